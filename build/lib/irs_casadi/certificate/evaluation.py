"""The certificate of a design, rechecked from its saved arrays alone: ``certify``.

``certify`` checks every constraint C1-C15 of problem ``proposed_formulation_origion``
with NumPy (its own check of C9-C14, independent of the optimizer's constraints), the
outage by the closed form and by the Monte-Carlo of the full vector channel
(``montecarlo``) with its exact binomial test (``binomial_test``), the objective
recomputed from positions and powers (``objective_w``), and the physical flight bound.
The lines are collected by ``report.Checker`` into a ``report.Certificate``.

Never imports the optimizer (scheduling, trajectory, alternating, gains) or the
surrogate.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.results import Result
from irs_casadi.system import ROLE_NAMES, Scenario, Schedule, flight
from irs_casadi.system import ROLE_NSIC as _NSIC
from irs_casadi.system import ROLE_OMA as _OMA
from irs_casadi.system import ROLE_SIC as _SIC

from . import binomial_test
from .binomial_test import OutageTestResult
from .montecarlo import (
    OutageReport,
    check_arrays,
    outage_analytic,
    outage_monte_carlo,
    served_entries,
)
from .report import Certificate, Checker

__all__ = ["certify", "objective_w"]


def objective_w(scenario: Scenario, trajectory_m: ArrayLike, power_w: ArrayLike
                ) -> dict[str, float]:
    """Objective of ``proposed_formulation_origion`` recomputed from positions and powers.

    comm_w = mean over slots of sum_k p_k[n]; fly_w = ``flight.average_power`` (the N - 1
    segments between positions, PAPER-NOTES 8); total_w = comm_w + fly_w. All in W.
    """
    comm = float(np.mean(np.sum(np.asarray(power_w, dtype=float), axis=1)))
    fly = flight.average_power(scenario, trajectory_m)
    return {"total_w": comm + fly, "comm_w": comm, "fly_w": fly}


@dataclass(frozen=True)
class _Inputs:
    """What ``certify`` checks: the scenario and the design's arrays (SI units)."""

    scenario: Scenario
    trajectory_m: np.ndarray
    velocity_mps: np.ndarray | None
    schedule: np.ndarray
    power_w: np.ndarray
    rate_bps_hz: np.ndarray
    phases_rad: np.ndarray | None
    objective: dict[str, float] | None


def _inputs(obj: Result | Mapping[str, Any]) -> _Inputs:
    """The design's arrays from a Result or a dict of arrays (shapes checked, NaN kept)."""
    if isinstance(obj, Result):
        return _Inputs(obj.scenario_obj(), obj.trajectory_m, obj.velocity_mps, obj.schedule,
                       obj.power_w, obj.rate_bps_hz, obj.phases_rad, dict(obj.objective))
    if not isinstance(obj, Mapping):
        raise ValueError("result_or_arrays: expected a Result or a dict of arrays")
    for key in ("scenario", "trajectory_m", "schedule", "power_w", "rate_bps_hz"):
        if key not in obj:
            raise ValueError(f"{key}: missing key")
    scen = obj["scenario"]
    if not isinstance(scen, Scenario):
        scen = Scenario.from_dict(scen)
    t, sched, p, r = check_arrays(scen, obj["trajectory_m"], obj["schedule"], obj["power_w"],
                                  obj["rate_bps_hz"], finite=False)
    vel = obj.get("velocity_mps")
    if vel is not None:
        vel = np.asarray(vel, dtype=float)
        if vel.shape != (scen.N, 3):
            raise ValueError(f"velocity_mps: expected shape {(scen.N, 3)}, got {vel.shape}")
    ph = obj.get("phases_rad")
    if ph is not None:
        ph = np.asarray(ph, dtype=float)
        if ph.shape != (scen.N, scen.M):
            raise ValueError(f"phases_rad: expected shape {(scen.N, scen.M)}, got {ph.shape}")
    objective = obj.get("objective")
    return _Inputs(scen, t, vel, sched, p, r, ph,
                   None if objective is None else {k: float(v) for k, v in objective.items()})


