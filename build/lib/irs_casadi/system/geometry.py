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
    """Euclidean distance ||a - b||.

    Parameters
    ----------
    a_m, b_m : arrays (..., 3), metres (broadcast against each other).

    Returns
    -------
    array of shape broadcast(a, b)[:-1], metres.
    """
    d = np.asarray(a_m, dtype=float) - np.asarray(b_m, dtype=float)
    return np.sqrt(np.sum(d * d, axis=-1))


def elevation_rad(t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Elevation angle theta_k^AG = arcsin((z - z_k) / d_k^AG) from the UAV to a user.

    Paper: the equation after ``kappa_k_AG`` (there ``arcsin(z / d)``: ground users,
    z_k = 0). At d = 0 (UAV at the user) the limit from above, pi/2, is returned.

    Parameters
    ----------
    t_m : array (..., 3), UAV positions, metres.
    user_m : array (..., 3), user positions, metres.

    Returns
    -------
    array of shape broadcast(t, user)[:-1], radians in [-pi/2, pi/2].
    """
    t = np.asarray(t_m, dtype=float)
    u = np.asarray(user_m, dtype=float)
    d = distance_m(t, u)
    dz = t[..., 2] - u[..., 2]
    ratio = np.where(d > 0, dz / np.where(d > 0, d, 1.0), 1.0)
    return np.arcsin(np.clip(ratio, -1.0, 1.0))


def upa_direction(irs_m: ArrayLike, p_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Spatial frequencies (u_x, u_y) of the IRS array towards point ``p`` (paper's angles).

    u_x = sin(theta) cos(xi), u_y = sin(theta) sin(xi) with
    sin(theta) = |z_p - z_R| / d, sin(xi) = |x_R - x_p| / rho, cos(xi) = |y_R - y_p| / rho,
    rho the horizontal and d the 3-D distance (Fig. 2; for the UAV these are
    theta^RA, xi^RA, for a user theta_k^RG, xi_k^RG).

    Edge cases: directly above/below the IRS (rho = 0) xi is undefined; we take
    xi = 0 (cos xi = 1, sin xi = 0), the limit along the line x = x_R, so
    u = (sin theta, 0) = (1, 0) there. At p = l_R (d = 0), u = (0, 0). Both the
    channel and the phase policy call this function, so any choice keeps Theorem 1 exact.

    Parameters
    ----------
    irs_m : array (..., 3), IRS position l_R, metres.
    p_m : array (..., 3), the other end (UAV or user), metres.

    Returns
    -------
    (u_x, u_y): two arrays of shape broadcast(irs, p)[:-1] (dimensionless).
    """
    r = np.asarray(irs_m, dtype=float)
    p = np.asarray(p_m, dtype=float)
    dx = np.abs(r[..., 0] - p[..., 0])
    dy = np.abs(r[..., 1] - p[..., 1])
    dz = np.abs(p[..., 2] - r[..., 2])
    rho = np.sqrt(dx * dx + dy * dy)
    d = np.sqrt(rho * rho + dz * dz)
    sin_theta = np.where(d > 0, dz / np.where(d > 0, d, 1.0), 0.0)
    cos_xi = np.where(rho > 0, dy / np.where(rho > 0, rho, 1.0), 1.0)
    sin_xi = np.where(rho > 0, dx / np.where(rho > 0, rho, 1.0), 0.0)
    return sin_theta * cos_xi, sin_theta * sin_xi
