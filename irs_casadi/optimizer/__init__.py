"""The optimizer (Sec. IV): gain providers, IPOPT helper, flight constraints,
subproblem 1 (``scheduling``), subproblem 2 (``trajectory``), Algorithm 3
(``alternating``) with its stopping rules and starts, phase 1 and the proofs of
infeasibility.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
}
_MODULES = ("alternating", "cell_gains", "direct", "feasibility", "gains", "initial_trajectory",
            "motion_bound", )

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
