"""irs-casadi: IRS-assisted UAV-NOMA resource allocation and 3D trajectory design.

The package layout follows the paper's section headings:

- ``scenario``                  Tables I and II (system parameters)
- ``geometry``, ``channel``     Sec. II-A/B (distances, angles, Rician channels)
- ``noma``                      Sec. II-C (NOMA rates and decoding thresholds)
- ``flight``                    Sec. II-D (rotary-wing flight power)
- ``phase``                     Sec. IV-A, Theorem 1 (IRS phase policy)
- ``outage``                    Sec. IV-A (outage-guaranteed effective gains)
- ``surrogate``                 Sec. IV-A (ReLU network approximation)
- ``scheduling``                Sec. IV-B, Algorithm 1 (subproblem 1)
- ``trajectory``                Sec. IV-C, Algorithm 2 (subproblem 2)
- ``alternating``               Sec. IV-D, Algorithm 3
- ``schemes``                   Sec. V (proposed scheme and baselines)
- ``evaluation``                certificate and Monte-Carlo outage evaluator
- ``api``                       ``optimize``: from a Scenario to a certified Result

The names most users need are available at the top level (imported on first use, so
``import irs_casadi`` stays instant and never imports the optimizer, let alone torch):

>>> import irs_casadi as ic
>>> r = ic.optimize(ic.Scenario(N=100))   # doctest: +SKIP
>>> print(r.summary())                     # doctest: +SKIP

``optimize``, ``OptimizationError`` (``irs_casadi.api``), ``Scenario``, ``preset``
(``irs_casadi.scenario``), ``Result``, ``load_result`` (``irs_casadi.result``) and
``certify`` (``irs_casadi.evaluation``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: top-level name -> (module, attribute), resolved lazily by ``__getattr__``
_EXPORTS: dict[str, tuple[str, str]] = {
    "optimize": ("irs_casadi.api", "optimize"),
    "OptimizationError": ("irs_casadi.api", "OptimizationError"),
    "Scenario": ("irs_casadi.scenario", "Scenario"),
    "preset": ("irs_casadi.scenario", "preset"),
    "Result": ("irs_casadi.result", "Result"),
    "load_result": ("irs_casadi.result", "load_result"),
    "certify": ("irs_casadi.evaluation", "certify"),
}

__all__ = ["OptimizationError", "Result", "Scenario", "__version__", "certify", "load_result",
           "optimize", "preset"]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time ``__getattr__`` imports them
    from irs_casadi.api import OptimizationError, optimize
    from irs_casadi.evaluation import certify
    from irs_casadi.result import Result, load_result
    from irs_casadi.scenario import Scenario, preset


def __getattr__(name: str) -> Any:
    try:
        module, attr = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'irs_casadi' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value   # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
