"""The Lagrangian time-sharing heuristic of subproblem 1 and the fixed-schedule dual.

For rate prices lambda_k every slot independently picks the option minimizing
P - sum_k lambda_k r_k; the per-option minimizer is closed form, peak power included
(:func:`option_response`). The prices maximize a smoothed dual (L-BFGS-B,
temperature continuation, :func:`dual_heuristic`); the hard dual value is a lower
bound on the optimal average communication power (weak duality). For a fixed binary
schedule the same dual is exact (:func:`fixed_value`, strong duality: the problem is
convex in the rates). All quantities are in units of a power unit P_u (gains
P_u f / s2), the rate formulas are ``problem.UNIT_RATES``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

from irs_casadi.system import LN2

from .problem import UNIT_RATES, Problem
from .symmetry import balance_choice

#: Upper limit of a rate price (units p_unit per bit/s/Hz); reaching it signals
#: infeasibility.
PRICE_LIMIT = 1e12


def option_response(lam1: np.ndarray, lam2: np.ndarray, a: np.ndarray, b: np.ndarray,
                     xp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-option minimizer of P - lam1 r1 - lam2 r2 s.t. P <= xp, r >= 0 (closed form).

    Convex in the rates, so the minimum is the best of the face-wise stationary
    points: r2 = 0 (1-D, clipped at peak), r1 = 0 (1-D, clipped), interior without
    and with the peak constraint active. All arrays broadcast to one shape;
    ``lam2 = 0`` and ``b = a`` for OMA options. Returns (r1, r2, P, L).
    """
    tiny = 1e-300
    c = np.maximum(1.0 / b - 1.0 / a, 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # face r2 = 0
        r1a = np.clip(np.log2(np.maximum(lam1 * a / LN2, tiny)), 0.0,
                      UNIT_RATES.peak_capacity_bps_hz(a, xp))
        pa = UNIT_RATES.slot_power_w(r1a, 0.0, a, a)[0]
        la = pa - lam1 * r1a
        best_r1, best_r2, best_p, best_l = r1a, np.zeros_like(r1a), pa, la
        # face r1 = 0: P = (2^r2 - 1)/b
        r2b = np.clip(np.log2(np.maximum(lam2 * b / LN2, tiny)), 0.0,
                      UNIT_RATES.peak_capacity_bps_hz(b, xp))
        pb = UNIT_RATES.slot_power_w(r2b, 0.0, b, b)[0]      # alone, at gain b
        lb = pb - lam2 * r2b
        take = lb < best_l
        best_r1 = np.where(take, 0.0, best_r1)
        best_r2 = np.where(take, r2b, best_r2)
        best_p = np.where(take, pb, best_p)
        best_l = np.where(take, lb, best_l)
        has_c = (c > 0) & (lam2 > lam1) & (lam1 > 0)
        # interior, peak inactive: 2^S = lam1 a / ln2, 2^r2 = (lam2 - lam1) / (c ln2)
        r2c = np.log2(np.where(has_c, (lam2 - lam1) / np.where(c > 0, c, 1.0) / LN2, 1.0))
        sc = np.log2(np.maximum(lam1 * a / LN2, tiny))
        r1c = sc - r2c
        pc = UNIT_RATES.slot_total_power(r1c, r2c, 1.0 / a, c)
        lc = pc - lam1 * r1c - lam2 * r2c
        ok = has_c & (r2c > 0) & (r1c > 0) & (pc <= xp) & (lc < best_l)
        best_r1 = np.where(ok, r1c, best_r1)
        best_r2 = np.where(ok, r2c, best_r2)
        best_p = np.where(ok, pc, best_p)
        best_l = np.where(ok, lc, best_l)
        # interior, peak active: 2^S = (a xp + a c + 1) lam1 / lam2,
        # 2^r2 = (lam2 - lam1) 2^S / (lam1 a c)
        sd = np.log2(np.where(has_c, (a * xp + a * c + 1.0) * lam1 / np.where(lam2 > 0, lam2, 1.0),
                              1.0))
        r2d = sd + np.log2(np.where(has_c, (lam2 - lam1) / np.maximum(lam1 * a * c, tiny), 1.0))
        r1d = sd - r2d
        ld = xp - lam1 * r1d - lam2 * r2d
        ok = has_c & (r2d > 0) & (r1d > 0) & (ld < best_l)
        best_r1 = np.where(ok, r1d, best_r1)
        best_r2 = np.where(ok, r2d, best_r2)
        best_p = np.where(ok, xp, best_p)
        best_l = np.where(ok, ld, best_l)
    return best_r1, best_r2, best_p, best_l



@dataclass
class DualSolution:
    """Lagrangian time-sharing solution in units of the power unit ``p_unit_w``."""

    p_unit_w: float
    lam: np.ndarray           # (K,) prices, p_unit per bit/s/Hz
    r1: np.ndarray            # (N, n_opt) option responses at lam
    r2: np.ndarray
    power: np.ndarray         # (N, n_opt)
    lagr: np.ndarray          # (N, n_opt) P - lam . r
    pi: np.ndarray            # (N, n_opt) smoothed weights at the last temperature
    choice: np.ndarray        # (N,) hard argmin option, -1 idle
    bound: float              # hard dual value / N (lower bound, units p_unit)
    relaxed_power: float      # smoothed average power (units p_unit)
    n_eval: int
    saturated: bool           # some price hit its upper limit (sign of infeasibility)


def option_prices(prob: Problem, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lam1 = lam[prob.opt_u1]
    lam2 = np.where(prob.opt_u2 >= 0, lam[np.maximum(prob.opt_u2, 0)], 0.0)
    return lam1, lam2


def responses(prob: Problem, lam: np.ndarray, p_unit: float) -> tuple[np.ndarray, ...]:
    lam1, lam2 = option_prices(prob, lam)
    xp = prob.p_peak_w / p_unit
    return option_response(lam1[None, :], lam2[None, :], p_unit * prob.gam_a,
                            p_unit * prob.gam_b, xp)


def softmin(lagr: np.ndarray, temp: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-slot softmin over the options and idle (value 0); returns (value (N,), pi)."""
    m = np.minimum(lagr.min(axis=1), 0.0)
    w = np.exp(-(lagr - m[:, None]) / temp)
    w_idle = np.exp(m / temp)
    z = w.sum(axis=1) + w_idle
    return m - temp * np.log(z), w / z[:, None]


def user_rates(prob: Problem, weight: np.ndarray, r1: np.ndarray,
                r2: np.ndarray) -> np.ndarray:
    """Sum over slots of weight * rate per user, shape (K,)."""
    out = np.zeros(prob.K)
    np.add.at(out, prob.opt_u1, (weight * r1).sum(axis=0))
    m = prob.opt_u2 >= 0
    np.add.at(out, prob.opt_u2[m], (weight * r2).sum(axis=0)[m])
    return out


def initial_prices(prob: Problem, p_unit: float) -> np.ndarray:
    """Rough prices (p_unit per bit/s/Hz): a median slot at the rate each user needs
    when it shares the slots with the others (OMA: K users, NOMA: about K/2 per slot)."""
    active = np.flatnonzero(prob.rmin > 0)
    med = np.maximum(np.median(prob.gam_oma[:, active], axis=0), 1e-300)
    share = max(1.0, active.size / (2.0 if np.any(prob.opt_u2 >= 0) else 1.0))
    lam = np.zeros(prob.K)
    lam[active] = LN2 * np.exp2(np.minimum(prob.rmin[active] * share, 60.0)) / (p_unit * med)
    return lam


def dual_heuristic(prob: Problem, lam0_w: np.ndarray | None = None) -> DualSolution:
    """Maximize the smoothed Lagrangian dual over the rate prices (L-BFGS-B, lambda >= 0).

    ``lam0_w``: starting prices (W per bit/s/Hz), e.g. a previous result's.
    """
    N = prob.N
    active = np.flatnonzero(prob.rmin > 0)
    rmin = prob.rmin
    # power unit: one median slot of the median user at its target rate
    med = np.median(prob.gam_oma[:, active], axis=0)
    med = np.maximum(med, 1e-300)
    p_unit = float(np.median(UNIT_RATES.slot_power_w(rmin[active], 0.0, med, med)[0]))
    p_unit = min(max(p_unit, 1e-12 * prob.p_peak_w), prob.p_peak_w)
    if lam0_w is not None and np.all(np.isfinite(lam0_w)) and np.all(lam0_w[active] > 0):
        lam = np.where(prob.rmin > 0, lam0_w / p_unit, 0.0)
    else:
        lam = initial_prices(prob, p_unit)
    lam_hi = PRICE_LIMIT
    x0 = np.clip(lam[active], 1e-9, lam_hi / 10)
    n_eval = 0

    def fun(x: np.ndarray, temp: float) -> tuple[float, np.ndarray]:
        nonlocal n_eval
        n_eval += 1
        lam_ = np.zeros(prob.K)
        lam_[active] = x
        r1, r2, _, lagr = responses(prob, lam_, p_unit)
        val, pi = softmin(lagr, temp)
        rates = user_rates(prob, pi, r1, r2) / N
        d = val.mean() + lam_ @ rmin
        return -d, -(rmin[active] - rates[active])

    # smoothed dual (softmin over options, temperature continuation), concave in lambda
    temp = 1.0
    for tau in (1e-1, 1e-2, 1e-3):
        res = optimize.minimize(fun, x0, args=(tau * temp,), jac=True, method="L-BFGS-B",
                                bounds=[(0.0, lam_hi)] * active.size,
                                options={"maxiter": 300, "ftol": 1e-13, "gtol": 1e-10})
        x0 = res.x
        lam = np.zeros(prob.K)
        lam[active] = x0
        r1, r2, power, lagr = responses(prob, lam, p_unit)
        _, pi = softmin(lagr, tau * temp)
        temp = max(float((pi * power).sum(axis=1).mean()), 1e-12)
    lam = np.zeros(prob.K)
    lam[active] = x0
    r1, r2, power, lagr = responses(prob, lam, p_unit)
    _, pi = softmin(lagr, 1e-3 * temp)
    best = lagr.argmin(axis=1)
    best_l = lagr[np.arange(N), best]
    # interchangeable users (same gains) tie: spread their slots (``symmetry``)
    choice = balance_choice(prob, np.where(best_l < 0.0, best, -1), r1, r2)
    bound = float(np.minimum(best_l, 0.0).mean() + lam @ rmin)
    return DualSolution(p_unit, lam, r1, r2, power, lagr, pi, choice, bound,
                         float((pi * power).sum(axis=1).mean()), n_eval,
                         bool(np.any(x0 >= lam_hi * (1 - 1e-9))))


def water_level(b: np.ndarray, cap: np.ndarray, target: float) -> float:
    """The level t with sum_n clip(t + b_n, 0, cap_n) = target (exact, piecewise linear).

    The per-slot rates of one OMA user at price lambda are r_n = clip(log2(lambda a_n /
    ln 2), 0, cap_n) (``option_response``); with t = log2(lambda) and b_n = log2(a_n /
    ln 2) their sum is continuous, piecewise linear and non-decreasing in t, with
    breakpoints -b_n (slot n starts) and cap_n - b_n (slot n saturates at peak power).
    Requires 0 < target < sum(cap) (the caller checks the peak capacity first).
    """
    o_lo, o_hi = np.argsort(-b), np.argsort(cap - b)
    lo, hi = -b[o_lo], (cap - b)[o_hi]
    cb_lo = np.concatenate([[0.0], np.cumsum(b[o_lo])])
    cb_hi = np.concatenate([[0.0], np.cumsum((b - cap)[o_hi])])
    pts = np.sort(np.concatenate([lo, hi]))

    def parts(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i = np.searchsorted(lo, t, side="right")          # slots rising (or saturated)
        j = np.searchsorted(hi, t, side="right")          # slots saturated
        return (i - j).astype(float), cb_lo[i] - cb_hi[j]     # f(t) = slope t + offset

    slope, off = parts(pts)
    f = slope * pts + off
    k = int(np.searchsorted(f, target, side="left"))      # first breakpoint with f >= target
    k = min(max(k, 1), len(pts) - 1)
    sl, of = parts(np.array([0.5 * (pts[k - 1] + pts[k])]))   # the segment [pts[k-1], pts[k]]
    if sl[0] <= 0:
        return float(pts[k])
    return float((target - of[0]) / sl[0])


def _oma_fixed_value(prob: Problem, u1: np.ndarray, a: np.ndarray,
                     xp: float) -> tuple[float, np.ndarray]:
    """Optimal average power and prices of an OMA schedule: one water-filling per user.

    Without NOMA slots the fixed-schedule dual separates over the users, each a 1-D
    concave problem in its own price; :func:`water_level` solves it exactly."""
    lam = np.zeros(prob.K)
    total = 0.0
    cap_all = UNIT_RATES.peak_capacity_bps_hz(a, xp)
    b_all = np.log2(a / LN2)
    for k in np.flatnonzero(prob.rmin > 0):
        mine = u1 == k
        t = water_level(b_all[mine], cap_all[mine], prob.N * float(prob.rmin[k]))
        r = np.clip(t + b_all[mine], 0.0, cap_all[mine])
        total += float(np.sum(UNIT_RATES.slot_power_w(r, 0.0, a[mine], a[mine])[0]))
        lam[k] = float(np.exp2(t))
    return total / prob.N, lam


def fixed_value(prob: Problem, choice: np.ndarray, p_unit: float,
                 lam0: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Optimal average power (units p_unit) of a fixed schedule, by its dual.

    The fixed-schedule problem is convex in the rates and separable over slots, so
    strong duality holds and max over prices of the dual equals its optimum. Returns
    (value, prices, deficient): value inf when the schedule cannot meet the targets,
    ``deficient`` the users that then lack rate (per-user peak capacity short, else
    the users whose prices diverge), empty when feasible.
    """
    active = np.flatnonzero(prob.rmin > 0)
    on = np.flatnonzero(choice >= 0)
    o = choice[on]
    u1, u2 = prob.opt_u1[o], prob.opt_u2[o]
    nom = u2 >= 0
    a = p_unit * prob.gam_a[on, o]
    b = p_unit * prob.gam_b[on, o]
    xp = prob.p_peak_w / p_unit
    cap = np.bincount(u1, UNIT_RATES.peak_capacity_bps_hz(a, xp), prob.K)
    cap += np.bincount(u2[nom], UNIT_RATES.peak_capacity_bps_hz(b[nom], xp), prob.K)
    short = np.flatnonzero(cap < prob.N * prob.rmin * (1.0 + 1e-9))
    if short.size:
        return float("inf"), lam0, short
    if not np.any(nom):
        value, lam = _oma_fixed_value(prob, u1, a, xp)
        return value, lam, np.zeros(0, dtype=int)
    lam_hi = PRICE_LIMIT

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        lam = np.zeros(prob.K)
        lam[active] = x
        r1, r2, _, lagr = option_response(lam[u1], np.where(nom, lam[np.maximum(u2, 0)], 0.0),
                                           a, b, xp)
        rates = np.bincount(u1, r1, prob.K) + np.bincount(u2[nom], r2[nom], prob.K)
        d = lagr.sum() / prob.N + lam @ prob.rmin
        return -d, -(prob.rmin - rates / prob.N)[active]

    # concave in the prices: L-BFGS-B on lambda >= 0 (not log lambda, whose gradient
    # vanishes at small prices and stops the search early with a too-low value)
    x0 = np.clip(lam0[active], 1e-9, lam_hi / 10)
    res = optimize.minimize(fun, x0, jac=True, method="L-BFGS-B",
                            bounds=[(0.0, lam_hi)] * active.size,
                            options={"maxiter": 1000, "ftol": 1e-15, "gtol": 1e-11})
    lam = np.zeros(prob.K)
    lam[active] = res.x
    sat = active[res.x >= lam_hi * (1 - 1e-9)]
    if sat.size:
        return float("inf"), lam0, sat
    return float(-res.fun), lam, sat

