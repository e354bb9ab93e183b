"""Exact minimum power of subproblem 1 for a fixed binary schedule.

Written in the per-slot rates the power of a slot is convex (OMA: (2^r - 1)/a;
NOMA: (2^(r1+r2) - 1)/a + (2^r2 - 1)(1/b - 1/a) with b <= a,
``noma.RateModel.slot_total_power``), so the fixed-schedule problem is convex; IPOPT
solves it in the rates (:class:`PowerModel`) and returns its global optimum. The
fixed-schedule dual (``dual.fixed_value``) screens infeasible schedules first.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import RateModel, Scenario, Schedule

from . import solver
from .dual import fixed_value, initial_prices
from .problem import UNIT_RATES, Problem
from .settings import SchedulingSettings


class PowerModel:
    """Fixed-schedule power problem in the per-slot rates (convex), one Opti per (N, K).

    Variables r1 (N,) (SIC-or-OMA user), r2 (N,) (non-SIC user); the slot power
    (2^(r1+r2) - 1)/a + (2^r2 - 1) c with c = 1/b - 1/a >= 0 (units of P_u).
    Idle slots and the r2 of OMA slots are pinned to 0 by their bounds.
    """

    def __init__(self, N: int, K: int, settings: SchedulingSettings) -> None:
        opti = ca.Opti()
        self.r1 = opti.variable(N)
        self.r2 = opti.variable(N)
        self.inv_a = opti.parameter(N)
        self.c = opti.parameter(N)
        self.ub1 = opti.parameter(N)
        self.ub2 = opti.parameter(N)
        self.A1 = opti.parameter(K, N)
        self.A2 = opti.parameter(K, N)
        self.req = opti.parameter(K)
        self.xp = opti.parameter()
        power = UNIT_RATES.slot_total_power(self.r1, self.r2, self.inv_a, self.c)
        self.power = power
        opti.minimize(ca.sum1(power) / N)
        opti.subject_to(opti.bounded(0.0, self.r1, self.ub1))
        opti.subject_to(opti.bounded(0.0, self.r2, self.ub2))
        opti.subject_to(power <= self.xp)
        opti.subject_to((ca.mtimes(self.A1, self.r1) + ca.mtimes(self.A2, self.r2)) / N
                        >= self.req)
        solver.attach(opti, settings, warm=False)
        self.opti = opti


@dataclass
class PowerSolution:
    """An allocation for a fixed schedule (SI units)."""

    status: str               # "solved" | "infeasible" | "solver_failure"
    message: str
    schedule: np.ndarray      # (N, 2)
    power_w: np.ndarray       # (N, K)
    rate_bps_hz: np.ndarray   # (N, K)
    comm_power_w: float
    ipopt_iter: int = 0
    dual_value_w: float = float("nan")    # the screening dual's optimum (cross-check)


def allocated_rates_bps_hz(scenario: Scenario, gains: dict[str, ArrayLike],
                           schedule: ArrayLike, power_w: ArrayLike) -> np.ndarray:
    """Outage-guaranteed rates of a schedule at given powers (``noma.RateModel``).

    Parameters
    ----------
    gains : {"sic", "nsic", "oma"} -> (N, K) outage-guaranteed gains (W/W); "sic" and
        "nsic" may be missing when the schedule has no NOMA slot.
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user], [-1, -1] idle.
    power_w : array (N, K), powers (W).

    Returns
    -------
    array (N, K) (bit/s/Hz): OMA log2(1 + p f^oma/s2); SIC user log2(1 + p f^sic/s2);
    non-SIC user log2(1 + p' g/(p g + s2)) with g = min(f_k'^nsic, f_k^sic) (own
    decoding and SIC stage I).
    """
    sch = np.asarray(schedule)
    p = np.asarray(power_w, dtype=float)
    N, K = scenario.N, scenario.K
    if sch.shape != (N, 2) or p.shape != (N, K):
        raise ValueError(f"schedule: expected (N, 2) = ({N}, 2) and power_w (N, K) = ({N}, {K}), "
                         f"got {sch.shape} and {p.shape}")
    s = Schedule.from_array(sch, K)
    rm = RateModel(scenario.noise_w)
    n = np.arange(N)
    k1, k2 = s.first, s.second
    oma, nom = s.oma_mask, s.noma_mask
    out = np.zeros((N, K))
    if np.any(oma):
        f = np.asarray(gains[vocab.ROLE_OMA], dtype=float)
        out[n[oma], k1[oma]] = rm.direct_bps_hz(p[n[oma], k1[oma]], f[n[oma], k1[oma]])
    if np.any(nom):
        fs = np.asarray(gains[vocab.ROLE_SIC], dtype=float)
        fn = np.asarray(gains[vocab.ROLE_NSIC], dtype=float)
        a, b = n[nom], k1[nom]
        c = k2[nom]
        g = rm.design_nsic_gain(fn[a, c], fs[a, b], scenario.p_peak_w)
        out[a, b] = rm.direct_bps_hz(p[a, b], fs[a, b])
        out[a, c] = rm.interfered_bps_hz(p[a, c], p[a, b], g)
    return out


def _deficiency_message(prob: Problem, sched: Schedule, deficient: np.ndarray,
                        ub1: np.ndarray, ub2: np.ndarray) -> str:
    """Why a schedule cannot meet the targets (the users the exact dual names)."""
    idle, nom = sched.idle_mask, sched.noma_mask
    cap = np.zeros(prob.K)
    np.add.at(cap, sched.first[~idle], ub1[~idle])
    np.add.at(cap, sched.second[nom], ub2[nom])
    cap /= prob.N
    ks = [int(k) for k in deficient]
    if len(ks) == 1 and cap[ks[0]] < prob.rmin[ks[0]] * (1.0 + 1e-9):
        k = ks[0]
        return (f"user {k}: R_min = {prob.rmin[k]:g} bit/s/Hz cannot be met with "
                f"this schedule even at peak power in its slots (max {cap[k]:.6g})")
    return (f"users {ks}: R_min = {np.round(prob.rmin[ks], 4).tolist()} "
            f"bit/s/Hz cannot be met with this schedule: its rate prices "
            f"diverge (peak capacity {np.round(cap[ks], 6).tolist()})")


def solve_schedule_power(prob: Problem, sched: Schedule, settings: SchedulingSettings,
                         p_unit_w: float,
                         rate_init: tuple[np.ndarray, np.ndarray] | None = None,
                         lam0: np.ndarray | None = None) -> PowerSolution:
    """Exact minimum power for a binary schedule (convex in rates; IPOPT).

    ``lam0``: starting prices of the screening dual, units p_unit_w per bit/s/Hz.
    ``rate_init``: initial per-slot rates (r1 (N,), r2 (N,)); None: equal rate per
    served slot of each user.
    """
    N, K = prob.N, prob.K
    sch = np.array(sched.pairs)
    k1, k2 = sched.first, sched.second
    idle, nom = sched.idle_mask, sched.noma_mask
    ga, gb = prob.slot_gains(sched)
    a, b = p_unit_w * ga, p_unit_w * gb
    xp = prob.p_peak_w / p_unit_w
    with np.errstate(divide="ignore"):
        ub1 = np.where(idle, 0.0, UNIT_RATES.peak_capacity_bps_hz(a, xp))
        ub2 = np.where(nom, UNIT_RATES.peak_capacity_bps_hz(b, xp), 0.0)
    zeros = np.zeros((N, K))
    empty = PowerSolution(vocab.INFEASIBLE, "", sch, zeros, zeros.copy(), float("nan"))
    # exact screening by the fixed-schedule dual (IPOPT cannot be relied on to prove
    # infeasibility: it tends to stall in restoration instead)
    if lam0 is None:
        lam0 = initial_prices(prob, p_unit_w)
    value, _, deficient = fixed_value(prob, prob.choice(sched), p_unit_w, lam0)
    if not np.isfinite(value):
        empty.message = _deficiency_message(prob, sched, deficient, ub1, ub2)
        return empty
    A1 = np.zeros((K, N))
    A2 = np.zeros((K, N))
    A1[k1[~idle], np.flatnonzero(~idle)] = 1.0
    A2[k2[nom], np.flatnonzero(nom)] = 1.0
    model = solver.MODEL_CACHE.get(("rate", N, K, solver.solver_key(settings)),
                                   lambda: PowerModel(N, K, settings))
    opti = model.opti
    inv_a = np.where(idle, 0.0, 1.0 / a)
    c = np.where(nom, np.maximum(1.0 / b - 1.0 / a, 0.0), 0.0)
    target = np.where(prob.rmin > 0, prob.rmin + settings.rate_margin_bps_hz, 0.0)
    for par, val in ((model.inv_a, inv_a), (model.c, c), (model.ub1, ub1), (model.ub2, ub2),
                     (model.A1, A1), (model.A2, A2), (model.req, target), (model.xp, xp)):
        opti.set_value(par, val)
    if rate_init is None:
        cnt = np.maximum(A1.sum(axis=1) + A2.sum(axis=1), 1.0)
        per = target * N / cnt
        r1_0, r2_0 = np.where(idle, 0.0, per[np.maximum(k1, 0)]), np.where(nom, per[k2], 0.0)
    else:
        r1_0, r2_0 = rate_init
    opti.set_initial(model.r1, np.clip(r1_0, 0.0, 0.999 * ub1))
    opti.set_initial(model.r2, np.clip(r2_0, 0.0, 0.999 * ub2))
    out = solver.solve(opti)
    if out.status in solver.INFEASIBLE_STATUSES:
        empty.message = (f"IPOPT: {out.status} for the power allocation of this schedule (the "
                         f"targets R_min + {settings.rate_margin_bps_hz:g} conflict with C4)")
        empty.ipopt_iter = out.iterations
        return empty
    if not out.ok:
        return PowerSolution(vocab.SOLVER_FAILURE, f"IPOPT: {out.status} (power re-solve)", sch,
                             zeros, zeros.copy(), float("nan"), out.iterations)
    r1 = np.clip(np.asarray(out.sol.value(model.r1)).reshape(N), 0.0, ub1)
    r2 = np.clip(np.asarray(out.sol.value(model.r2)).reshape(N), 0.0, ub2)
    p1, p2 = UNIT_RATES.slot_power_w(r1, r2, a, b)
    p1 = np.where(idle, 0.0, p1)
    p2 = np.where(nom, p2, 0.0)
    power = np.zeros((N, K))
    n = np.arange(N)
    power[n[~idle], k1[~idle]] = p1[~idle] * p_unit_w
    power[n[nom], k2[nom]] = p2[nom] * p_unit_w
    rates = rates_from_power(prob, sched, power)
    bad = violation(prob, power, rates)
    comm = float(power.sum(axis=1).mean())
    if bad:
        return PowerSolution(vocab.SOLVER_FAILURE, f"power re-solve ({out.status}): {bad}", sch,
                             power, rates, comm, out.iterations)
    return PowerSolution(vocab.SOLVED, out.status, sch, power, rates, comm, out.iterations,
                         value * p_unit_w)


def rates_from_power(prob: Problem, sched: Schedule, power_w: np.ndarray) -> np.ndarray:
    """Outage-guaranteed rates (N, K) from the normalized gains (``noma.RateModel``)."""
    N = prob.N
    k1, k2 = sched.first, sched.second
    idle, nom = sched.idle_mask, sched.noma_mask
    ga, gb = prob.slot_gains(sched)
    s2 = prob.noise_w
    rm = prob.rates()
    n = np.arange(N)
    out = np.zeros((N, prob.K))
    p1 = power_w[n, np.maximum(k1, 0)]
    p2 = power_w[n, np.maximum(k2, 0)]
    r1 = rm.direct_bps_hz(p1, ga * s2)
    r2 = rm.interfered_bps_hz(p2, p1, gb * s2)
    out[n[~idle], k1[~idle]] = r1[~idle]
    out[n[nom], k2[nom]] = r2[nom]
    return out


def violation(prob: Problem, power_w: np.ndarray, rate: np.ndarray) -> str:
    """'' if C3, C4 and C5 hold exactly (floating point), else a description."""
    if np.any(power_w < 0):
        return "C3 violated (negative power)"
    slot = power_w.sum(axis=1)
    if np.any(slot > prob.p_peak_w * (1.0 + 1e-9)):
        n = int(np.argmax(slot))
        return f"C4 violated in slot {n}: {slot[n]:.6g} W > P_peak = {prob.p_peak_w:.6g} W"
    avg = rate.mean(axis=0)
    short = np.flatnonzero(avg < prob.rmin)
    if short.size:
        k = int(short[0])
        return f"C5 violated for user {k}: average rate {avg[k]:.9g} < R_min = {prob.rmin[k]:g}"
    return ""
