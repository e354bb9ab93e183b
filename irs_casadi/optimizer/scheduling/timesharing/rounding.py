"""Binary rounding of the time-sharing relaxation (a small MILP).

The LP's basic solution splits at most about K slots between different options;
:func:`round_binary` fixes the others and decides the split slots by a MILP (HiGHS)
that maximizes the binary margin, with the power split inside each option left
continuous (a convex combination of boundary points of one option is achievable in one
slot). :func:`binary_design` is the relaxation followed by the rounding.

Units: gains W/W, rates bit/s/Hz, powers W; inside, powers in units of P_peak.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize, sparse

from irs_casadi.common import native_output
from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario

from ..problem import UNIT_RATES
from .options import Options, boundary_rates, margin_bound, user_matrix
from .relaxation import TimeSharing, TimeSharingSettings, relax

_SPLIT_GRID = (0.0, 0.25, 0.5, 0.75, 1.0)   # extra NOMA boundary points in the rounding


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
        return _rounded_fail(scenario, ts, vocab.INFEASIBLE if ts.infeasible else "ok",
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
        return Rounded(vocab.INFEASIBLE, sched, power, rate, margin, ts.margin_bps_hz, frac.size,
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
    um = user_matrix(opt, col_o, col_1, col_2)[act].tocoo()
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
    t_hi = margin_bound(opt)
    c = np.zeros(C + Z + 1)
    c[-1] = -1.0
    integrality = np.zeros(C + Z + 1)
    integrality[C:C + Z] = 1
    bounds = optimize.Bounds(np.concatenate([np.zeros(C + Z), [-t_hi]]),
                             np.concatenate([np.ones(C + Z), [t_hi]]))
    cons = optimize.LinearConstraint(a_mat, lo, hi)
    with native_output.filtered_stdout():      # HiGHS's stray debug line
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
    p1, p2 = UNIT_RATES.slot_power_w(r1, r2, a, b)
    tot = p1 + p2
    # the combination lies in the convex region: total <= 1 up to round-off
    fix = 1.0 / np.maximum(tot, 1.0)
    p1, p2 = p1 * fix, p2 * fix
    # rates at the (possibly scaled) powers, recomputed exactly
    r1 = np.where(on, UNIT_RATES.direct_bps_hz(p1, a), 0.0)
    r2 = np.where(noma, UNIT_RATES.interfered_bps_hz(p2, p1, b), 0.0)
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

