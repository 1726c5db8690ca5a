"""Tracking an optimal plan: a time-varying LQR along a planning.Plan, with SwitchedController's
step() shape, so it runs wherever the switched controller runs (closed_loop.simulate,
batch.simulate_batch, the realtime control process).

One plan's tracking (`_Track`, built once per plan):
  - the samples k = 0, 1, ... at t_k = k / control_rate from the plan's time 0 (the stamp of the
    first step after the plan was made) up to the plan's end, and `tail` seconds beyond it at
    the goal;
  - the reference x_ref[k] = plan.state_at(t_k) and the feedforward u_ff[k]: the plan's torque
    averaged over the control period (Simpson's rule: the plant holds the command over the
    period), plus with a motor the back-EMF the held voltage loses over the period,
    b (mean planned dq1 over the period - dq1_ref[k]), b = n^2 kt ke / Ra;
  - the discrete model x_{k+1} = F(x_k, u_k): RK4 sub-steps (<= 1 ms) of the smooth dynamics
    (model.forward_dynamics_generic, the planner's friction scale) over one control period
    with the command held (with a motor: the voltage held, torque u + b dq1_k - b dq1(t));
    A_k, B_k its CasADi jacobians at (x_ref[k], u_ff[k]);
  - the backward Riccati recursion P_K = Q, K_k = (R + B'PB)^-1 B'PA, P = Q + A'P(A - B K_k),
    Q = diag(1/angle^2, 1/speed^2, 1/angle^2, 1/speed^2), R = 1/torque^2 (Bryson's rule on the
    TrackingConfig tolerances).
The law at sample k:  u = u_ff[k] - K_k (x - x_ref[k]).

After the track (the terminal law): a shoulder PD hold of the goal's q1 with the elbow free,
u = -kp (q1 - q1_goal) - kv dq1, kp = J w^2, kv = 2 J w (J = m11 - m12^2 / m22, the shoulder's
inertia with the elbow free, at the goal's q2; w = hold_bandwidth).  The elbow's error is left
out on purpose: at rest the linearisation leaves q2 + (m12/m22) q1 uncontrollable (the
smoothed elbow friction adds a viscous term, the conserved combination stays), so a linear
elbow term could only push the shoulder off its goal against a stuck elbow.  The elbow is
corrected by planning again instead: once the arm is at rest (|dq1|, |dq2| <= rest_speed)
after the track with either joint more than replan_tolerance from the goal, the controller
plans from that state (at most max_replans times per reference).

Arrays: with a state of four numpy arrays of shape (N,) (batch.simulate_batch) every arm
runs the same plan and gains (the plan is made from arm 0's state) and the same operations
as a single arm, so each arm equals the scalar loop's to the bit as long as no replan
happens; on arrays the controller never replans (the arms would need plans of their own).

background=True (the realtime process): plans run in a worker process of their own (spawned
once, at the first background plan or at prepare()); until one is ready
step() holds the present pose (the shoulder PD on the q1 seen when the hold began, the elbow
free).  A process, not a thread: the plan's and the track's Python work would hold the GIL
in turns with the loop, and a 2048 Hz loop then misses its periods for as long as the plan
takes (100-190 ms a replan, measured with a thread).  background=False (simulate, lockstep):
plans are made inside step(), deterministic.
Not thread safe apart from that: one caller (the loop).
"""
from __future__ import annotations

import functools
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import arraymath as am
from .errors import ParameterError
from .model import ArmParameters, forward_dynamics_generic, mass_matrix
from .planning import CASADI_LOCK, Plan, PlanConfig, PlanningError, check_number, plan_point_to_point
from .switched_controller import ControlOutput

TRACKING = 3        # ControlOutput.active of the trajectory controller (1, 2: the PFL controllers)
MAX_SUBSTEP = 1e-3  # s, the discrete model's longest RK4 sub-step




@dataclass(frozen=True)
class TrackingConfig:
    """The tracker's tuning.

    angle, speed, torque: Bryson's-rule scales of the LQR weights (rad, rad/s, N m).
    tail: s of TVLQR at the goal after the plan's end, before the terminal PD hold.
    hold_bandwidth: rad/s, w of the shoulder PD hold (terminal law, and while a plan is made).
    max_replans, replan_tolerance (rad), rest_speed (rad/s): the terminal replanning.
    """

    angle: float = 0.03
    speed: float = 0.5
    torque: float = 0.05
    tail: float = 0.2
    hold_bandwidth: float = 20.0
    max_replans: int = 5
    replan_tolerance: float = 0.003
    rest_speed: float = 0.02

    def __post_init__(self):
        for name in ("angle", "speed", "torque", "hold_bandwidth", "replan_tolerance", "rest_speed"):
            check_number(getattr(self, name), name, "tracking")
        check_number(self.tail, "tail", "tracking", positive=False)
        if isinstance(self.max_replans, bool) or not isinstance(self.max_replans, int) or self.max_replans < 0:
            raise ParameterError(f"tracking max_replans must be an integer >= 0, got {self.max_replans!r}")


