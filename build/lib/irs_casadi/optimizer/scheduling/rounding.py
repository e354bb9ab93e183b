"""Rounding of the SCA's relaxed schedule to a binary one, and its exact power.

``rounding="argmax"``: each slot takes its largest s, idle if that is below
``idle_threshold``; a rounded schedule that misses the targets is repaired
(``search.repair``), then its powers are re-solved exactly (``power``). If that
fails the idle slots are un-rounded (threshold 0) and the same is tried again.
Further rounding rules go here, next to ``ROUNDING_RULES`` in ``settings``.
"""

from __future__ import annotations

import numpy as np

from irs_casadi.common import vocabulary as vocab

from .dual import DualSolution
from .power import PowerSolution, solve_schedule_power
from .problem import Problem
from .sca import ScaRun
from .search import max_repair_moves, repair
from .settings import SchedulingSettings

#: s below this never counts as a served option, whatever ``idle_threshold``.
S_FLOOR = 1e-6


def dense_s(prob: Problem, run: ScaRun) -> np.ndarray:
    """The SCA's s as a dense (N, n_opt) table (0 for options outside the model)."""
    s_dense = np.zeros((prob.N, prob.n_opt))
    s_dense[run.col_slot, run.col_opt] = run.s
    return s_dense


def round_argmax(prob: Problem, run: ScaRun, dual: DualSolution,
                 settings: SchedulingSettings, p_unit: float) -> PowerSolution:
    """Argmax rounding, repair and the exact power re-solve (see the module docstring).

    Returns the first solved allocation, or the last attempt (status "infeasible" when
    no rounding could be repaired, "solver_failure" when IPOPT failed).
    """
    s_dense = dense_s(prob, run)
    n = np.arange(prob.N)
    best = s_dense.argmax(axis=1)
    smax = s_dense[n, best]
    lam_m = dual.lam * dual.p_unit_w / p_unit
    ps = None
    for thr in dict.fromkeys((settings.idle_threshold, 0.0)):   # then un-round idle slots
        choice, _ = repair(prob, np.where(smax >= max(thr, S_FLOOR), best, -1), dual,
                           max_repair_moves(prob))
        if choice is None:
            continue
        ps = solve_schedule_power(prob, prob.schedule(choice), settings, p_unit, lam0=lam_m)
        if ps.status == vocab.SOLVED:
            break
    if ps is None:
        z = np.zeros((prob.N, prob.K))
        ps = PowerSolution(vocab.INFEASIBLE, "rounding and repair found no feasible schedule",
                           np.full((prob.N, 2), -1), z, z.copy(), float("nan"))
    return ps
