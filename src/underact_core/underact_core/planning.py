"""Optimal point-to-point motions of the arm: trajectory optimisation with CasADi and IPOPT.

`plan_point_to_point(model, x0, x_goal, config)` finds the shoulder torque u(t) and the motion
x(t) that take the arm from x0 to x_goal in the least time, within the torque limit and (with
a DCMotor) within the motor's voltage limit, and returns it as a `Plan`.

Transcription: direct collocation, Hermite-Simpson in its compressed form, on `intervals`
equal intervals of the free duration T (h = T / intervals).  The decision variables are T,
the states at the N + 1 knots and the torque at the knots and at the N interval midpoints
(the torque is quadratic on each interval through those three values; the state is the
cubic Hermite polynomial through the knots whose slopes are the dynamics there).  Per
interval the Simpson defect

    x_{k+1} - x_k - h/6 (f_k + 4 f_m + f_{k+1}) = 0,   x_m = (x_k + x_{k+1})/2 + h/8 (f_k - f_{k+1})

makes the cubic's slope at the midpoint equal the dynamics there too.

Dynamics: model.forward_dynamics_generic built on CasADi symbols, with Coulomb friction
smoothed as fs tanh(dq / friction_scale) (the optimiser needs derivatives; the plan is then
run on the project's exact stick-slip plant, and a tracker corrects what the smoothing and
the discretisation leave).  The physics stays in model.py.

Cost (stated):  J = T + effort_weight * integral of (u / L)^2 dt
                      + smoothness_weight * sum over successive collocation points of ((u_j+1 - u_j) / L)^2
with L = torque_limit: the duration, a small torque effort, and a small penalty on torque
jumps between neighbouring collocation points (it keeps IPOPT away from the chattering a pure
minimum-time, bang-bang solution has, and leaves the tracker a smooth feedforward).

Constraints: the boundary states (bounds on the first and last knots), the end torque 0 (at
rest at the goal nothing else holds it there), |u| <= limit_margin * torque_limit at every
collocation point, and with a motor |u Ra / (n kt) + ke n dq1| <= limit_margin * supply at
every collocation point (knots and midpoints): the armature voltage model.DCMotor asks for
(voltage_for_torque before its clip).  limit_margin < 1 keeps a share of both limits for the
tracker's feedback.  T is bounded to [min_duration, max_duration].

Warm start: the straight line from x0 to x_goal in the joint angles (constant speeds, zero at
the ends), zero torque, T from a bang-bang estimate of the larger joint step; when IPOPT does
not converge from it, the solve is retried from the same line with longer guesses of T.
"""
from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from .conditions import STALL_TORQUE
from .errors import ParameterError
from .model import ArmParameters, DCMotor, forward_dynamics_generic

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
CONSTRAINT_TOLERANCE = 1e-6     # accepted violation of a limit / boundary state in the solution
# One CasADi evaluation at a time in the process: IPOPT/MUMPS and a CasADi Function's work
# memory are not safe to enter from two threads at once (a background plan of the tracker
# beside a synchronous one aborts the process).  The solve releases the GIL, so a loop
# thread keeps running while the planner thread holds this.
CASADI_LOCK = threading.RLock()


class PlanningError(ValueError):
    """A plan that cannot be made or read: IPOPT failed, bad input, a bad plan file (one line)."""


def check_number(value, name: str, what: str = "plan", positive: bool = True, integer: bool = False):
    """A finite number (not a bool), > 0 (positive) or >= 0, whole with `integer`; else a
    ParameterError naming `what` and `name` in one line."""
    bad = isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
    if not bad and integer and value != int(value):
        bad = True
    if bad or (value <= 0 if positive else value < 0):
        kind = "a positive" if positive else "a non-negative"
        raise ParameterError(f"{what} {name} must be {kind} {'integer' if integer else 'number'}, got {value!r}")


