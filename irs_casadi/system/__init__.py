"""The system model (Sec. II of the paper): scenario (Tables I, II), geometry,
channel, IRS phases (Theorem 1), outage-guaranteed gains, the NOMA rate model, the
rotary-wing flight power and the schedule value type.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "LN2": "noma",
    "ROLE_NAMES": "schedule",
    "ROLE_NSIC": "schedule",
    "ROLE_OMA": "schedule",
    "ROLE_SIC": "schedule",
    "RateModel": "noma",
    "Scenario": "scenario",
    "Schedule": "schedule",
    "ServedEntries": "schedule",
    "preset": "scenario",
    "read_toml": "scenario",
}
_MODULES = ("channel", "flight", "geometry", "noma", "outage", "phase", "scenario", )

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
