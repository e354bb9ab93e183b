"""Driver of subproblem 1: :func:`solve_scheduling` (Algorithm 1) and :func:`solve_power`.

Stages (the package docstring has the full pipeline): infeasibility proofs
(``proofs``), the dual heuristic (``dual``), repair and the exact power of its
schedule (``search``, ``power``), the SCA (``sca``), rounding (``rounding``), the
gap-triggered local search (``search``), and a final check of C3-C5 at the returned
allocation with the rates recomputed from the raw gains.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario, Schedule

from .dual import DualSolution, dual_heuristic
from .power import PowerSolution, allocated_rates_bps_hz, solve_schedule_power, violation
from .problem import UNIT_RATES, Problem, build_problem, check_gains
from .proofs import infeasibility
from .relaxation import relaxation_design
from .result import SchedulingResult, empty_result, result_from_power
from .rounding import round_argmax
from .sca import run_sca
from .search import local_search, max_repair_moves, repair
from .settings import SchedulingSettings

#: The default settings (immutable).
DEFAULT_SETTINGS = SchedulingSettings()


def _clamp_unit(p_unit: float, prob: Problem) -> float:
    return min(max(p_unit, 1e-12 * prob.p_peak_w), prob.p_peak_w)


def solve_power(scenario: Scenario, gains: dict[str, ArrayLike], schedule: ArrayLike,
                settings: SchedulingSettings = DEFAULT_SETTINGS) -> SchedulingResult:
    """Minimum-power allocation for a fixed binary schedule (exact: convex in rates).

    Parameters
    ----------
    gains : {"sic", "nsic", "oma"} -> (N, K) outage-guaranteed gains (W/W).
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user], [-1, -1] idle.

    Returns
    -------
    SchedulingResult with the given schedule (``relaxed_comm_power_w`` = comm_power_w).

    Raises
    ------
    ValueError
        ``schedule: ...`` for an invalid schedule or one serving a user with R_min = 0
        (such a user has no option), ``gains: ...`` for bad gains.
    """
    t0 = time.perf_counter()
    sch = np.asarray(schedule)
    if sch.shape != (scenario.N, 2):
        raise ValueError(f"schedule: expected shape (N, 2) = ({scenario.N}, 2), got {sch.shape}")
    sched = Schedule.from_array(sch, scenario.K)
    g = check_gains(scenario, gains, sched.has_noma)
    prob = build_problem(scenario, g, sched.has_noma)
    ga, _ = prob.slot_gains(sched)
    served = ~sched.idle_mask
    if np.any(served):
        unit = UNIT_RATES.slot_power_w(np.max(prob.rmin), 0.0, ga[served], ga[served])[0]
        p_unit = float(np.median(unit))
    else:
        p_unit = prob.p_peak_w
    ps = solve_schedule_power(prob, sched, settings, _clamp_unit(p_unit, prob))
    wall = time.perf_counter() - t0
    if ps.status != vocab.SOLVED:
        return empty_result(scenario.N, scenario.K, ps.status, ps.message, wall_time_s=wall)
    return result_from_power(ps, vocab.SOLVED, "fixed schedule", ps.comm_power_w, wall_time_s=wall,
                             source="fixed")


def verified(scenario: Scenario, gains: dict[str, np.ndarray], prob: Problem,
             res: SchedulingResult) -> SchedulingResult:
    """Recompute the rates from the raw gains; a violated C3/C4/C5 is a solver failure."""
    if not Schedule.from_array(res.schedule, prob.K).idle_mask.all():
        res.rate_bps_hz = allocated_rates_bps_hz(scenario, gains, res.schedule, res.power_w)
    bad = violation(prob, res.power_w, res.rate_bps_hz)
    if bad:
        res.status = vocab.SOLVER_FAILURE
        res.message = f"{bad} at the returned allocation ({res.message})"
    return res


def improve(prob: Problem, ps: PowerSolution, src: str, dual: DualSolution,
            settings: SchedulingSettings, p_unit: float, lower_w: float,
            timings: dict[str, float]) -> tuple[PowerSolution, str]:
    """Gap-triggered local search (see ``gap_tol``); keeps ps unless strictly better."""
    if settings.local_search_evals == 0 or \
            ps.comm_power_w - lower_w <= settings.gap_tol * ps.comm_power_w:
        return ps, src
    t = time.perf_counter()
    choice0 = prob.choice(Schedule.from_array(ps.schedule, prob.K))
    choice, evals, moves = local_search(prob, choice0, dual, settings.local_search_evals)
    timings["local_search_s"] = time.perf_counter() - t
    timings["local_search_evals"] = float(evals)
    if moves == 0:
        return ps, src
    cand = solve_schedule_power(prob, prob.schedule(choice), settings, p_unit,
                                lam0=dual.lam * dual.p_unit_w / p_unit)
    if cand.status == vocab.SOLVED and cand.comm_power_w < ps.comm_power_w:
        return cand, f"{src}+local search ({moves} moves)"
    return ps, src


@dataclass
class _Heuristic:
    """The dual heuristic's outcome: its prices, bound, power unit and allocation."""

    dual: DualSolution
    p_unit: float             # model power unit (W)
    lower_w: float            # dual lower bound (W)
    relaxed_w: float          # smoothed time-sharing power (W)
    ps: PowerSolution         # the repaired heuristic schedule's exact power


