"""The sensings the studies can run the controllers on (`--sensing`).

    ideal           the plant's exact state (the default; the figures quoted so far)
    board           what the board path gives: the encoders' quantisation (4288 / 4096 counts
                    per revolution, underact_board_driver.encoders) and the driver's velocity
                    filter at its default cutoff (SessionConfig, 50 Hz), formed at the control
                    rate (the bringup streams one board frame per control period); the
                    controllers' rest-speed deadband 0, the exact test dq == 0
    board-deadband  the same sensing, the controllers with the deadband it gives
                    (underact_core.sensing.rest_speed: one count through the filter)

`sensing_kwargs(name, control_rate)` is what simulate() / simulate_batch() take for one.
"""
from __future__ import annotations

from underact_core.batch import Sensor
from underact_core.errors import ParameterError

SENSINGS = ("ideal", "board", "board-deadband")


def board_sensor() -> Sensor:
    """The board path's sensing as a batch.Sensor: the encoders and the driver's default filter."""
    from underact_board_driver.encoders import ELBOW_ENCODER, SHOULDER_ENCODER
    from underact_board_driver.session_config import SessionConfig
    return Sensor((SHOULDER_ENCODER.radians_per_count, ELBOW_ENCODER.radians_per_count), 0,
                  SessionConfig().velocity_cutoff_hz)


def sensing_kwargs(name: str, control_rate: float) -> dict:
    """simulate()'s sensor and rest_speed for the sensing `name` (one of SENSINGS)."""
    if name not in SENSINGS:
        raise ParameterError(f"sensing must be one of {', '.join(SENSINGS)}, got {name!r}")
    if name == "ideal":
        return {}
    sensor = board_sensor()
    speeds = sensor.rest_speeds(1.0 / control_rate) if name == "board-deadband" else (0.0, 0.0)
    return {"sensor": sensor, "rest_speed": speeds}
