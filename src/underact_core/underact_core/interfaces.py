"""The graph's topic names and message conventions, and pure helpers to check messages.

Every node uses relative topic names, so a whole graph can be pushed into a namespace.

  joint_states            sensor_msgs/JointState  plant or board driver -> everyone
                          names (shoulder, elbow); position, velocity; effort = the torque
                          actually applied at the shoulder over the period that ended at this
                          sample (0 for the elbow); header.stamp = sample time.
  torque_command          std_msgs/Float64        supervisor -> plant or board driver (N m)
  controller1/torque      std_msgs/Float64        collocated PFL output, for inspection
  controller2/torque      std_msgs/Float64        non-collocated PFL output, for inspection
  controller1/command     sensor_msgs/JointState  the state the output was computed from
  controller2/command                             (its stamp, names, position, velocity)
                                                  with the output as the shoulder's effort
                                                  [u, 0]: the supervisor decides from that
                                                  state and pairs the outputs by its stamp
  supervisor/active_controller  std_msgs/Float64  1.0 or 2.0, once per decision
  supervisor/energy1, supervisor/energy2  std_msgs/Float64  E1, E2 of that state
  trajectory/desired      sensor_msgs/JointState  trajectory controller (in place of the two
                                                  controllers and the supervisor): its plan's
                                                  desired state of each sample it answers
                                                  (that sample's stamp), the plan's
                                                  feedforward torque as the shoulder's effort
  reference               sensor_msgs/JointState  desired state: position (qd1, qd2),
                                                  velocity (dqd1, dqd2); transient local
  clock                   rosgraph_msgs/Clock     plant in lockstep mode (sim time)
  diagnostics             diagnostic_msgs/DiagnosticArray  board driver: frame rate, bad and
                                                  dropped frames, watchdog trips, ...
  board/status            std_msgs/String         board driver, latched: connecting, running,
                                                  disconnected: <why>, fault: ...
"""
from __future__ import annotations

import math

JOINT_NAMES = ("shoulder", "elbow")

STATE_TOPIC = "joint_states"
COMMAND_TOPIC = "torque_command"
REFERENCE_TOPIC = "reference"
CONTROLLER_TORQUE_TOPIC = "controller{}/torque"
CONTROLLER_COMMAND_TOPIC = "controller{}/command"
ACTIVE_TOPIC = "supervisor/active_controller"
ENERGY_TOPIC = "supervisor/energy{}"
TRAJECTORY_DESIRED_TOPIC = "trajectory/desired"


class MessageError(ValueError):
    """A message that does not describe the arm; the text says what is wrong."""


def state_from_arrays(names, position, velocity) -> tuple:
    """(q1, dq1, q2, dq2) from JointState fields, or MessageError naming what is wrong."""
    names = tuple(names)
    if names != JOINT_NAMES:
        raise MessageError(f"joint names must be {list(JOINT_NAMES)}, got {list(names)}")
    if len(position) != 2 or len(velocity) != 2:
        raise MessageError(
            f"position and velocity must have 2 entries each, got {len(position)} and {len(velocity)}")
    x = (float(position[0]), float(velocity[0]), float(position[1]), float(velocity[1]))
    if not all(math.isfinite(v) for v in x):
        raise MessageError(f"state has a non-finite value: {list(x)}")
    return x


def reference_from_arrays(names, position, velocity) -> tuple:
    """Desired state from a reference JointState; velocity may be empty (zero)."""
    if len(velocity) == 0:
        velocity = (0.0, 0.0)
    return state_from_arrays(names, position, velocity)


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def sample_time_ns(k: int, control_rate: float) -> int:
    """Stamp of sample k at control_rate, rounded to the nanosecond, never accumulated."""
    return int(round(k * 1e9 / control_rate))
