"""Algorithm 3 (Sec. IV-D): alternate subproblem 1 and subproblem 2.

Each outer iteration solves subproblem 2 (trajectory for the current schedule and
power, driven by a gain provider: surrogate, exact or perfect CSI) and then
subproblem 1 (schedule and power for the new trajectory, with the *exact* gains at
that fixed trajectory, so the resource allocation the result reports is outage-exact:
docs/deviations.md). The objective of an iteration is the comm power of its SP1
solution plus the flight power of its positions; an iteration whose objective does
not decrease is rejected and the previous one is kept, so the reported objective
never increases between accepted iterations.

Stopping rules are composable (``RelativeChange(1e-3) | MaxIterations(10) |
TimeBudget(60)``); the first one that fires stops the loop and names itself.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from irs_casadi import flight, interrupt
from irs_casadi.scenario import Scenario
from irs_casadi.scheduling import SchedulingResult, SchedulingSettings, solve_scheduling
from irs_casadi.trajectory import TrajectorySettings, solve_trajectory


# ---------------------------------------------------------------------- stopping rules
class StoppingRule:
    """A termination criterion over the list of accepted objectives (W)."""

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        """Return a short reason string when the loop should stop, else None."""
        raise NotImplementedError

    def __or__(self, other: StoppingRule) -> AnyOf:
        return AnyOf((self, other))


@dataclass(frozen=True)
class AnyOf(StoppingRule):
    """Stop when any of the rules fires."""

    rules: tuple[StoppingRule, ...]

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        for rule in self.rules:
            r = rule.reason(objectives_w, elapsed_s)
            if r is not None:
                return r
        return None

    def __or__(self, other: StoppingRule) -> AnyOf:
        return AnyOf((*self.rules, other))


@dataclass(frozen=True)
class RelativeChange(StoppingRule):
    """|P^j - P^(j-1)| / P^j <= tol (epsilon_3 of Algorithm 3)."""

    tol: float = 1e-4

    def __post_init__(self) -> None:
        if not self.tol > 0:
            raise ValueError(f"tol: must be > 0, got {self.tol!r}")

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        if len(objectives_w) >= 2:
            a, b = objectives_w[-2], objectives_w[-1]
            if abs(a - b) <= self.tol * abs(b):
                return f"relative change {abs(a - b) / abs(b):.2e} <= {self.tol:g}"
        return None


@dataclass(frozen=True)
class MaxIterations(StoppingRule):
    """At most ``n`` outer iterations (I_3,max)."""

    n: int = 10

    def __post_init__(self) -> None:
        if int(self.n) < 1:
            raise ValueError(f"n: must be >= 1, got {self.n!r}")

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        # objectives_w[0] belongs to the initial trajectory (iteration 0)
        if len(objectives_w) - 1 >= self.n:
            return f"max iterations {self.n}"
        return None


@dataclass(frozen=True)
class TimeBudget(StoppingRule):
    """Stop starting new iterations after ``seconds`` of wall time."""

    seconds: float = 600.0

    def __post_init__(self) -> None:
        if not self.seconds > 0:
            raise ValueError(f"seconds: must be > 0, got {self.seconds!r}")

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        if elapsed_s >= self.seconds:
            return f"time budget {self.seconds:g} s"
        return None


def default_stopping() -> StoppingRule:
    """The paper's setting: I_3,max = 10 and a small relative change."""
    return RelativeChange(1e-4) | MaxIterations(10)


# ---------------------------------------------------------------------- initial trajectory
def visiting_order(scenario: Scenario) -> list[int]:
    """Order in which the initial trajectory passes the users: shortest horizontal path
    t0 -> users -> tF (exhaustive for K <= 7, nearest neighbour beyond)."""
    t0 = np.asarray(scenario.t0_m)[:2]
    tf = np.asarray(scenario.tF_m)[:2]
    xy = scenario.users[:, :2]

    def length(order: Sequence[int]) -> float:
        pts = np.vstack([t0, xy[list(order)], tf])
        return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))

    if scenario.K <= 7:
        return list(min(itertools.permutations(range(scenario.K)), key=length))
    order: list[int] = []
    here = t0
    left = set(range(scenario.K))
    while left:
        k = min(left, key=lambda j: float(np.linalg.norm(xy[j] - here)))
        order.append(k)
        left.remove(k)
        here = xy[k]
    return order


