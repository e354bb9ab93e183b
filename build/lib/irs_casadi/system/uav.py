"""Rotary-wing UAV parameters (Table I of the paper) as a frozen, validated dataclass."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from .field_checks import positive, reject_unknown


@dataclass(frozen=True)
class UavParams:
    """Rotary-wing UAV parameters (Table I of the paper, SI units)."""

    def __new__(cls, *args: Any, **kwargs: Any) -> UavParams:
        reject_unknown(cls, kwargs, prefix="uav.")
        return super().__new__(cls)

    weight_n: float = 20.0
    blade_angular_velocity_radps: float = 300.0
    rotor_radius_m: float = 0.4
    air_density_kgpm3: float = 1.225
    rotor_solidity: float = 0.05
    rotor_disc_area_m2: float = 0.503
    induced_velocity_mps: float = 4.03
    fuselage_drag_ratio: float = 0.3
    blade_profile_power_w: float = 79.86
    induced_power_w: float = 88.63

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, positive(f"uav.{f.name}", getattr(self, f.name)))

    @property
    def tip_speed_mps(self) -> float:
        """Rotor blade tip speed Omega * r (m/s)."""
        return self.blade_angular_velocity_radps * self.rotor_radius_m

    @property
    def parasite_coeff(self) -> float:
        """0.5 d0 rho s A_r (W / (m/s)^3), the coefficient of V^3."""
        return (0.5 * self.fuselage_drag_ratio * self.air_density_kgpm3
                * self.rotor_solidity * self.rotor_disc_area_m2)