@functools.lru_cache(maxsize=8)
def _discrete_model(model: ArmParameters, friction_scale: float, dt: float, back_emf: float):
    """CasADi Function (x, u) -> (x_next, A, B): one control period of the smooth model with the
    command held (back_emf b > 0: the motor's torque u + b dq1_k - b dq1(t))."""
    import casadi as ca
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    sub = max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))
    h = dt / sub
    a = u + back_emf * x[1]

    def f(y):
        return ca.vertcat(*forward_dynamics_generic(model, (y[0], y[1], y[2], y[3]), a - back_emf * y[1],
                                                    ca.cos, ca.sin, ca.tanh, friction_scale))
    y = x
    for _ in range(sub):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F", [x, u], [y, ca.jacobian(y, x), ca.jacobian(y, u)])


def back_emf_gain(motor) -> float:
    """b = n^2 kt ke / Ra: the link torque lost per rad/s of shoulder speed with the voltage held."""
    if motor is None:
        return 0.0
    return motor.gear_ratio * motor.kt / motor.Ra * motor.ke * motor.gear_ratio


class _Track:
    """A plan's reference, feedforward and TVLQR gains at the control samples (see the module)."""

    def __init__(self, plan: Plan, control_rate: float, tracking: TrackingConfig):
        self.plan = plan
        dt = 1.0 / control_rate
        n_plan = max(1, math.ceil(plan.duration * control_rate - 1e-9))
        n = n_plan + int(round(tracking.tail * control_rate))
        b = back_emf_gain(plan.config.motor)
        times = np.arange(n) * dt
        xr = np.array([plan.state_at(t) for t in times])
        uff = np.empty(n)
        for k, t in enumerate(times):
            u = (plan.torque_at(t) + 4.0 * plan.torque_at(t + 0.5 * dt) + plan.torque_at(t + dt)) / 6.0
            if b > 0.0:
                mean_dq1 = (xr[k, 1] + 4.0 * plan.state_at(t + 0.5 * dt)[1] + plan.state_at(t + dt)[1]) / 6.0
                u += b * (mean_dq1 - xr[k, 1])
            uff[k] = u
        with CASADI_LOCK:
            F = _discrete_model(plan.model, plan.config.friction_scale, dt, b).map(n)
            _, A, B = F(xr.T, uff[None, :])
        A = np.array(A).reshape(4, n, 4).transpose(1, 0, 2)      # casadi map stacks the jacobians side by side
        B = np.array(B).reshape(4, n)
        Q = np.diag([1 / tracking.angle ** 2, 1 / tracking.speed ** 2, 1 / tracking.angle ** 2,
                     1 / tracking.speed ** 2])
        R = 1.0 / tracking.torque ** 2
        P = Q.copy()
        K = np.empty((n, 4))
        for k in range(n - 1, -1, -1):
            Ak, Bk = A[k], B[:, k]
            PB = P @ Bk
            K[k] = (PB @ Ak) / (R + Bk @ PB)
            Acl = Ak - np.outer(Bk, K[k])
            P = Q + Ak.T @ P @ Acl
            P = 0.5 * (P + P.T)
        self.samples = n
        # plain floats: the scalar law's arithmetic, and the batch's per arm, are then the same
        self.reference = [tuple(float(v) for v in row) for row in xr]
        self.feedforward = [float(v) for v in uff]
        self.gains = [tuple(float(v) for v in row) for row in K]


def plan_and_track(model: ArmParameters, x0, goal, plan_config: PlanConfig, control_rate: float,
                   tracking: TrackingConfig) -> _Track:
    """A plan from x0 to goal and its track: what the background planner process computes."""
    plan = plan_point_to_point(model, x0, goal, plan_config)
    return _Track(plan, control_rate, tracking)


def _load_planner() -> None:
    """The background planner's first task: import CasADi before the first plan is asked for."""
    import casadi  # noqa: F401


