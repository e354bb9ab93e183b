"""Workflows: the schemes of Sec. V as configurations of one pipeline, the run options,
the ``optimize`` API, multistart, sweeps, regression and the resource check.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "OptimizationError": "api",
    "InfeasibleError": "api",
    "NoFeasibleDesignError": "api",
    "SolverFailureError": "api",
    "CertificateError": "api",
    "ExitStatus": "api",
    "optimize": "api",
    "run_options": "options",
    "round_robin_oma": "schemes",
}
_MODULES = ("options", "resources", "schemes", )

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