@dataclass(frozen=True)
class PlanConfig:
    """What a plan is made under.

    torque_limit: N m, the bound |u| <= limit_margin * torque_limit of every collocation point.
      The default is the stall torque (conditions.STALL_TORQUE, 1.41 N m).  A plan needs a
      bound even where the plant has none (the `thesis` condition set applies any command):
      without one the minimum time is zero.
    motor: a DCMotor bounds the armature voltage as well (the `realistic` set); None: torque only.
    intervals: collocation intervals N (Hermite-Simpson: 2 N + 1 collocation points).
    friction_scale: rad/s, eps of the smoothed Coulomb friction fs tanh(dq / eps) inside the
      optimiser.
    min_duration, max_duration: s, the bounds of the free final time T.
    effort_weight, smoothness_weight: the small extra costs (module docstring).
    limit_margin: the share of the torque and voltage limits the plan may use (the rest is the
      tracker's feedback's).
    max_iterations, tolerance: IPOPT's max_iter and tol.
    """

    torque_limit: float = STALL_TORQUE
    motor: DCMotor | None = None
    intervals: int = 40
    friction_scale: float = 0.05
    min_duration: float = 0.05
    max_duration: float = 10.0
    effort_weight: float = 0.02
    smoothness_weight: float = 0.02
    limit_margin: float = 0.85
    max_iterations: int = 1000
    tolerance: float = 1e-8

    def __post_init__(self):
        check_number(self.torque_limit, "torque_limit")
        if self.motor is not None and not isinstance(self.motor, DCMotor):
            raise ParameterError(f"plan motor must be a DCMotor or None, got {self.motor!r}")
        check_number(self.intervals, "intervals", integer=True)
        if self.intervals < 4:
            raise ParameterError(f"plan intervals must be at least 4, got {self.intervals!r}")
        for name in ("friction_scale", "min_duration", "max_duration", "limit_margin", "tolerance"):
            check_number(getattr(self, name), name)
        for name in ("effort_weight", "smoothness_weight"):
            check_number(getattr(self, name), name, positive=False)
        check_number(self.max_iterations, "max_iterations", integer=True)
        if self.min_duration >= self.max_duration:
            raise ParameterError(f"plan min_duration ({self.min_duration:g} s) must be below max_duration "
                                 f"({self.max_duration:g} s)")
        if self.limit_margin > 1.0:
            raise ParameterError(f"plan limit_margin must be in (0, 1], got {self.limit_margin!r}")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["motor"] = None if self.motor is None else self.motor.as_dict()
        return d

    @classmethod
    def from_dict(cls, values: dict) -> "PlanConfig":
        values = dict(values)
        motor = values.pop("motor", None)
        names = {f.name for f in fields(cls)}
        return cls(motor=None if motor is None else DCMotor(**motor),
                   **{k: v for k, v in values.items() if k in names})


