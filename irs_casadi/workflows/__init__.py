"""Workflows: the schemes of Sec. V as configurations of one pipeline, the run options,
the ``optimize`` API, multistart, the executor of independent runs, sweeps (cached,
resumable), regression against stored results and the resource check.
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
    "with_prefix": "api",
    "feasibility_bracket": "frontier",
    "FeasibilityBracket": "frontier",
    "run_options": "options",
    "round_robin_oma": "schemes",
    "RunSpec": "sweep_spec",
    "grid_specs": "sweep_spec",
    "preset_overrides": "sweep_spec",
    "specs_from_toml": "sweep_spec",
    "validate_specs": "sweep_spec",
    "RunRecord": "sweeps",
    "load_record": "sweeps",
    "run_spec": "sweeps",
    "run_chain": "sweeps",
    "run_sweep": "sweeps",
    "code_fingerprint": "fingerprint",
}
_MODULES = ("continuation", "executor", "fingerprint", "frontier", "multistart", "options",
            "out_lock", "regression", "resources", "schemes", "sweep_spec", "sweeps")

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