def polyline_trajectory(scenario: Scenario, waypoints_m: np.ndarray) -> np.ndarray:
    """N positions at constant speed along a polyline through ``waypoints_m`` (W, 3)."""
    seg = np.linalg.norm(np.diff(waypoints_m, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.linspace(0.0, s[-1], scenario.N)
    return np.column_stack([np.interp(target, s, waypoints_m[:, i]) for i in range(3)])


def straight_trajectory(scenario: Scenario) -> np.ndarray:
    """Straight line t0 -> tF at the constant speed D / ((N-1) tau) (baseline ST)."""
    return polyline_trajectory(scenario, np.vstack([scenario.t0_m, scenario.tF_m]))


def project_flight_constraints(scenario: Scenario, trajectory_m: np.ndarray,
                               fixed_altitude_m: float | None = None) -> np.ndarray:
    """Closest trajectory (least squares) that satisfies C9-C14.

    Endpoints (C10, C11), box (C12), acceleration (C13) and speed (C14), solved once
    with IPOPT. Raises RuntimeError if IPOPT fails.
    """
    n = scenario.N
    tau = scenario.tau_s
    ref_np = np.asarray(trajectory_m, dtype=float)
    opti = ca.Opti()
    x = opti.variable(n, 3)
    v = opti.variable(n - 1, 3)      # C9 as linear equalities keeps C13 well scaled
    ref = ca.DM(ref_np)
    scale = max(float(np.max(scenario.tmax - scenario.tmin)), 1.0)
    opti.minimize(ca.sumsqr((x - ref) / scale) / n)
    opti.subject_to(x[0, :] == ca.DM(scenario.t0_m).T)
    opti.subject_to(x[n - 1, :] == ca.DM(scenario.tF_m).T)
    lo = ca.repmat(ca.DM(scenario.tmin).T, n, 1)
    hi = ca.repmat(ca.DM(scenario.tmax).T, n, 1)
    opti.subject_to(opti.bounded(lo, x, hi))
    if fixed_altitude_m is not None:
        opti.subject_to(x[:, 2] == fixed_altitude_m)
    opti.subject_to(ca.vec(x[1:, :] - x[:-1, :] - tau * v) / scale == 0)
    opti.subject_to(ca.sum2(v**2) / scenario.vmax_mps**2 <= 1)
    if n >= 3:
        dv = v[1:, :] - v[:-1, :]
        opti.subject_to(ca.sum2(dv**2) / (scenario.amax_mps2 * tau) ** 2 <= 1)
    opti.set_initial(x, ref)
    opti.set_initial(v, np.diff(ref_np, axis=0) / tau)
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "sb": "yes", "max_iter": 3000, "tol": 1e-9})
    try:
        sol = opti.solve()
    except RuntimeError as exc:
        interrupt.check()
        raise RuntimeError(f"initial trajectory projection failed: "
                           f"{opti.stats().get('return_status')}") from exc
    return np.asarray(sol.value(x)).reshape(n, 3)


