"""Geometry of Section II-A: distances and the angles of Fig. 2 (paper's convention).

All functions broadcast over leading dimensions: positions are arrays of shape
(..., 3) in metres. Angles follow the paper's figure, which uses absolute
coordinate differences (PAPER-NOTES 4); the steering vectors in ``channel`` and the
phase policy in ``phase`` use the same convention, so Theorem 1 is exact.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def distance_m(a_m: ArrayLike, b_m: ArrayLike) -> np.ndarray:
    """Euclidean distance ||a - b||, shape broadcast(a, b)[:-1], metres."""
    d = np.asarray(a_m, dtype=float) - np.asarray(b_m, dtype=float)
    return np.sqrt(np.sum(d * d, axis=-1))


def elevation_rad(t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Elevation angle theta_k^AG = arcsin((z - z_k) / d_k^AG) from the UAV to a user (rad).

    Paper: eq. after ``kappa_k_AG``. Shape broadcast(t, user)[:-1].
    """
    t = np.asarray(t_m, dtype=float)
    u = np.asarray(user_m, dtype=float)
    d = distance_m(t, u)
    return np.arcsin(np.clip((t[..., 2] - u[..., 2]) / d, -1.0, 1.0))


def upa_direction(irs_m: ArrayLike, p_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Spatial frequencies (u_x, u_y) of the IRS array towards point ``p`` (paper's angles).

    u_x = sin(theta) cos(xi), u_y = sin(theta) sin(xi) with
    sin(theta) = |z_p - z_R| / d, sin(xi) = |x_R - x_p| / rho, cos(xi) = |y_R - y_p| / rho,
    rho the horizontal distance (Fig. 2; for the UAV these are theta^RA, xi^RA, for a
    user theta_k^RG, xi_k^RG). Directly above/below the IRS (rho = 0), u = (0, 0)
    when also d = 0 and sin(theta) otherwise times an undefined xi, which we set to 0.

    Returns two arrays of shape broadcast(irs, p)[:-1] (dimensionless).
    """
    r = np.asarray(irs_m, dtype=float)
    p = np.asarray(p_m, dtype=float)
    dx = np.abs(r[..., 0] - p[..., 0])
    dy = np.abs(r[..., 1] - p[..., 1])
    dz = np.abs(p[..., 2] - r[..., 2])
    rho = np.sqrt(dx * dx + dy * dy)
    d = np.sqrt(rho * rho + dz * dz)
    with np.errstate(invalid="ignore", divide="ignore"):
        sin_theta = np.where(d > 0, dz / np.where(d > 0, d, 1.0), 0.0)
        cos_xi = np.where(rho > 0, dy / np.where(rho > 0, rho, 1.0), 0.0)
        sin_xi = np.where(rho > 0, dx / np.where(rho > 0, rho, 1.0), 0.0)
    return sin_theta * cos_xi, sin_theta * sin_xi