def certify(result_or_arrays: Result | Mapping[str, Any], n_real: int = 1000, seed: int = 0,
            rel_tol: float = 1e-6, *, max_chunk_bytes: int = 256 * 2**20) -> Certificate:
    """Check a design against problem ``proposed_formulation_origion`` from its arrays.

    Parameters
    ----------
    result_or_arrays : a ``Result``, or a dict with ``scenario`` (Scenario or dict),
        ``trajectory_m`` (N, 3) m, ``schedule`` (N, 2), ``power_w`` (N, K) W,
        ``rate_bps_hz`` (N, K) and optionally ``velocity_mps`` (N, 3) m/s,
        ``phases_rad`` (N, M) rad, ``objective`` {total_w, comm_w, fly_w} W.
    n_real : Monte-Carlo realizations per served (slot, user).
    seed : seed of the Monte-Carlo generator.
    rel_tol : relative tolerance of every deterministic check.
    max_chunk_bytes : memory budget of one Monte-Carlo chunk (bytes).

    Returns
    -------
    Certificate; ``ok`` is True only if every check holds. The IRS phases are the saved
    ones when present, else the ones the schedule implies (Theorem 1).
    """
    t_start = time.perf_counter()
    x = _inputs(result_or_arrays)
    c = Checker(float(rel_tol))

    def finish(recomputed: dict[str, float], report: OutageReport | None,
               analytic: np.ndarray | None, mc_test: OutageTestResult | None = None
               ) -> Certificate:
        return Certificate(checks=tuple(c.checks), objective_recomputed=recomputed,
                           outage=report, analytic_outage=analytic, n_real=int(n_real),
                           seed=int(seed), rel_tol=float(rel_tol),
                           wall_time_s=time.perf_counter() - t_start, outage_test=mc_test)

    if not _check_finite(c, x):   # a failed run: nothing else can be evaluated
        return finish({}, None, None)
    sched = _check_schedule(c, x)             # C1, C2
    _check_powers(c, x)                       # C3, C4
    _check_rates(c, x, sched)                 # C5
    report, analytic, mc_test = _check_outage(c, x, sched is not None, n_real, seed,
                                              max_chunk_bytes)     # C6-C8
    _check_trajectory(c, x)                   # C9-C14
    _check_phases(c, x)                       # C15
    recomputed = _check_objective(c, x)       # objective, physical flight bound
    return finish(recomputed, report, analytic, mc_test)


def _check_finite(c: Checker, x: _Inputs) -> bool:
    """All arrays finite (else the design is a failed run)."""
    nonfinite = [name for name in ("trajectory_m", "velocity_mps", "schedule", "power_w",
                                   "rate_bps_hz", "phases_rad")
                 if getattr(x, name) is not None and not np.all(np.isfinite(getattr(x, name)))]
    if nonfinite:
        c.upper("arrays finite", len(nonfinite), 0, 1.0, "arrays",
                "non-finite values in " + ", ".join(nonfinite))
        return False
    c.upper("arrays finite", 0, 0, 1.0, "arrays")
    return True


def _check_schedule(c: Checker, x: _Inputs) -> Schedule | None:
    """C1/C2: valid schedule, nothing given to users that are not scheduled.

    Returns the decoded schedule, None when it is invalid (later checks are skipped).
    """
    K, p_peak = x.scenario.K, x.scenario.p_peak_w
    bad = Schedule.violations(x.schedule, K)
    c.upper("C1 schedule entries valid", bad, 0, 1.0, "entries",
            f"{bad} entries not integers in -1..{K - 1} or half-idle slots" if bad else "")
    if bad:
        c.skip("C2 power to unscheduled users", "skipped: invalid schedule")
        c.skip("C2 rate to unscheduled users", "skipped: invalid schedule")
        return None
    sched = Schedule.from_array(x.schedule, K)
    mask = sched.served_mask()
    p_un = float(np.max(np.abs(x.power_w[~mask]), initial=0.0))
    r_un = float(np.max(np.abs(x.rate_bps_hz[~mask]), initial=0.0))
    c.upper("C2 power to unscheduled users", p_un, 0.0, p_peak, "W")
    c.upper("C2 rate to unscheduled users", r_un, 0.0, 1.0, "bit/s/Hz")
    return sched


def _check_powers(c: Checker, x: _Inputs) -> None:
    """C3 (powers >= 0) and C4 (peak power per slot)."""
    p_peak = x.scenario.p_peak_w
    i_min = np.unravel_index(np.argmin(x.power_w), x.power_w.shape)
    c.lower("C3 power >= 0", float(x.power_w[i_min]), 0.0, p_peak, "W",
            f"slot {i_min[0]}, user {i_min[1]}")
    p_sum = np.sum(x.power_w, axis=1)
    n_max = int(np.argmax(p_sum))
    c.upper("C4 peak power", float(p_sum[n_max]), p_peak, p_peak, "W", f"slot {n_max}")