def _state(values, name: str) -> tuple:
    try:
        x = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise PlanningError(f"{name} must be 4 numbers [q1, dq1, q2, dq2], got {values!r}") from None
    if len(x) != 4 or not all(math.isfinite(v) for v in x):
        raise PlanningError(f"{name} must be 4 finite numbers [q1, dq1, q2, dq2], got {list(x)}")
    return x


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned motion, sampled at its 2 N + 1 collocation points (the N + 1 knots and the N
    interval midpoints of the Hermite-Simpson transcription), time from 0 to `duration`.

    t (M,), x (M, 4) states (q1, dq1, q2, dq2), u (M,) shoulder torques (N m), dx (M, 4) the
    smooth model's derivative at each point (the slopes of the cubic state interpolation).
    state_at / torque_at interpolate as the transcription does (cubic Hermite states,
    quadratic torque per interval), and hold the goal and torque 0 after the end."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x0: tuple
    x_goal: tuple
    model: ArmParameters
    config: PlanConfig
    solve_time_s: float
    dx: np.ndarray = field(default=None)
    status: str = ""
    iterations: int = 0
    cost: float = math.nan

    def __post_init__(self):
        if self.dx is None:
            object.__setattr__(self, "dx", _derivatives(self.model, self.config, self.x, self.u))

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def peak_torque(self) -> float:
        return float(np.max(np.abs(self.u)))

    def _locate(self, t: float):
        """(j, s, h): the fine segment [t_j, t_j+1] holding t, the position s in [0, 1] in it, its length."""
        j = int(np.searchsorted(self.t, t, side="right")) - 1
        j = min(max(j, 0), len(self.t) - 2)
        h = float(self.t[j + 1] - self.t[j])
        return j, (t - float(self.t[j])) / h, h

    def state_at(self, t: float) -> tuple:
        """The planned state at time t (s): x0's plan point before 0, the goal after the end."""
        t = float(t)
        if t <= 0.0:
            return tuple(float(v) for v in self.x[0])
        if t >= self.duration:
            return tuple(self.x_goal)
        j, s, h = self._locate(t)
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        v = h00 * self.x[j] + h10 * h * self.dx[j] + h01 * self.x[j + 1] + h11 * h * self.dx[j + 1]
        return tuple(float(a) for a in v)

    def torque_at(self, t: float) -> float:
        """The planned torque at time t (s): the first before 0, 0 after the end."""
        t = float(t)
        if t <= 0.0:
            return float(self.u[0])
        if t >= self.duration:
            return 0.0
        k = min(int(np.searchsorted(self.t[::2], t, side="right")) - 1, (len(self.t) - 1) // 2 - 1)
        t0, t1 = float(self.t[2 * k]), float(self.t[2 * k + 2])
        s = (t - t0) / (t1 - t0)
        a, m, b = (float(v) for v in self.u[2 * k:2 * k + 3])
        # the quadratic through (0, a), (1/2, m), (1, b)
        return a * (1 - s) * (1 - 2 * s) + 4 * m * s * (1 - s) + b * s * (2 * s - 1)

    def metadata(self) -> dict:
        """The plan in a few strings, for a bag's metadata record."""
        c = self.config
        return {
            "plan.duration_s": f"{self.duration:.6g}",
            "plan.x0": json.dumps(list(self.x0)),
            "plan.x_goal": json.dumps(list(self.x_goal)),
            "plan.intervals": str(c.intervals),
            "plan.torque_limit": f"{c.torque_limit:g}",
            "plan.limit_margin": f"{c.limit_margin:g}",
            "plan.motor": "none" if c.motor is None else json.dumps(c.motor.as_dict()),
            "plan.friction_scale": f"{c.friction_scale:g}",
            "plan.peak_torque": f"{self.peak_torque:.6g}",
            "plan.solve_time_s": f"{self.solve_time_s:.4f}",
            "plan.solver_status": self.status,
            "plan.iterations": str(self.iterations),
            "plan.transcription": "Hermite-Simpson collocation (compressed), CasADi + IPOPT",
        }

    def save(self, path) -> None:
        """One .npz: the arrays, and the model, config and scalars as JSON (what load reads)."""
        meta = {"x0": list(self.x0), "x_goal": list(self.x_goal), "model": self.model.as_dict(),
                "config": self.config.as_dict(), "solve_time_s": self.solve_time_s, "status": self.status,
                "iterations": self.iterations, "cost": self.cost, "format": 1}
        try:
            with open(path, "wb") as f:
                np.savez(f, t=self.t, x=self.x, u=self.u, dx=self.dx, meta=np.array(json.dumps(meta)))
        except OSError as e:
            raise PlanningError(f"cannot write plan {path}: {e.strerror or e}") from None

    @classmethod
    def load(cls, path) -> "Plan":
        """The plan that save() wrote; PlanningError (one line) for a missing or bad file."""
        try:
            with np.load(path, allow_pickle=False) as d:
                arrays = {k: np.array(d[k], dtype=np.float64) for k in ("t", "x", "u", "dx")}
                meta = json.loads(str(d["meta"]))
            t, x, u, dx = arrays["t"], arrays["x"], arrays["u"], arrays["dx"]
            m = len(t)
            if m < 3 or m % 2 == 0 or x.shape != (m, 4) or u.shape != (m,) or dx.shape != (m, 4) \
                    or not np.all(np.diff(t) > 0):
                raise ValueError("inconsistent arrays")
            return cls(t=t, x=x, u=u, dx=dx, x0=tuple(float(v) for v in meta["x0"]),
                       x_goal=tuple(float(v) for v in meta["x_goal"]), model=ArmParameters(**meta["model"]),
                       config=PlanConfig.from_dict(meta["config"]), solve_time_s=float(meta["solve_time_s"]),
                       status=str(meta.get("status", "")), iterations=int(meta.get("iterations", 0)),
                       cost=float(meta.get("cost", math.nan)))
        except FileNotFoundError:
            raise PlanningError(f"plan file {path} does not exist") from None
        except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError, ParameterError) as e:
            why = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise PlanningError(f"plan file {path} is not a plan: {why}") from None


