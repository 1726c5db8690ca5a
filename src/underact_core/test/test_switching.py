"""The supervisor's switching index (eqs. 3.35-3.37) and its optional hysteresis and dwell."""
import math
import random
import re

import pytest

from underact_core.control_laws import COLLOCATED, NONCOLLOCATED
from underact_core.errors import ParameterError
from underact_core.switching import Supervisor, SwitchingConfig, error_energies, thesis_rule

pytestmark = pytest.mark.unit

ORIGIN = (0.0, 0.0, 0.0, 0.0)


def state_with_energies(a, b):
    """A state whose error energies about the origin are exactly (a^2, b^2)."""
    return (a, 0.0, b, 0.0)


def test_thesis_rule_hand_cases():
    assert thesis_rule(2.0, 1.0) == COLLOCATED        # E1 > E2
    assert thesis_rule(1.0, 1.0) == NONCOLLOCATED     # tie goes to controller 2
    assert thesis_rule(0.0, 0.0) == NONCOLLOCATED
    assert thesis_rule(1.0, 2.0) == NONCOLLOCATED     # E1 < E2
    assert thesis_rule(1e-12, 0.0) == COLLOCATED


def test_error_energies_by_hand():
    x = (1.0, 2.0, 3.0, 4.0)
    xd = (0.5, 0.0, 1.0, 1.0)
    # e1 = -0.5, de1 = -2 -> 0.25 + 4 = 4.25; e2 = -2, de2 = -3 -> 4 + 9 = 13
    assert error_energies(x, xd) == (4.25, 13.0)
    assert error_energies((0.0, 0.0, 2.0, 0.0), ORIGIN) == (0.0, 4.0)
    assert error_energies((2.0, 0.0, 0.0, 0.0), ORIGIN) == (4.0, 0.0)
    assert error_energies(xd, xd) == (0.0, 0.0)


def test_default_supervisor_is_the_thesis_rule_at_every_sample():
    rng = random.Random(42)
    sup = Supervisor()
    expected_switches = 0
    previous = None
    for k in range(3000):
        if k % 7 == 0:       # exact ties E1 == E2 (e1 = dq2 error, de1 = q2 error)
            a, b = rng.uniform(-2, 2), rng.uniform(-2, 2)
            x = (a, b, b, a)
        else:
            x = tuple(rng.uniform(-2, 2) for _ in range(4))
        xd = tuple(rng.uniform(-0.5, 0.5) for _ in range(4)) if k % 3 == 0 else ORIGIN
        expected = thesis_rule(*error_energies(x, xd))
        got = sup.select(0.01 * k, x, xd)
        assert got == expected, f"sample {k}: supervisor {got}, eq. 3.37 {expected}"
        assert sup.active == got
        assert sup.energies == error_energies(x, xd)
        if previous is not None and got != previous:
            expected_switches += 1
        previous = got
    assert sup.switches == expected_switches
    assert expected_switches > 100


def test_supervisor_has_no_decision_before_the_first_sample():
    sup = Supervisor()
    assert sup.active is None and sup.switches == 0
    assert all(math.isnan(e) for e in sup.energies)


def test_first_decision_is_not_a_switch():
    for a, b, first in ((2.0, 1.0, COLLOCATED), (1.0, 2.0, NONCOLLOCATED)):
        sup = Supervisor(SwitchingConfig(hysteresis_ratio=1.0, hysteresis_band=1.0, min_dwell=5.0))
        # Even with hysteresis and dwell, the first decision is eq. 3.37.
        assert sup.select(0.0, state_with_energies(a, b), ORIGIN) == first
        assert sup.switches == 0


def select_after(config, first_state, state):
    sup = Supervisor(config)
    sup.select(0.0, first_state, ORIGIN)
    return sup, sup.select(1.0, state, ORIGIN)


START_IN_1 = state_with_energies(2.0, 0.0)
START_IN_2 = state_with_energies(0.0, 2.0)


def test_hysteresis_ratio_hand_cases():
    cfg = SwitchingConfig(hysteresis_ratio=0.5625)   # k = 1.5625: 4 * k = 6.25 exactly
    # Active 1 leaves for 2 only if E2 >= k E1.
    assert select_after(cfg, START_IN_1, state_with_energies(2.0, 2.25))[1] == COLLOCATED    # E2 = 5.0625 < 6.25
    assert select_after(cfg, START_IN_1, state_with_energies(2.0, 2.5))[1] == NONCOLLOCATED  # E2 = 6.25, on the edge
    assert select_after(cfg, START_IN_1, state_with_energies(2.0, 3.0))[1] == NONCOLLOCATED  # E2 = 9
    # Active 2 leaves for 1 only if E1 > k E2.
    assert select_after(cfg, START_IN_2, state_with_energies(2.25, 2.0))[1] == NONCOLLOCATED
    assert select_after(cfg, START_IN_2, state_with_energies(2.5, 2.0))[1] == NONCOLLOCATED  # E1 = k E2: stays
    assert select_after(cfg, START_IN_2, state_with_energies(3.0, 2.0))[1] == COLLOCATED
    sup, active = select_after(cfg, START_IN_2, state_with_energies(3.0, 2.0))
    assert sup.switches == 1