def _heuristic(prob: Problem, dual: DualSolution, settings: SchedulingSettings,
               timings: dict[str, float]) -> _Heuristic:
    """Repair the heuristic's schedule and solve its exact power."""
    lower_w = dual.bound * dual.p_unit_w
    relaxed_h = dual.relaxed_power * dual.p_unit_w
    # model power unit: the heuristic's average power (objective of order 1)
    p_unit = relaxed_h if np.isfinite(relaxed_h) and relaxed_h > 0 else dual.p_unit_w
    p_unit = _clamp_unit(p_unit, prob)
    t = time.perf_counter()
    n = np.arange(prob.N)
    choice_h, moves = repair(prob, dual.choice, dual, max_repair_moves(prob))
    timings["repair_moves"] = float(moves)
    if choice_h is None:
        choice_h = dual.choice           # solve_schedule_power names the deficient users
    ch = np.maximum(choice_h, 0)
    on = choice_h >= 0
    ps_h = solve_schedule_power(prob, prob.schedule(choice_h), settings, p_unit,
                                (dual.r1[n, ch] * on, dual.r2[n, ch] * on),
                                dual.lam * dual.p_unit_w / p_unit)
    timings["heuristic_power_s"] = time.perf_counter() - t
    return _Heuristic(dual, p_unit, lower_w, relaxed_h, ps_h)


def _warm_prices(warm: SchedulingResult | None, K: int) -> np.ndarray | None:
    if warm is not None and warm.prices_w is not None and np.shape(warm.prices_w) == (K,):
        return np.asarray(warm.prices_w, dtype=float)
    return None


