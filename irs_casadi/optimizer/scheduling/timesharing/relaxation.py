"""The time-sharing relaxation of subproblem 1: largest common rate margin (an LP).

Column generation (:func:`relax`): HiGHS solves the LP over the columns found so far,
and the exact pricing oracle (``options.weighted_best_split``) adds each slot's best
boundary point for the LP's rate prices; weak duality gives the certified upper bound
``bound_bps_hz`` (``< 0``: a proof that no schedule meets the targets on this
trajectory).

Units: gains W/W, rates bit/s/Hz; inside, powers in units of P_peak.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize, sparse

from irs_casadi.common import validation
from irs_casadi.system import Scenario

from .options import Options, build_options, margin_bound, user_matrix, weighted_best_split


@dataclass(frozen=True)
class TimeSharingSettings:
    """Settings of the time-sharing relaxation (validated).

    Attributes
    ----------
    tol_bps_hz : stop the column generation when the dual bound exceeds the LP margin
        by at most this (bit/s/Hz).
    max_rounds : at most this many LP solves.
    milp_time_limit_s : time limit of the rounding MILP (s).
    """

    tol_bps_hz: float = 1e-6
    max_rounds: int = 60
    milp_time_limit_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("tol_bps_hz", "milp_time_limit_s"):
            validation.positive(name, getattr(self, name))
        validation.integer("max_rounds", self.max_rounds)


@dataclass
class TimeSharing:
    """The time-sharing relaxation of one trajectory (max common rate margin).

    Attributes
    ----------
    margin_bps_hz : t of the LP over the generated columns: a time-sharing allocation
        with powers <= P_peak reaches min_k (avg rate_k - R_min,k) = t (achievable).
    bound_bps_hz : dual upper bound on the margin of every allocation (binary or
        time-shared); < 0 proves the targets infeasible on this trajectory.
    prices : array (K,), the LP's rate prices lambda (sum 1 over the active users).
    col_slot, col_opt : int arrays (C,), slot and option of each generated column.
    col_x, col_r1, col_r2 : arrays (C,), the SIC share of P_peak and the two rates.
    share : array (C,), the LP solution's share of each column (slot sums <= 1).
    rounds : LP solves used.
    options : the ``Options`` table.
    """

    margin_bps_hz: float
    bound_bps_hz: float
    prices: np.ndarray
    col_slot: np.ndarray
    col_opt: np.ndarray
    col_x: np.ndarray
    col_r1: np.ndarray
    col_r2: np.ndarray
    share: np.ndarray
    rounds: int
    options: Options = field(repr=False)

    @property
    def infeasible(self) -> bool:
        """True when the dual bound proves the targets infeasible on this trajectory."""
        return self.bound_bps_hz < -1e-9 * max(1.0, float(np.max(self.options.rmin)))

    def proof_message(self) -> str:
        """One line with the numbers of the proof (meaningful when ``infeasible``)."""
        opt = self.options
        act = opt.active
        lam = self.prices
        need = float(lam @ opt.rmin)
        names = ", ".join(f"{k}: {lam[k]:.3g}" for k in act if lam[k] > 1e-4)
        return (f"users {[int(k) for k in act]}: R_min = {np.round(opt.rmin[act], 4).tolist()} "
                f"bit/s/Hz cannot be met even by time-sharing at peak power in every slot "
                f"(weighted average rate at most {need + self.bound_bps_hz:.6g} < {need:.6g} "
                f"required, weights {{{names}}})")


def _slot_best(opt: Options, lam: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per slot the best (option, x, r1, r2, value) for the prices lam (K,)."""
    w1 = lam[opt.u1][None, :]
    w2 = np.where(opt.u2 >= 0, lam[np.maximum(opt.u2, 0)], 0.0)[None, :]
    noma = (opt.u2 >= 0)[None, :]
    val, x, r1, r2 = weighted_best_split(w1, w2, opt.a, opt.b, noma)
    o = val.argmax(axis=1)
    n = np.arange(opt.N)
    return o, x[n, o], r1[n, o], r2[n, o], val[n, o]


def relax(scenario: Scenario, gains: dict[str, ArrayLike], allow_noma: bool = True,
          settings: TimeSharingSettings | None = None) -> TimeSharing:
    """Largest common rate margin of the time-sharing relaxation (column generation).

    Parameters
    ----------
    scenario : N, K, noise, P_peak and R_min.
    gains : {"oma"[, "sic", "nsic"]} -> (N, K) outage-guaranteed gains (W/W).
    allow_noma : False for OMA-only schemes.

    Returns
    -------
    TimeSharing (``margin_bps_hz`` achievable, ``bound_bps_hz`` certified upper bound).
    """
    settings = settings or TimeSharingSettings()
    return relax_options(build_options(scenario, gains, allow_noma), settings)


def _initial_columns(opt: Options) -> tuple[np.ndarray, ...]:
    """Initial columns (slot, option, x, r1, r2), each (C,): the best responses to the
    uniform prices and to each active user alone, duplicates removed."""
    N, K = opt.N, opt.K
    cs, co, cx, c1, c2 = [], [], [], [], []
    starts = [np.where(opt.rmin > 0, 1.0, 0.0)]
    for k in opt.active:
        e = np.zeros(K)
        e[k] = 1.0
        starts.append(e)
    for lam in starts:
        o, x, r1, r2, _ = _slot_best(opt, lam)
        cs.append(np.arange(N))
        co.append(o)
        cx.append(x)
        c1.append(r1)
        c2.append(r2)
    col_slot, col_opt = np.concatenate(cs), np.concatenate(co)
    col_x, col_r1, col_r2 = np.concatenate(cx), np.concatenate(c1), np.concatenate(c2)
    key = np.round(np.column_stack([col_slot, col_opt, col_x * 1e9]))
    _, keep = np.unique(key, axis=0, return_index=True)
    keep = np.sort(keep)
    return tuple(v[keep] for v in (col_slot, col_opt, col_x, col_r1, col_r2))


