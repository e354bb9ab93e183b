"""Results: the ``Result`` value (result.json), its summary and provenance.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "Result": "result",
    "load_result": "result",
    "versions": "result",
}
_MODULES = ("provenance", )

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
