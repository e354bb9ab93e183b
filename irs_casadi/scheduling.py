"""Subproblem 1 (Sec. IV-B, Algorithm 1): user scheduling and power allocation.

For a fixed trajectory the outage-guaranteed gains f (W/W) of every user, slot and
role are numbers; this module chooses per slot one *option* (idle, OMA user k, or the
NOMA pair [k SIC, k' non-SIC]) and the powers, minimizing the average communication
power subject to the average-rate targets (C5), the per-slot peak power (C4) and
C2 (at most one option per slot).

Pipeline of :func:`solve_scheduling` (``method="sca"``, the paper's Algorithm 1):

1. **Checks** (cheap, exact): each user alone in every slot at peak power, and a
   joint weighted time-sharing bound. A failing check returns ``status="infeasible"``
   with a message naming the binding users.
2. **Lagrangian time-sharing heuristic** (NumPy). For rate prices lambda_k every slot
   independently picks the option minimizing P - sum_k lambda_k r_k; the per-option
   minimizer is closed form, peak power included (:func:`_option_response`). The
   prices maximize a smoothed dual (L-BFGS-B, temperature continuation). It gives a
   binary schedule and the dual value, a *lower bound* on the optimal average
   communication power (weak duality): ``lower_bound_w``.
3. **Exact power for a binary schedule.** Written in the per-slot rates the power of
   a slot is convex (OMA: (2^r - 1)/a; NOMA: (2^(r1+r2) - 1)/a + (2^r2 - 1)(1/b - 1/a)
   with b <= a), so the fixed-schedule problem is convex; IPOPT solves it in the rates
   (:class:`_RateModel`) and returns its global optimum.
4. **SCA** (CasADi ``Opti``/IPOPT) on the paper's ``sub_1_final``: relaxed s in [0, 1]
   (C1b), C2, the big-M rows C17-C20 for p~ = s p, C3, C4, C5 with the perspective
   rates, the penalty zeta (s - s^2) upper-bounded by its tangent (``s_up``, sign
   corrected) and the non-SIC rate's subtracted concave term by its tangent
   (``r_up``). Started at the heuristic's binary allocation (feasible, so the SCA, a
   majorization-minimization, cannot end above it); one model per column structure,
   re-solved with the linearization points as parameters, warm-started.
5. **Rounding** (argmax of s per slot) and the exact power re-solve; the better of
   the rounded SCA schedule and the heuristic's is returned (``source``).
6. If the certified gap to ``lower_bound_w`` still exceeds ``gap_tol`` (happens at
   small N per user, mostly OMA-only), a local search (one-slot changes, two-slot
   swaps) improves the schedule; moves are screened exactly by weak duality and
   evaluated by the fixed-schedule dual value (:func:`_fixed_value`).

A schedule that cannot meet the targets (rounding can starve a user when peak power
binds) is repaired before any IPOPT solve (:func:`_repair`): IPOPT is never asked to
prove infeasibility, which it does poorly.

Rates (outage-guaranteed, eqs. ``r_kn``, ``r_kn_2``) of a slot [k, k'] (k SIC):
r_k = log2(1 + p_k f_k^sic / s2), r_k' = log2(1 + p_k' g / (p_k g + s2)) with
g = min(f_k'^nsic, f_k^sic): the min enforces SIC stage I (PAPER-NOTES 5), because
the SIC user must decode the non-SIC user's message first, with its own gain. OMA:
log2(1 + p f^oma / s2).

Internally powers are in units of a reference power ``P_u`` (the heuristic's average
communication power), gains as P_u f / s2 (with the literal 1 Hz bandwidth f / s2 is
1e4..1e7 and powers are milliwatts); all reported values are SI.
``method="dual"`` skips the SCA (steps 1-3 and 6 only).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from irs_casadi import interrupt, noma
from irs_casadi.scenario import Scenario

LN2 = float(np.log(2.0))
STATUSES = ("solved", "infeasible", "solver_failure")
ROUNDING_RULES = ("argmax",)
METHODS = ("sca", "dual")
_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_IPOPT_INFEASIBLE = ("Infeasible_Problem_Detected",)
_GAIN_FLOOR = 1e-30          # W/W; far below any physical gain of the scenarios
_P_REGULARIZATION = 1e-2     # weight of sum(p) in the SCA objective, relative to eta


# ====================================================================== settings
@dataclass(frozen=True)
class SchedulingSettings:
    """Settings of subproblem 1 (validated; errors start with the field name).

    Attributes
    ----------
    zeta : penalty weight of s - s^2, *relative* to the reference power P_u (the
        heuristic's average communication power, so the objective is of order 1): the
        penalty term is zeta * P_u * (1/N) sum (s - s^2). Splitting one slot between two
        options saves at most about one slot's power, ~P_u/N of the average, while the
        penalty of a half-half slot is zeta P_u / (2N): zeta = 10 makes fractional
        slots cost far more than any time-sharing gain, so the SCA ends binary
        (measured: max min(s, 1 - s) below 1e-6). Started from a binary point, the
        linearized penalty charges 2 zeta P_u / N for moving a whole slot, so the SCA
        then re-optimizes the powers and keeps the schedule (step 4 above).
    eta : weight of the communication power (PAPER-NOTES 11), default 1.
    max_sca_iter : I_1,max of Algorithm 1.
    tol : epsilon_1, relative change of the penalized objective that stops the SCA.
    allow_noma : False for the OMA-only baseline (only s_kk options).
    method : "sca" (Algorithm 1) or "dual" (heuristic + exact power re-solve only).
    rounding : "argmax": each slot takes its largest s, idle if that is below
        ``idle_threshold``.
    idle_threshold : see ``rounding``.
    max_options_per_slot : at most this many options (OMA users, ordered NOMA pairs;
        K^2 of them, 100 at K = 10) per slot enter the SCA model, ranked by the
        heuristic's Lagrangian P - lambda . r; None: no cap.
    prune_margin : an option also enters only if its Lagrangian is within
        prune_margin * (mean slot power) of the slot's best (None: no margin test).
        Options far above the best are "obviously bad": at the heuristic's prices,
        moving any s onto them raises the Lagrangian (measured: 0.3 keeps about 3
        of 9 options per slot at K = 3 and 7 of 100 at K = 10).
    gap_tol : if the returned power exceeds the dual lower bound by more than this
        fraction, a local search over the schedule runs (small N per user, OMA-only).
    local_search_evals : budget of exact fixed-schedule evaluations of that search.
    perspective_guard : delta in the perspective rates (s + delta) log2(1 + p~ a / (s + delta)),
        which keeps them smooth at s = 0 (relative rate error delta at s = 1).
    rate_margin_bps_hz : the exact power re-solve asks for R_min + margin, so C5 holds
        at the returned powers despite IPOPT's tolerances.
    ipopt_max_iter, ipopt_tol, ipopt_print_level : IPOPT options.
    linear_solver : IPOPT linear solver ("mumps"; "ma27"/"ma57" need ``hsllib``).
    hsllib : path of a user's HSL library (optional).
    warm_start : warm-start IPOPT (primal and lam_g) between SCA iterations.
    """

    zeta: float = 10.0
    eta: float = 1.0
    max_sca_iter: int = 10
    tol: float = 1e-4
    allow_noma: bool = True
    method: str = "sca"
    rounding: str = "argmax"
    idle_threshold: float = 0.5
    max_options_per_slot: int | None = 16
    prune_margin: float | None = 0.3
    gap_tol: float = 1e-3
    local_search_evals: int = 2000
    perspective_guard: float = 1e-7
    rate_margin_bps_hz: float = 1e-6
    ipopt_max_iter: int = 500
    ipopt_tol: float = 1e-8
    ipopt_print_level: int = 0
    linear_solver: str = "mumps"
    hsllib: str | None = None
    warm_start: bool = True

    def __post_init__(self) -> None:
        for name in ("zeta", "eta", "tol", "perspective_guard", "ipopt_tol", "gap_tol"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v) \
                    or v <= 0:
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")
        if not isinstance(self.rate_margin_bps_hz, (int, float)) \
                or not 0 <= self.rate_margin_bps_hz < 1e-2:
            raise ValueError(f"rate_margin_bps_hz: must lie in [0, 0.01), got "
                             f"{self.rate_margin_bps_hz!r}")
        pm = self.prune_margin
        if pm is not None and (not isinstance(pm, (int, float)) or isinstance(pm, bool)
                               or not pm >= 0):
            raise ValueError(f"prune_margin: must be None or a number >= 0, got "
                             f"{self.prune_margin!r}")
        if isinstance(self.local_search_evals, bool) or not isinstance(
                self.local_search_evals, (int, np.integer)) or self.local_search_evals < 0:
            raise ValueError(f"local_search_evals: must be an integer >= 0, got "
                             f"{self.local_search_evals!r}")
        for name in ("max_sca_iter", "ipopt_max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {v!r}")
        if isinstance(self.ipopt_print_level, bool) or self.ipopt_print_level not in range(13):
            raise ValueError(f"ipopt_print_level: must be an integer in 0..12, got "
                             f"{self.ipopt_print_level!r}")
        for name in ("allow_noma", "warm_start"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: expected True or False, got {getattr(self, name)!r}")
        if self.method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, got {self.method!r}")
        if self.rounding not in ROUNDING_RULES:
            raise ValueError(f"rounding: must be one of {ROUNDING_RULES}, got {self.rounding!r}")
        if not isinstance(self.idle_threshold, (int, float)) or not 0 <= self.idle_threshold < 1:
            raise ValueError(f"idle_threshold: must lie in [0, 1), got {self.idle_threshold!r}")
        m = self.max_options_per_slot
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, np.integer))
                              or m < 1):
            raise ValueError(f"max_options_per_slot: must be None or an integer >= 1, got {m!r}")
        if not isinstance(self.linear_solver, str) or not self.linear_solver:
            raise ValueError(f"linear_solver: expected a solver name, got {self.linear_solver!r}")
        if self.hsllib is not None and not isinstance(self.hsllib, str):
            raise ValueError(f"hsllib: expected a path or None, got {self.hsllib!r}")


# ====================================================================== result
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
    status : "solved", "infeasible" or "solver_failure".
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


# ====================================================================== problem data
@dataclass
class _Problem:
    """Gains normalized by the noise, options table, targets (internal)."""

    N: int
    K: int
    noise_w: float
    p_peak_w: float
    rmin: np.ndarray          # (K,)
    gam_sic: np.ndarray       # (N, K) f_sic / s2 (1/W)
    gam_nsic: np.ndarray      # (N, K)
    gam_oma: np.ndarray       # (N, K)
    opt_u1: np.ndarray        # (n_opt,) SIC-or-OMA user
    opt_u2: np.ndarray        # (n_opt,) non-SIC user, -1 for OMA
    gam_a: np.ndarray         # (N, n_opt) primary gain / s2 (1/W)
    gam_b: np.ndarray         # (N, n_opt) secondary (stage-I-limited) gain / s2; = gam_a for OMA

    @property
    def n_opt(self) -> int:
        return int(self.opt_u1.size)


def _check_gains(scenario: Scenario, gains: dict[str, ArrayLike],
                 allow_noma: bool) -> dict[str, np.ndarray]:
    if not isinstance(gains, dict):
        raise ValueError(f"gains: expected a dict of (N, K) arrays, got {type(gains).__name__}")
    need = ("sic", "nsic", "oma") if allow_noma else ("oma",)
    out = {}
    for role in need:
        if role not in gains:
            raise ValueError(f"gains: missing role {role!r}")
        g = np.asarray(gains[role], dtype=float)
        if g.shape != (scenario.N, scenario.K):
            raise ValueError(f"gains: {role!r} has shape {g.shape}, expected "
                             f"(N, K) = ({scenario.N}, {scenario.K})")
        if not np.all(np.isfinite(g)) or np.any(g < 0):
            raise ValueError(f"gains: {role!r} must be finite and >= 0")
        out[role] = g
    return out


def _build_problem(scenario: Scenario, gains: dict[str, np.ndarray],
                   allow_noma: bool) -> _Problem:
    N, K = scenario.N, scenario.K
    s2 = scenario.noise_w
    rmin = scenario.rmin
    active = np.flatnonzero(rmin > 0)
    # floors keep 1/a and 1/b finite; a gain at the floor gives a rate ~0 (the returned
    # rates are recomputed from the raw gains and C5 re-checked, see solve_scheduling)
    floor = _GAIN_FLOOR / s2
    g_oma = np.maximum(gains["oma"] / s2, floor)
    g_sic = np.maximum(gains["sic"] / s2, floor) if allow_noma else np.full((N, K), floor)
    g_nsic = np.maximum(gains["nsic"] / s2, floor) if allow_noma else np.full((N, K), floor)
    # users with R_min = 0 are never worth serving: no options for them
    u1 = [int(k) for k in active]
    u2 = [-1] * len(u1)
    if allow_noma:
        for k in active:
            for kp in active:
                if k != kp:
                    u1.append(int(k))
                    u2.append(int(kp))
    opt_u1 = np.asarray(u1, dtype=int)
    opt_u2 = np.asarray(u2, dtype=int)
    n_oma = active.size
    gam_a = np.empty((N, opt_u1.size))
    gam_b = np.empty((N, opt_u1.size))
    gam_a[:, :n_oma] = g_oma[:, opt_u1[:n_oma]]
    gam_b[:, :n_oma] = gam_a[:, :n_oma]
    if opt_u1.size > n_oma:
        k1, k2 = opt_u1[n_oma:], opt_u2[n_oma:]
        gam_a[:, n_oma:] = g_sic[:, k1]
        # stage I (PAPER-NOTES 5): the SIC user decodes k2's message with its own gain
        gam_b[:, n_oma:] = np.maximum(np.minimum(g_nsic[:, k2], g_sic[:, k1]),
                                      1e-9 * g_sic[:, k1])
    return _Problem(N, K, s2, scenario.p_peak_w, rmin, g_sic, g_nsic, g_oma,
                    opt_u1, opt_u2, gam_a, gam_b)


# ====================================================================== slot power in rates
def slot_power_from_rates(r1: Any, r2: Any, a: Any, b: Any) -> Any:
    """Minimum power of one slot for given rates (units of 1/a), NumPy arrays.

    Parameters
    ----------
    r1 : array, rate of the SIC-or-OMA user (bit/s/Hz).
    r2 : array, rate of the non-SIC user (bit/s/Hz), 0 for OMA.
    a : array, primary gain over noise times the power unit (P_u f / s2).
    b : array, secondary gain over noise times P_u (P_u g / s2, g <= f); b = a for OMA.

    Returns
    -------
    (p1, p2): powers of the two users in units of P_u. Total
    (2^(r1+r2) - 1)/a + (2^r2 - 1)(1/b - 1/a), convex in (r1, r2) since b <= a.
    """
    p1 = np.expm1(r1 * LN2) / a
    p2 = np.expm1(r2 * LN2) * (p1 + 1.0 / b)
    return p1, p2


def _option_response(lam1: np.ndarray, lam2: np.ndarray, a: np.ndarray, b: np.ndarray,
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
        r1a = np.clip(np.log2(np.maximum(lam1 * a / LN2, tiny)), 0.0, np.log2(1.0 + a * xp))
        pa = np.expm1(r1a * LN2) / a
        la = pa - lam1 * r1a
        best_r1, best_r2, best_p, best_l = r1a, np.zeros_like(r1a), pa, la
        # face r1 = 0: P = (2^r2 - 1)/b
        r2b = np.clip(np.log2(np.maximum(lam2 * b / LN2, tiny)), 0.0, np.log2(1.0 + b * xp))
        pb = np.expm1(r2b * LN2) / b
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
        pc = np.expm1(sc * LN2) / a + np.expm1(r2c * LN2) * c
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


# ====================================================================== dual heuristic
@dataclass
class _DualSolution:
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


def _option_prices(prob: _Problem, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lam1 = lam[prob.opt_u1]
    lam2 = np.where(prob.opt_u2 >= 0, lam[np.maximum(prob.opt_u2, 0)], 0.0)
    return lam1, lam2


def _responses(prob: _Problem, lam: np.ndarray, p_unit: float) -> tuple[np.ndarray, ...]:
    lam1, lam2 = _option_prices(prob, lam)
    xp = prob.p_peak_w / p_unit
    return _option_response(lam1[None, :], lam2[None, :], p_unit * prob.gam_a,
                            p_unit * prob.gam_b, xp)


def _softmin(lagr: np.ndarray, temp: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-slot softmin over the options and idle (value 0); returns (value (N,), pi)."""
    m = np.minimum(lagr.min(axis=1), 0.0)
    w = np.exp(-(lagr - m[:, None]) / temp)
    w_idle = np.exp(m / temp)
    z = w.sum(axis=1) + w_idle
    return m - temp * np.log(z), w / z[:, None]


def _user_rates(prob: _Problem, weight: np.ndarray, r1: np.ndarray,
                r2: np.ndarray) -> np.ndarray:
    """Sum over slots of weight * rate per user, shape (K,)."""
    out = np.zeros(prob.K)
    np.add.at(out, prob.opt_u1, (weight * r1).sum(axis=0))
    m = prob.opt_u2 >= 0
    np.add.at(out, prob.opt_u2[m], (weight * r2).sum(axis=0)[m])
    return out


def _initial_prices(prob: _Problem, p_unit: float) -> np.ndarray:
    """Rough prices (p_unit per bit/s/Hz): a median slot at the rate each user needs
    when it shares the slots with the others (OMA: K users, NOMA: about K/2 per slot)."""
    active = np.flatnonzero(prob.rmin > 0)
    med = np.maximum(np.median(prob.gam_oma[:, active], axis=0), 1e-300)
    share = max(1.0, active.size / (2.0 if np.any(prob.opt_u2 >= 0) else 1.0))
    lam = np.zeros(prob.K)
    lam[active] = LN2 * np.exp2(np.minimum(prob.rmin[active] * share, 60.0)) / (p_unit * med)
    return lam


def _dual_heuristic(prob: _Problem, lam0_w: np.ndarray | None = None) -> _DualSolution:
    """Maximize the smoothed Lagrangian dual over the rate prices (L-BFGS-B, lambda >= 0).

    ``lam0_w``: starting prices (W per bit/s/Hz), e.g. a previous result's.
    """
    N = prob.N
    active = np.flatnonzero(prob.rmin > 0)
    rmin = prob.rmin
    # power unit: one median slot of the median user at its target rate
    med = np.median(prob.gam_oma[:, active], axis=0)
    p_unit = float(np.median(np.expm1(rmin[active] * LN2) / np.maximum(med, 1e-300)))
    p_unit = min(max(p_unit, 1e-12 * prob.p_peak_w), prob.p_peak_w)
    if lam0_w is not None and np.all(np.isfinite(lam0_w)) and np.all(lam0_w[active] > 0):
        lam = np.where(prob.rmin > 0, lam0_w / p_unit, 0.0)
    else:
        lam = _initial_prices(prob, p_unit)
    lam_hi = 1e12
    x0 = np.clip(lam[active], 1e-9, lam_hi / 10)
    n_eval = 0

    def fun(x: np.ndarray, temp: float) -> tuple[float, np.ndarray]:
        nonlocal n_eval
        n_eval += 1
        lam_ = np.zeros(prob.K)
        lam_[active] = x
        r1, r2, _, lagr = _responses(prob, lam_, p_unit)
        val, pi = _softmin(lagr, temp)
        rates = _user_rates(prob, pi, r1, r2) / N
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
        r1, r2, power, lagr = _responses(prob, lam, p_unit)
        _, pi = _softmin(lagr, tau * temp)
        temp = max(float((pi * power).sum(axis=1).mean()), 1e-12)
    lam = np.zeros(prob.K)
    lam[active] = x0
    r1, r2, power, lagr = _responses(prob, lam, p_unit)
    _, pi = _softmin(lagr, 1e-3 * temp)
    best = lagr.argmin(axis=1)
    best_l = lagr[np.arange(N), best]
    choice = np.where(best_l < 0.0, best, -1)
    bound = float(np.minimum(best_l, 0.0).mean() + lam @ rmin)
    return _DualSolution(p_unit, lam, r1, r2, power, lagr, pi, choice, bound,
                         float((pi * power).sum(axis=1).mean()), n_eval,
                         bool(np.any(x0 >= lam_hi * (1 - 1e-9))))


def _fixed_value(prob: _Problem, choice: np.ndarray, p_unit: float,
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
    cap = np.bincount(u1, np.log2(1.0 + a * xp), prob.K)
    cap += np.bincount(u2[nom], np.log2(1.0 + b[nom] * xp), prob.K)
    short = np.flatnonzero(cap < prob.N * prob.rmin * (1.0 + 1e-9))
    if short.size:
        return float("inf"), lam0, short
    lam_hi = 1e12

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        lam = np.zeros(prob.K)
        lam[active] = x
        r1, r2, _, lagr = _option_response(lam[u1], np.where(nom, lam[np.maximum(u2, 0)], 0.0),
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


def _repair(prob: _Problem, choice: np.ndarray, dual: _DualSolution,
            max_moves: int) -> tuple[np.ndarray | None, int]:
    """Make a schedule feasible by giving deficient users more slots.

    While the exact check (:func:`_fixed_value`) reports a deficient user k, move the
    (slot, option) that serves k with the smallest Lagrangian increase per unit of
    peak capacity it adds for k (an idle slot, or an option that keeps the slot's
    current user as NOMA partner, is typically cheapest). Needed when peak power
    binds: rounding a time-sharing solution then loses rate that no power can
    restore. Returns (choice or None, moves).
    """
    pu = dual.p_unit_w
    xp = prob.p_peak_w / pu
    cap1 = np.log2(1.0 + pu * prob.gam_a * xp)                     # (N, n_opt)
    cap2 = np.where(prob.opt_u2[None, :] >= 0, np.log2(1.0 + pu * prob.gam_b * xp), 0.0)
    lagr = np.concatenate([np.zeros((prob.N, 1)), dual.lagr], axis=1)   # idle first
    n = np.arange(prob.N)
    choice = choice.copy()
    lam = dual.lam.copy()
    for move in range(max_moves + 1):
        val, lam, deficient = _fixed_value(prob, choice, pu, lam)
        if np.isfinite(val):
            return choice, move
        if move == max_moves or deficient.size == 0:
            break
        k = int(deficient[0])
        ch = np.maximum(choice, 0)
        cur_k = np.where(choice >= 0, np.where(prob.opt_u1[ch] == k, cap1[n, ch], 0.0)
                         + np.where(prob.opt_u2[ch] == k, cap2[n, ch], 0.0), 0.0)
        gain = (np.where(prob.opt_u1[None, :] == k, cap1, 0.0)
                + np.where(prob.opt_u2[None, :] == k, cap2, 0.0)) - cur_k[:, None]
        cost = lagr[:, 1:] - lagr[n, choice + 1][:, None]
        score = np.where(gain > 1e-12, np.maximum(cost, 0.0) / np.maximum(gain, 1e-300), np.inf)
        flat = int(np.argmin(score))
        if not np.isfinite(score.flat[flat]):
            break
        choice[flat // prob.n_opt] = flat % prob.n_opt
    return None, max_moves


def _local_search(prob: _Problem, choice: np.ndarray, dual: _DualSolution,
                  budget: int) -> tuple[np.ndarray, int, int]:
    """Local search over binary schedules: one-slot changes and two-slot swaps.

    Exact screening: with lambda* the current schedule's optimal prices, a schedule
    that changes some slots has optimal value >= current + Delta / N, where Delta is
    the change of the slots' Lagrangians P - lambda* . r (weak duality). So only
    moves with Delta < 0 can improve; they are evaluated exactly
    (:func:`_fixed_value`) from the most negative Delta on, the first improvement is
    taken, and the Lagrangian table is rebuilt. Swaps matter for OMA: giving a slot to
    another user breaks the first user's target unless it gets a slot back. Stops when
    no candidate improves or after ``budget`` evaluations. Returns (choice, evals, moves).
    """
    pu = dual.p_unit_w
    cur, lam, _ = _fixed_value(prob, choice, pu, dual.lam.copy())
    n = np.arange(prob.N)
    margin = np.sort(np.concatenate([np.zeros((prob.N, 1)), dual.lagr], axis=1), axis=1)
    swap_slots = np.argsort(margin[:, 1] - margin[:, 0], kind="stable")[:400]
    evals = moves = 0
    while evals < budget and np.isfinite(cur):
        table = np.concatenate([np.zeros((prob.N, 1)), _responses(prob, lam, pu)[3]], axis=1)
        cur_l = table[n, choice + 1]
        scale = 1e-12 * max(float(np.abs(cur_l).max()), 1e-300)
        d1 = table - cur_l[:, None]                              # (N, n_opt + 1)
        s1, o1 = np.nonzero(d1 < -scale)
        cands = [(float(d1[a, b]), int(a), int(b) - 1, -1, 0) for a, b in zip(s1, o1, strict=True)]
        ss = swap_slots
        cs = choice[ss] + 1
        d2 = table[ss[:, None], cs[None, :]] + table[ss[None, :], cs[:, None]] \
            - cur_l[ss][:, None] - cur_l[ss][None, :]
        iu, ju = np.nonzero(np.triu(d2 < -scale, k=1))
        cands += [(float(d2[a, b]), int(ss[a]), int(choice[ss[b]]), int(ss[b]),
                   int(choice[ss[a]])) for a, b in zip(iu, ju, strict=True)]
        cands.sort(key=lambda c: c[0])
        accepted = False
        for _, n1, o1_, n2, o2 in cands:
            if evals >= budget:
                break
            trial = choice.copy()
            trial[n1] = o1_
            if n2 >= 0:
                trial[n2] = o2
            if np.array_equal(trial, choice):
                continue
            val, lam_t, _ = _fixed_value(prob, trial, pu, lam)
            evals += 1
            if val < cur * (1.0 - 1e-9):
                choice, cur, lam = trial, val, lam_t
                moves += 1
                accepted = True
                break
        if not accepted:
            break
    return choice, evals, moves


# ====================================================================== feasibility checks
def _weighted_rate_bound(prob: _Problem, w: np.ndarray) -> float:
    """max over schedules and powers (time-sharing allowed) of (1/N) sum_n w . r[n].

    Every slot at peak power maximizes w . r over its options (closed form, with
    prices w times a huge factor so the power cost is negligible). An upper bound
    of w . (average rates) of any feasible allocation: if it is below w . R_min,
    the targets are infeasible.
    """
    big = 1e9 / max(float(np.max(w)), 1e-300)
    lam = big * np.asarray(w, dtype=float)
    r1, r2, _, _ = _responses(prob, lam, prob.p_peak_w)
    lam1, lam2 = _option_prices(prob, np.asarray(w, dtype=float))
    val = lam1[None, :] * r1 + lam2[None, :] * r2
    return float(np.maximum(val.max(axis=1), 0.0).mean())


def _infeasibility(prob: _Problem, extra_directions: list[np.ndarray] = ()) -> str | None:
    """A message naming the binding constraint if the rate targets are infeasible."""
    active = np.flatnonzero(prob.rmin > 0)
    if active.size == 0:
        return None
    if prob.n_opt == 0:
        return "no option can serve any user"
    for k in active:
        w = np.zeros(prob.K)
        w[k] = 1.0
        best = _weighted_rate_bound(prob, w)
        if best < prob.rmin[k] * (1.0 - 1e-12):
            return (f"user {k}: R_min = {prob.rmin[k]:g} bit/s/Hz cannot be met even at peak "
                    f"power in every slot (max {best:.4g})")
    dirs = [np.where(prob.rmin > 0, 1.0 / np.where(prob.rmin > 0, prob.rmin, 1.0), 0.0)]
    dirs += [np.asarray(d, dtype=float) for d in extra_directions]
    for w in dirs:
        if not np.all(np.isfinite(w)) or np.max(w) <= 0:
            continue
        w = w / np.max(w)
        best = _weighted_rate_bound(prob, w)
        need = float(w @ prob.rmin)
        if best < need * (1.0 - 1e-9):
            names = ", ".join(f"{k}: {w[k]:.3g}" for k in active if w[k] > 1e-3)
            return (f"users {[int(k) for k in active if w[k] > 1e-3]}: R_min = "
                    f"{np.round(prob.rmin[active], 4).tolist()} bit/s/Hz cannot be met jointly "
                    f"even at peak power in every slot (time-sharing bound: weighted average "
                    f"rate at most {best:.4g} < {need:.4g} required, weights {{{names}}})")
    return None


# ====================================================================== exact power for a schedule
def _ipopt_options(settings: SchedulingSettings, warm: bool) -> dict[str, Any]:
    opts: dict[str, Any] = {
        "print_level": settings.ipopt_print_level, "sb": "yes",
        "max_iter": settings.ipopt_max_iter, "tol": settings.ipopt_tol,
        "linear_solver": settings.linear_solver,
        # iterates strictly inside the variable bounds: the logs stay defined
        "bound_relax_factor": 0.0,
    }
    if settings.hsllib is not None:
        opts["hsllib"] = settings.hsllib
    if warm:
        opts.update({"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
                     "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-6})
    return opts


def _solver_key(settings: SchedulingSettings) -> tuple:
    return (settings.ipopt_max_iter, settings.ipopt_tol, settings.ipopt_print_level,
            settings.linear_solver, settings.hsllib)


def _solve(opti: ca.Opti) -> tuple[Any, str, int]:
    """Solve an Opti problem; returns (solution or None, IPOPT return status, iterations).

    ``solve_limited`` accepts iteration/time limits but still raises for other IPOPT
    failures (e.g. Error_In_Step_Computation); those become a status, never hidden.
    """
    try:
        sol = opti.solve_limited()
    except RuntimeError:
        sol = None
    interrupt.check()   # a Ctrl-C inside IPOPT surfaces here, not as a solver failure
    try:
        stats = opti.stats()
    except RuntimeError:
        stats = {}
    status = str(stats.get("return_status", "unknown"))
    if status not in _IPOPT_OK:
        sol = None
    return sol, status, int(stats.get("iter_count", 0))


class _RateModel:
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
        power = ((ca.exp(LN2 * (self.r1 + self.r2)) - 1.0) * self.inv_a
                 + (ca.exp(LN2 * self.r2) - 1.0) * self.c)
        self.power = power
        opti.minimize(ca.sum1(power) / N)
        opti.subject_to(opti.bounded(0.0, self.r1, self.ub1))
        opti.subject_to(opti.bounded(0.0, self.r2, self.ub2))
        opti.subject_to(power <= self.xp)
        opti.subject_to((ca.mtimes(self.A1, self.r1) + ca.mtimes(self.A2, self.r2)) / N
                        >= self.req)
        opti.solver("ipopt", {"print_time": False, "detect_simple_bounds": True},
                    _ipopt_options(settings, warm=False))
        self.opti = opti


_MODEL_CACHE: OrderedDict[tuple, Any] = OrderedDict()
_MODEL_CACHE_SIZE = 4


def _cached(key: tuple, build: Any) -> Any:
    """Small LRU cache of built Opti models (keyed on the problem structure)."""
    if key in _MODEL_CACHE:
        _MODEL_CACHE.move_to_end(key)
        return _MODEL_CACHE[key]
    model = build()
    _MODEL_CACHE[key] = model
    while len(_MODEL_CACHE) > _MODEL_CACHE_SIZE:
        _MODEL_CACHE.popitem(last=False)
    return model


@dataclass
class _PowerSolution:
    status: str               # "solved" | "infeasible" | "solver_failure"
    message: str
    schedule: np.ndarray      # (N, 2)
    power_w: np.ndarray       # (N, K)
    rate_bps_hz: np.ndarray   # (N, K)
    comm_power_w: float
    ipopt_iter: int = 0
    dual_value_w: float = float("nan")    # the screening dual's optimum (cross-check)


def _slot_gains(prob: _Problem, schedule: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-slot (gamma_a, gamma_b) (1/W) of a schedule; idle slots get 1."""
    n = np.arange(prob.N)
    k1, k2 = schedule[:, 0], schedule[:, 1]
    idle = k1 < 0
    oma = (~idle) & (k1 == k2)
    nom = (~idle) & (k1 != k2)
    ga = np.ones(prob.N)
    gb = np.ones(prob.N)
    ga[oma] = prob.gam_oma[n[oma], k1[oma]]
    gb[oma] = ga[oma]
    ga[nom] = prob.gam_sic[n[nom], k1[nom]]
    gb[nom] = np.maximum(np.minimum(prob.gam_nsic[n[nom], k2[nom]], ga[nom]), 1e-9 * ga[nom])
    return ga, gb


def allocated_rates_bps_hz(scenario: Scenario, gains: dict[str, ArrayLike],
                           schedule: ArrayLike, power_w: ArrayLike) -> np.ndarray:
    """Outage-guaranteed rates of a schedule at given powers (``noma`` formulas).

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
    sch = np.asarray(schedule, dtype=int)
    p = np.asarray(power_w, dtype=float)
    N, K = scenario.N, scenario.K
    if sch.shape != (N, 2) or p.shape != (N, K):
        raise ValueError(f"schedule: expected (N, 2) = ({N}, 2) and power_w (N, K) = ({N}, {K}), "
                         f"got {sch.shape} and {p.shape}")
    s2 = scenario.noise_w
    n = np.arange(N)
    k1, k2 = sch[:, 0], sch[:, 1]
    idle = k1 < 0
    oma = (~idle) & (k1 == k2)
    nom = (~idle) & (k1 != k2)
    out = np.zeros((N, K))
    if np.any(oma):
        f = np.asarray(gains["oma"], dtype=float)
        out[n[oma], k1[oma]] = noma.rate_direct_bps_hz(p[n[oma], k1[oma]], f[n[oma], k1[oma]], s2)
    if np.any(nom):
        fs = np.asarray(gains["sic"], dtype=float)
        fn = np.asarray(gains["nsic"], dtype=float)
        a, b = n[nom], k1[nom]
        c = k2[nom]
        g = np.minimum(fn[a, c], fs[a, b])
        out[a, b] = noma.rate_direct_bps_hz(p[a, b], fs[a, b], s2)
        out[a, c] = noma.rate_interfered_bps_hz(p[a, c], p[a, b], g, s2)
    return out


def _solve_power(prob: _Problem, schedule: np.ndarray, settings: SchedulingSettings,
                 p_unit_w: float, rate_init: tuple[np.ndarray, np.ndarray] | None = None,
                 lam0: np.ndarray | None = None) -> _PowerSolution:
    """Exact minimum power for a binary schedule (convex in rates; IPOPT).

    ``lam0``: starting prices of the screening dual, units p_unit_w per bit/s/Hz.
    """
    N, K = prob.N, prob.K
    sch = np.asarray(schedule, dtype=int)
    k1, k2 = sch[:, 0], sch[:, 1]
    idle = k1 < 0
    nom = (~idle) & (k1 != k2)
    ga, gb = _slot_gains(prob, sch)
    a, b = p_unit_w * ga, p_unit_w * gb
    xp = prob.p_peak_w / p_unit_w
    with np.errstate(divide="ignore"):
        ub1 = np.where(idle, 0.0, np.log2(1.0 + a * xp))
        ub2 = np.where(nom, np.log2(1.0 + b * xp), 0.0)
    zeros = np.zeros((N, K))
    empty = _PowerSolution("infeasible", "", sch, zeros, zeros.copy(), float("nan"))
    # exact screening by the fixed-schedule dual (IPOPT cannot be relied on to prove
    # infeasibility: it tends to stall in restoration instead)
    choice = _choice_of(prob, sch)
    if lam0 is None:
        lam0 = _initial_prices(prob, p_unit_w)
    value, _, deficient = _fixed_value(prob, choice, p_unit_w, lam0)
    if not np.isfinite(value):
        cap = np.zeros(K)
        np.add.at(cap, k1[~idle], ub1[~idle])
        np.add.at(cap, k2[nom], ub2[nom])
        cap /= N
        ks = [int(k) for k in deficient]
        if len(ks) == 1 and cap[ks[0]] < prob.rmin[ks[0]] * (1.0 + 1e-9):
            k = ks[0]
            empty.message = (f"user {k}: R_min = {prob.rmin[k]:g} bit/s/Hz cannot be met with "
                             f"this schedule even at peak power in its slots "
                             f"(max {cap[k]:.6g})")
        else:
            empty.message = (f"users {ks}: R_min = {np.round(prob.rmin[ks], 4).tolist()} "
                             f"bit/s/Hz cannot be met with this schedule: its rate prices "
                             f"diverge (peak capacity {np.round(cap[ks], 6).tolist()})")
        return empty
    A1 = np.zeros((K, N))
    A2 = np.zeros((K, N))
    A1[k1[~idle], np.flatnonzero(~idle)] = 1.0
    A2[k2[nom], np.flatnonzero(nom)] = 1.0
    model = _cached(("rate", N, K, _solver_key(settings)), lambda: _RateModel(N, K, settings))
    opti = model.opti
    inv_a = np.where(idle, 0.0, 1.0 / a)
    c = np.where(nom, np.maximum(1.0 / b - 1.0 / a, 0.0), 0.0)
    target = np.where(prob.rmin > 0, prob.rmin + settings.rate_margin_bps_hz, 0.0)
    for par, val in ((model.inv_a, inv_a), (model.c, c), (model.ub1, ub1), (model.ub2, ub2),
                     (model.A1, A1), (model.A2, A2), (model.req, target), (model.xp, xp)):
        opti.set_value(par, val)
    if rate_init is None:
        # equal rate per served slot of each user
        cnt = np.maximum(A1.sum(axis=1) + A2.sum(axis=1), 1.0)
        per = target * N / cnt
        r1_0, r2_0 = np.where(idle, 0.0, per[np.maximum(k1, 0)]), np.where(nom, per[k2], 0.0)
    else:
        r1_0, r2_0 = rate_init
    opti.set_initial(model.r1, np.clip(r1_0, 0.0, 0.999 * ub1))
    opti.set_initial(model.r2, np.clip(r2_0, 0.0, 0.999 * ub2))
    sol, status, n_iter = _solve(opti)
    if status in _IPOPT_INFEASIBLE:
        empty.message = (f"IPOPT: {status} for the power allocation of this schedule (the "
                         f"targets R_min + {settings.rate_margin_bps_hz:g} conflict with C4)")
        empty.ipopt_iter = n_iter
        return empty
    if status not in _IPOPT_OK:
        return _PowerSolution("solver_failure", f"IPOPT: {status} (power re-solve)", sch, zeros,
                              zeros.copy(), float("nan"), n_iter)
    r1 = np.clip(np.asarray(sol.value(model.r1)).reshape(N), 0.0, ub1)
    r2 = np.clip(np.asarray(sol.value(model.r2)).reshape(N), 0.0, ub2)
    p1, p2 = slot_power_from_rates(r1, r2, a, b)
    p1 = np.where(idle, 0.0, p1)
    p2 = np.where(nom, p2, 0.0)
    power = np.zeros((N, K))
    n = np.arange(N)
    power[n[~idle], k1[~idle]] = p1[~idle] * p_unit_w
    power[n[nom], k2[nom]] = p2[nom] * p_unit_w
    rates = _rates_from_power(prob, sch, power)
    bad = _violation(prob, power, rates)
    if bad:
        return _PowerSolution("solver_failure", f"power re-solve ({status}): {bad}", sch, power,
                              rates, float(power.sum(axis=1).mean()), n_iter)
    return _PowerSolution("solved", status, sch, power, rates, float(power.sum(axis=1).mean()),
                          n_iter, value * p_unit_w)


def _rates_from_power(prob: _Problem, schedule: np.ndarray, power_w: np.ndarray) -> np.ndarray:
    """Outage-guaranteed rates (N, K) from the normalized gains (``noma`` formulas)."""
    N = prob.N
    k1, k2 = schedule[:, 0], schedule[:, 1]
    idle = k1 < 0
    nom = (~idle) & (k1 != k2)
    ga, gb = _slot_gains(prob, schedule)
    s2 = prob.noise_w
    n = np.arange(N)
    out = np.zeros((N, prob.K))
    p1 = power_w[n, np.maximum(k1, 0)]
    p2 = power_w[n, np.maximum(k2, 0)]
    r1 = noma.rate_direct_bps_hz(p1, ga * s2, s2)
    r2 = noma.rate_interfered_bps_hz(p2, p1, gb * s2, s2)
    out[n[~idle], k1[~idle]] = r1[~idle]
    out[n[nom], k2[nom]] = r2[nom]
    return out


def _violation(prob: _Problem, power_w: np.ndarray, rate: np.ndarray) -> str:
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


# ====================================================================== SCA model (sub_1_final)
def _sparse(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray) -> ca.DM:
    sp = ca.Sparsity.triplet(nrow, ncol, np.asarray(rows, dtype=int).tolist(),
                             np.asarray(cols, dtype=int).tolist())
    return ca.DM(sp, 1.0)


class _ScaModel:
    """The relaxed, convexified problem ``sub_1_final`` over a set of columns.

    A column is one (slot, option) pair; every quantity is a vector over columns
    (``ncol``) or over the NOMA columns (``nn``), and per-slot / per-user sums are
    sparse constant matrices times those vectors (no per-slot Python loop).
    Powers are in units of P_u. Variables: s (C1b), y1 = p~ of the SIC-or-OMA user,
    y2 = p~ of the non-SIC user, p (N K) the user powers of C17-C20.
    """

    def __init__(self, N: int, K: int, col_slot: np.ndarray, col_u1: np.ndarray,
                 col_u2: np.ndarray, active: np.ndarray, settings: SchedulingSettings) -> None:
        ncol = col_slot.size
        nidx = np.flatnonzero(col_u2 >= 0)
        nn = nidx.size
        self.ncol, self.nn, self.nidx = ncol, nn, nidx
        delta = settings.perspective_guard
        opti = ca.Opti()
        s = opti.variable(ncol)
        y1 = opti.variable(ncol)
        p = opti.variable(N * K)
        self.s, self.y1, self.p = s, y1, p
        self.a = opti.parameter(ncol)
        self.s_lin = opti.parameter(ncol)
        self.xp = opti.parameter()
        self.zeta = opti.parameter()
        self.eta = opti.parameter()
        self.rmin = opti.parameter(active.size)
        sg = s + delta
        r_prim = sg * ca.log(1.0 + y1 * self.a / sg) / LN2            # R~SIC, R~OMA
        S_slot = _sparse(N, ncol, col_slot, np.arange(ncol))
        G1 = _sparse(ncol, N * K, np.arange(ncol), col_slot * K + col_u1)
        U1 = _sparse(active.size, ncol, np.searchsorted(active, col_u1), np.arange(ncol))
        user_rate = ca.mtimes(U1, r_prim)
        power_sum = ca.mtimes(S_slot, y1)
        total = ca.sum1(y1)
        if nn:
            y2 = opti.variable(nn)
            self.y2 = y2
            self.b = opti.parameter(nn)
            self.y1_lin = opti.parameter(nn)
            sgn = sg[nidx.tolist()]
            y1n = y1[nidx.tolist()]
            sn = s[nidx.tolist()]
            r_one = sgn * ca.log(1.0 + (y1n + y2) * self.b / sgn) / LN2    # R~I
            # r_up: tangent of the concave R~II at the last point (an upper bound)
            sl = self.s_lin[nidx.tolist()] + delta
            yl = self.y1_lin
            q = sl + yl * self.b
            h0 = sl * ca.log(q / sl) / LN2
            ds = ca.log(q / sl) / LN2 - yl * self.b / (q * LN2)
            dy = sl * self.b / (q * LN2)
            r_two_up = h0 + ds * (sgn - sl) + dy * (y1n - yl)
            U2 = _sparse(active.size, nn, np.searchsorted(active, col_u2[nidx]), np.arange(nn))
            user_rate = user_rate + ca.mtimes(U2, r_one - r_two_up)
            power_sum = power_sum + ca.mtimes(_sparse(N, nn, col_slot[nidx], np.arange(nn)), y2)
            total = total + ca.sum1(y2)
            G2 = _sparse(nn, N * K, np.arange(nn), col_slot[nidx] * K + col_u2[nidx])
            p2sel = ca.mtimes(G2, p)
            opti.subject_to(y2 <= p2sel)                                  # C17
            opti.subject_to(y2 <= sn * self.xp)                           # C18
            opti.subject_to(y2 >= 0)                                      # C19, C3~
            opti.subject_to(y2 >= p2sel - (1.0 - sn) * self.xp)           # C20
        else:
            self.y2 = None
        p1sel = ca.mtimes(G1, p)
        opti.subject_to(opti.bounded(0.0, s, 1.0))                        # C1b
        opti.subject_to(ca.mtimes(S_slot, s) <= 1.0)                      # C2
        opti.subject_to(opti.bounded(0.0, p, self.xp))                    # C3
        opti.subject_to(y1 <= p1sel)                                      # C17
        opti.subject_to(y1 <= s * self.xp)                                # C18
        opti.subject_to(y1 >= 0)                                          # C19, C3~
        opti.subject_to(y1 >= p1sel - (1.0 - s) * self.xp)                # C20
        opti.subject_to(power_sum <= self.xp)                             # C4~
        opti.subject_to(user_rate / N >= self.rmin)                       # C5~~
        # s_up: s - s^2 <= s - s_l^2 - 2 s_l (s - s_l)  (tangent of the concave -s^2)
        pen_up = ca.sum1(s - self.s_lin**2 - 2.0 * self.s_lin * (s - self.s_lin))
        self.comm = total / N
        # + eps sum(p): without it a p whose columns are all unused floats freely in
        # [max p~, xp] with almost no barrier curvature, and IPOPT's KKT matrix turns
        # singular (steps of 1e60, Restoration_Failed). It makes p = max over the user's
        # columns of p~, which at a binary point is the served power, so the optimum
        # is unchanged (objective scaled by 1 + eps/eta).
        reg = _P_REGULARIZATION * self.eta * ca.sum1(p)
        self.objective = (self.eta * total + self.zeta * pen_up + reg) / N
        opti.minimize(self.objective)
        opti.solver("ipopt", {"print_time": False, "detect_simple_bounds": True},
                    _ipopt_options(settings, warm=settings.warm_start))
        self.opti = opti
        self.warm_lam: np.ndarray | None = None    # lam_g of the last solve (warm start)


# ====================================================================== driver
def _schedule_from_choice(prob: _Problem, choice: np.ndarray) -> np.ndarray:
    """(N, 2) schedule from per-slot option indices (-1 idle)."""
    sch = np.full((prob.N, 2), -1, dtype=int)
    on = choice >= 0
    o = choice[on]
    sch[on, 0] = prob.opt_u1[o]
    sch[on, 1] = np.where(prob.opt_u2[o] >= 0, prob.opt_u2[o], prob.opt_u1[o])
    return sch


def _keep_mask(prob: _Problem, dual: _DualSolution, settings: SchedulingSettings,
               init_choice: np.ndarray) -> np.ndarray:
    """Options kept per slot in the SCA model (see ``max_options_per_slot``, ``prune_margin``)."""
    keep = np.ones((prob.N, prob.n_opt), dtype=bool)
    lagr = dual.lagr
    if settings.prune_margin is not None:
        pbar = max(float((dual.pi * dual.power).sum(axis=1).mean()), 1e-300)
        best = np.minimum(lagr.min(axis=1, keepdims=True), 0.0)
        keep &= lagr <= best + settings.prune_margin * pbar
    limit = settings.max_options_per_slot
    if limit is not None and limit < prob.n_opt:
        order = np.argsort(lagr, axis=1, kind="stable")[:, :limit]
        top = np.zeros_like(keep)
        np.put_along_axis(top, order, True, axis=1)
        keep &= top
    on = init_choice >= 0
    keep[np.flatnonzero(on), init_choice[on]] = True      # the starting point's columns
    return keep


def _result_from_power(ps: _PowerSolution, status: str, message: str, relaxed_w: float,
                       **extra: Any) -> SchedulingResult:
    return SchedulingResult(
        schedule=ps.schedule, power_w=ps.power_w, rate_bps_hz=ps.rate_bps_hz,
        comm_power_w=ps.comm_power_w, relaxed_comm_power_w=relaxed_w,
        rounding_loss_w=ps.comm_power_w - relaxed_w, status=status, message=message, **extra)


def _empty_result(N: int, K: int, status: str, message: str, **extra: Any) -> SchedulingResult:
    z = np.zeros((N, K))
    nan = float("nan")
    comm = 0.0 if status == "solved" else nan
    return SchedulingResult(np.full((N, 2), -1, dtype=int), z, z.copy(), comm, comm,
                            0.0 if status == "solved" else nan, status, message, **extra)


def solve_power(scenario: Scenario, gains: dict[str, ArrayLike], schedule: ArrayLike,
                settings: SchedulingSettings = SchedulingSettings()) -> SchedulingResult:
    """Minimum-power allocation for a fixed binary schedule (exact: convex in rates).

    Parameters
    ----------
    gains : {"sic", "nsic", "oma"} -> (N, K) outage-guaranteed gains (W/W).
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user], [-1, -1] idle.

    Returns
    -------
    SchedulingResult with the given schedule (``relaxed_comm_power_w`` = comm_power_w).
    """
    t0 = time.perf_counter()
    sch = np.asarray(schedule, dtype=int)
    if sch.shape != (scenario.N, 2) or np.any(sch < -1) or np.any(sch >= scenario.K) \
            or np.any((sch[:, 0] < 0) != (sch[:, 1] < 0)):
        raise ValueError(f"schedule: expected (N, 2) user indices in -1..K-1 with -1 only "
                         f"in idle slots, got shape {sch.shape}")
    has_noma = bool(np.any((sch[:, 0] >= 0) & (sch[:, 0] != sch[:, 1])))
    g = _check_gains(scenario, gains, has_noma)
    prob = _build_problem(scenario, g, has_noma)
    ga, _ = _slot_gains(prob, sch)
    served = sch[:, 0] >= 0
    p_unit = float(np.median(np.expm1(LN2 * np.max(prob.rmin)) / ga[served])) if np.any(served) \
        else prob.p_peak_w
    p_unit = min(max(p_unit, 1e-12 * prob.p_peak_w), prob.p_peak_w)
    ps = _solve_power(prob, sch, settings, p_unit)
    wall = time.perf_counter() - t0
    if ps.status != "solved":
        return _empty_result(scenario.N, scenario.K, ps.status, ps.message, wall_time_s=wall)
    return _result_from_power(ps, "solved", "fixed schedule", ps.comm_power_w, wall_time_s=wall,
                              source="fixed")


def solve_scheduling(scenario: Scenario, gains: dict[str, ArrayLike],
                     settings: SchedulingSettings = SchedulingSettings(),
                     warm: SchedulingResult | None = None) -> SchedulingResult:
    """Subproblem 1: user scheduling and power allocation for a fixed trajectory.

    Parameters
    ----------
    scenario : the scenario (N, K, noise, P_peak, R_min).
    gains : {"sic", "nsic", "oma"} -> array (N, K) of outage-guaranteed gains f (W/W)
        at the fixed trajectory (``outage.guaranteed_gain``; perfect-CSI gains for
        baseline PCSI). Only "oma" is needed when ``settings.allow_noma`` is False.
    settings : SchedulingSettings.
    warm : the previous SchedulingResult (its prices start the dual heuristic; the
        IPOPT multipliers of a cached model with the same structure are reused).

    Returns
    -------
    SchedulingResult. With ``status == "solved"`` the schedule is binary and C3, C4
    and C5 hold at the returned powers, with the rates recomputed from ``gains``.
    """
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    g = _check_gains(scenario, gains, settings.allow_noma)
    prob = _build_problem(scenario, g, settings.allow_noma)
    N, K = prob.N, prob.K

    def done(res: SchedulingResult) -> SchedulingResult:
        if res.status == "solved":
            res = _verified(scenario, g, prob, res)
        res.wall_time_s = time.perf_counter() - t_start
        res.timings_s = timings
        return res

    if not np.any(prob.rmin > 0):
        return done(_empty_result(N, K, "solved", "every R_min is 0: all slots idle",
                                  lower_bound_w=0.0, source="trivial"))
    t = time.perf_counter()
    msg = _infeasibility(prob)
    timings["checks_s"] = time.perf_counter() - t
    if msg:
        return done(_empty_result(N, K, "infeasible", msg))
    # ---- Lagrangian time-sharing heuristic
    t = time.perf_counter()
    lam0 = None
    if warm is not None and warm.prices_w is not None and np.shape(warm.prices_w) == (K,):
        lam0 = np.asarray(warm.prices_w, dtype=float)
    dual = _dual_heuristic(prob, lam0)
    timings["dual_s"] = time.perf_counter() - t
    if dual.saturated:
        msg = _infeasibility(prob, [dual.lam])
        if msg:
            return done(_empty_result(N, K, "infeasible", msg))
    lower_w = dual.bound * dual.p_unit_w
    relaxed_h = dual.relaxed_power * dual.p_unit_w
    # model power unit: the heuristic's average power (objective of order 1)
    p_unit = relaxed_h if np.isfinite(relaxed_h) and relaxed_h > 0 else dual.p_unit_w
    p_unit = min(max(p_unit, 1e-12 * prob.p_peak_w), prob.p_peak_w)
    t = time.perf_counter()
    n = np.arange(N)
    choice_h, moves = _repair(prob, dual.choice, dual, _max_repair_moves(prob))
    timings["repair_moves"] = float(moves)
    if choice_h is None:
        choice_h = dual.choice           # _solve_power names the deficient users
    ch = np.maximum(choice_h, 0)
    on = choice_h >= 0
    ps_h = _solve_power(prob, _schedule_from_choice(prob, choice_h), settings, p_unit,
                        (dual.r1[n, ch] * on, dual.r2[n, ch] * on),
                        dual.lam * dual.p_unit_w / p_unit)
    timings["heuristic_power_s"] = time.perf_counter() - t
    common: dict[str, Any] = {"lower_bound_w": lower_w, "prices_w": dual.lam * dual.p_unit_w,
                              "heuristic_comm_power_w": ps_h.comm_power_w}
    if settings.method == "dual" or ps_h.status != "solved":
        if ps_h.status != "solved":
            # the heuristic's schedule can miss C5 where the SCA could still succeed only
            # through a different schedule; report it rather than guess
            return done(_empty_result(N, K, ps_h.status, f"heuristic schedule: {ps_h.message}",
                                      **common))
        ps, src = _improve(prob, ps_h, "heuristic", dual, settings, p_unit, lower_w, timings)
        gap = (ps.comm_power_w - lower_w) / ps.comm_power_w
        return done(_result_from_power(ps, "solved", f"{src}; dual gap {gap:.2e}", relaxed_h,
                                       source=src, **common))
    # ---- SCA (Algorithm 1), started at the heuristic's allocation
    sca = _run_sca(prob, ps_h, dual, settings, p_unit, timings)
    history = sca["history"]
    common["history"] = history
    if sca["status"] != "solved":
        return done(_result_from_power(
            ps_h, "solver_failure",
            f"{sca['message']}; the arrays hold the dual heuristic's feasible allocation",
            relaxed_h, source="heuristic", **common))
    relaxed_w = sca["relaxed_comm"] * p_unit
    # ---- rounding (argmax per slot) and exact power re-solve
    t = time.perf_counter()
    s_dense = np.zeros((N, prob.n_opt))
    s_dense[sca["col_slot"], sca["col_opt"]] = sca["s"]
    best = s_dense.argmax(axis=1)
    smax = s_dense[n, best]
    ps_r = None
    lam_m = dual.lam * dual.p_unit_w / p_unit
    for thr in dict.fromkeys((settings.idle_threshold, 0.0)):   # then un-round idle slots
        choice, _ = _repair(prob, np.where(smax >= max(thr, 1e-6), best, -1), dual,
                            _max_repair_moves(prob))
        if choice is None:
            continue
        ps_r = _solve_power(prob, _schedule_from_choice(prob, choice), settings, p_unit,
                            lam0=lam_m)
        if ps_r.status == "solved":
            break
    if ps_r is None:
        ps_r = _PowerSolution("infeasible", "rounding and repair found no feasible schedule",
                              np.full((N, 2), -1), np.zeros((N, K)), np.zeros((N, K)),
                              float("nan"))
    timings["rounding_s"] = time.perf_counter() - t
    if ps_r.status == "solver_failure":
        return done(_result_from_power(
            ps_h, "solver_failure",
            f"rounded schedule: {ps_r.message}; the arrays hold the dual heuristic's "
            f"feasible allocation", relaxed_w, source="heuristic", **common))
    if ps_r.status == "solved" and ps_r.comm_power_w <= ps_h.comm_power_w:
        ps, src = ps_r, "sca"
    else:
        ps, src = ps_h, "heuristic"
    ps, src = _improve(prob, ps, src, dual, settings, p_unit, lower_w, timings)
    gap = (ps.comm_power_w - lower_w) / ps.comm_power_w
    msg = (f"SCA {len(history)} iterations ({history[-1]['ipopt_status']}); returned: {src} "
           f"schedule; dual gap {gap:.2e}")
    return done(_result_from_power(ps, "solved", msg, relaxed_w, source=src, **common))


def _max_repair_moves(prob: _Problem) -> int:
    return max(4 * prob.K, prob.N // 4)


def _verified(scenario: Scenario, gains: dict[str, np.ndarray], prob: _Problem,
              res: SchedulingResult) -> SchedulingResult:
    """Recompute the rates from the raw gains; a violated C3/C4/C5 is a solver failure."""
    if not np.any(res.schedule[:, 0] >= 0):
        bad = _violation(prob, res.power_w, res.rate_bps_hz)
    else:
        res.rate_bps_hz = allocated_rates_bps_hz(scenario, gains, res.schedule, res.power_w)
        bad = _violation(prob, res.power_w, res.rate_bps_hz)
    if bad:
        res.status = "solver_failure"
        res.message = f"{bad} at the returned allocation ({res.message})"
    return res


def _choice_of(prob: _Problem, schedule: np.ndarray) -> np.ndarray:
    """Option index per slot of a schedule (-1 idle)."""
    k1, k2 = schedule[:, 0], schedule[:, 1]
    u2 = np.where(prob.opt_u2 >= 0, prob.opt_u2, prob.opt_u1)
    match = (prob.opt_u1[None, :] == k1[:, None]) & (u2[None, :] == k2[:, None])
    return np.where(k1 >= 0, match.argmax(axis=1), -1)


def _improve(prob: _Problem, ps: _PowerSolution, src: str, dual: _DualSolution,
             settings: SchedulingSettings, p_unit: float, lower_w: float,
             timings: dict[str, float]) -> tuple[_PowerSolution, str]:
    """Gap-triggered local search (see ``gap_tol``); keeps ps unless strictly better."""
    if settings.local_search_evals == 0 or \
            ps.comm_power_w - lower_w <= settings.gap_tol * ps.comm_power_w:
        return ps, src
    t = time.perf_counter()
    choice0 = _choice_of(prob, ps.schedule)
    choice, evals, moves = _local_search(prob, choice0, dual, settings.local_search_evals)
    timings["local_search_s"] = time.perf_counter() - t
    timings["local_search_evals"] = float(evals)
    if moves == 0:
        return ps, src
    cand = _solve_power(prob, _schedule_from_choice(prob, choice), settings, p_unit,
                        lam0=dual.lam * dual.p_unit_w / p_unit)
    if cand.status == "solved" and cand.comm_power_w < ps.comm_power_w:
        return cand, f"{src}+local search ({moves} moves)"
    return ps, src


def _initial_point(prob: _Problem, init: _PowerSolution, col_slot: np.ndarray,
                   col_opt: np.ndarray, p_unit: float) -> tuple[np.ndarray, ...]:
    """(s, y1, y2, p) of a binary allocation on the columns (units of p_unit)."""
    sch = init.schedule
    k1, k2 = sch[:, 0], sch[:, 1]
    u1, u2 = prob.opt_u1[col_opt], prob.opt_u2[col_opt]
    on = (k1[col_slot] == u1) & np.where(u2 >= 0, k2[col_slot] == u2,
                                         k2[col_slot] == u1) & (k1[col_slot] >= 0)
    s0 = on.astype(float)
    pw = init.power_w / p_unit
    y1 = s0 * pw[col_slot, u1]
    y2 = s0 * np.where(u2 >= 0, pw[col_slot, np.maximum(u2, 0)], 0.0)
    return s0, y1, y2, pw.reshape(-1).copy()


def _run_sca(prob: _Problem, init: _PowerSolution, dual: _DualSolution,
             settings: SchedulingSettings, p_unit: float,
             timings: dict[str, float]) -> dict[str, Any]:
    """Algorithm 1 on the columns kept from the heuristic, started at ``init`` (binary).

    Returns a dict with status, message, history, the final s over the columns
    (col_slot, col_opt) and the relaxed communication power (units p_unit).
    """
    N, K = prob.N, prob.K
    active = np.flatnonzero(prob.rmin > 0)
    t = time.perf_counter()
    keep = _keep_mask(prob, dual, settings, _choice_of(prob, init.schedule))
    col_slot, col_opt = np.nonzero(keep)
    col_u1 = prob.opt_u1[col_opt]
    col_u2 = prob.opt_u2[col_opt]
    key = ("sca", N, K, col_slot.tobytes(), col_opt.tobytes(), prob.opt_u1.tobytes(),
           prob.opt_u2.tobytes(), settings.perspective_guard, settings.warm_start,
           _solver_key(settings))
    model: _ScaModel = _cached(key, lambda: _ScaModel(N, K, col_slot, col_u1, col_u2, active,
                                                      settings))
    timings["sca_build_s"] = time.perf_counter() - t
    opti = model.opti
    nidx = model.nidx
    xp = prob.p_peak_w / p_unit
    opti.set_value(model.a, p_unit * prob.gam_a[col_slot, col_opt])
    if model.nn:
        opti.set_value(model.b, p_unit * prob.gam_b[col_slot[nidx], col_opt[nidx]])
    opti.set_value(model.xp, xp)
    opti.set_value(model.zeta, settings.zeta)
    opti.set_value(model.eta, settings.eta)
    opti.set_value(model.rmin, prob.rmin[active])
    # initial point: the heuristic's binary schedule with its exact powers (feasible,
    # so the SCA, a majorization-minimization, can only improve on it)
    s0, y1, y2, p0 = _initial_point(prob, init, col_slot, col_opt, p_unit)
    y2 = y2[nidx]
    s_lin, y_lin = s0, y1[nidx]
    opti.set_initial(model.s, s0)
    opti.set_initial(model.y1, y1)
    opti.set_initial(model.p, p0)
    if model.nn:
        opti.set_initial(model.y2, y2)
    if settings.warm_start and model.warm_lam is not None:
        opti.set_initial(opti.lam_g, model.warm_lam)   # same structure, previous call
    history: list[dict[str, Any]] = []
    # Algorithm 1 starts from the initial objective value (binary start: no penalty)
    prev = settings.eta * init.comm_power_w / p_unit
    status, message = "solved", ""
    sol_s = s0
    comm = float("nan")
    t_sca = time.perf_counter()
    for it in range(1, settings.max_sca_iter + 1):
        ti = time.perf_counter()
        opti.set_value(model.s_lin, s_lin)
        if model.nn:
            opti.set_value(model.y1_lin, y_lin)
        sol, ist, n_it = _solve(opti)
        entry = {"iteration": it, "ipopt_status": ist, "ipopt_iter": n_it,
                 "wall_time_s": time.perf_counter() - ti}
        if sol is None:
            history.append(entry)
            status = "infeasible" if ist in _IPOPT_INFEASIBLE else "solver_failure"
            message = f"IPOPT: {ist} in SCA iteration {it}"
            break
        sol_s = np.clip(np.asarray(sol.value(model.s)).reshape(-1), 0.0, 1.0)
        y1v = np.asarray(sol.value(model.y1)).reshape(-1)
        comm = float(sol.value(model.comm))
        pen = float(np.sum(sol_s - sol_s**2)) / N
        obj = settings.eta * comm + settings.zeta * pen
        frac = float(np.max(np.minimum(sol_s, 1.0 - sol_s))) if sol_s.size else 0.0
        entry.update({"objective_w": obj * p_unit, "comm_power_w": comm * p_unit,
                      "penalty": pen, "max_frac": frac})
        history.append(entry)
        opti.set_initial(opti.x, sol.value(opti.x))     # next SCA iteration starts here
        if settings.warm_start:
            lam = sol.value(opti.lam_g)
            opti.set_initial(opti.lam_g, lam)
            model.warm_lam = np.asarray(lam).reshape(-1)
        s_lin = sol_s
        y_lin = np.maximum(y1v[nidx], 0.0)
        if abs(obj - prev) <= settings.tol * abs(obj):
            break
        prev = obj
    timings["sca_s"] = time.perf_counter() - t_sca
    return {"status": status, "message": message, "history": history, "s": sol_s,
            "col_slot": col_slot, "col_opt": col_opt, "relaxed_comm": comm}


def round_robin_oma(scenario: Scenario, gain_oma: np.ndarray,
                    margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A simple feasible design: OMA round robin (slot n serves user n mod K) with the
    powers that give every user ``margin * R_min`` on average at the given gains.

    Parameters
    ----------
    gain_oma : array (N, K), outage-guaranteed OMA gains f (W/W) at a trajectory.
    margin : rate margin factor (>= 1 for a design that meets C5 with slack).

    Returns
    -------
    (schedule (N, 2) int, power_w (N, K)). Peak power (C4) is not enforced.
    """
    g = np.asarray(gain_oma, dtype=float)
    n, k = scenario.N, scenario.K
    users = np.arange(n) % k
    slots = np.bincount(users, minlength=k)
    r = margin * scenario.rmin[users] * n / slots[users]
    p = np.zeros((n, k))
    p[np.arange(n), users] = np.expm1(r * np.log(2.0)) * scenario.noise_w / g[np.arange(n), users]
    return np.stack([users, users], axis=1), p