def _check_rates(c: Checker, x: _Inputs, sched: Schedule | None) -> None:
    """C5: average rate of every user, counting scheduled slots only."""
    if sched is None:
        c.skip("C5 average rate", "skipped: invalid schedule")
        return
    avg = np.mean(np.where(sched.served_mask(), x.rate_bps_hz, 0.0), axis=0)
    rmin = x.scenario.rmin
    short = (rmin - avg) / np.where(rmin > 0, rmin, 1.0)
    k_w = int(np.argmax(short))
    c.lower("C5 average rate", float(avg[k_w]), float(rmin[k_w]),
            float(rmin[k_w]) if rmin[k_w] > 0 else 1.0, "bit/s/Hz", f"user {k_w}")


#: the analytic outage checks, by role code (in the order C6, C7, C8)
_ANALYTIC_CHECKS = {_SIC: "C6 SIC outage, analytic max", _NSIC: "C7 non-SIC outage, analytic max",
                    _OMA: "C8 OMA outage, analytic max"}
#: the Monte-Carlo outage lines: the binomial test (pass/fail), then two informational ones
_MC_TEST = "C6-C8 outage, MC binomial test per user"
_MC_POOLED = "C6-C8 outage, MC pooled per user"
_MC_SLOT = "C6-C8 outage, MC per-slot max"


def _check_outage(c: Checker, x: _Inputs, valid: bool, n_real: int, seed: int,
                  max_chunk_bytes: int
                  ) -> tuple[OutageReport | None, np.ndarray | None, OutageTestResult | None]:
    """C6-C8: analytic outage per role and the Monte-Carlo outage test.

    Returns (Monte-Carlo report, analytic outage (N, K), outage test result); Nones
    when the schedule is invalid.
    """
    if not valid:
        for name in (*_ANALYTIC_CHECKS.values(), _MC_TEST, _MC_POOLED, _MC_SLOT):
            c.skip(name, "skipped: invalid schedule")
        return None, None, None
    analytic = _check_outage_analytic(c, x)
    report, mc_test = _check_outage_mc(c, x, n_real, seed, max_chunk_bytes)
    return report, analytic, mc_test


def _check_outage_analytic(c: Checker, x: _Inputs) -> np.ndarray:
    """C6-C8 from the closed-form outage: the worst served entry of each role.

    Returns the analytic outage (N, K), NaN where not served.
    """
    sc = x.scenario
    analytic = outage_analytic(sc, x.trajectory_m, x.schedule, x.power_w, x.rate_bps_hz,
                               x.phases_rad)
    entries = served_entries(x.schedule, sc.K)
    probs = analytic[entries.slot, entries.user]
    for code, name in _ANALYTIC_CHECKS.items():
        sel = entries.role == code
        eps = sc.eps(ROLE_NAMES[code])
        if not np.any(sel):
            c.info(name, None, eps, "prob", "no slot in this role")
            continue
        j = int(np.argmax(np.where(sel, probs, -np.inf)))
        c.upper(name, float(probs[j]), eps, eps, "prob",
                f"slot {entries.slot[j]}, user {entries.user[j]}")
    return analytic


def _check_outage_mc(c: Checker, x: _Inputs, n_real: int, seed: int, max_chunk_bytes: int
                     ) -> tuple[OutageReport, OutageTestResult]:
    """C6-C8 by Monte-Carlo: the exact binomial test per user at a family-wise level
    (``binomial_test.run``, draws seeded by the design's content), and the pooled and
    per-slot frequencies against eps + 3 std (informational).

    Returns (the stage-1 Monte-Carlo report, the outage test result).
    """
    sc, t = x.scenario, x.trajectory_m

    def _sample(n_r: int, rng: np.random.Generator) -> OutageReport:
        return outage_monte_carlo(sc, t, x.schedule, x.power_w, x.rate_bps_hz, n_r,
                                  rng=rng, phases_rad=x.phases_rad,
                                  max_chunk_bytes=max_chunk_bytes)

    seed_seq = binomial_test.content_seed(
        (t, x.schedule, x.power_w, x.rate_bps_hz, x.phases_rad), sc.to_dict(), seed)
    mc_test, report = binomial_test.run(_sample, n_real, seed_seq)
    excess = report.pooled_excess()
    if not mc_test.users:
        c.info(_MC_TEST, None, None, "p-value", "no user served")
        c.info(_MC_POOLED, None, None, "prob", "no user served")
        c.info(_MC_SLOT, None, None, "prob", "no user served")
        return report, mc_test
    w = mc_test.worst()
    c.lower(_MC_TEST, w.p_value, w.level, w.level,
            "p-value", f"user {w.user}: {w.failures} failures in {w.trials} trials "
            f"(eps {w.eps_mean:.4g}), stage {w.stage}; family-wise alpha "
            f"{mc_test.alpha:g} over {len(mc_test.users)} users")
    kk = int(np.nanargmax(excess))
    c.info(_MC_POOLED, float(report.pooled[kk]), float(report.threshold_pooled[kk]), "prob",
           f"user {kk}, {int(report.trials[kk])} trials, eps + 3 std (not a pass/fail "
           f"check: the binomial test decides)")
    ex_slot = report.per_slot - report.threshold_slot
    jn, jk = np.unravel_index(np.nanargmax(ex_slot), ex_slot.shape)
    c.info(_MC_SLOT, float(report.per_slot[jn, jk]), float(report.threshold_slot[jn, jk]),
           "prob", f"slot {jn}, user {jk}, {report.n_real} trials (not a pass/fail check)")
    return report, mc_test