def solve_scheduling(scenario: Scenario, gains: dict[str, ArrayLike],
                     settings: SchedulingSettings = DEFAULT_SETTINGS,
                     warm: SchedulingResult | None = None) -> SchedulingResult:
    """Subproblem 1: user scheduling and power allocation for a fixed trajectory.

    Parameters
    ----------
    scenario : the scenario (N, K, noise, P_peak, R_min).
    gains : {"sic", "nsic", "oma"} -> array (N, K) of outage-guaranteed gains f (W/W)
        at the fixed trajectory (``outage.guaranteed_gain``; perfect-CSI gains for
        baseline PCSI). Only "oma" is needed when ``settings.allow_noma`` is False.
    settings : SchedulingSettings.
    warm : the previous SchedulingResult: its prices start the dual heuristic, and its
        ``sca_duals`` warm-start the SCA's IPOPT multipliers when the SCA model has the
        same structure. The result depends on the arguments only (no call history).

    Returns
    -------
    SchedulingResult. With ``status == "solved"`` the schedule is binary and C3, C4
    and C5 hold at the returned powers, with the rates recomputed from ``gains``.
    """
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    g = check_gains(scenario, gains, settings.allow_noma)
    prob = build_problem(scenario, g, settings.allow_noma)
    N, K = prob.N, prob.K

    def done(res: SchedulingResult) -> SchedulingResult:
        if res.status == vocab.SOLVED:
            res = verified(scenario, g, prob, res)
        res.wall_time_s = time.perf_counter() - t_start
        res.timings_s = timings
        return res

    if not np.any(prob.rmin > 0):
        return done(empty_result(N, K, vocab.SOLVED, "every R_min is 0: all slots idle",
                                 lower_bound_w=0.0, source="trivial"))
    t = time.perf_counter()
    msg = infeasibility(prob.for_bounds())   # a proof bounds with the unrounded gains
    timings["checks_s"] = time.perf_counter() - t
    if msg:
        return done(empty_result(N, K, vocab.INFEASIBLE, msg))
    # ---- Lagrangian time-sharing heuristic
    t = time.perf_counter()
    dual = dual_heuristic(prob, _warm_prices(warm, K))
    timings["dual_s"] = time.perf_counter() - t
    if dual.saturated:
        msg = infeasibility(prob.for_bounds(), [dual.lam])
        if msg:
            return done(empty_result(N, K, vocab.INFEASIBLE, msg))
    h = _heuristic(prob, dual, settings, timings)
    common: dict[str, Any] = {"lower_bound_w": h.lower_w, "prices_w": dual.lam * dual.p_unit_w,
                              "heuristic_comm_power_w": h.ps.comm_power_w}
    if h.ps.status != vocab.SOLVED:
        # the heuristic's schedule misses C5 (peak power binds): the time-sharing
        # relaxation decides; its rounding starts the SCA (relaxation.py)
        ps_t = relaxation_design(scenario, g, prob, settings, h.p_unit,
                                 dual.lam * dual.p_unit_w / h.p_unit, timings)
        if ps_t.status != vocab.SOLVED:
            return done(empty_result(N, K, ps_t.status, f"heuristic schedule: "
                                     f"{h.ps.message}; {ps_t.message}", **common))
        h.ps = ps_t
        common["heuristic_comm_power_w"] = ps_t.comm_power_w
    gap_h = (h.ps.comm_power_w - h.lower_w) / h.ps.comm_power_w
    certified = settings.sca_gap_tol > 0 and gap_h <= settings.sca_gap_tol
    if settings.method == "dual" or certified:
        ps, src = improve(prob, h.ps, "heuristic", dual, settings, h.p_unit, h.lower_w, timings)
        gap = (ps.comm_power_w - h.lower_w) / ps.comm_power_w
        skip = "" if settings.method == "dual" else \
            f" <= sca_gap_tol {settings.sca_gap_tol:.0e}: SCA not needed"
        return done(result_from_power(ps, vocab.SOLVED, f"{src}; dual gap {gap:.2e}{skip}",
                                      h.relaxed_w, source=src, **common))
    return done(_sca_stage(prob, h, settings, warm, timings, common))


def _sca_stage(prob: Problem, h: _Heuristic, settings: SchedulingSettings,
               warm: SchedulingResult | None, timings: dict[str, float],
               common: dict[str, Any]) -> SchedulingResult:
    """SCA (Algorithm 1) from the heuristic's allocation, rounding, local search."""
    warm_duals = warm.sca_duals if warm is not None else None
    run = run_sca(prob, h.ps, h.dual, settings, h.p_unit, timings, warm_duals)
    common = {**common, "history": run.history, "sca_duals": run.duals}
    if run.status != vocab.SOLVED:
        return result_from_power(
            h.ps, vocab.SOLVER_FAILURE,
            f"{run.message}; the arrays hold the dual heuristic's feasible allocation",
            h.relaxed_w, source="heuristic", **common)
    relaxed_w = run.relaxed_comm * h.p_unit
    t = time.perf_counter()
    ps_r = round_argmax(prob, run, h.dual, settings, h.p_unit)
    timings["rounding_s"] = time.perf_counter() - t
    if ps_r.status == vocab.SOLVER_FAILURE:
        return result_from_power(
            h.ps, vocab.SOLVER_FAILURE,
            f"rounded schedule: {ps_r.message}; the arrays hold the dual heuristic's "
            f"feasible allocation", relaxed_w, source="heuristic", **common)
    if ps_r.status == vocab.SOLVED and ps_r.comm_power_w <= h.ps.comm_power_w:
        ps, src = ps_r, "sca"
    else:
        ps, src = h.ps, "heuristic"
    ps, src = improve(prob, ps, src, h.dual, settings, h.p_unit, h.lower_w, timings)
    gap = (ps.comm_power_w - h.lower_w) / ps.comm_power_w
    msg = (f"SCA {len(run.history)} iterations ({run.history[-1]['ipopt_status']}); "
           f"returned: {src} schedule; dual gap {gap:.2e}")
    return result_from_power(ps, vocab.SOLVED, msg, relaxed_w, source=src, **common)