def initial_trajectory(scenario: Scenario, altitude_m: float = 100.0,
                       fixed_altitude_m: float | None = None) -> np.ndarray:
    """The paper's initial trajectory: piecewise linear at ``altitude_m`` through all users
    between the start and the final point, constant speed, then projected onto the
    flight constraints (so the first SP2 starts from a flyable trajectory).

    If the tour is too long to fly within T at 90 % of V_max, it is blended towards the
    straight start-to-end line until it is not (docs/deviations.md).
    """
    alt = min(max(altitude_m, scenario.tmin[2]), scenario.tmax[2])
    order = visiting_order(scenario)
    pts = [np.asarray(scenario.t0_m)]
    for k in order:
        pts.append(np.array([scenario.users[k, 0], scenario.users[k, 1], alt]))
    pts.append(np.asarray(scenario.tF_m))
    poly = polyline_trajectory(scenario, np.vstack(pts))
    if fixed_altitude_m is not None:
        poly[:, 2] = fixed_altitude_m
    # When T is too short to fly through every user, pull the polyline towards the
    # straight line (which is flyable whenever the endpoints are reachable at all).
    straight = straight_trajectory(scenario)
    if fixed_altitude_m is not None:
        straight[:, 2] = fixed_altitude_m
    for lam in np.linspace(1.0, 0.0, 11):
        cand = straight + lam * (poly - straight)
        speed = np.linalg.norm(np.diff(cand, axis=0), axis=1) / scenario.tau_s
        if np.max(speed) <= 0.9 * scenario.vmax_mps:
            poly = cand
            break
    else:
        poly = straight
    return project_flight_constraints(scenario, poly, fixed_altitude_m)


# ---------------------------------------------------------------------- Algorithm 3
@dataclass(frozen=True)
class AlternatingSettings:
    """Settings of Algorithm 3 and of its two subproblems."""

    scheduling: SchedulingSettings = field(default_factory=SchedulingSettings)
    #: SP2 re-optimizes the powers of the fixed schedule by default (docs/deviations.md);
    #: ``TrajectorySettings(optimize_power=False)`` is the paper's SP2 (powers fixed).
    trajectory: TrajectorySettings = field(
        default_factory=lambda: TrajectorySettings(optimize_power=True))
    stopping: StoppingRule = field(default_factory=default_stopping)
    optimize_trajectory: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.stopping, StoppingRule):
            raise ValueError(f"stopping: expected a StoppingRule, got {self.stopping!r}")


@dataclass
class AlternatingOutcome:
    """Best accepted iterate of Algorithm 3 and its history."""

    trajectory_m: np.ndarray
    scheduling: SchedulingResult
    objective_w: dict[str, float]
    history: list[dict[str, Any]]
    status: str                      # "solved" | "infeasible" | "solver_failure" | "interrupted"
    message: str
    stop_reason: str
    wall_time_s: float
    warnings: list[str] = field(default_factory=list)


class InfeasibleError(RuntimeError):
    """Raised when subproblem 1 proves the scenario infeasible (e.g. R_min unreachable)."""


def _objective(scenario: Scenario, traj: np.ndarray, sp1: SchedulingResult) -> dict[str, float]:
    fly = flight.average_power(scenario, traj)
    return {"total_w": sp1.comm_power_w + fly, "comm_w": sp1.comm_power_w, "fly_w": fly}


