"""The certificate: every constraint of a design rechecked from its arrays alone,
the Monte-Carlo outage and its exact binomial test. Imports no optimizer module.

Modules, in import order: ``report`` (Check, Certificate, the checker), ``montecarlo``
(decoding thresholds, Monte-Carlo and analytic outage), ``binomial_test`` (the outage
test), ``evaluation`` (``certify`` and its checks).
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "Certificate": "report",
    "Check": "report",
    "OutageReport": "montecarlo",
    "certify": "evaluation",
    "objective_w": "evaluation",
    "outage_analytic": "montecarlo",
    "outage_monte_carlo": "montecarlo",
}
_MODULES = ("binomial_test", "evaluation")

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