def _check_trajectory(c: Checker, x: _Inputs) -> None:
    """C9-C14: velocities, end points, flight box, acceleration, speed."""
    sc, t = x.scenario, x.trajectory_m
    tau = sc.tau_s
    box_scale = float(np.linalg.norm(sc.tmax - sc.tmin))
    v_seg = flight.segment_velocities_mps(sc, t)
    if x.velocity_mps is not None:
        dv = np.linalg.norm(x.velocity_mps[:-1] - v_seg, axis=1)
        j = int(np.argmax(dv))
        c.upper("C9 velocity = position difference", float(dv[j]), 0.0, sc.vmax_mps, "m/s",
                f"segment {j}")
    else:
        c.info("C9 velocity = position difference", None, 0.0, "m/s", "no velocities given")
    c.upper("C10 start point", float(np.linalg.norm(t[0] - sc.t0_m)), 0.0, box_scale, "m")
    c.upper("C11 end point", float(np.linalg.norm(t[-1] - sc.tF_m)), 0.0, box_scale, "m")
    out_box = np.maximum(np.maximum(sc.tmin - t, t - sc.tmax), 0.0)
    jn, ja = np.unravel_index(np.argmax(out_box), out_box.shape)
    c.upper("C12 flight box", float(out_box[jn, ja]), 0.0, box_scale, "m",
            f"slot {jn}, axis {'xyz'[ja]}")
    if v_seg.shape[0] >= 2:
        acc = np.linalg.norm(np.diff(v_seg, axis=0), axis=1)
        j = int(np.argmax(acc))
        c.upper("C13 acceleration |v[n+1]-v[n]|", float(acc[j]), sc.amax_mps2 * tau,
                sc.amax_mps2 * tau, "m/s", f"segments {j}, {j + 1}")
    else:
        c.info("C13 acceleration |v[n+1]-v[n]|", None, sc.amax_mps2 * tau, "m/s",
               "a single segment")
    speed = np.linalg.norm(v_seg, axis=1)
    j = int(np.argmax(speed))
    c.upper("C14 speed", float(speed[j]), sc.vmax_mps, sc.vmax_mps, "m/s", f"segment {j}")


def _check_phases(c: Checker, x: _Inputs) -> None:
    """C15: saved IRS phases in [0, 2 pi)."""
    two_pi = 2.0 * np.pi
    if x.phases_rad is not None:
        lo, hi = float(np.min(x.phases_rad)), float(np.max(x.phases_rad))
        c.upper("C15 IRS phases in [0, 2 pi)", max(-lo, hi - two_pi, 0.0), 0.0, two_pi, "rad",
                f"range [{lo:.6g}, {hi:.6g}]")
    else:
        c.info("C15 IRS phases in [0, 2 pi)", None, None, "rad",
               "phases not saved (Theorem 1 phases are in range by construction)")


def _check_objective(c: Checker, x: _Inputs) -> dict[str, float]:
    """The objective recomputed from positions and powers, and the physical flight bound."""
    sc = x.scenario
    recomputed = objective_w(sc, x.trajectory_m, x.power_w)
    if x.objective is not None:
        for key in ("comm_w", "fly_w", "total_w"):
            if key not in x.objective:
                c.info(f"objective {key} reported = recomputed", None, recomputed[key], "W",
                       "not reported")
                continue
            ref = recomputed[key]
            c.equal(f"objective {key} reported = recomputed", x.objective[key], ref,
                    max(abs(ref), 1e-12), "W")
    else:
        c.info("objective reported = recomputed", None, recomputed["total_w"], "W",
               "no objective reported")
    lb = flight.lower_bound_w(sc)
    c.lower("flight power >= physical bound", recomputed["fly_w"], lb, abs(lb), "W")
    return recomputed
