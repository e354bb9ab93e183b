"""The outcome of subproblem 1 and its constructors."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from irs_casadi.common import vocabulary as vocab

from .power import PowerSolution


@dataclass
class SchedulingResult:
    """Outcome of subproblem 1 (SI units).

    Attributes
    ----------
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user]; OMA: equal entries;
        idle: [-1, -1].
    power_w : array (N, K), transmit powers (W), zero for users not served.
    rate_bps_hz : array (N, K), allocated outage-guaranteed rates at ``power_w``.
    comm_power_w : average over slots of the per-slot power sum (W), after rounding.
    relaxed_comm_power_w : the same for the SCA's relaxed solution before rounding (W)
        (the heuristic's relaxed value for ``method="dual"``).
    rounding_loss_w : comm_power_w - relaxed_comm_power_w (W).
    status : "solved", "infeasible" (a proof for this trajectory), "rounding_failed" (the
        time-sharing relaxation is feasible, no binary rounding found: not a proof) or
        "solver_failure".
    message : the binding constraint (infeasible), IPOPT's return status (failure),
        or a summary.
    history : one dict per SCA iteration (objective_w, comm_power_w, penalty,
        ipopt_iter, ipopt_status, wall_time_s, max_frac).
    wall_time_s : total wall time (s).
    lower_bound_w : Lagrangian dual bound on the optimal comm_power_w (W); the gap
        comm_power_w - lower_bound_w bounds the suboptimality.
    heuristic_comm_power_w : the heuristic schedule's power after the exact re-solve.
    source : "sca" or "heuristic": which candidate is returned.
    prices_w : array (K,), dual prices (W per bit/s/Hz of average rate).
    timings_s : wall time per stage.
    sca_duals : (structure key, lam_g) of the SCA's last solve, or None: the explicit
        warm-start state a later call reads when given this result as ``warm``.
    """

    schedule: np.ndarray
    power_w: np.ndarray
    rate_bps_hz: np.ndarray
    comm_power_w: float
    relaxed_comm_power_w: float
    rounding_loss_w: float
    status: str
    message: str
    history: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = 0.0
    lower_bound_w: float = float("nan")
    heuristic_comm_power_w: float = float("nan")
    source: str = ""
    prices_w: np.ndarray | None = None
    timings_s: dict[str, float] = field(default_factory=dict)

    sca_duals: tuple[tuple, np.ndarray] | None = None


def result_from_power(ps: PowerSolution, status: str, message: str, relaxed_w: float,
                      **extra: Any) -> SchedulingResult:
    """A SchedulingResult holding the allocation of ``ps``."""
    return SchedulingResult(
        schedule=ps.schedule, power_w=ps.power_w, rate_bps_hz=ps.rate_bps_hz,
        comm_power_w=ps.comm_power_w, relaxed_comm_power_w=relaxed_w,
        rounding_loss_w=ps.comm_power_w - relaxed_w, status=status, message=message, **extra)


def empty_result(N: int, K: int, status: str, message: str, **extra: Any) -> SchedulingResult:
    """All slots idle, zero powers (comm power 0 when solved, NaN otherwise)."""
    z = np.zeros((N, K))
    nan = float("nan")
    comm = 0.0 if status == vocab.SOLVED else nan
    return SchedulingResult(np.full((N, 2), -1, dtype=int), z, z.copy(), comm, comm,
                            0.0 if status == vocab.SOLVED else nan, status, message, **extra)
