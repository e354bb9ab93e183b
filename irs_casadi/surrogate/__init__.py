"""The outage-guaranteed gain surrogate (Sec. IV-A): the ReLU network, its label
generator, the artefact on disk (weights, scaling, input box, sidecar) and training.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "ReluNetwork": "network",
    "stack_inputs": "network",
}
_MODULES = ("artefact", )

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
