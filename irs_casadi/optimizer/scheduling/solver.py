"""IPOPT set-up of subproblem 1: options, statuses and the explicit model cache.

Built on ``irs_casadi.ipopt``. The cache holds built Opti models keyed on their
structure and nothing else: every caller sets all initial values (primal and dual)
before it solves, so a result never depends on which problem used a model before.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from .. import ipopt
from .settings import SchedulingSettings

#: IPOPT statuses that prove (locally) that the constraints cannot hold.
INFEASIBLE_STATUSES = frozenset({"Infeasible_Problem_Detected"})

#: Built Opti models of subproblem 1 (power re-solve and SCA), keyed on structure.
MODEL_CACHE = ipopt.ModelCache(maxsize=4)


#: IPOPT step rules of the SCA model (not tolerances, not stopping rules): the
#: multipliers of the constraints take the step of the bound multipliers
#: (``alpha_for_y``; IPOPT's default is the primal step) and the barrier parameter is
#: updated adaptively. The default run's three SCA solves 101 -> 62 IPOPT iterations,
#: the returned designs identical (docs/performance.md, issue 19).
SCA_STEP_OPTIONS: dict[str, Any] = {"alpha_for_y": "bound-mult", "mu_strategy": "adaptive"}


def options(settings: SchedulingSettings, warm: bool,
            extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """IPOPT options of a subproblem-1 model (``warm``: the warm-start set; ``extra``
    added last)."""
    # iterates strictly inside the variable bounds: the logs stay defined
    opts: dict[str, Any] = {"bound_relax_factor": 0.0}
    opts.update(extra or {})
    return settings.options(print_level=int(settings.ipopt_print_level), warm=warm,
                            extra=opts)


def attach(opti: ca.Opti, settings: SchedulingSettings, warm: bool,
           extra: dict[str, Any] | None = None) -> None:
    """Attach IPOPT with :func:`options` to ``opti``."""
    ipopt.use_ipopt(opti, options(settings, warm, extra))


def solver_key(settings: SchedulingSettings) -> tuple:
    """The settings that change a built model (part of every cache key)."""
    return (settings.ipopt_max_iter, settings.ipopt_tol, settings.ipopt_print_level,
            settings.linear_solver, settings.hsllib)


def solve(opti: ca.Opti) -> ipopt.SolveOutcome:
    """``ipopt.solve_opti`` with ``solve_limited``: iteration limits give a status, other
    IPOPT failures too (never hidden); Ctrl-C is re-raised after the solve."""
    return ipopt.solve_opti(opti, limited=True)
