"""The rollout supervisor (rollout.py): its bound against eq. 3.37 on the case the improved rule
alone settles late (x_d1 at 1 kHz), and on x1 and x_d2 (where other switch costs lost a target),
under `realistic`; that a look which finds
nothing better leaves the base rule as it is; and one-line errors for bad settings."""
import math

import pytest

from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_core.closed_loop import simulate
from underact_core.conditions import REALISTIC
from underact_core.control_laws import PROTOTYPE_GAINS, pd_gains
from underact_core.errors import ParameterError
from underact_core.metrics import both_joints_settling_time
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM
from underact_core.rollout import RolloutConfig
from underact_core.switched_controller import SwitchedController
from underact_core.switching import IMPROVED_SWITCHING, SwitchingConfig

pytestmark = pytest.mark.slow

ORIGIN = (0.0, 0.0, 0.0, 0.0)
PROTOTYPE_PD = pd_gains(PROTOTYPE_GAINS)     # simulate()'s gains1 / gains2
XD1 = PROTOTYPE_CASES["xd1"]


def _bound(plant, x0, xd, duration, rate, gains):
    kw = dict(**gains, **REALISTIC.simulate_kwargs(rate))
    thesis = simulate(plant, x0, xd, duration, switching=SwitchingConfig(), **kw)
    rolled = simulate(plant, x0, xd, duration, switching=IMPROVED_SWITCHING, rollout=RolloutConfig(), **kw)
    return thesis, rolled


def _settling(tr, xd):
    """Both joints within the band from then on (None: never)."""
    return both_joints_settling_time(tr.t, tr.x, xd)


def _final(tr, xd):
    return max(abs(tr.x[-1][0] - xd[0]), abs(tr.x[-1][2] - xd[2]))


def test_rollout_settles_xd1_at_1khz_no_later_than_eq_3_37_with_5x_fewer_switches():
    thesis, rolled = _bound(PROTOTYPE_ARM, ORIGIN, XD1, 20.0, 1000.0, PROTOTYPE_PD)
    assert _final(rolled, XD1) <= 0.005
    assert rolled.switches * 5 <= thesis.switches
    assert _settling(rolled, XD1) <= _settling(thesis, XD1)
    # the improved rule alone settles this case later than eq. 3.37 (docs/friction.md section 6)
    alone = simulate(PROTOTYPE_ARM, ORIGIN, XD1, 20.0, switching=IMPROVED_SWITCHING, **PROTOTYPE_PD,
                     **REALISTIC.simulate_kwargs(1000.0))
    assert _settling(alone, XD1) > _settling(thesis, XD1)


def test_rollout_keeps_the_bound_on_x1():
    thesis, rolled = _bound(SIMULATION_ARM, THESIS_CASES["x1"], ORIGIN, 30.0, 100.0, {})
    assert _final(rolled, ORIGIN) <= 0.005
    assert rolled.switches * 5 <= thesis.switches
    assert _settling(rolled, ORIGIN) <= _settling(thesis, ORIGIN)


def test_rollout_keeps_the_bound_on_xd2_at_1khz():
    xd2 = PROTOTYPE_CASES["xd2"]
    thesis, rolled = _bound(PROTOTYPE_ARM, ORIGIN, xd2, 20.0, 1000.0, PROTOTYPE_PD)
    assert _final(rolled, xd2) <= 0.005
    assert rolled.switches * 5 <= thesis.switches
    assert _settling(rolled, xd2) <= _settling(thesis, xd2)


def test_a_look_that_finds_nothing_better_leaves_the_base_rule_as_it_is():
    never = RolloutConfig(margin=1e9, horizon=0.2, hold=0.1)   # cheaper by 1e9 s: never
    kw = dict(**PROTOTYPE_PD, **REALISTIC.simulate_kwargs(1000.0))
    base = simulate(PROTOTYPE_ARM, ORIGIN, XD1, 1.0, switching=IMPROVED_SWITCHING, **kw)
    looked = simulate(PROTOTYPE_ARM, ORIGIN, XD1, 1.0, switching=IMPROVED_SWITCHING, rollout=never, **kw)
    assert looked.active == base.active and looked.x == base.x and looked.switches == base.switches
    control = SwitchedController(PROTOTYPE_ARM, switching=IMPROVED_SWITCHING, control_rate=1000.0,
                                 x_desired=XD1, rollout=never, **PROTOTYPE_PD)
    for k in range(100):
        control.step(k * 1_000_000, (0.0, 0.0, 0.0, 0.0))
    assert control.supervisor.looks > 0 and control.supervisor.overrides == 0


@pytest.mark.parametrize("field, value", [("period", 0.0), ("horizon", -1.0), ("step", math.nan),
                                          ("torque_limit", 0.0), ("switch_cost", -0.1), ("margin", math.inf)])
def test_bad_rollout_settings_are_one_line_naming_the_field(field, value):
    with pytest.raises(ParameterError) as excinfo:
        RolloutConfig(**{field: value})
    message = str(excinfo.value)
    assert field in message and "\n" not in message


def test_a_step_longer_than_the_period_is_refused():
    with pytest.raises(ParameterError) as excinfo:
        RolloutConfig(step=0.05, period=0.02)
    assert "step" in str(excinfo.value) and "period" in str(excinfo.value)
