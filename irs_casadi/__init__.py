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

from irs_casadi.common import lazy_surface

__version__ = "0.1.0"

#: The layers, lowest first: a subpackage imports only from its own layer and the ones
#: before it; the modules directly in ``irs_casadi/`` (the command lines and this
#: surface) stand above them all. ``tests/test_architecture.py`` holds the code to it.
LAYERS = ("common", "system", "surrogate", "optimizer", "figures", "results",
          "certificate", "workflows")

#: top-level name -> the layer whose surface defines it (imported on first use)
_NAMES = {
    "optimize": "workflows",
    "OptimizationError": "workflows",
    "Scenario": "system",
    "preset": "system",
    "Result": "results",
    "load_result": "results",
    "certify": "certificate",
}

__getattr__, _dir, _public = lazy_surface(__name__, _NAMES)
__all__ = [*_public, "LAYERS", "__version__"]


def __dir__() -> list[str]:
    return sorted({*globals(), *_NAMES})