def relax_options(opt: Options, settings: TimeSharingSettings | None = None) -> TimeSharing:
    """:func:`relax` on a prepared ``Options`` table."""
    settings = settings or TimeSharingSettings()
    N, K = opt.N, opt.K
    act = opt.active
    empty = np.zeros(0)
    if act.size == 0 or opt.u1.size == 0:
        inf = float("inf") if act.size == 0 else -float(np.max(opt.rmin))
        return TimeSharing(inf, inf, np.zeros(K), empty.astype(int), empty.astype(int),
                           empty, empty, empty, empty, 0, opt)
    col_slot, col_opt, col_x, col_r1, col_r2 = _initial_columns(opt)
    t_hi = margin_bound(opt)
    rmin_act = opt.rmin[act]
    best_bound, best_lam = np.inf, np.where(opt.rmin > 0, 1.0 / act.size, 0.0)
    margin, share = -np.inf, np.zeros(col_slot.size)
    rounds = 0
    prev_margin = -np.inf
    for _ in range(settings.max_rounds):
        rounds += 1
        C = col_slot.size
        a_slot = sparse.csr_matrix((np.ones(C), (col_slot, np.arange(C))), shape=(N, C))
        a_user = -user_matrix(opt, col_opt, col_r1, col_r2)[act]
        a_ub = sparse.vstack([
            sparse.hstack([a_slot, sparse.csr_matrix((N, 1))]),
            sparse.hstack([a_user, sparse.csr_matrix(np.ones((act.size, 1)))]),
        ]).tocsc()
        b_ub = np.concatenate([np.ones(N), -rmin_act])
        c = np.zeros(C + 1)
        c[-1] = -1.0
        res = optimize.linprog(c, A_ub=a_ub, b_ub=b_ub,
                               bounds=[(0, None)] * C + [(-t_hi, t_hi)], method="highs")
        if res.status != 0:
            raise RuntimeError(f"time-sharing LP: HiGHS status {res.status}: {res.message}")
        margin = float(res.x[-1])
        share = res.x[:-1]
        marg = -np.asarray(res.ineqlin.marginals)
        pi = np.maximum(marg[:N], 0.0)
        lam = np.zeros(K)
        lam[act] = np.maximum(marg[N:], 0.0)
        if lam.sum() <= 0:
            lam[act] = 1.0
        lam /= lam.sum()
        o, x, r1, r2, val = _slot_best(opt, lam)
        bound = float(val.sum() / N - lam @ opt.rmin)
        if bound < best_bound:
            best_bound, best_lam = bound, lam
        if best_bound - margin <= settings.tol_bps_hz or margin <= prev_margin + 1e-12:
            break
        prev_margin = margin
        add = val / N > pi + 1e-12 * max(1.0, float(val.max()) / N)
        if not np.any(add):
            break
        idx = np.flatnonzero(add)
        col_slot = np.concatenate([col_slot, idx])
        col_opt = np.concatenate([col_opt, o[idx]])
        col_x = np.concatenate([col_x, x[idx]])
        col_r1 = np.concatenate([col_r1, r1[idx]])
        col_r2 = np.concatenate([col_r2, r2[idx]])
    share = np.concatenate([share, np.zeros(col_slot.size - share.size)])
    return TimeSharing(margin, max(best_bound, margin), best_lam, col_slot, col_opt, col_x,
                       col_r1, col_r2, share, rounds, opt)


def smallest_refuted_scale(scenario: Scenario, gains: dict[str, ArrayLike],
                           allow_noma: bool = True, top: float = 1.0, steps: int = 12,
                           settings: TimeSharingSettings | None = None) -> float:
    """Smallest common scale s of the targets that :func:`relax` proves unreachable on
    these gains (no schedule, time-shared, at powers up to the peak, meets s R_min).

    Bisection over [0, top] (``steps`` halvings); the returned scale is proved (the
    largest reachable one lies within top 2^-steps below it). inf when not even ``top``
    is proved unreachable.

    Parameters
    ----------
    gains : {"oma"[, "sic", "nsic"]} -> (N, K) gains (W/W), exact on a trajectory (the
        trajectory's own capacity) or upper bounds (a bound for every trajectory whose
        gains they bound).
    top : float > 0, the largest scale tried.
    """
    if not (np.isfinite(top) and top > 0):
        raise ValueError(f"top: must be finite and > 0, got {top!r}")
    validation.integer("steps", steps, least=0)

    def proves(s: float) -> bool:
        sc = scenario.replace(rmin_bps_hz=tuple(float(s * r) for r in scenario.rmin))
        return bool(relax(sc, gains, allow_noma, settings).infeasible)

    if not proves(top):
        return float("inf")
    lo = 0.0
    for _ in range(steps):
        mid = 0.5 * (lo + top)
        if proves(mid):
            top = mid
        else:
            lo = mid
    return top
