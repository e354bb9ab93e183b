"""Phase 1 of Algorithm 3: restore feasibility from a trajectory that misses the rate targets.

On a trajectory where no binary schedule meets the targets (the straight line at a
realistic bandwidth, the paper's path when the users are far apart, or a step of
subproblem 2 that the exact gains do not confirm), phase 1 maximizes the smallest rate
margin over the trajectory until the targets are met, then Algorithm 3 continues with
phase 2 (power minimization) from there.

Each phase-1 iteration (:func:`restore`):

1. the time-sharing relaxation on the current trajectory (``timesharing.relax``, exact
   gains) and its binary rounding of largest margin (``timesharing.round_binary``): if
   the binary margin is >= 0, done;
2. otherwise subproblem 2 (``trajectory.solve_trajectory``, joint powers) with that
   schedule and its powers, asked for R_min + delta: its elastic C5 (shortfall weight
   ``rate_penalty_w``) moves the trajectory to shrink the shortfall first, which is the
   smallest-margin objective, and then keeps C5 at R_min + delta while lowering power.
   delta (``margin_bps_hz``, default :func:`rounding_cover_bps_hz`) covers the binary
   rounding and the difference between the gains that drive subproblem 2 (e.g. a
   surrogate) and the exact gains of the check.

It stops when the binary margin is met, after ``max_iter`` iterations, or when the
margin stops improving; the best binary margin reached is reported either way. A
failure is *not* a proof of infeasibility (``feasibility.rate_bound_proof`` gives one
for every trajectory when it applies).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from irs_casadi.common import interrupt, validation
from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import RateModel, Scenario

from .scheduling import timesharing
from .trajectory import TrajectorySettings, solve_trajectory

if TYPE_CHECKING:
    from .gains import GainProvider


@dataclass(frozen=True)
class RestorationSettings:
    """Settings of phase 1 (validated).

    Attributes
    ----------
    max_iter : at most this many subproblem-2 calls.
    margin_bps_hz : the rate margin delta asked of subproblem 2 over R_min (bit/s/Hz);
        None: :func:`rounding_cover_bps_hz` of the current trajectory.
    stall_iter : stop after this many iterations without a better binary margin.
    """

    max_iter: int = 8
    margin_bps_hz: float | None = None
    stall_iter: int = 2

    def __post_init__(self) -> None:
        for name in ("max_iter", "stall_iter"):
            validation.integer(name, getattr(self, name))
        m = self.margin_bps_hz
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, float))
                              or not np.isfinite(m) or m < 0):
            raise ValueError(f"margin_bps_hz: must be None or a finite number >= 0, got {m!r}")


@dataclass
class Restoration:
    """Outcome of phase 1.

    Attributes
    ----------
    ok : the returned trajectory has a binary schedule meeting every target.
    trajectory_m : (N, 3) the trajectory of the best binary margin (m).
    rounded : its ``timesharing.Rounded`` design (schedule, powers <= P_peak, rates).
    margin_bps_hz : the best binary margin reached (bit/s/Hz; >= 0 when ok).
    relaxed_margin_bps_hz : the time-sharing margin on that trajectory.
    history : one dict per phase-1 iteration.
    message : one line.
    wall_time_s : wall time (s).
    """

    ok: bool
    trajectory_m: np.ndarray
    rounded: timesharing.Rounded
    margin_bps_hz: float
    relaxed_margin_bps_hz: float
    history: list[dict[str, Any]] = field(default_factory=list)
    message: str = ""
    wall_time_s: float = 0.0


def slot_rate_bps_hz(scenario: Scenario, gains: dict[str, Any]) -> float:
    """(peak rate) / N: what one slot adds to a user's average rate (bit/s/Hz).

    The peak rate is the median over slots of the best user's log2(1 + P_peak f / s2)
    at the OMA gains (which bound every option's rate of one user).
    """
    g = np.asarray(gains[vocab.ROLE_OMA], dtype=float)
    act = np.flatnonzero(scenario.rmin > 0)
    if act.size == 0:
        return 0.0
    peak = RateModel(scenario.noise_w).peak_capacity_bps_hz(
        g[:, act], scenario.p_peak_w).max(axis=1)
    return float(np.median(peak) / scenario.N)


def rounding_cover_bps_hz(scenario: Scenario, gains: dict[str, Any]) -> float:
    """About K x (peak rate) / N: what rounding about K split slots can cost a user at
    most (:func:`slot_rate_bps_hz` times the number of users with R_min > 0)."""
    return int(np.count_nonzero(scenario.rmin > 0)) * slot_rate_bps_hz(scenario, gains)


def with_rate_margin(scenario: Scenario, margin_bps_hz: float) -> Scenario:
    """The scenario with R_min + margin for every user with R_min > 0."""
    r = scenario.rmin
    return scenario.replace(rmin_bps_hz=tuple(float(v) for v in
                                              np.where(r > 0, r + margin_bps_hz, 0.0)))


def _entry(it: int, ts: timesharing.TimeSharing, rd: timesharing.Rounded,
           t0: float) -> dict[str, Any]:
    return {"iteration": it, "binary_margin_bps_hz": float(rd.margin_bps_hz),
            "relaxed_margin_bps_hz": float(ts.margin_bps_hz),
            "relaxation_bound_bps_hz": float(ts.bound_bps_hz), "status": rd.status,
            "wall_time_s": time.perf_counter() - t0}


def restore(scenario: Scenario, sp2_provider: GainProvider, sp1_provider: GainProvider,
            init_trajectory_m: np.ndarray, allow_noma: bool = True,
            trajectory_settings: TrajectorySettings | None = None,
            settings: RestorationSettings | None = None,
            progress: Callable[[dict[str, Any]], None] | None = None) -> Restoration:
    """Phase 1: maximize the smallest rate margin until a binary design meets R_min.

    Parameters
    ----------
    scenario : the (scheme-adjusted) scenario.
    sp2_provider : gain provider driving subproblem 2 (surrogate, exact or perfect CSI).
    sp1_provider : provider whose ``gain_table`` gives the exact gains of the check.
    init_trajectory_m : (N, 3) flyable start (m).
    allow_noma : False for OMA-only schemes.
    trajectory_settings : subproblem-2 settings (``optimize_power`` is switched on).
    settings : RestorationSettings.
    progress : called with each iteration's history entry.
    """
    settings = settings or RestorationSettings()
    traj_settings = dataclasses.replace(trajectory_settings or TrajectorySettings(),
                                        optimize_power=True)
    t_start = time.perf_counter()
    traj = np.asarray(init_trajectory_m, dtype=float)
    history: list[dict[str, Any]] = []
    best: tuple[float, np.ndarray, timesharing.Rounded, float] | None = None
    stall = 0
    for it in range(settings.max_iter + 1):
        t_it = time.perf_counter()
        g = sp1_provider.gain_table(traj)
        ts, rd = timesharing.binary_design(scenario, g, allow_noma)
        entry = _entry(it, ts, rd, t_it)
        if best is None or rd.margin_bps_hz > best[0]:
            best = (float(rd.margin_bps_hz), traj, rd, float(ts.margin_bps_hz))
            stall = 0
        else:
            stall += 1
        if rd.status == "ok" or it == settings.max_iter or stall >= settings.stall_iter:
            history.append(entry)
            if progress:
                progress(entry)
            break
        delta = settings.margin_bps_hz
        if delta is None:
            delta = rounding_cover_bps_hz(scenario, g)
        sp2 = solve_trajectory(with_rate_margin(scenario, delta), rd.schedule, rd.power_w,
                               sp2_provider, traj, traj_settings)
        interrupt.check()
        entry.update({"sp2_status": sp2.status, "sp2_shortfall_bps_hz":
                      float(sp2.rate_shortfall_bps_hz), "rate_margin_bps_hz": float(delta),
                      "fly_power_w": float(sp2.fly_power_w),
                      "wall_time_s": time.perf_counter() - t_it})
        history.append(entry)
        if progress:
            progress(entry)
        new = np.asarray(sp2.trajectory_m, dtype=float)
        if np.max(np.abs(new - traj)) <= 1e-9:
            break                      # subproblem 2 could not move: stop
        traj = new
    margin, traj, rd, relaxed = best
    ok = rd.status == "ok"
    msg = (f"phase 1: binary margin {margin:.4g} bit/s/Hz after {len(history)} iterations"
           if ok else
           f"no feasible design found: the best binary margin reached is {margin:.4g} "
           f"bit/s/Hz (time-sharing margin {relaxed:.4g}) after {len(history)} phase-1 "
           f"iterations")
    return Restoration(ok, traj, rd, margin, relaxed, history, msg,
                       time.perf_counter() - t_start)


def restore_or_exact(scenario: Scenario, sp2_provider: GainProvider,
                     sp1_provider: GainProvider, init_trajectory_m: np.ndarray,
                     allow_noma: bool = True,
                     trajectory_settings: TrajectorySettings | None = None,
                     settings: RestorationSettings | None = None,
                     progress: Callable[[dict[str, Any]], None] | None = None) -> Restoration:
    """:func:`restore`; when it finds no design and subproblem 2 was not driven by the
    exact gains (a surrogate, perfect CSI), phase 1 once more from its best trajectory
    with subproblem 2 on the exact gains ``sp1_provider`` (affine formulation: the exact
    gains have no network for big-M). Returns the better of both (a design first, then
    the larger binary margin), the history of both."""
    from .gains import ExactGains

    first = restore(scenario, sp2_provider, sp1_provider, init_trajectory_m, allow_noma,
                    trajectory_settings, settings, progress)
    if first.ok or isinstance(sp2_provider, ExactGains):
        return first
    exact_settings = dataclasses.replace(trajectory_settings or TrajectorySettings(),
                                         formulation=vocab.FORMULATION_AFFINE)

    def tagged(entry: dict[str, Any]) -> None:
        entry["sp2_gain"] = "exact"
        if progress:
            progress(entry)

    second = restore(scenario, sp1_provider, sp1_provider, first.trajectory_m, allow_noma,
                     exact_settings, settings, tagged)
    best = second if (second.ok or second.margin_bps_hz > first.margin_bps_hz) else first
    n = len(first.history) + len(second.history)
    message = best.message.replace(f"after {len(best.history)} ", f"after {n} ") + \
        " (the last on exact gains)" * (best is second)
    return dataclasses.replace(best, history=first.history + second.history, message=message,
                               wall_time_s=first.wall_time_s + second.wall_time_s)
