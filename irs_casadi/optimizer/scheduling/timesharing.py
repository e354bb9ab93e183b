"""Time-sharing relaxation of subproblem 1 on a fixed trajectory: margin, proof, rounding.

For fixed gains, slot n can use one *option* (OMA user k, or the NOMA pair [k SIC,
k' non-SIC]) at a power of at most P_peak. At peak power an option's achievable rates
form a convex region R_no (OMA: the interval r <= log2(1 + a); NOMA, with
a = P f_k^sic / s2 and b = P min(f_k'^nsic, f_k^sic) / s2 <= a and the SIC user's
power share x in [0, 1]: r1 = log2(1 + a x), r2 = log2((1 + b) / (1 + b x)), concave
boundary since b <= a). Letting each slot split its time over options and boundary
points gives the *time-sharing relaxation*; its largest common rate margin

    t* = max  min_k (1/N) sum_n r_k[n] - R_min,k     over time-sharing allocations

is an LP over slot shares. It is solved by column generation (:func:`relax`): HiGHS
solves the LP over the columns found so far, and the exact pricing oracle
(:func:`weighted_best_split`, closed form over the continuous region) adds each slot's
best boundary point for the LP's rate prices lambda (sum lambda = 1). Weak duality
gives the certified upper bound

    t* <= (1/N) sum_n max_o max_{r in R_no} lambda . r - lambda . R_min,

so ``bound_bps_hz < 0`` is a *proof* that no schedule, binary or time-shared, with
any powers up to the peak meets the targets on this trajectory (the message names the
weights). The LP's basic solution splits at most about K slots between different
options; :func:`round_binary` fixes the others and decides the split slots by a tiny
MILP (HiGHS) that maximizes the binary margin, with the power split inside each
option left continuous (a convex combination of boundary points of one option is
achievable in one slot). A non-negative binary margin gives a binary schedule with
powers at most the peak that meets every target; the exact minimal powers are then
the power re-solve's job (``scheduling.solve_power``). When the relaxation is
feasible but the binary margin is negative, the rounding failed: say that, not
"infeasible".

Units: gains W/W, rates bit/s/Hz, powers W; inside, powers in units of P_peak.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize, sparse

from irs_casadi.common import validation
from irs_casadi.system import RateModel, Scenario

from .problem import check_gains, option_users

_RATES = RateModel(1.0)          # normalized: gains P_peak f / s2, powers / P_peak
_GAIN_FLOOR = 1e-300
_SPLIT_GRID = (0.0, 0.25, 0.5, 0.75, 1.0)   # extra NOMA boundary points in the rounding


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


# ---------------------------------------------------------------------- options
@dataclass(frozen=True)
class Options:
    """The per-slot options and their normalized peak gains.

    Attributes
    ----------
    u1, u2 : int arrays (n_opt,), SIC-or-OMA user and non-SIC user (-1 for OMA).
    a, b : arrays (N, n_opt), P_peak f / s2 of the first user and the stage-I-limited
        gain P_peak min(f_k'^nsic, f_k^sic) / s2 of the second (b = 0 for OMA).
    rmin : array (K,), targets (bit/s/Hz); users with R_min = 0 have no option.
    """

    u1: np.ndarray
    u2: np.ndarray
    a: np.ndarray
    b: np.ndarray
    rmin: np.ndarray

    @property
    def N(self) -> int:
        return int(self.a.shape[0])

    @property
    def K(self) -> int:
        return int(self.rmin.size)

    @property
    def active(self) -> np.ndarray:
        return np.flatnonzero(self.rmin > 0)


def build_options(scenario: Scenario, gains: dict[str, ArrayLike],
                  allow_noma: bool = True) -> Options:
    """Options table of a trajectory's gains.

    Parameters
    ----------
    gains : {"oma"[, "sic", "nsic"]} -> arrays (N, K) of outage-guaranteed gains (W/W);
        "sic" and "nsic" only with ``allow_noma``.
    """
    N = scenario.N
    checked = check_gains(scenario, gains, allow_noma)
    g = {role: np.maximum(arr * scenario.p_peak_w / scenario.noise_w, _GAIN_FLOOR)
         for role, arr in checked.items()}
    rmin = np.asarray(scenario.rmin, dtype=float)
    act = np.flatnonzero(rmin > 0)
    u1a, u2a = option_users(rmin, allow_noma)
    a = np.empty((N, u1a.size))
    b = np.zeros((N, u1a.size))
    n_oma = act.size
    a[:, :n_oma] = g["oma"][:, u1a[:n_oma]]
    if u1a.size > n_oma:
        k1, k2 = u1a[n_oma:], u2a[n_oma:]
        a[:, n_oma:] = g["sic"][:, k1]
        b[:, n_oma:] = RateModel.effective_nsic_gain(g["nsic"][:, k2], g["sic"][:, k1])
    return Options(u1a, u2a, a, b, rmin)


def boundary_rates(x: ArrayLike, a: ArrayLike, b: ArrayLike,
                   noma: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Rates of the boundary point with SIC-user power share x of a peak-power slot.

    Parameters
    ----------
    x : array, share of P_peak given to the first user (in [0, 1]; 1 for OMA).
    a, b : arrays, normalized peak gains (``Options``).
    noma : bool array, True for NOMA options.

    Returns
    -------
    (r1, r2) arrays (bit/s/Hz); r2 = 0 for OMA.
    """
    x = np.where(noma, x, 1.0)
    r1 = _RATES.direct_bps_hz(x, a)
    r2 = np.where(noma, _RATES.interfered_bps_hz(1.0 - x, x, np.where(noma, b, 1.0)), 0.0)
    return r1, r2


def weighted_best_split(w1: ArrayLike, w2: ArrayLike, a: ArrayLike, b: ArrayLike,
                        noma: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray]:
    """max of w1 r1 + w2 r2 over an option's peak-power rate region (closed form).

    The derivative in x of w1 log2(1 + a x) + w2 log2((1 + b)/(1 + b x)) has the sign
    of (w1 a - w2 b) + a b (w1 - w2) x (linear in x, b <= a): x = 1 when w1 >= w2,
    else the root clipped to [0, 1]. Arrays broadcast; returns (value, x, r1, r2).
    """
    w1, w2, a, b, noma = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                               (w1, w2, a, b, noma)))
    noma = noma.astype(bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = (w1 * a - w2 * b) / (a * b * (w2 - w1))
    x = np.where(noma & (w2 > w1), np.clip(np.nan_to_num(root, nan=0.0, posinf=1.0,
                                                         neginf=0.0), 0.0, 1.0), 1.0)
    r1, r2 = boundary_rates(x, a, b, noma)
    return w1 * r1 + w2 * r2, x, r1, r2


# ---------------------------------------------------------------------- relaxation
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


def _user_matrix(opt: Options, col_opt: np.ndarray, r1: np.ndarray,
                 r2: np.ndarray) -> sparse.csr_matrix:
    """(K, C) average-rate contribution of each column (1/N per unit share)."""
    c = np.arange(col_opt.size)
    u1 = opt.u1[col_opt]
    u2 = opt.u2[col_opt]
    m = u2 >= 0
    rows = np.concatenate([u1, u2[m]])
    cols = np.concatenate([c, c[m]])
    vals = np.concatenate([r1, r2[m]]) / opt.N
    return sparse.csr_matrix((vals, (rows, cols)), shape=(opt.K, col_opt.size))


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
    # initial columns: best responses to the uniform prices and to each user alone
    cs, co, cx, c1, c2 = [], [], [], [], []
    starts = [np.where(opt.rmin > 0, 1.0, 0.0)]
    for k in act:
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
    col_slot, col_opt, col_x, col_r1, col_r2 = (v[keep] for v in
                                                (col_slot, col_opt, col_x, col_r1, col_r2))
    t_hi = float(np.max(opt.rmin)) + float(np.log2(1.0 + np.max(opt.a)))
    rmin_act = opt.rmin[act]
    best_bound, best_lam = np.inf, np.where(opt.rmin > 0, 1.0 / act.size, 0.0)
    margin, share = -np.inf, np.zeros(col_slot.size)
    rounds = 0
    prev_margin = -np.inf
    for _ in range(settings.max_rounds):
        rounds += 1
        C = col_slot.size
        a_slot = sparse.csr_matrix((np.ones(C), (col_slot, np.arange(C))), shape=(N, C))
        a_user = -_user_matrix(opt, col_opt, col_r1, col_r2)[act]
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


# ---------------------------------------------------------------------- rounding
@dataclass
class Rounded:
    """A binary schedule from the relaxation (powers at most P_peak).

    Attributes
    ----------
    status : "ok" (binary margin >= 0: every target met), "rounding failed" (the
        relaxation is feasible, the binary rounding is not) or "infeasible" (the
        relaxation itself is: a proof for this trajectory). The arrays hold the
        rounding of largest margin in every case (a start for a phase 1).
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user], [-1, -1] idle.
    power_w : array (N, K), powers (W) that reach ``rate_bps_hz``, slot sums <= P_peak.
    rate_bps_hz : array (N, K), per-slot rates (bit/s/Hz).
    margin_bps_hz : min over active users of (average rate - R_min) (binary).
    relaxed_margin_bps_hz : the relaxation's margin; ``fractional_slots``: how many
        slots the LP split between options.
    message : one line.
    """

    status: str
    schedule: np.ndarray
    power_w: np.ndarray
    rate_bps_hz: np.ndarray
    margin_bps_hz: float
    relaxed_margin_bps_hz: float
    fractional_slots: int
    message: str


def round_binary(scenario: Scenario, ts: TimeSharing,
                 settings: TimeSharingSettings | None = None) -> Rounded:
    """Binary schedule of largest margin near the relaxation's basic solution.

    Slots the LP gives to one option keep it (its power split stays free); the slots
    it splits between options are decided by a MILP that maximizes the binary margin.
    """
    settings = settings or TimeSharingSettings()
    opt = ts.options
    N = opt.N
    act = opt.active
    if act.size == 0 or opt.u1.size == 0 or ts.col_slot.size == 0:
        return _rounded_fail(scenario, ts, "infeasible" if ts.infeasible else "ok",
                             ts.proof_message() if ts.infeasible else "nothing to serve", 0)
    used = ts.share > 1e-9
    slot_opt_share = np.zeros((N, opt.u1.size))
    np.add.at(slot_opt_share, (ts.col_slot[used], ts.col_opt[used]), ts.share[used])
    n_opts = (slot_opt_share > 1e-9).sum(axis=1)
    frac = np.flatnonzero(n_opts >= 2)
    # candidate columns: the LP's, plus a split grid for every (slot, option) kept
    pairs_n, pairs_o = np.nonzero(slot_opt_share > 1e-9)
    grid = np.asarray(_SPLIT_GRID)
    gs = np.repeat(pairs_n, grid.size)
    go = np.repeat(pairs_o, grid.size)
    gx = np.tile(grid, pairs_n.size)
    noma_g = opt.u2[go] >= 0
    keep_g = noma_g | (gx == 1.0)
    gs, go, gx = gs[keep_g], go[keep_g], gx[keep_g]
    g1, g2 = boundary_rates(gx, opt.a[gs, go], opt.b[gs, go], opt.u2[go] >= 0)
    lp_keep = slot_opt_share[ts.col_slot, ts.col_opt] > 1e-9
    col_s = np.concatenate([ts.col_slot[lp_keep], gs])
    col_o = np.concatenate([ts.col_opt[lp_keep], go])
    col_1 = np.concatenate([ts.col_r1[lp_keep], g1])
    col_2 = np.concatenate([ts.col_r2[lp_keep], g2])
    res = _rounding_milp(opt, frac, pairs_n, pairs_o, col_s, col_o, col_1, col_2,
                         settings.milp_time_limit_s)
    C = col_s.size
    if res.x is None:
        return _rounded_fail(scenario, ts, "rounding failed",
                             f"rounding MILP found no point: {res.message}", frac.size)
    w = np.clip(res.x[:C], 0.0, None)
    # per slot: the option with the largest weight; rates = convex combination of its columns
    wsum = np.zeros((N, opt.u1.size))
    np.add.at(wsum, (col_s, col_o), w)
    o_n = wsum.argmax(axis=1)
    on = wsum[np.arange(N), o_n] > 1e-9
    mine = on[col_s] & (col_o == o_n[col_s])
    rr1 = np.zeros(N)
    rr2 = np.zeros(N)
    tot = np.zeros(N)
    np.add.at(rr1, col_s[mine], w[mine] * col_1[mine])
    np.add.at(rr2, col_s[mine], w[mine] * col_2[mine])
    np.add.at(tot, col_s[mine], w[mine])
    # a combination of one option's boundary points, normalized, lies in its region
    rr1 = np.where(on, rr1 / np.maximum(tot, 1e-300), 0.0)
    rr2 = np.where(on, rr2 / np.maximum(tot, 1e-300), 0.0)
    sched, power, rate = _design(scenario, opt, o_n, on, rr1, rr2)
    margin = float(np.min(rate.mean(axis=0)[act] - opt.rmin[act]))
    if ts.infeasible:     # the rounding of largest margin still helps a phase 1
        return Rounded("infeasible", sched, power, rate, margin, ts.margin_bps_hz, frac.size,
                       ts.proof_message())
    if margin >= 0:
        return Rounded("ok", sched, power, rate, margin, ts.margin_bps_hz, frac.size,
                       f"binary margin {margin:.3g} bit/s/Hz (relaxation {ts.margin_bps_hz:.3g},"
                       f" {frac.size} split slots)")
    return Rounded("rounding failed", sched, power, rate, margin, ts.margin_bps_hz, frac.size,
                   f"the time-sharing relaxation is feasible (margin {ts.margin_bps_hz:.3g} "
                   f"bit/s/Hz) but the best binary rounding misses a target by "
                   f"{-margin:.3g} bit/s/Hz ({frac.size} split slots)")


def _rounding_milp(opt: Options, frac: np.ndarray, pairs_n: np.ndarray, pairs_o: np.ndarray,
                   col_s: np.ndarray, col_o: np.ndarray, col_1: np.ndarray, col_2: np.ndarray,
                   time_limit_s: float) -> Any:
    """The rounding MILP (HiGHS): max t over column weights w (C), binaries z of the split
    slots' (slot, option) pairs and t; returns scipy's result (x = [w, z, t])."""
    N = opt.N
    act = opt.active
    C = col_s.size
    # binaries z for the (slot, option) pairs of the split slots
    zf = np.isin(pairs_n, frac)
    z_n, z_o = pairs_n[zf], pairs_o[zf]
    Z = z_n.size
    zid = {(int(n), int(o)): i for i, (n, o) in enumerate(zip(z_n, z_o, strict=True))}
    # rows: (1) fixed slots: sum of their columns <= 1; (2) split slots: columns of
    # (n, o) <= z[n, o]; (3) split slots: sum_o z <= 1; (4) users: t - avg rate <= -R_min
    rows, cols, vals, lo, hi = [], [], [], [], []
    r = 0
    fixed_slot = ~np.isin(col_s, frac)
    slot_row = {}
    for n in np.unique(col_s[fixed_slot]):
        slot_row[int(n)] = r
        r += 1
    lo += [-np.inf] * r
    hi += [1.0] * r
    ci = np.flatnonzero(fixed_slot)
    rows += [slot_row[int(n)] for n in col_s[ci]]
    cols += ci.tolist()
    vals += [1.0] * ci.size
    for i in np.flatnonzero(~fixed_slot):
        rows.append(r + zid[(int(col_s[i]), int(col_o[i]))])
        cols.append(int(i))
        vals.append(1.0)
    for j in range(Z):
        rows.append(r + j)
        cols.append(C + j)
        vals.append(-1.0)
    lo += [-np.inf] * Z
    hi += [0.0] * Z
    r += Z
    for n in frac:
        for j in np.flatnonzero(z_n == n):
            rows.append(r)
            cols.append(C + int(j))
            vals.append(1.0)
        r += 1
        lo.append(-np.inf)
        hi.append(1.0)
    # user rows scaled by N (sum of rates, not averages: better conditioned for HiGHS)
    um = _user_matrix(opt, col_o, col_1, col_2)[act].tocoo()
    rows += (r + um.row).tolist()
    cols += um.col.tolist()
    vals += (-N * um.data).tolist()
    for i in range(act.size):
        rows.append(r + i)
        cols.append(C + Z)
        vals.append(float(N))
    lo += [-np.inf] * act.size
    hi += (-N * opt.rmin[act]).tolist()
    r += act.size
    a_mat = sparse.csr_matrix((vals, (rows, cols)), shape=(r, C + Z + 1))
    t_hi = float(np.max(opt.rmin)) + float(np.log2(1.0 + np.max(opt.a)))
    c = np.zeros(C + Z + 1)
    c[-1] = -1.0
    integrality = np.zeros(C + Z + 1)
    integrality[C:C + Z] = 1
    bounds = optimize.Bounds(np.concatenate([np.zeros(C + Z), [-t_hi]]),
                             np.concatenate([np.ones(C + Z), [t_hi]]))
    cons = optimize.LinearConstraint(a_mat, lo, hi)
    res = optimize.milp(c, constraints=cons, integrality=integrality, bounds=bounds,
                        options={"time_limit": time_limit_s})
    if res.x is None:   # HiGHS rejects a solution at 1e-6 row violation: retry unpresolved
        res = optimize.milp(c, constraints=cons, integrality=integrality, bounds=bounds,
                            options={"time_limit": time_limit_s,
                                     "presolve": False})
    return res


def _design(scenario: Scenario, opt: Options, o_n: np.ndarray, on: np.ndarray,
            r1: np.ndarray, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Schedule, powers (W) and rates of per-slot options and rates inside their regions."""
    N, K = opt.N, opt.K
    n = np.arange(N)
    a = opt.a[n, o_n]
    noma = on & (opt.u2[o_n] >= 0)
    b = np.where(noma, opt.b[n, o_n], a)
    r2 = np.where(noma, r2, 0.0)
    r1 = np.where(on, r1, 0.0)
    p1, p2 = _RATES.slot_power_w(r1, r2, a, b)
    tot = p1 + p2
    # the combination lies in the convex region: total <= 1 up to round-off
    fix = 1.0 / np.maximum(tot, 1.0)
    p1, p2 = p1 * fix, p2 * fix
    # rates at the (possibly scaled) powers, recomputed exactly
    r1 = np.where(on, _RATES.direct_bps_hz(p1, a), 0.0)
    r2 = np.where(noma, _RATES.interfered_bps_hz(p2, p1, b), 0.0)
    sched = np.full((N, 2), -1, dtype=int)
    sched[on, 0] = opt.u1[o_n[on]]
    sched[on, 1] = np.where(noma[on], opt.u2[o_n[on]], opt.u1[o_n[on]])
    power = np.zeros((N, K))
    rate = np.zeros((N, K))
    power[n[on], sched[on, 0]] = p1[on] * scenario.p_peak_w
    rate[n[on], sched[on, 0]] = r1[on]
    power[n[noma], sched[noma, 1]] = p2[noma] * scenario.p_peak_w
    rate[n[noma], sched[noma, 1]] = r2[noma]
    return sched, power, rate


def _rounded_fail(scenario: Scenario, ts: TimeSharing, status: str, message: str,
                  frac: int) -> Rounded:
    N, K = scenario.N, scenario.K
    return Rounded(status, np.full((N, 2), -1, dtype=int), np.zeros((N, K)), np.zeros((N, K)),
                   -float("inf"), ts.margin_bps_hz, frac, message)


def binary_design(scenario: Scenario, gains: dict[str, ArrayLike], allow_noma: bool = True,
                  settings: TimeSharingSettings | None = None) -> tuple[TimeSharing, Rounded]:
    """:func:`relax` then :func:`round_binary`; returns both."""
    settings = settings or TimeSharingSettings()
    ts = relax(scenario, gains, allow_noma, settings)
    return ts, round_binary(scenario, ts, settings)

