"""Foundation shared by every layer: units, validation, the NumPy/CasADi backend,
errors, vocabulary, Ctrl-C handling, atomic writes and the lazy surfaces.
"""

from __future__ import annotations

from .lazy import lazy_surface

_NAMES = {
    "lazy_surface": "lazy",
    "atomic_write": "storage",
    "atomic_write_json": "storage",
    "jsonable": "storage",
    "check_output_folder": "storage",
    "check_replaceable": "storage",
    "ExitStatus": "errors",
    "ArgumentParser": "errors",
    "OptimizationError": "errors",
    "InfeasibleError": "errors",
    "NoFeasibleDesignError": "errors",
    "SolverFailureError": "errors",
    "CertificateError": "errors",
}
_MODULES = ("backend", "closed_stdout", "errors", "interrupt", "native_output", "units",
            "validation", "vocabulary")

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
