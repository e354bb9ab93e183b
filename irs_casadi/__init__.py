"""irs-casadi: IRS-assisted UAV-NOMA resource allocation and 3D trajectory design.

The package is layered (``LAYERS``, lowest first), following the paper's sections:

- ``common``       units, backend, validation, errors, vocabulary, Ctrl-C, storage
- ``system``       Sec. II and Tables I/II: scenario, geometry, channel, NOMA, flight,
                   IRS phases (Theorem 1), outage-guaranteed gains
- ``surrogate``    Sec. IV-A: the ReLU network approximation of the gains
- ``optimizer``    Sec. IV-B..D: subproblems 1 and 2 (Algorithms 1, 2), Algorithm 3
- ``figures``      plotting
- ``results``      the saved ``Result``, summaries, provenance
- ``certificate``  the independent certificate and Monte-Carlo outage evaluator
- ``workflows``    Sec. V schemes, run options, ``optimize``, multistart, sweeps,
                   regression

The modules directly in ``irs_casadi/`` are the command lines (``solve``, ``verify``,
``train``, ``sweep``, ``regression``, ``cli``).

The names most users need are available at the top level (imported on first use, so
``import irs_casadi`` stays instant and never imports the optimizer, let alone torch):

>>> import irs_casadi as ic
>>> r = ic.optimize(ic.Scenario(N=100))   # doctest: +SKIP
>>> print(r.summary())                     # doctest: +SKIP

``optimize`` (``irs_casadi.workflows``), ``Scenario``, ``preset``
(``irs_casadi.system``), ``Result``, ``load_result`` (``irs_casadi.results``),
``certify`` (``irs_casadi.certificate``), the errors ``optimize`` raises
(``OptimizationError`` and its subclasses ``InfeasibleError``, ``NoFeasibleDesignError``,
``SolverFailureError``, ``CertificateError``) and the command lines' ``ExitStatus``
(``irs_casadi.common``).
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
    "feasibility_bracket": "workflows",
    "FeasibilityBracket": "workflows",
    "OptimizationError": "common",
    "InfeasibleError": "common",
    "NoFeasibleDesignError": "common",
    "SolverFailureError": "common",
    "CertificateError": "common",
    "ExitStatus": "common",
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