def alternate(scenario: Scenario, sp2_provider: Any, sp1_provider: Any,
              init_trajectory_m: np.ndarray, settings: AlternatingSettings | None = None,
              progress: Callable[[dict[str, Any]], None] | None = None) -> AlternatingOutcome:
    """Run Algorithm 3 from an initial trajectory.

    Parameters
    ----------
    scenario : the (scheme-adjusted) scenario.
    sp2_provider : gain provider for subproblem 2 (``irs_casadi.gains``).
    sp1_provider : gain provider whose ``gain_table`` feeds subproblem 1 (exact gains).
    init_trajectory_m : array (N, 3), a flyable initial trajectory (m).
    settings : AlternatingSettings.
    progress : called with each history entry of an outer iteration.
    """
    settings = settings or AlternatingSettings()
    t_start = time.perf_counter()
    history: list[dict[str, Any]] = []
    traj = np.asarray(init_trajectory_m, dtype=float)

    sp1 = solve_scheduling(scenario, sp1_provider.gain_table(traj), settings.scheduling)
    interrupt.check()
    entry = _sp1_entry(0, sp1, t_start)
    if sp1.status != "solved":
        history.append(entry)
        where = ("on the initial trajectory (which passes over every user; a bound, not a "
                 "proof for every trajectory): " if sp1.status == "infeasible" else "")
        return AlternatingOutcome(traj, sp1, {"total_w": float("nan"), "comm_w": float("nan"),
                                              "fly_w": flight.average_power(scenario, traj)},
                                  history, sp1.status, where + sp1.message,
                                  "subproblem 1 failed", time.perf_counter() - t_start)
    obj = _objective(scenario, traj, sp1)
    entry.update({"objective": obj, "accepted": True})
    history.append(entry)
    if progress:
        progress(entry)
    objectives = [obj["total_w"]]
    warnings: list[str] = []
    best = (traj, sp1, obj)
    stop_reason = "trajectory fixed by the scheme"
    status, message = "solved", ""

    if settings.optimize_trajectory:
        stop_reason = ""
        it = 0
        while True:
            reason = settings.stopping.reason(objectives, time.perf_counter() - t_start)
            if reason is not None:
                stop_reason = reason
                break
            it += 1
            t_iter = time.perf_counter()
            cur_traj, cur_sp1, _ = best
            sp2 = solve_trajectory(scenario, cur_sp1.schedule, cur_sp1.power_w, sp2_provider,
                                   cur_traj, settings.trajectory)
            interrupt.check()
            entry = {"iteration": it, "sp2": _sp2_summary(sp2)}
            if sp2.status != "solved":
                entry.update({"accepted": False, "wall_time_s": time.perf_counter() - t_iter})
                history.append(entry)
                if progress:
                    progress(entry)
                note = f"subproblem 2 {sp2.status} at outer iteration {it}: {sp2.message}"
                if it == 1:   # the optimizer never improved on the initial trajectory
                    status, message = "solver_failure", note
                else:         # keep the best accepted iterate, say why the loop stopped
                    warnings.append(f"{note}; the best accepted iterate is returned")
                stop_reason = f"subproblem 2 {sp2.status}"
                break
            new_traj = np.asarray(sp2.trajectory_m, dtype=float)
            new_sp1 = solve_scheduling(scenario, sp1_provider.gain_table(new_traj),
                                       settings.scheduling, warm=cur_sp1)
            interrupt.check()
            entry["sp1"] = _sp1_entry(it, new_sp1, t_iter)["sp1"]
            entry["wall_time_s"] = time.perf_counter() - t_iter
            if new_sp1.status != "solved":
                entry["accepted"] = False
                history.append(entry)
                if progress:
                    progress(entry)
                stop_reason = f"subproblem 1 {new_sp1.status} on the new trajectory"
                break
            new_obj = _objective(scenario, new_traj, new_sp1)
            entry["objective"] = new_obj
            accepted = new_obj["total_w"] <= best[2]["total_w"]
            entry["accepted"] = accepted
            history.append(entry)
            if progress:
                progress(entry)
            if not accepted:
                stop_reason = "no decrease in the outer objective"
                break
            best = (new_traj, new_sp1, new_obj)
            objectives.append(new_obj["total_w"])

    traj, sp1, obj = best
    return AlternatingOutcome(traj, sp1, obj, history, status, message, stop_reason,
                              time.perf_counter() - t_start, warnings)


def _sp1_entry(iteration: int, sp1: SchedulingResult, t0: float) -> dict[str, Any]:
    return {
        "iteration": iteration,
        "sp1": {
            "status": sp1.status, "comm_power_w": sp1.comm_power_w,
            "relaxed_comm_power_w": getattr(sp1, "relaxed_comm_power_w", None),
            "rounding_loss_w": getattr(sp1, "rounding_loss_w", None),
            "sca_iterations": len(getattr(sp1, "history", []) or []),
            "wall_time_s": getattr(sp1, "wall_time_s", None), "message": sp1.message,
            "inner": list(getattr(sp1, "history", []) or []),
        },
        "wall_time_s": time.perf_counter() - t0,
    }


def _sp2_summary(sp2: Any) -> dict[str, Any]:
    return {
        "status": sp2.status, "fly_power_w": getattr(sp2, "fly_power_w", None),
        "sca_iterations": len(getattr(sp2, "history", []) or []),
        "wall_time_s": getattr(sp2, "wall_time_s", None), "message": sp2.message,
        "inner": list(getattr(sp2, "history", []) or []),
    }
