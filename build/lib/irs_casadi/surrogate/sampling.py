"""Training inputs and exact labels of the outage-guaranteed gain surrogates (Sec. IV-A).

Labels are u = 1/f with f the exact gain of ``outage.guaranteed_gain`` at q = [t; l_k]
(UAV position and user position, metres).

Sampling scheme (``SamplingSettings``), one mixture of four components:
- ``uniform``: UAV uniform in the trajectory box [tmin, tmax], user uniform in the
  service area [tmin_x, tmax_x] x [tmin_y, tmax_y] at ground level (z = 0);
- ``near_user``: user uniform, UAV horizontally within ``near_user_radius_m`` of it
  (offset r = R U^p, denser at the user for p > 0.5; clipped to the box), altitude
  z = zmin + (zmax - zmin) U^p' (p' = 1: uniform; larger: denser at the box floor):
  the region where the gain is large, where the optimizer flies when it serves a
  user, and where the bowl-shaped minimum of 1/f is hardest to fit;
- ``near_irs_user``: user within ``near_irs_radius_m`` of the IRS's ground point (where
  the reflected link matters: d_RG is small), UAV uniform;
- ``near_irs_uav``: user within ``near_irs_radius_m`` of the IRS's ground point and the
  UAV within ``near_irs_radius_m`` of the IRS horizontally.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.system import Scenario, outage

from .network import stack_inputs
from .roles import check_role


@dataclass(frozen=True)
class SamplingSettings:
    """Mixture weights and radii of the training-data sampler (see module docstring).

    Attributes
    ----------
    frac_uniform, frac_near_user, frac_near_irs_user, frac_near_irs_uav : mixture
        weights (>= 0, normalized by their sum, which must be > 0).
    near_user_radius_m : horizontal radius of the near-user disc (m, > 0).
    near_irs_radius_m : horizontal radius of the near-IRS discs (m, > 0).
    near_user_radial_power : near-user horizontal offset r = R U^p with U uniform in
        [0, 1] (p = 0.5: uniform on the disc; p = 1: uniform in r, denser at the user).
    near_user_altitude_power : near-user altitude z = zmin + (zmax - zmin) U^p
        (p = 1 uniform; p = 2 denser near the lowest altitude, the box floor, where the
        gain is largest and the function curves most).
    """

    frac_uniform: float = 0.4
    frac_near_user: float = 0.35
    frac_near_irs_user: float = 0.15
    frac_near_irs_uav: float = 0.10
    near_user_radius_m: float = 150.0
    near_irs_radius_m: float = 120.0
    near_user_radial_power: float = 0.75
    near_user_altitude_power: float = 1.0

    def __post_init__(self) -> None:
        for name in ("frac_uniform", "frac_near_user", "frac_near_irs_user", "frac_near_irs_uav"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")
        if self.fractions.sum() <= 0:
            raise ValueError("frac_uniform: the mixture weights must not all be zero")
        for name in ("near_user_radius_m", "near_irs_radius_m", "near_user_radial_power",
                     "near_user_altitude_power"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")

    @property
    def fractions(self) -> np.ndarray:
        """The four mixture weights as an array (4,) (not normalized)."""
        return np.array([self.frac_uniform, self.frac_near_user,
                         self.frac_near_irs_user, self.frac_near_irs_uav], dtype=float)

    def to_dict(self) -> dict[str, float]:
        """Plain dict for the sidecar."""
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


UNIFORM = SamplingSettings(frac_uniform=1.0, frac_near_user=0.0, frac_near_irs_user=0.0,
                           frac_near_irs_uav=0.0)


def input_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Valid input box of q = [t; l_k]: trajectory box x service area x {z = 0}.

    Returns
    -------
    (lo, hi): arrays (6,), metres.
    """
    lo = np.concatenate([scenario.tmin, [scenario.tmin[0], scenario.tmin[1], 0.0]])
    hi = np.concatenate([scenario.tmax, [scenario.tmax[0], scenario.tmax[1], 0.0]])
    return lo, hi


def _disc(rng: np.random.Generator, centre_xy: np.ndarray, radius_m: float,
          radial_power: float = 0.5) -> np.ndarray:
    """Points on discs around ``centre_xy`` (n, 2), r = R U^p (p = 0.5: uniform)."""
    n = centre_xy.shape[0]
    r = radius_m * rng.uniform(0.0, 1.0, n) ** radial_power
    a = rng.uniform(0.0, 2.0 * np.pi, n)
    return centre_xy + np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def sample_inputs(scenario: Scenario, n: int, rng: np.random.Generator,
                  settings: SamplingSettings | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Draw UAV and user positions from the sampling mixture (vectorized).

    Parameters
    ----------
    scenario : defines the trajectory box, service area and IRS position.
    n : number of samples (>= 1).
    rng : the only source of randomness.
    settings : mixture (default ``SamplingSettings()``).

    Returns
    -------
    (t_m, user_m): arrays (n, 3) and (n, 3), metres, inside ``input_box``.
    """
    if int(n) < 1:
        raise ValueError(f"n: need at least one sample, got {n!r}")
    n = int(n)
    settings = SamplingSettings() if settings is None else settings
    lo, hi = input_box(scenario)
    t = rng.uniform(lo[:3], hi[:3], (n, 3))
    user = np.zeros((n, 3))
    user[:, :2] = rng.uniform(lo[3:5], hi[3:5], (n, 2))
    p = settings.fractions / settings.fractions.sum()
    kind = rng.choice(4, size=n, p=p)
    irs_xy = np.broadcast_to(scenario.irs[:2], (n, 2))
    # users near the IRS (components 2 and 3)
    near_irs = kind >= 2
    user[near_irs, :2] = _disc(rng, irs_xy[near_irs], settings.near_irs_radius_m)
    # UAV near the user (component 1) or near the IRS (component 3)
    m1 = kind == 1
    t[m1, :2] = _disc(rng, user[m1, :2], settings.near_user_radius_m,
                      settings.near_user_radial_power)
    t[m1, 2] = lo[2] + (hi[2] - lo[2]) * rng.uniform(0.0, 1.0, int(m1.sum())) \
        ** settings.near_user_altitude_power
    m3 = kind == 3
    t[m3, :2] = _disc(rng, irs_xy[m3], settings.near_irs_radius_m)
    t[:, :2] = np.clip(t[:, :2], lo[:2], hi[:2])
    user[:, :2] = np.clip(user[:, :2], lo[3:5], hi[3:5])
    return t, user


def inv_gain_labels(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                    role: str) -> np.ndarray:
    """Exact labels u = 1/f of ``outage.guaranteed_gain``.

    Parameters
    ----------
    t_m : array (B, 3), UAV positions (m).
    user_m : array (B, 3) or (3,), user positions (m).
    role : "sic", "nsic" or "oma".

    Returns
    -------
    array (B,), u in 1/(W/W).
    """
    check_role(role)
    if scenario.perfect_csi:
        raise ValueError("perfect_csi: perfect-CSI gains are analytic; no surrogate is trained")
    f = outage.guaranteed_gain(scenario, t_m, np.asarray(user_m, dtype=float), role)
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"role: exact gains of {role!r} are not all positive and finite")
    return 1.0 / f


def generate_dataset(scenario: Scenario, role: str, n: int, rng: np.random.Generator,
                     settings: SamplingSettings | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and labels for training or testing.

    Returns
    -------
    (q, u): q of shape (n, 6) = [t; l_k] in metres, u of shape (n,) = 1/f in SI.
    """
    t, user = sample_inputs(scenario, n, rng, settings)
    return stack_inputs(t, user), inv_gain_labels(scenario, t, user, role)
