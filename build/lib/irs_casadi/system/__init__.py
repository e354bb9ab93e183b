"""The system model (Sec. II of the paper): scenario (Tables I, II) and its presets,
geometry, channel, IRS phases (Theorem 1), outage-guaranteed gains, the NOMA rate
model, the rotary-wing flight power and the schedule value type.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "CALIBRATED_BANDWIDTH_HZ": "presets",
    "DB_RANGES": "scenario",
    "FLIGHT_MODELS": "scenario",
    "IRS_VARIANCE_MODELS": "scenario",
    "LN2": "noma",
    "NSIC_MEAN_MODELS": "scenario",
    "PAPER_USERS_K10_XY_M": "presets",
    "PRESETS": "presets",
    "ROLE_NAMES": "schedule",
    "ROLE_NSIC": "schedule",
    "ROLE_OMA": "schedule",
    "ROLE_SIC": "schedule",
    "RateModel": "noma",
    "Scenario": "scenario",
    "Schedule": "schedule",
    "ServedEntries": "schedule",
    "UavParams": "uav",
    "dumps_toml": "toml_io",
    "paper_users_k": "presets",
    "parse_value": "toml_io",
    "preset": "scenario",
    "read_toml": "toml_io",
}
_MODULES = ("channel", "flight", "geometry", "noma", "outage", "phase", "scenario")

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