def test_hysteresis_band_hand_cases():
    cfg = SwitchingConfig(hysteresis_band=1.25)
    # Active 1: to 2 only if E2 >= E1 + 1.25.  E1 = 1.
    assert select_after(cfg, START_IN_1, state_with_energies(1.0, 1.25))[1] == COLLOCATED    # 1.5625
    assert select_after(cfg, START_IN_1, state_with_energies(1.0, 1.5))[1] == NONCOLLOCATED  # 2.25 = 1 + 1.25
    # Active 2: to 1 only if E1 > E2 + 1.25.  E2 = 1.
    assert select_after(cfg, START_IN_2, state_with_energies(1.5, 1.0))[1] == NONCOLLOCATED  # 2.25, edge: stays
    assert select_after(cfg, START_IN_2, state_with_energies(1.75, 1.0))[1] == COLLOCATED    # 3.0625


@pytest.mark.parametrize("ratio,band", [(0.3, 0.0), (0.0, 0.2), (0.5, 0.1)])
def test_hysteresis_keeps_active_inside_band_and_switches_outside(ratio, band):
    cfg = SwitchingConfig(hysteresis_ratio=ratio, hysteresis_band=band)
    k = 1.0 + ratio
    rng = random.Random(int(100 * ratio + 1000 * band))
    stayed = switched = 0
    for _ in range(2000):
        a, b = rng.uniform(0, 1.5), rng.uniform(0, 1.5)
        e1, e2 = a * a, b * b
        for start in (START_IN_1, START_IN_2):
            sup, got = select_after(cfg, start, state_with_energies(a, b))
            before = COLLOCATED if start is START_IN_1 else NONCOLLOCATED
            if e1 > k * e2 + band:
                assert got == COLLOCATED
            elif e2 >= k * e1 + band:
                assert got == NONCOLLOCATED
            else:
                assert got == before, f"inside the band (E1={e1}, E2={e2}) the active controller must stay"
            stayed += got == before
            switched += got != before
            assert sup.switches == int(got != before)
    assert stayed > 100 and switched > 100


def test_hysteresis_switches_less_than_the_thesis_rule_on_a_chattering_sequence():
    # E1 and E2 cross back and forth by a small margin: the thesis rule follows every crossing.
    seq = [state_with_energies(1.0 + 0.01 * (-1) ** k, 1.0) for k in range(100)]
    plain, braked = Supervisor(), Supervisor(SwitchingConfig(hysteresis_ratio=0.1))
    for k, x in enumerate(seq):
        plain.select(0.01 * k, x, ORIGIN)
        braked.select(0.01 * k, x, ORIGIN)
    assert plain.switches == 99
    assert braked.switches == 0


def test_min_dwell_blocks_switch_before_dwell_time_and_allows_after():
    sup = Supervisor(SwitchingConfig(min_dwell=0.125))
    in_1, in_2 = state_with_energies(2.0, 1.0), state_with_energies(1.0, 2.0)
    assert sup.select(0.0, in_1, ORIGIN) == COLLOCATED
    assert sup.select(0.0625, in_2, ORIGIN) == COLLOCATED      # 0.0625 s since the first decision
    assert sup.switches == 0
    assert sup.select(0.125, in_2, ORIGIN) == NONCOLLOCATED    # exactly the dwell: allowed
    assert sup.switches == 1
    assert sup.select(0.1875, in_1, ORIGIN) == NONCOLLOCATED   # 0.0625 s after the switch
    assert sup.select(0.24, in_1, ORIGIN) == NONCOLLOCATED
    assert sup.switches == 1
    assert sup.select(0.25, in_1, ORIGIN) == COLLOCATED        # 0.125 s after the switch
    assert sup.switches == 2
    assert sup.last_switch_time == 0.25


def test_min_dwell_does_not_delay_staying():
    # While a switch is blocked the energies are still reported.
    sup = Supervisor(SwitchingConfig(min_dwell=1.0))
    sup.select(0.0, state_with_energies(2.0, 1.0), ORIGIN)
    sup.select(0.5, state_with_energies(1.0, 3.0), ORIGIN)
    assert sup.energies == (1.0, 9.0)
    assert sup.active == COLLOCATED


def test_switch_counter_counts_changes():
    sup = Supervisor()
    pattern = [1, 1, 2, 2, 2, 1, 2, 1, 1, 2]
    for k, which in enumerate(pattern):
        x = state_with_energies(2.0, 1.0) if which == 1 else state_with_energies(1.0, 2.0)
        assert sup.select(0.01 * k, x, ORIGIN) == which
    assert sup.switches == 5   # 1->2, 2->1, 1->2, 2->1, 1->2


@pytest.mark.parametrize("name", ["hysteresis_ratio", "hysteresis_band", "min_dwell"])
@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf, True, "0", None])
def test_invalid_switching_config_names_the_parameter(name, value):
    with pytest.raises(ParameterError) as excinfo:
        SwitchingConfig(**{name: value})
    assert re.search(rf"\b{name}\b", str(excinfo.value)), str(excinfo.value)
    assert "\n" not in str(excinfo.value)
