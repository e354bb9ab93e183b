"""The capacity search: a trajectory of largest common scale of the rate targets (issue 20).

Near the edge of feasibility the question is not the power but whether any trajectory
supports the targets at all. This module maximizes, over flyable trajectories (C9-C14)
and time-sharing shares, the common scale c of the targets that the trajectory supports
with every slot time-shared at peak power (the time-sharing relaxation of C1-C5 on the
exact gains, OMA options; ``timesharing.relax`` decides the same question on a fixed
trajectory):

    maximize  c
    s.t.      (1/N) sum_n s[k, n] r_k(t[n]) >= c R_min,k          for every user k (C5)
              r_k(t) = log2(1 + P_peak f_k(t) / s2)               (C4 at the peak)
              s[k, n] in [0, 1],  sum_k s[k, n] <= 1               (C1-C3 relaxed)
              the positions t[n] fly (C9-C14)

with the exact outage-guaranteed OMA gains f_k of the positions (``direct.gain_expr``,
the quantile B-spline). OMA time-sharing at peak power lies inside every NOMA rate
region, so a scale found here is one the NOMA schemes reach too; subproblem 1 (NOMA
allowed) pairs the users on the trajectory found. (The rates are expressions of the
positions, not variables with C4 rows as in the direct NLP: with rate variables the
products s r made IPOPT take about 500 iterations on the coarse grid, measured.)
It is solved by IPOPT on a coarse slot grid from the given start, resampled to N and
solved again there (:func:`max_common_scale`); the full-grid solution is kept only when
its scale is not below that of its start (the resampled coarse solution with its best
shares, an LP: on Table II with K = 8, T = 100 s the full-grid solve ended at 0.973-0.989
from starts at 0.988-0.990). NOMA pairs are not in the NLP: with every
ordered pair at five fixed power splits (OMA and pair shares linear, rates smooth in the
positions) bench_edge case 2 reached 0.958 instead of 0.950 x R_min, in 57 s at IPOPT's
iteration limit instead of 1.7 s converged; with the split as a variable, 0.93 (measured,
not kept).

The result is a local optimum: a scale c >= 1 says that the trajectory supports the
targets time-shared (subproblem 1 then rounds a binary schedule on it); c < 1 is the
best this search found, not a proof (``motion_bound`` gives one for every trajectory).
Algorithm 3 runs it where neither the start nor the direct NLP gave a design
(``initial_design``), the feasibility bracket starts its probes below the scale it
reached (``workflows.frontier``), and ``benchmarks/bench_bound_gap.py`` compares it with
the cell-graph bound.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy import optimize, sparse

from irs_casadi.common import interrupt, validation
from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import RateModel, Scenario

from . import ipopt
from .direct import flight_power_w, gain_expr, resample_trajectory
from .flight_constraints import add_flight_constraints, is_flyable
from .initial_trajectories import (
    TOURS,
    initial_trajectory,
    project_flight_constraints,
    tour_order,
)


@dataclass(frozen=True)
class CapacitySettings(ipopt.IpoptSettings):
    """Settings of the capacity search (validated).

    Attributes
    ----------
    ipopt_max_iter, ipopt_tol, linear_solver, hsllib : IPOPT settings
        (``ipopt.IpoptSettings``; defaults 500 and 1e-6).
    coarse_slot_s : the first solves use a grid of slots of about this duration (s)
        (same T; at least 3 slots, at most N), one from each start resampled; the best
        solution, resampled to N, starts the solve on the full grid. Measured on Table II
        with K = 8, T = 100 s: 1 s slots (100) led the full grid to 0.982, 0.5 s slots
        (200) to 0.990.
    tours : also start from the tours through the users in the other visiting orders
        (``initial_trajectories.TOURS``; the coarse solves cost a few seconds each at
        100 slots). On Table II with K = 8, T = 100 s the paper's tour ends at 0.982 and
        the other orders at 0.990.
    fine : solve again on the full grid (False: the coarse solution resampled).
    flight_weight_per_w : the objective is -c + this x the average flight power (W): a
        tie-break among the many trajectories of the same scale (without it IPOPT
        wanders along the flat directions), small enough not to trade scale for power.
    """

    coarse_slot_s: float = 0.5
    tours: bool = True
    fine: bool = True
    flight_weight_per_w: float = 1e-6

    def __post_init__(self) -> None:
        super().__post_init__()
        validation.positive("coarse_slot_s", self.coarse_slot_s)
        validation.flag("tours", self.tours)
        validation.flag("fine", self.fine)
        w = self.flight_weight_per_w
        if not (validation.is_number(w) and 0 <= w < float("inf")):
            raise ValueError(f"flight_weight_per_w: must be a finite number >= 0, got {w!r}")


@dataclass
class CapacityResult:
    """Outcome of the capacity search.

    Attributes
    ----------
    status : "solved" (the last solve converged) or "solver_failure".
    scale : the common scale c of the targets reached on ``trajectory_m`` (time-shared
        at peak power, exact gains, with the NLP's shares: :func:`supported_scale`; with
        the best shares, :func:`best_shares`, when the full-grid solve ended below its
        resampled start and that start is kept); nan when no solve gave a point.
    coarse_scale : c of the best coarse solve (nan when none gave a point; the full
        grid's c when the coarse grid is the full one).
    trajectory_m : (N, 3) positions (m), flyable (projected after resampling); the
        start when no solve gave a point.
    iterations : IPOPT iterations of both solves; wall_time_s : wall time (s).
    message : the last IPOPT status.
    """

    status: str
    scale: float
    coarse_scale: float
    trajectory_m: np.ndarray
    iterations: int
    wall_time_s: float
    message: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no trajectory)."""
        return {"status": self.status, "scale": self.scale, "coarse_scale": self.coarse_scale,
                "ipopt_iterations": self.iterations, "wall_time_s": self.wall_time_s,
                "message": self.message}


def solve_capacity(scenario: Scenario, init_trajectory_m: np.ndarray,
                   fixed_altitude_m: float | None = None,
                   settings: CapacitySettings | None = None
                   ) -> tuple[str, float, np.ndarray, np.ndarray | None, int, str]:
    """One capacity NLP on ``scenario``'s slot grid.

    Parameters
    ----------
    init_trajectory_m : (N, 3) flyable start (m); need not meet R_min.
    fixed_altitude_m : None, or the altitude of every slot (baseline CFA).

    Returns
    -------
    (status, scale c, (N, 3) trajectory (m), shares (K_active, N), IPOPT iterations,
    IPOPT status text); scale nan, the start and shares None when IPOPT gave no point.
    The trajectory is flyable whatever IPOPT's outcome: a last iterate that leaves
    C9-C14 is projected onto them (status "solver_failure"), or there is no point when
    that fails; c is recomputed on it (:func:`supported_scale`).
    """
    settings = settings or CapacitySettings()
    N = scenario.N
    traj0 = np.asarray(init_trajectory_m, dtype=float)
    act = np.flatnonzero(scenario.rmin > 0)
    opti = ca.Opti()
    fv = add_flight_constraints(opti, scenario, fixed_altitude_m=fixed_altitude_m)
    scale = opti.variable()
    share = opti.variable(act.size, N)
    opti.subject_to(opti.bounded(0.0, share, 1.0))                      # C3 relaxed
    opti.subject_to(ca.sum1(share) <= 1.0)                              # C1, C2 relaxed
    rate_rows = peak_rates(scenario, fv.positions)                     # C4 at the peak
    for i, k in enumerate(act):
        opti.subject_to(ca.sum2(share[i, :] * rate_rows[i, :])
                        / (N * float(scenario.rmin[k])) >= scale)        # C5 x scale
    opti.minimize(-scale + settings.flight_weight_per_w * flight_power_w(scenario, fv))
    lo = np.asarray(scenario.tmin)[: fv.rows, None] * np.ones((1, N - 2))
    hi = np.asarray(scenario.tmax)[: fv.rows, None] * np.ones((1, N - 2))
    fv.set_bounds(opti, lo, hi)
    fv.set_initial(opti, scenario, traj0)
    # shares start at 1 / K each and c at 0 (warm shares from the coarse grid, nearest
    # slot, made the full-grid solve stop at IPOPT's iteration limit lower: 0.984 against
    # 0.987 converged on Table II K = 8, T = 100 s)
    opti.set_initial(share, np.full((act.size, N), 1.0 / act.size))
    opti.set_initial(scale, 0.0)
    ipopt.use_ipopt(opti, settings.options())
    out = ipopt.solve_opti(opti, limited=True)
    interrupt.check()
    sol = out.sol if out.ok else out.last
    status = vocab.SOLVED if out.ok else vocab.SOLVER_FAILURE
    if sol is None:
        return (vocab.SOLVER_FAILURE, float("nan"), traj0, None, out.iterations,
                f"IPOPT: {out.status}")
    share_v = np.asarray(sol.value(share), dtype=float).reshape(act.size, N)
    traj = fv.trajectory(scenario, sol.value(fv.x))
    message = f"IPOPT: {out.status}"
    if not is_flyable(scenario, traj, fixed_altitude_m):
        # IPOPT's last iterate (an iteration limit, a failed or an acceptable-level solve)
        # may leave C9-C14 (seen: C13 exceeded by 2 m/s^2 after an iteration limit):
        # the closest flyable trajectory instead, or no point at all
        try:
            traj = project_flight_constraints(scenario, traj, fixed_altitude_m)
        except RuntimeError as exc:
            return (vocab.SOLVER_FAILURE, float("nan"), traj0, None, out.iterations,
                    f"{message}; its last iterate violates the flight constraints and "
                    f"does not project onto them ({exc})")
        status, message = vocab.SOLVER_FAILURE, f"{message}; last iterate projected onto C9-C14"
    # the scale this trajectory supports with the NLP's shares made feasible (the NLP's
    # c holds only to IPOPT's tolerance, and not at all at a failed iterate)
    rate_v = trajectory_rates(scenario, traj)
    return (status, supported_scale(scenario, rate_v, share_v), traj, share_v,
            out.iterations, message)


def peak_rates(scenario: Scenario, positions: Any) -> Any:
    """Peak-power OMA rates (K_active, B) (bit/s/Hz) of the active users at CasADi
    positions (3, B): C4 at P_peak on the exact outage-guaranteed OMA gains."""
    rates = RateModel(scenario.noise_w)
    return ca.vertcat(*[rates.peak_capacity_bps_hz(
        gain_expr(scenario, positions, int(k), vocab.ROLE_OMA), scenario.p_peak_w)
        for k in np.flatnonzero(scenario.rmin > 0)])


def trajectory_rates(scenario: Scenario, trajectory_m: np.ndarray) -> np.ndarray:
    """:func:`peak_rates` (K_active, N) along a NumPy trajectory (N, 3) (m).

    A plain CasADi Function of the positions (``Opti.to_function`` of an NLP's rates
    would re-solve the NLP from its input and give the rates at that other solution).
    """
    traj = np.asarray(trajectory_m, dtype=float)
    pos = ca.MX.sym("positions", 3, traj.shape[0])
    fn = ca.Function("capacity_rates", [pos], [peak_rates(scenario, pos)])
    return np.asarray(fn(traj.T), dtype=float).reshape(-1, traj.shape[0])


def best_shares(scenario: Scenario, rate_bps_hz: np.ndarray) -> tuple[float, np.ndarray]:
    """The time shares of largest common scale on fixed rates (an LP, HiGHS):

        maximize c  s.t.  (1/N) sum_n s[k, n] r[k, n] >= c R_min,k,  s >= 0,
                          sum_k s[k, n] <= 1.

    Parameters
    ----------
    rate_bps_hz : (K_active, N) peak-power OMA rates of the active users (bit/s/Hz).

    Returns
    -------
    (c, shares (K_active, N)); c is recomputed from the shares (:func:`supported_scale`),
    so an LP that fails gives the scale of equal shares, never more than they reach.
    """
    r = np.asarray(rate_bps_hz, dtype=float)
    A, N = r.shape
    if A == 0 or not np.all(np.isfinite(r)):
        return supported_scale(scenario, r, np.zeros_like(r)), np.zeros_like(r)
    act = np.flatnonzero(scenario.rmin > 0)
    col = np.arange(A * N)
    need = np.repeat(scenario.N * scenario.rmin[act], N)
    users = sparse.csr_matrix((-r.ravel() / need, (np.repeat(np.arange(A), N), col)),
                              shape=(A, A * N))
    slots = sparse.csr_matrix((np.ones(A * N), (np.tile(np.arange(N), A), col)),
                              shape=(N, A * N))
    a_ub = sparse.bmat([[users, np.ones((A, 1))], [slots, None]], format="csr")
    c = np.zeros(A * N + 1)
    c[-1] = -1.0
    res = optimize.linprog(c, A_ub=a_ub, b_ub=np.concatenate([np.zeros(A), np.ones(N)]),
                           bounds=[(0.0, 1.0)] * (A * N) + [(None, None)], method="highs")
    share = res.x[:-1].reshape(A, N) if res.status == 0 else np.full((A, N), 1.0 / A)
    return supported_scale(scenario, r, share), share


def supported_scale(scenario: Scenario, rate_bps_hz: np.ndarray, share: np.ndarray) -> float:
    """Common scale of the targets reached with slot shares made feasible.

    Parameters
    ----------
    rate_bps_hz : (K_active, N) peak-power OMA rates of the active users (bit/s/Hz).
    share : (K_active, N) time shares (any values: clipped to [0, 1], and each slot's
        shares scaled down to sum at most 1).

    Returns
    -------
    min over active users of (1/N) sum_n share r / R_min (nan for non-finite rates, inf
    without an active user).
    """
    act = np.flatnonzero(scenario.rmin > 0)
    s = np.clip(np.nan_to_num(np.asarray(share, dtype=float), nan=0.0), 0.0, 1.0)
    s = s / np.maximum(s.sum(axis=0, keepdims=True), 1.0)
    r = np.asarray(rate_bps_hz, dtype=float)
    if act.size == 0:
        return float("inf")
    if not np.all(np.isfinite(r)):
        return float("nan")
    avg = np.sum(s * r, axis=1) / scenario.N
    return float(np.min(avg / scenario.rmin[act]))


def max_common_scale(scenario: Scenario, init_trajectory_m: np.ndarray,
                     fixed_altitude_m: float | None = None,
                     settings: CapacitySettings | None = None,
                     project: Callable[[Scenario, np.ndarray], np.ndarray] | None = None
                     ) -> CapacityResult:
    """The capacity search: from each start on the coarse grid, then from the best of
    them on the full grid.

    Parameters
    ----------
    init_trajectory_m : (N, 3) start (m); with ``settings.tours`` also the tours through
        the users in the other visiting orders (``initial_trajectories.TOURS``).
    fixed_altitude_m : None, or the altitude of every slot (baseline CFA).
    project : callable (scenario, trajectory) -> flyable trajectory (C9-C14), applied to
        every resampled trajectory; default
        ``initial_trajectories.project_flight_constraints`` at ``fixed_altitude_m``.

    Returns
    -------
    CapacityResult: the full grid's solution; where that solve gave no point or ended
    below its start, the best coarse solution resampled to N (projected) with its scale on
    the full grid (:func:`best_shares`).
    """
    settings = settings or CapacitySettings()
    if project is None:
        def project(sc: Scenario, tr: np.ndarray) -> np.ndarray:
            return project_flight_constraints(sc, tr, fixed_altitude_m)
    t0 = time.perf_counter()
    nc = min(scenario.N, max(3, math.ceil(scenario.T_s / settings.coarse_slot_s - 1e-9)))
    coarse = scenario.replace(N=nc) if nc < scenario.N else scenario
    starts = [np.asarray(init_trajectory_m, dtype=float)]
    if settings.tours:
        starts += [initial_trajectory(scenario, fixed_altitude_m=fixed_altitude_m,
                                      order=tour_order(scenario, name)) for name in TOURS]
    iters = 0
    best: tuple[float, np.ndarray, str, str] | None = None
    for start in starts:
        if nc < scenario.N:
            start = project(coarse, resample_trajectory(start, nc))
        status, c, traj, _, it, message = solve_capacity(coarse, start, fixed_altitude_m,
                                                         settings)
        iters += it
        if best is None or (np.isfinite(c) and not c <= best[0]):
            best = (c, traj, status, message)
    coarse_scale, traj, status, message = best
    scale = coarse_scale
    if nc < scenario.N and np.isfinite(coarse_scale):
        traj = project(scenario, resample_trajectory(traj, scenario.N))
        # the resampled solution's own scale on the full grid (best shares): the search
        # never ends below the start of its last solve
        scale = best_shares(scenario, trajectory_rates(scenario, traj))[0]
        if settings.fine:
            fstatus, fine_scale, ftraj, _, it, fmessage = solve_capacity(
                scenario, traj, fixed_altitude_m, settings)
            iters += it
            if np.isfinite(fine_scale) and not fine_scale < scale:
                traj, scale, status, message = ftraj, fine_scale, fstatus, fmessage
            else:
                ended = (f"ended at {fine_scale:.4g}, below its start" if np.isfinite(fine_scale)
                         else "gave no point")
                message = f"{message}; the full-grid solve ({fmessage}) {ended}: the start kept"
    return CapacityResult(status, scale, coarse_scale, traj, iters,
                          time.perf_counter() - t0, message)
