"""Trajectory controller node: the optimal-control baseline in place of both controllers and the supervisor.

`trajectory_controller` (node trajectory_controller) runs underact_core.tracking's
TrajectoryController: a plan from the state of the first sample to the desired state
(underact_core.planning, direct collocation), tracked sample by sample.  For every sample on
joint_states it publishes the command on torque_command, once per stamp (a sample the
lockstep plant sends again is not answered again: the plant takes one command per sample),
and, while a reader is matched, the plan's desired state of that sample on
trajectory/desired (sensor_msgs/JointState, effort = the plan's feedforward torque).

With no supervisor in the graph this node is the one reader of /reference (the same three
subscriptions as the supervisor's, underact_control.reference_input.ReferenceInput): a new
desired state is applied from the next sample it answers, and logged with that sample's stamp
(docs/design.md, "The trajectory controller and the one reference").  A new desired state
replans: in a planner process while the pose is held (replan_in_background true, for real time) or
within the next sample (false: lockstep, where the plant waits and the run stays
deterministic).

Without plan_file the node plans from the first sample it gets, in a thread; the samples
that come meanwhile (in real time) are not answered, so the plant holds its torque (0 N m
at the start: the horizontal arm stays at rest), and the newest one is answered once the plan
is there.  In lockstep the plant waits for that answer, re-sending the sample after its
lockstep_timeout, which the node does not answer twice.  With plan_file the saved Plan is
loaded at start (its goal must be desired_state) and nothing is planned for it.

Parameters: the Param table TRAJECTORY_PARAMETERS below, arm.* (the model the plan is made
on and tracked with), desired_state (settable while running: replans).
"""
from __future__ import annotations

import collections
import threading
from dataclasses import dataclass

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from underact_core.errors import ParameterError
from underact_core.interfaces import COMMAND_TOPIC, STATE_TOPIC, TRAJECTORY_DESIRED_TOPIC
from underact_ros import cdr
from underact_ros.messages import accepted_state
from underact_ros.parameters import Param, control_rate_param, declare_arm, declare_parameters, desired_state_param
from underact_ros.qos import reliable_qos
from underact_ros.sample_publisher import SamplePublisher
from underact_ros.spin import spin_node

from .reference_input import ReferenceInput
from .runtime_parameters import desired_after

NODE_NAME = "trajectory_controller"
CONDITION_CHOICES = ("", "thesis", "realistic")

# the node's own rows, beside arm.* and desired_state; the realtime control process's
# trajectory_controller node declares the same table (underact_realtime.control_loop)
TRAJECTORY_PARAMETERS = (
    Param("plan_file", "", "a saved Plan (.npz, underact_core.planning.Plan.save) to track; its goal must be "
          "desired_state; empty = plan from the first sample's state at start"),
    control_rate_param(100.0),
    Param("torque_limit", 1.41, "N m: the plan's torque limit (PlanConfig.torque_limit; the plant's saturation)",
          low=0.0, low_open=True),
    Param("conditions", "", "a named condition set (underact_core.conditions) the plan respects: realistic = its "
          "1.41 N m and the Table 5.2 motor's voltage limit; thesis = torque_limit (the set has no limit, a plan needs "
          "one), no motor; empty = torque_limit, no motor", choices=CONDITION_CHOICES),
    Param("replan_in_background", True, "a new desired state is planned in a planner process while the pose is held "
          "(real time); false: within the next sample, the run waits for it (lockstep, deterministic)"),
)


@dataclass(frozen=True)
class TrajectorySetup:
    """What a trajectory_controller node's parameters give: the model, the plan's config,
    the saved plan (or None), the desired state, the control rate, background replanning."""
    model: object
    config: object
    plan: object
    desired: tuple
    control_rate: float
    background: bool
    plan_file: str


def plan_config_for(torque_limit: float, conditions: str = ""):
    """The PlanConfig of a torque limit, or of a named condition set's limit and motor."""
    from underact_core.planning import PlanConfig
    limit, motor = float(torque_limit), None
    if conditions:
        from underact_core.conditions import condition_set
        c = condition_set(conditions)
        # the thesis set has no actuator limit, but a plan needs one (without it the least time
        # is zero): there the plan keeps torque_limit
        limit = c.torque_limit if c.torque_limit > 0 else limit
        motor = c.motor
    return PlanConfig(torque_limit=limit, motor=motor)


def load_plan(path: str, what: str = "parameter plan_file"):
    """The Plan saved at `path`; ParameterError (one line) when it cannot be read."""
    from underact_core.planning import Plan, PlanningError
    try:
        return Plan.load(path)
    except PlanningError as exc:
        raise ParameterError(f"{what}: {exc}") from None
    except OSError as exc:
        raise ParameterError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None


