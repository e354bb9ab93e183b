"""Users with identical gains (e.g. at the same position) in subproblem 1.

Two active users whose gain columns are equal in every role and slot are
interchangeable: relabelling them maps each option to one with the same gains, so
every slot's Lagrangian ties (or nearly ties, at prices that differ by rounding)
between the relabelled options. The hard argmin then gives every tied slot to the
same user and starves the other, and the repair and the local search spend thousands
of exact evaluations to undo it (issue 18 item 12: 10x the work of users 1 m apart).

:func:`balance_choice` relabels, slot by slot, the users of each class of
interchangeable users so that the slot's rates go to the users of the class that
still need the most rate (their target N R_min minus what the slots before gave
them). Schedules without such users are returned unchanged.
"""

from __future__ import annotations

import numpy as np

from .problem import Problem


def equivalent_users(prob: Problem) -> list[np.ndarray]:
    """Classes (>= 2 users, sorted) of active users with identical gains in every role."""
    active = np.flatnonzero(prob.rmin > 0)
    cols = np.concatenate([prob.gam_sic[:, active], prob.gam_nsic[:, active],
                           prob.gam_oma[:, active]], axis=0).T        # (n_active, 3N)
    _, label = np.unique(cols, axis=0, return_inverse=True)
    label = np.asarray(label).ravel()
    classes = [active[label == c] for c in np.unique(label)]
    return [c for c in classes if c.size > 1]


def balance_choice(prob: Problem, choice: np.ndarray, r1: np.ndarray,
                   r2: np.ndarray) -> np.ndarray:
    """Relabel interchangeable users in a schedule so their rates are balanced.

    Parameters
    ----------
    choice : (N,) option per slot, -1 idle (``Problem.choice``).
    r1, r2 : (N, n_opt) rates (bit/s/Hz) of the SIC-or-OMA and non-SIC user of every
        option (the dual heuristic's responses); identical for relabelled options.

    Returns
    -------
    (N,) the relabelled choice (the same slots served, with the same gains).
    """
    classes = equivalent_users(prob)
    if not classes or prob.n_opt == 0:
        return choice
    pairs = zip(prob.opt_u1.tolist(), prob.opt_u2.tolist(), strict=True)
    index = {pair: o for o, pair in enumerate(pairs)}
    need = prob.N * np.asarray(prob.rmin, dtype=float)
    out = choice.copy()
    for n in range(prob.N):
        o = int(out[n])
        if o < 0:
            continue
        users = [int(prob.opt_u1[o]), int(prob.opt_u2[o])]
        rates = [float(r1[n, o]), float(r2[n, o]) if users[1] >= 0 else 0.0]
        for cls in classes:
            roles = [i for i in (0, 1) if users[i] in cls]
            free = [int(k) for k in cls if int(k) not in users] + [users[i] for i in roles]
            for i in sorted(roles, key=lambda i: -rates[i]):   # larger rate: neediest user
                k = max(free, key=lambda k: (need[k], -k))
                free.remove(k)
                users[i] = k
        out[n] = index[(users[0], users[1])]
        need[users[0]] -= rates[0]
        if users[1] >= 0:
            need[users[1]] -= rates[1]
    return out
