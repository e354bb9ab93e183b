"""Schedule repair and local search of subproblem 1 (exact screening by the dual).

:func:`repair` makes a schedule feasible before any IPOPT solve (IPOPT is never asked
to prove infeasibility, which it does poorly); :func:`local_search` improves a
schedule by one-slot changes and two-slot swaps when the certified gap to the dual
bound is large. Both work on per-slot option indices (``Problem.choice``).
"""

from __future__ import annotations

import numpy as np

from .dual import DualSolution, fixed_value, responses
from .problem import UNIT_RATES, Problem


def max_repair_moves(prob: Problem) -> int:
    """The move budget of :func:`repair`."""
    return max(4 * prob.K, prob.N // 4)


def repair(prob: Problem, choice: np.ndarray, dual: DualSolution,
            max_moves: int) -> tuple[np.ndarray | None, int]:
    """Make a schedule feasible by giving deficient users more slots.

    While the exact check (:func:`fixed_value`) reports a deficient user k, move the
    (slot, option) that serves k with the smallest Lagrangian increase per unit of
    peak capacity it adds for k (an idle slot, or an option that keeps the slot's
    current user as NOMA partner, is typically cheapest). Needed when peak power
    binds: rounding a time-sharing solution then loses rate that no power can
    restore. Returns (choice or None, moves).
    """
    pu = dual.p_unit_w
    xp = prob.p_peak_w / pu
    cap1 = UNIT_RATES.peak_capacity_bps_hz(pu * prob.gam_a, xp)      # (N, n_opt)
    cap2 = np.where(prob.opt_u2[None, :] >= 0,
                    UNIT_RATES.peak_capacity_bps_hz(pu * prob.gam_b, xp), 0.0)
    lagr = np.concatenate([np.zeros((prob.N, 1)), dual.lagr], axis=1)   # idle first
    n = np.arange(prob.N)
    choice = choice.copy()
    lam = dual.lam.copy()
    for move in range(max_moves + 1):
        val, lam, deficient = fixed_value(prob, choice, pu, lam)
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
        score = np.full(gain.shape, np.inf)     # cost per unit of rate gained
        np.divide(np.maximum(cost, 0.0), gain, out=score, where=gain > 1e-12)
        flat = int(np.argmin(score))
        if not np.isfinite(score.flat[flat]):
            break
        choice[flat // prob.n_opt] = flat % prob.n_opt
    return None, max_moves


def local_search(prob: Problem, choice: np.ndarray, dual: DualSolution,
                  budget: int) -> tuple[np.ndarray, int, int]:
    """Local search over binary schedules: one-slot changes and two-slot swaps.

    Exact screening: with lambda* the current schedule's optimal prices, a schedule
    that changes some slots has optimal value >= current + Delta / N, where Delta is
    the change of the slots' Lagrangians P - lambda* . r (weak duality). So only
    moves with Delta < 0 can improve; they are evaluated exactly
    (:func:`fixed_value`) from the most negative Delta on, the first improvement is
    taken, and the Lagrangian table is rebuilt. Swaps matter for OMA: giving a slot to
    another user breaks the first user's target unless it gets a slot back. Stops when
    no candidate improves or after ``budget`` evaluations. Returns (choice, evals, moves).
    """
    pu = dual.p_unit_w
    cur, lam, _ = fixed_value(prob, choice, pu, dual.lam.copy())
    n = np.arange(prob.N)
    margin = np.sort(np.concatenate([np.zeros((prob.N, 1)), dual.lagr], axis=1), axis=1)
    swap_slots = np.argsort(margin[:, 1] - margin[:, 0], kind="stable")[:400]
    evals = moves = 0
    while evals < budget and np.isfinite(cur):
        table = np.concatenate([np.zeros((prob.N, 1)), responses(prob, lam, pu)[3]], axis=1)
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
            val, lam_t, _ = fixed_value(prob, trial, pu, lam)
            evals += 1
            if val < cur * (1.0 - 1e-9):
                choice, cur, lam = trial, val, lam_t
                moves += 1
                accepted = True
                break
        if not accepted:
            break
    return choice, evals, moves