def plan_path_for(record: str) -> str:
    """Where a recorded run's plan goes: beside the recording, <path without .mcap>.plan.npz
    (a bag directory D: D.plan.npz), so the bag and its plan travel as a pair."""
    base = record.rstrip("/")
    if base.endswith(".mcap"):
        base = base[:-len(".mcap")]
    return base + ".plan.npz"


def plan_record(plan, file: str, source: str) -> dict:
    """The bag's metadata record underact.plan: Plan.metadata(), the saved plan's file, how it
    was made ("planned at start", "planned by the bringup", "loaded from PATH")."""
    return {**plan.metadata(), "file": file, "source": source}


def same_state(a, b, tol: float = 1e-9) -> bool:
    return len(a) == len(b) == 4 and all(abs(float(u) - float(v)) <= tol for u, v in zip(a, b))


def declare_trajectory(node) -> TrajectorySetup:
    """Declare the trajectory controller's parameters on `node` (arm.*, the table,
    desired_state) and check them together; ParameterError, one line, for a bad one."""
    model = declare_arm(node)
    p = declare_parameters(node, TRAJECTORY_PARAMETERS + (desired_state_param(),))
    config = plan_config_for(p["torque_limit"], p["conditions"])
    desired = tuple(p["desired_state"])
    plan = None
    if p["plan_file"]:
        plan = load_plan(p["plan_file"])
        goal = tuple(float(v) for v in plan.x_goal)
        if not same_state(goal, desired):
            raise ParameterError(f"parameter plan_file {p['plan_file']} goes to {list(goal)}, but desired_state is "
                                 f"{list(desired)}: give desired_state the plan's goal")
    return TrajectorySetup(model, config, plan, desired, p["control_rate"], p["replan_in_background"], p["plan_file"])


def make_tracker(setup: TrajectorySetup, control_rate: float, background: bool) -> GuardedTracker:
    """The TrajectoryController of a node's setup (holding its saved plan, if any), guarded."""
    from underact_core.tracking import TrajectoryController
    # a saved plan's goal is desired_state to 1e-9 (declare_trajectory): the tracker holds a
    # plan for its reference only when they are equal, so the reference is the plan's own goal
    desired = tuple(float(v) for v in setup.plan.x_goal) if setup.plan is not None else setup.desired
    return GuardedTracker(TrajectoryController(setup.model, control_rate=control_rate, x_desired=desired,
                                               plan_config=setup.config, plan=setup.plan, background=background))


def describe_plan(plan) -> str:
    """One line on a plan: where from, where to, how long, how it was made."""
    return (f"plan {[round(float(v), 6) for v in plan.x0]} -> {[round(float(v), 6) for v in plan.x_goal]}: "
            f"{float(plan.duration):.3f} s, {plan.config.intervals} intervals, torque limit {plan.config.torque_limit:g} N m, "
            f"solved in {float(plan.solve_time_s):.2f} s")


class GuardedTracker:
    """A TrajectoryController that a loop can step whatever the solver says: step() never
    raises.  A plan that cannot be made (PlanningError, when a new reference is planned within
    a sample) is noted in `errors` (for a log line off the loop) and from then on the shoulder
    is held where it is, with the tracker's own hold gains and the elbow free, until the next
    reference.  reference, switches, plan, last, prepare, set_reference and close are the
    tracker's; desired(stamp) is its desired_at's."""

    def __init__(self, tracker):
        self.tracker = tracker
        self.failed_hold = None          # q1 held after a failed plan, or None
        self.errors = collections.deque()
        self.last = None

    def step(self, stamp, x):
        from underact_core.planning import PlanningError
        from underact_core.switched_controller import ControlOutput
        from underact_core.tracking import TRACKING
        if self.failed_hold is None:
            try:
                self.last = self.tracker.step(stamp, x)
                return self.last
            except PlanningError as exc:
                self.failed_hold = float(x[0])
                self.errors.append(f"no plan from {[float(v) for v in x]} to {list(self.tracker.reference)}: {exc}; "
                                   f"holding the shoulder at {self.failed_hold:g} rad until a new reference")
        if self.last is not None and stamp == self.last.stamp:
            return self.last
        kp, kv = self.tracker.hold_gains
        u = -kp * (x[0] - self.failed_hold) - kv * x[1]
        self.last = ControlOutput(stamp, u, u, TRACKING, u, (float("nan"), float("nan")))
        return self.last

    def set_reference(self, value):
        if tuple(float(v) for v in value) != tuple(self.tracker.reference):
            self.failed_hold = None
        self.tracker.set_reference(value)

    def prepare(self, x):
        return self.tracker.prepare(x)

    def desired(self, stamp):
        return None if self.failed_hold is not None else self.tracker.desired_at(stamp)

    def close(self):
        self.tracker.close()

    @property
    def reference(self):
        return self.tracker.reference

    @property
    def switches(self):
        return self.tracker.switches

    @property
    def plan(self):
        return self.tracker.plan

    @property
    def planning_error(self):
        return self.tracker.planning_error


class TrajectoryControllerNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        s = declare_trajectory(self)
        self.setup = s
        self.controller = make_tracker(s, s.control_rate, s.background)
        log = self.get_logger()
        log.info(f"trajectory controller at {s.control_rate:g} Hz, desired {list(s.desired)}, "
                 + (describe_plan(s.plan) + f" (from {s.plan_file})" if s.plan is not None
                    else "planning from the first sample"))
        self.last_stamp = None        # the newest stamp answered
        self.latest = None            # (stamp, x) of the newest sample while the first plan is made
        self.preparing = None         # the thread that makes the first plan
        self.prepare_error = None
        self.prepared = False
        self.reported_plan = s.plan
        self.reported_error = ""
        self.command_out = SamplePublisher(self.create_publisher(Float64, COMMAND_TOPIC, reliable_qos()))
        self.desired_out = SamplePublisher(
            self.create_publisher(JointState, TRAJECTORY_DESIRED_TOPIC, reliable_qos()))
        self.create_subscription(JointState, STATE_TOPIC, self.on_state, reliable_qos(), raw=True)
        self.pending_reference = None
        self.reference_input = ReferenceInput(self, self.on_reference)
        from underact_ros.parameters import add_set_check
        add_set_check(self, desired_after)
        self.add_post_set_parameters_callback(lambda params: self.on_reference(desired_after(params)))
        self.ready_timer = None

    # ------------------------------------------------------------ the reference
    def on_reference(self, value):
        """A new desired state (from /reference or the desired_state parameter): applied from
        the next sample answered."""
        if value is None:
            return
        self.pending_reference = tuple(float(v) for v in value)

    def _apply_reference(self, stamp):
        value, self.pending_reference = self.pending_reference, None
        if value is None or same_state(value, self.controller.reference, 0.0):
            return
        self.controller.set_reference(value)
        self.get_logger().info(f"desired state now {list(value)} from sample stamp {stamp} ns (replanning"
                               + (" in the background, holding the pose meanwhile)" if self.setup.background
                                  else " within this sample)"))

    # ------------------------------------------------------------ the first plan
    def _prepare(self, x):
        try:
            self.controller.prepare(x)
        except Exception as exc:            # PlanningError and the solver's own: reported once, by the executor
            self.prepare_error = exc

    def _check_prepared(self):
        if self.preparing is None or self.preparing.is_alive():
            return
        self.ready_timer.cancel()
        self.preparing = None
        if self.prepare_error is not None:
            self.get_logger().error(f"no plan: {self.prepare_error}; no command is sent")
            return
        self.prepared = True
        self._report_plan()
        if self.latest is not None:
            self._answer(*self.latest)

    def _report_plan(self):
        plan = self.controller.plan
        if plan is not None and plan is not self.reported_plan:
            self.reported_plan = plan
            self.get_logger().info(describe_plan(plan))

    # ------------------------------------------------------------ samples
    def on_state(self, data: bytes):
        sample = accepted_state(self, data)
        if sample is None:
            return
        stamp, x = sample
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return                      # answered already (a re-sent sample): one command per sample
        if not self.prepared:
            if self.setup.plan is not None:
                self.controller.prepare(x)      # holds the plan for the reference: nothing to plan
                self.prepared = True
            else:
                self.latest = (stamp, x)
                if self.preparing is None and self.prepare_error is None:
                    self.preparing = threading.Thread(target=self._prepare, args=(x,), name="first-plan",
                                                      daemon=True)
                    self.preparing.start()
                    self.ready_timer = self.create_timer(0.01, self._check_prepared)
                return
        self._answer(stamp, x)

    def _answer(self, stamp, x):
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return
        if self.pending_reference is not None:
            self._apply_reference(stamp)
        out = self.controller.step(stamp, x)
        self.last_stamp = stamp
        if out.replaced:
            self.get_logger().error(f"the tracker's output was not finite at stamp {stamp} ns; sent "
                                    f"{out.command:g} N m instead")
        self.command_out.publish(cdr.float64(float(out.command)))
        if self.desired_out.readers():
            desired = self.controller.desired(stamp)
            if desired is not None:
                xd, u_ff = desired
                self.desired_out.send(cdr.joint_state(stamp, xd, u_ff))
        self._report_plan()
        while self.controller.errors:
            self.get_logger().error(self.controller.errors.popleft())
        if self.controller.planning_error and self.controller.planning_error != self.reported_error:
            self.reported_error = self.controller.planning_error
            self.get_logger().warning(f"a plan failed: {self.reported_error}")

    def destroy_node(self):
        self.controller.close()          # its planning thread, if it started one
        return super().destroy_node()


def main(args=None):
    raise SystemExit(spin_node(TrajectoryControllerNode, args))
