"""S6 (wiring.py): the checks as pure functions, and their false-alarm margin on the closed
loop: the prototype cases x_d1..x_d4 and the thesis cases (from rest at 0 to minus their
initial state, since the board's angles start at 0) with the prototype gains, through the
session, the board's firmware and the Table 5.1 arm in simulated time, at 1 kHz, with 1 % of
the bytes damaged both ways, and at 2048 Hz on the compact frames.  The margins printed
(-s) are the README's."""
import random

import pytest

from underact_board_driver.drive import duty_for_torque
from underact_board_driver.emulator.plant import ArmPlant
from underact_board_driver.encoders import ELBOW_ENCODER, SHOULDER_ENCODER
from underact_board_driver.firmware import BoardFirmware
from underact_board_driver.session import RUN, BoardSession, SessionConfig
from underact_board_driver.wiring import (FrozenTrack, WiringConfig, duty_applied, frozen_step, shoulder_residual)
from underact_core.cases import PROTOTYPE_CASES, THESIS_CASES
from underact_core.control_laws import OuterLoopGains
from underact_core.interfaces import sample_time_ns
from underact_core.model import PROTOTYPE_ARM, mass_matrix
from underact_core.switched_controller import SwitchedController

pytestmark = pytest.mark.unit

W = WiringConfig()
RPC = (SHOULDER_ENCODER.radians_per_count, ELBOW_ENCODER.radians_per_count)


def travel_after(torque, seconds, dt=1e-3):
    duty = duty_for_torque(W.motor, torque, 0.0)
    track, n = FrozenTrack(0), 0.0
    for _ in range(round(seconds / dt)):
        track, n = frozen_step(W, track, 0, duty, True, dt, RPC[0])
    return n


def test_frozen_needs_a_torque_beyond_friction_and_counts_only_while_the_count_stands():
    assert travel_after(0.09, 5.0) == 0.0                     # under the friction allowance: stiction holds
    assert travel_after(0.3, 0.021) >= W.frozen_counts         # 0.3 N m: 8 counts in 21 ms on the slowest arm
    assert travel_after(0.3, 0.015) < W.frozen_counts
    track, _ = frozen_step(W, FrozenTrack(0), 0, 458, True, 1e-3, RPC[0])
    track, n = frozen_step(W, track, 1, 458, True, 1e-3, RPC[0])   # the count moved: start again
    assert n == 0.0 and track.travel == 0.0
    _, n = frozen_step(W, FrozenTrack(0), 0, 2047, False, 1.0, RPC[0])   # bridge off: no torque
    assert n == 0.0


def test_the_residual_is_the_friction_for_a_motion_the_model_made():
    # constant torque on the straight arm, elbow following: the residual is ~0, far inside the bound
    m11, m12, m22 = mass_matrix(PROTOTYPE_ARM, 0.0)
    a1 = 0.3 / (m11 - m12 * m12 / m22)
    a2 = -m12 / m22 * a1
    span = 0.02
    q = [(0.5 * a1 * t * t, 0.5 * a2 * t * t) for t in (0.1, 0.1 + span, 0.1 + 2 * span)]
    residual, bound = shoulder_residual(W, *q, span, 0.3, RPC)
    assert abs(residual) < 0.25 * bound and bound >= W.friction_torque
    q_rev = [(-a, -b) for a, b in q]                           # the same motion, sign reversed
    residual, bound = shoulder_residual(W, *q_rev, span, 0.3, RPC)
    assert -residual > bound


def test_the_reported_duty_may_be_any_sent_in_the_latency_window():
    sent = [(i, 100 + i, True) for i in range(20)]
    assert duty_applied(119, sent, 20) and duty_applied(112, sent, 20) and duty_applied(111, sent, 20)
    assert not duty_applied(100, sent, 20) and not duty_applied(1800, sent, 20)
    assert duty_applied(0, [(5, 0, False)], 6)                # the session keeps ENABLE off as duty 0


# ------------------------------------------------------------------------- the closed loop
PROTOTYPE_GAINS = (OuterLoopGains(196.0, 28.0), OuterLoopGains(2500.0, 100.0))   # config/gains_prototype.yaml
TICK = 1e-4


def closed_loop(desired, seconds=3.0, rate=1000.0, compact=False, damage=0.0, seed=1):
    """The session against the firmware and the arm, the switched controller answering each
    sample at once; bytes damaged (one bit flipped) with probability `damage` both ways."""
    baud = 115200
    config = SessionConfig(stream_rate=rate, baud=baud, compact=compact)
    s, fw, plant = BoardSession(config), BoardFirmware(), ArmPlant(8192)
    control = SwitchedController(PROTOTYPE_ARM, *PROTOTYPE_GAINS, control_rate=rate, x_desired=desired)
    rng = random.Random(seed)

    def damaged(data):
        if not damage:
            return data
        out = bytearray(data)
        for i in range(len(out)):
            if rng.random() < damage:
                out[i] ^= 1 << rng.randrange(8)
        return bytes(out)
    t, next_sample, k = 0.0, None, 0

    def to_board(data):
        nonlocal next_sample
        if data:
            plant.advance(t)
            fw.receive(damaged(data), t, (SHOULDER_ENCODER.counts(plant.x[0]), ELBOW_ENCODER.counts(plant.x[2])))
            plant.set_drive(fw.applied_duties()[0], fw.bridge_enabled)
            if fw.stream_rate and next_sample is None:
                next_sample = t
    to_board(s.connect(t))
    while t < seconds:
        t += TICK
        if fw.check_watchdog(t):
            plant.advance(t)
            plant.set_drive(0, fw.bridge_enabled)
        plant.advance(t)
        if next_sample is not None and t >= next_sample - 1e-9:
            next_sample += 1.0 / fw.stream_rate
            frame = fw.board_frame((SHOULDER_ENCODER.counts(plant.x[0]), ELBOW_ENCODER.counts(plant.x[2])))
            for sample in s.receive(damaged(frame), t):
                to_board(s.command(control.step(sample_time_ns(k, rate), sample.x).command, t))
                k += 1
        to_board(s.poll(t))
    return s, plant


CASES = [("prototype", name, x) for name, x in PROTOTYPE_CASES.items()] + \
        [("thesis", name, tuple(-v for v in x)) for name, x in THESIS_CASES.items()]


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["1kHz", "1kHz, 1 % damaged bytes", "2048 Hz compact"])
@pytest.mark.parametrize("kind, name, desired", CASES, ids=[c[1] for c in CASES])
def test_the_closed_loop_never_trips_a_wiring_check(kind, name, desired, variant):
    kwargs = {"1kHz": {}, "1kHz, 1 % damaged bytes": {"damage": 0.01},
              "2048 Hz compact": {"rate": 2048.0, "compact": True}}[variant]
    s, plant = closed_loop(desired, **kwargs)
    st = s.stats
    print(f"{kind} {name} ({variant}): frozen peak {st.frozen_peak_counts:.2f} of {W.frozen_counts:g} counts, "
          f"residual beyond its bound for {st.reverse_longest_s * 1000:.0f} of {W.reverse_time * 1000:.0f} ms, "
          f"duty mismatch {st.duty_mismatch_longest} of {W.duty_frames} frames; final q "
          f"({plant.x[0]:+.3f}, {plant.x[2]:+.3f}), desired ({desired[0]:+.3f}, {desired[2]:+.3f})")
    assert s.state == RUN and st.wiring_faults == 0 and s.wiring_fault is None
    assert st.reference_losses == 0
    assert abs(plant.x[0]) + abs(plant.x[2]) > 0.5       # it was driven: the checks saw the move