def _derivatives(model: ArmParameters, config: PlanConfig, x, u) -> np.ndarray:
    """The smooth model's state derivative at each (x, u) (float arithmetic)."""
    eps = config.friction_scale
    return np.array([forward_dynamics_generic(model, tuple(xi), float(ui), math.cos, math.sin, math.tanh, eps)
                     for xi, ui in zip(x, u)], dtype=np.float64)


def casadi_dynamics(model: ArmParameters, friction_scale: float):
    """f(x, u) -> dx as a CasADi Function of SX, from model.forward_dynamics_generic."""
    import casadi as ca
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    dx = forward_dynamics_generic(model, (x[0], x[1], x[2], x[3]), u, ca.cos, ca.sin, ca.tanh, friction_scale)
    return ca.Function("f", [x, u], [ca.vertcat(*dx)])


def duration_guess(model: ArmParameters, x0, x_goal, config: PlanConfig) -> float:
    """A first T: twice a bang-bang shoulder move over the larger joint step at a third of the
    limit (the passive elbow moves through the shoulder; a guess the fixed-duration first stage
    can meet), within the duration bounds."""
    step = max(abs(x_goal[0] - x0[0]), abs(x_goal[2] - x0[2]), 0.05)
    inertia = model.theta1 + model.theta2 + 2.0 * model.theta3
    accel = config.limit_margin * config.torque_limit / 3.0 / inertia
    guess = 4.0 * math.sqrt(step / accel)
    if config.motor is not None:   # the motor's no-load speed at the supply caps the mean speed
        m = config.motor
        guess = max(guess, 2.0 * step / (config.limit_margin * m.supply_voltage / (m.ke * m.gear_ratio)))
    return min(max(guess, 2.0 * config.min_duration), 0.5 * config.max_duration)


