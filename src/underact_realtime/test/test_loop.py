"""ControlLoop without ROS: the cycle, the deadlines and the change queue, on a fake clock."""
import threading

import pytest

from underact_core.closed_loop import Rates, simulate
from underact_core.control_laws import OuterLoopGains
from underact_core.hardware import SimulatedHardware
from underact_core.model import SIMULATION_ARM
from underact_core.switched_controller import SwitchedController
from underact_realtime.loop import ControlLoop

pytestmark = pytest.mark.unit


class Sink:
    def __init__(self):
        self.items = []

    def put(self, k, sample, output, t_read, t_done):
        self.items.append((k, sample, output))

    def backlog(self):
        return 0


class FakeClock:
    """Time advances only by sleeping (and by the stalls a test adds)."""

    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += dt


def make(rate=100.0, x0=(2.0, 0.0, 2.0, 0.0)):
    hw = SimulatedHardware(SIMULATION_ARM, rate, 1000.0, x0)
    return hw, SwitchedController(SIMULATION_ARM, control_rate=rate)


def test_lockstep_loop_gives_the_samples_of_simulate():
    hw, control = make()
    sink = Sink()
    loop = ControlLoop(hw, control, sink, "lockstep", steps=300)
    loop.run()
    expected = simulate(SIMULATION_ARM, (2.0, 0.0, 2.0, 0.0), (0, 0, 0, 0), 3.0, Rates(100.0, 1000.0))
    assert [s.x for _, s, _ in sink.items] == expected.x              # x_0 .. x_300, the last unanswered
    assert [o.command for _, _, o in sink.items[:-1]] == expected.command
    assert sink.items[-1][2] is None and loop.stats.cycles == 300 and loop.error is None


def test_a_stalled_wake_up_holds_the_torque_over_the_missed_periods_and_is_counted():
    hw, control = make()
    clock = FakeClock()
    sink = Sink()
    sleeps = []

    def sleep(dt):
        sleeps.append(dt)
        clock.sleep(dt)
        if len(sleeps) == 10:
            clock.t += 0.035          # the process was away for 3.5 periods
    loop = ControlLoop(hw, control, sink, "realtime", steps=50, clock=clock.now, sleep=sleep)
    loop.run()
    st = loop.stats
    assert st.overruns == 3 and st.cycles == 47 and st.late == 0
    ks = [k for k, _, o in sink.items if o is not None]
    assert ks[:10] == list(range(10)) and ks[10] == 13      # periods 10, 11, 12 were held, not computed
    stamps = [s.stamp for _, s, o in sink.items if o is not None]
    assert stamps[10] == 130_000_000                        # the plant moved on in time meanwhile
    assert hw.k == 50


def test_changes_apply_between_cycles_never_inside_one():
    hw, control = make()
    seen = []

    class Watch(Sink):
        def put(self, k, sample, output, t_read, t_done):
            seen.append((k, control.controllers[1].gains.kp))
            if k == 5:
                loop.submit(lambda c: c.set_gains(1, OuterLoopGains(100.0, 14.0)))
    loop = ControlLoop(hw, control, Watch(), "lockstep", steps=10)
    loop.run()
    assert [kp for k, kp in seen if k <= 5] == [49.0] * 6
    assert [kp for k, kp in seen[6:]] == [100.0] * len(seen[6:]) and loop.stats.changes_applied == 1


def test_a_hardware_error_ends_the_loop_with_the_motor_off():
    hw, control = make(x0=(0.0, 1e200, 0.5, 1e200))
    loop = ControlLoop(hw, control, Sink(), "lockstep", steps=10)
    loop.run()
    assert "diverged" in loop.error and hw.held == 0.0 and not hw.active


def test_a_stop_request_ends_an_endless_loop():
    hw, control = make()
    stop = threading.Event()

    class StopAt(Sink):
        def put(self, k, *rest):
            if k == 20:
                stop.set()
    loop = ControlLoop(hw, control, StopAt(), "lockstep", steps=None, stop=stop)
    loop.run()
    assert loop.stats.cycles == 21 and loop.error is None


def test_an_unknown_mode_is_refused():
    hw, control = make()
    with pytest.raises(ValueError, match="loop mode"):
        ControlLoop(hw, control, mode="sometimes")
