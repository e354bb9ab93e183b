"""Infeasibility proofs of subproblem 1 (exact, cheap, before any solve).

A rate target is infeasible when even peak power in every slot, with time sharing
allowed, cannot reach it: for weights w >= 0 the largest achievable (1/N) sum_n
w . r[n] is closed form per slot (:func:`weighted_rate_bound`), and it bounds
w . (average rates) of every feasible allocation. A bound below w . R_min proves
infeasibility (each user alone, then jointly along given directions).
"""

from __future__ import annotations

import numpy as np

from .dual import option_prices, responses
from .problem import Problem


def weighted_rate_bound(prob: Problem, w: np.ndarray) -> float:
    """max over schedules and powers (time-sharing allowed) of (1/N) sum_n w . r[n].

    Every slot at peak power maximizes w . r over its options (closed form, with
    prices w times a huge factor so the power cost is negligible). An upper bound
    of w . (average rates) of any feasible allocation: if it is below w . R_min,
    the targets are infeasible.
    """
    big = 1e9 / max(float(np.max(w)), 1e-300)
    lam = big * np.asarray(w, dtype=float)
    r1, r2, _, _ = responses(prob, lam, prob.p_peak_w)
    lam1, lam2 = option_prices(prob, np.asarray(w, dtype=float))
    val = lam1[None, :] * r1 + lam2[None, :] * r2
    return float(np.maximum(val.max(axis=1), 0.0).mean())


def infeasibility(prob: Problem, extra_directions: list[np.ndarray] = ()) -> str | None:
    """A message naming the binding constraint if the rate targets are infeasible."""
    active = np.flatnonzero(prob.rmin > 0)
    if active.size == 0:
        return None
    if prob.n_opt == 0:
        return "no option can serve any user"
    for k in active:
        w = np.zeros(prob.K)
        w[k] = 1.0
        best = weighted_rate_bound(prob, w)
        if best < prob.rmin[k] * (1.0 - 1e-12):
            return (f"user {k}: R_min = {prob.rmin[k]:g} bit/s/Hz cannot be met even at peak "
                    f"power in every slot (max {best:.4g})")
    dirs = [np.where(prob.rmin > 0, 1.0 / np.where(prob.rmin > 0, prob.rmin, 1.0), 0.0)]
    dirs += [np.asarray(d, dtype=float) for d in extra_directions]
    for w in dirs:
        if not np.all(np.isfinite(w)) or np.max(w) <= 0:
            continue
        w = w / np.max(w)
        best = weighted_rate_bound(prob, w)
        need = float(w @ prob.rmin)
        if best < need * (1.0 - 1e-9):
            names = ", ".join(f"{k}: {w[k]:.3g}" for k in active if w[k] > 1e-3)
            return (f"users {[int(k) for k in active if w[k] > 1e-3]}: R_min = "
                    f"{np.round(prob.rmin[active], 4).tolist()} bit/s/Hz cannot be met jointly "
                    f"even at peak power in every slot (time-sharing bound: weighted average "
                    f"rate at most {best:.4g} < {need:.4g} required, weights {{{names}}})")
    return None