class _Problem:
    """The NLP of one (model, config): built once, solved for any boundary states."""

    def __init__(self, model: ArmParameters, config: PlanConfig):
        import casadi as ca
        self.model, self.config = model, config
        n = config.intervals
        f = casadi_dynamics(model, config.friction_scale)
        limit = config.limit_margin * config.torque_limit
        w = ca.SX.sym("w", 1 + 4 * (n + 1) + (2 * n + 1))     # SX: the whole NLP as one expression graph
        T = w[0]
        X = ca.reshape(w[1:1 + 4 * (n + 1)], 4, n + 1)
        U = w[1 + 4 * (n + 1):]                      # 2n + 1 torques: knots at even, midpoints at odd
        Uk, Um = U[0::2], U[1::2]
        h = T / n
        fk = f.map(n + 1)(X, Uk.T)
        xm = 0.5 * (X[:, :-1] + X[:, 1:]) + (h / 8.0) * (fk[:, :-1] - fk[:, 1:])
        fm = f.map(n)(xm, Um.T)
        defects = X[:, 1:] - X[:, :-1] - (h / 6.0) * (fk[:, :-1] + 4.0 * fm + fk[:, 1:])
        g = [ca.reshape(defects, -1, 1)]
        lbg, ubg = [np.zeros(4 * n)], [np.zeros(4 * n)]
        motor = config.motor
        if motor is not None:
            nn = motor.gear_ratio
            vmax = config.limit_margin * motor.supply_voltage
            dq1 = ca.vertcat(ca.reshape(ca.vertcat(X[1, :-1], xm[1, :]), -1, 1), X[1, -1])   # interleaved
            volts = U * (motor.Ra / (nn * motor.kt)) + (motor.ke * nn) * dq1
            g.append(volts)
            lbg.append(np.full(2 * n + 1, -vmax))
            ubg.append(np.full(2 * n + 1, vmax))
        # Simpson's rule for the effort integral, per interval (h/6)(a + 4 m + b)
        un = U / config.torque_limit
        effort = (h / 6.0) * ca.sum1(un[0:-1:2] ** 2 + 4.0 * un[1::2] ** 2 + un[2::2] ** 2)
        jumps = ca.sum1((un[1:] - un[:-1]) ** 2)
        J = T + config.effort_weight * effort + config.smoothness_weight * jumps
        self.n, self.limit, self.ng_defects = n, limit, 4 * n
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": int(config.max_iterations), "ipopt.tol": float(config.tolerance),
                "ipopt.acceptable_tol": 1e-6, "ipopt.acceptable_iter": 10}
        self.solver = ca.nlpsol("plan", "ipopt", {"x": w, "f": J, "g": ca.vertcat(*g)}, opts)
        self.f = f

    def bounds(self, x0, x_goal):
        n, c = self.n, self.config
        lbx = np.full(1 + 4 * (n + 1) + 2 * n + 1, -np.inf)
        ubx = np.full_like(lbx, np.inf)
        lbx[0], ubx[0] = c.min_duration, c.max_duration
        first, last = 1, 1 + 4 * n
        lbx[first:first + 4] = ubx[first:first + 4] = x0
        lbx[last:last + 4] = ubx[last:last + 4] = x_goal
        uo = 1 + 4 * (n + 1)
        lbx[uo:], ubx[uo:] = -self.limit, self.limit
        lbx[-1] = ubx[-1] = 0.0                      # at rest at the goal: no torque holds it
        return lbx, ubx

    def warm_start(self, x0, x_goal, T: float) -> np.ndarray:
        n = self.n
        s = np.linspace(0.0, 1.0, n + 1)
        X = np.empty((4, n + 1))
        for i in (0, 2):
            X[i] = x0[i] + (x_goal[i] - x0[i]) * s
            X[i + 1] = (x_goal[i] - x0[i]) / T
            X[i + 1, 0], X[i + 1, -1] = x0[i + 1], x_goal[i + 1]
        return np.concatenate([[T], X.T.reshape(-1), np.zeros(2 * n + 1)])

    def solve(self, x0, x_goal, T0: float, start: np.ndarray | None = None, fixed_duration: bool = False):
        """One IPOPT solve from `start` (default the straight line with duration T0); with
        fixed_duration the duration is held at T0 (the cost is then effort and smoothness)."""
        lbx, ubx = self.bounds(x0, x_goal)
        if fixed_duration:
            lbx[0] = ubx[0] = T0
        w0 = self.warm_start(x0, x_goal, T0) if start is None else start
        with CASADI_LOCK:
            r = self.solver(x0=w0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
            stats = self.solver.stats()
        return np.array(r["x"]).ravel(), float(r["f"]), np.array(r["g"]).ravel(), stats


_PROBLEMS: dict = {}


def _problem(model: ArmParameters, config: PlanConfig) -> _Problem:
    """The NLP of (model, config), built on first use and kept (a few)."""
    key = (model, config)
    with CASADI_LOCK:
        return _PROBLEMS[key] if key in _PROBLEMS else _new_problem(key)


def _new_problem(key) -> _Problem:
    if len(_PROBLEMS) >= 8:
        _PROBLEMS.pop(next(iter(_PROBLEMS)))
    _PROBLEMS[key] = _Problem(*key)
    return _PROBLEMS[key]


def plan_point_to_point(model: ArmParameters, x0, x_goal, config: PlanConfig = PlanConfig(),
                        reuse: bool = True) -> Plan:
    """The minimum-time motion (plus the small stated costs) from x0 to x_goal; see the module.

    reuse: keep the NLP built for (model, config) and solve the next plan with it (False
    builds it again: a plan from scratch).  PlanningError (one line) when the input is bad or
    IPOPT finds no solution within the limits from any of its starts."""
    if not isinstance(model, ArmParameters):
        raise PlanningError(f"model must be an ArmParameters, got {type(model).__name__}")
    if not isinstance(config, PlanConfig):
        raise PlanningError(f"config must be a PlanConfig, got {type(config).__name__}")
    x0, x_goal = _state(x0, "x0"), _state(x_goal, "x_goal")
    if x_goal[1] != 0.0 or x_goal[3] != 0.0:
        raise PlanningError(f"x_goal must be at rest (dq1 = dq2 = 0), got {list(x_goal)}")
    c = config
    if abs(x0[1]) > 0 and c.motor is not None:
        v = abs(c.motor.ke * c.motor.gear_ratio * x0[1])
        if v > c.limit_margin * c.motor.supply_voltage:
            raise PlanningError(f"x0's shoulder speed {x0[1]:g} rad/s needs {v:.3g} V of back-EMF alone, beyond the "
                                f"plan's {c.limit_margin * c.motor.supply_voltage:.3g} V")
    started = time.perf_counter()
    if not reuse:
        with CASADI_LOCK:
            _PROBLEMS.pop((model, config), None)
    problem = _problem(model, config)
    T_first = duration_guess(model, x0, x_goal, config)
    last, best = "", None
    for T0 in (T_first, 2.0 * T_first, 4.0 * T_first):
        T0 = min(max(T0, 1.01 * c.min_duration), 0.99 * c.max_duration)
        # stage 1: the duration held at T0 (an easier problem); stage 2: the duration free, from stage 1
        w, cost, g, stats = problem.solve(x0, x_goal, T0, fixed_duration=True)
        last = str(stats.get("return_status", ""))
        if not _accepted(problem, w, g, stats):
            continue
        best = (w, cost, stats, "fixed duration: " + last)
        w, cost, g, stats = problem.solve(x0, x_goal, T0, start=w)
        last = str(stats.get("return_status", ""))
        if _accepted(problem, w, g, stats):
            best = (w, cost, stats, last)
        break
    if best is None:
        raise PlanningError(f"IPOPT found no plan from {list(x0)} to {list(x_goal)} within the limits "
                            f"(last status {last})")
    w, cost, stats, status = best
    solve_time = time.perf_counter() - started
    return _plan_from(problem, w, x0, x_goal, solve_time, status, int(stats.get("iter_count", 0)), cost)


def _accepted(problem: _Problem, w, g, stats) -> bool:
    return str(stats.get("return_status", "")) in SUCCESS_STATUSES and bool(np.all(np.isfinite(w))) \
        and _within(problem, w, g)


def _within(problem: _Problem, w: np.ndarray, g: np.ndarray) -> bool:
    """The solution keeps the defects, the voltage and the torque within tolerance."""
    n = problem.n
    if np.max(np.abs(g[:problem.ng_defects])) > 1e-5:
        return False
    if len(g) > problem.ng_defects:
        if np.any(g[problem.ng_defects:] > problem.ubg[problem.ng_defects:] + CONSTRAINT_TOLERANCE) or \
                np.any(g[problem.ng_defects:] < problem.lbg[problem.ng_defects:] - CONSTRAINT_TOLERANCE):
            return False
    u = w[1 + 4 * (n + 1):]
    return bool(np.all(np.abs(u) <= problem.limit + CONSTRAINT_TOLERANCE))


def _plan_from(problem: _Problem, w, x0, x_goal, solve_time, status, iterations, cost) -> Plan:
    n, c = problem.n, problem.config
    T = float(w[0])
    X = w[1:1 + 4 * (n + 1)].reshape(n + 1, 4)
    U = np.array(w[1 + 4 * (n + 1):])
    X[0], X[-1] = x0, x_goal                         # exactly (the bounds hold them to IPOPT's precision)
    U[-1] = 0.0
    U = np.clip(U, -problem.limit, problem.limit)
    h = T / n
    fk = _derivatives(problem.model, c, X, U[0::2])
    xm = 0.5 * (X[:-1] + X[1:]) + (h / 8.0) * (fk[:-1] - fk[1:])
    x = np.empty((2 * n + 1, 4))
    x[0::2], x[1::2] = X, xm
    t = np.linspace(0.0, T, 2 * n + 1)
    return Plan(t=t, x=x, u=U, x0=tuple(x0), x_goal=tuple(x_goal), model=problem.model, config=c,
                solve_time_s=solve_time, status=status, iterations=iterations, cost=cost)


__all__ = ["Plan", "PlanConfig", "PlanningError", "casadi_dynamics", "plan_point_to_point"]
