"""The certificate: every constraint of a design rechecked from its arrays alone,
the Monte-Carlo outage and its exact binomial test. Imports no optimizer module.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "Certificate": "evaluation",
    "Check": "evaluation",
    "OutageReport": "evaluation",
    "certify": "evaluation",
    "served_mask": "evaluation",
}
_MODULES = ("evaluation",)

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