def _check_state(values, name) -> tuple:
    try:
        x = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be 4 numbers [q1, dq1, q2, dq2], got {values!r}") from None
    if len(x) != 4 or not all(math.isfinite(v) for v in x):
        raise ParameterError(f"{name} must be 4 finite numbers [q1, dq1, q2, dq2], got {list(x)}")
    return x


class TrajectoryController:
    """Optimal point-to-point control: plan (planning.plan_point_to_point) from the state it
    sees to the reference, track the plan with a TVLQR, hold and replan at the end (module
    docstring).  step() has SwitchedController.step's shape."""

    def __init__(self, model: ArmParameters, control_rate: float = 100.0, x_desired=(0.0, 0.0, 0.0, 0.0),
                 plan_config: PlanConfig = PlanConfig(), plan: Plan | None = None, background: bool = False,
                 tracking: TrackingConfig = TrackingConfig()):
        if not isinstance(model, ArmParameters):
            raise ParameterError(f"model must be an ArmParameters, got {type(model).__name__}")
        if isinstance(control_rate, bool) or not isinstance(control_rate, (int, float)) \
                or not math.isfinite(control_rate) or control_rate <= 0:
            raise ParameterError(f"control_rate must be a positive number, got {control_rate!r}")
        if not isinstance(plan_config, PlanConfig):
            raise ParameterError(f"plan_config must be a PlanConfig, got {type(plan_config).__name__}")
        if not isinstance(tracking, TrackingConfig):
            raise ParameterError(f"tracking must be a TrackingConfig, got {type(tracking).__name__}")
        if plan is not None and not isinstance(plan, Plan):
            raise ParameterError(f"plan must be a planning.Plan or None, got {type(plan).__name__}")
        self.model, self.control_rate, self.plan_config = model, float(control_rate), plan_config
        self.tracking, self.background = tracking, bool(background)
        self.dt = 1.0 / control_rate
        self._reference = _check_state(x_desired, "desired_state")
        self._track = None            # the _Track in use
        self._start = None            # its time 0 (ns), the first step after it was made
        self._pending = None          # background: (future, goal)
        self._executor = None
        self._hold_q1 = None          # the shoulder angle the hold law keeps while there is no track
        self.replans = 0              # replans made for the present reference
        self.planning_error = ""      # the last plan's PlanningError message (background, replans)
        self.last_valid = 0.0
        self.last = None
        goal_q2 = self._reference[2]
        m11, m12, m22 = mass_matrix(model, goal_q2)
        inertia = m11 - m12 * m12 / m22
        w = tracking.hold_bandwidth
        self.hold_gains = (inertia * w * w, 2.0 * inertia * w)
        if plan is not None and tuple(plan.x_goal) == self._reference:
            self._use(plan)

    # ------------------------------------------------------------ what it holds
    @property
    def switches(self) -> int:
        return 0

    @property
    def plan(self) -> Plan | None:
        return None if self._track is None else self._track.plan

    @property
    def reference(self) -> tuple:
        return self._reference

    # ------------------------------------------------------------ planning
    def _make_track(self, x0) -> _Track:
        return plan_and_track(self.model, x0, self._reference, self.plan_config, self.control_rate, self.tracking)

    def _planner(self) -> ProcessPoolExecutor:
        """The background planner: one spawned worker process, importing the planner at once."""
        if self._executor is None:
            self._executor = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
            self._executor.submit(_load_planner)
        return self._executor

    def _use(self, plan_or_track):
        self._track = plan_or_track if isinstance(plan_or_track, _Track) else \
            _Track(plan_or_track, self.control_rate, self.tracking)
        self._start = None

    @staticmethod
    def _first_arm(x) -> tuple:
        return tuple(float(v[0]) if isinstance(v, np.ndarray) else float(v) for v in x)

    def prepare(self, x) -> Plan:
        """The plan from x to the reference, made now (synchronously) unless one for the
        reference is held; its time 0 is the next step's stamp.  PlanningError if none."""
        if self._track is not None and tuple(self._track.plan.x_goal) == self._reference:
            return self._track.plan
        self._pending = None
        self._use(self._make_track(self._first_arm(x)))
        if self.background:
            self._planner()          # the planner process starts now, before the loop's clock
        return self._track.plan

    def set_reference(self, x_desired):
        """A new goal: the next step (or prepare) plans from the state it sees.  The goal in
        use again is no change."""
        xd = _check_state(x_desired, "desired_state")
        if xd == self._reference:
            return
        self._reference = xd
        self._track, self._start, self._pending, self._hold_q1 = None, None, None, None
        self.replans = 0
        m11, m12, m22 = mass_matrix(self.model, xd[2])
        inertia = m11 - m12 * m12 / m22
        w = self.tracking.hold_bandwidth
        self.hold_gains = (inertia * w * w, 2.0 * inertia * w)

    def _request(self, x) -> None:
        """Plan from x: now (background False) or in the worker thread."""
        x0 = self._first_arm(x)
        if not self.background:
            self._use(self._make_track(x0))
            return
        if self._pending is None:
            self._pending = (self._planner().submit(plan_and_track, self.model, x0, self._reference,
                                                    self.plan_config, self.control_rate, self.tracking),
                             self._reference)

    def _collect(self) -> None:
        """A background plan that is ready becomes the track (a failed one is noted)."""
        future, goal = self._pending
        if not future.done():
            return
        self._pending = None
        try:
            track = future.result()
        except PlanningError as e:
            self.planning_error = str(e)
            return
        if goal == self._reference:
            self._use(track)
            self._hold_q1 = None

    def close(self) -> None:
        """Stop the planner process (background mode), a plan it is making with it."""
        if self._executor is not None:
            workers = list(getattr(self._executor, "_processes", {}).values())
            self._executor.shutdown(wait=False, cancel_futures=True)
            for w in workers:
                if w.is_alive():
                    w.terminate()
            self._executor = None

    # ------------------------------------------------------------ one sample
    def _hold(self, x, q1_target):
        kp, kv = self.hold_gains
        return -kp * (x[0] - q1_target) - kv * x[1]

    def step(self, stamp: int, x) -> ControlOutput:
        """The command for the state x sampled at `stamp` (ns)."""
        if self.last is not None and stamp == self.last.stamp:
            return self.last
        arrays = isinstance(x[0], np.ndarray)
        if self._pending is not None:
            self._collect()
        if self._track is None and self._pending is None and not self.background:
            self._request(x)                 # raises PlanningError when no plan can be made
        elif self._track is None and self._pending is None:
            self._request(x)
            if self._pending is not None:
                self._collect()
        u = self._law(stamp, x, arrays)
        if arrays:
            replaced = ~am.isfinite(u)
            u = am.select(replaced, self.last_valid, u)
        else:
            replaced = not math.isfinite(u)
            if replaced:
                u = self.last_valid
        self.last_valid = u
        self.last = ControlOutput(stamp, u, u, TRACKING, u, (math.nan, math.nan), replaced)
        return self.last

    def _law(self, stamp, x, arrays):
        track = self._track
        if track is None:                    # waiting for a background plan: hold the pose
            if self._hold_q1 is None:
                self._hold_q1 = x[0].copy() if arrays else float(x[0])
            return self._hold(x, self._hold_q1)
        if self._start is None:
            self._start = stamp
        k = self._sample_index(stamp)
        if k < track.samples:
            r, g = track.reference[k], track.gains[k]
            return track.feedforward[k] - (g[0] * (x[0] - r[0]) + g[1] * (x[1] - r[1])
                                           + g[2] * (x[2] - r[2]) + g[3] * (x[3] - r[3]))
        goal = self._reference
        if not arrays and self._needs_replan(x):
            self.replans += 1
            try:
                self._request(x)
            except PlanningError as e:
                self.planning_error = str(e)
            if self._track is not track:     # planned now: its first sample
                return self._law(stamp, x, arrays)
        return self._hold(x, goal[0])

    def _sample_index(self, stamp: int) -> int:
        """The track's control sample of `stamp`: k = round((stamp - start) x rate), from 0."""
        return max(0, int(round((stamp - self._start) * 1e-9 * self.control_rate)))

    def desired_at(self, stamp: int):
        """(desired state, feedforward torque) the track gives the sample at `stamp`: the
        plan's state and torque at its control sample, the goal and 0 N m after the track;
        None while there is no track in use (planning, the pose held) or it has not started."""
        track = self._track
        if track is None or self._start is None:
            return None
        k = self._sample_index(stamp)
        if k < track.samples:
            return track.reference[k], track.feedforward[k]
        return tuple(self._reference), 0.0

    def _needs_replan(self, x) -> bool:
        c, goal = self.tracking, self._reference
        return (self.replans < c.max_replans and self._pending is None
                and abs(x[1]) <= c.rest_speed and abs(x[3]) <= c.rest_speed
                and max(abs(x[0] - goal[0]), abs(x[2] - goal[2])) > c.replan_tolerance)


__all__ = ["TRACKING", "TrackingConfig", "TrajectoryController", "back_emf_gain", "plan_and_track"]
