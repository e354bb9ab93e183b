"""Outage-guaranteed effective channel gains (Sec. IV-A, eqs. ``c5outage``-``marcum_q_function_3``).

For h ~ CN(mu, s2) (s2 the total variance of the scattered part), |h|^2 / (s2/2) is
noncentral chi-square with 2 degrees of freedom and noncentrality 2|mu|^2/s2, so the
largest gain f with P(|h|^2 < f) <= eps is

    f = (s2 / 2) * ncx2.ppf(eps, 2, 2 |mu|^2 / s2)        (PAPER-NOTES 1).

Roles (who the IRS is aligned to, Theorem 1):

- ``"sic"`` / ``"oma"``: the IRS is aligned to this user, |mu| = a_d + M a_r.
  One distribution serves both SIC stages, so f^SIC = min(f^I, f^II) = F^-1(eps_sic)
  (PAPER-NOTES 6).
- ``"nsic"``: the IRS is aligned to the partner. ``nsic_mean="worst"`` (default) uses
  |mu| >= a_d - M a_r, valid for every partner, so the outage guarantee holds; the
  paper's reading (``"paper"``) uses a_d + a_r (PAPER-NOTES 3).
- ``"pcsi"``: perfect CSI, all links pure LoS, no outage (baseline PCSI). With
  ``scenario.perfect_csi`` every role maps to its pure-LoS counterpart.

Variance: beta0/A_k + M beta0^2/B_k (``irs_variance="m"``, PAPER-NOTES 2) or the
paper's M^2 (``"m2"``). ``use_irs=False`` drops the reflected link (baseline NI).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from irs_casadi import channel, geometry
from irs_casadi.scenario import Scenario

ROLES = ("sic", "nsic", "oma", "pcsi")


def gain_from_stats(mean_abs: ArrayLike, var: ArrayLike, eps: float) -> np.ndarray:
    """Outage-guaranteed gain f with P(|h|^2 < f) = eps for h ~ CN(mu, var).

    Parameters
    ----------
    mean_abs : array, |mu| (linear amplitude).
    var : array, total variance s2 of the scattered part (> 0).
    eps : outage probability in (0, 1).

    Returns
    -------
    array of f (linear power gain), same shape as the broadcast inputs.
    """
    mu = np.asarray(mean_abs, dtype=float)
    s2 = np.asarray(var, dtype=float)
    nc = 2.0 * mu * mu / s2
    q = np.empty(np.broadcast(mu, s2).shape)
    nc = np.broadcast_to(nc, q.shape)
    zero = nc <= 0.0
    q[zero] = -2.0 * np.log1p(-eps)           # central chi-square, 2 dof
    if np.any(~zero):
        q[~zero] = stats.ncx2.ppf(eps, 2.0, nc[~zero])
    return 0.5 * np.broadcast_to(s2, q.shape) * q


def effective_stats(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                    role: str) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form (|mu|, s2) of the effective channel of a user in a role.

    Parameters
    ----------
    t_m : array (B, 3), UAV positions (m).
    user_m : array (B, 3) or (3,), user positions (m).
    role : "sic", "oma" (IRS aligned to this user) or "nsic" (aligned to the partner).

    Returns
    -------
    (mean_abs, var), arrays of shape (B,).
    """
    s = channel.link_stats(scenario, t_m, user_m)
    var = channel.effective_variance(scenario, t_m, user_m)
    if not scenario.use_irs:
        return s.direct_los_amp, var
    if role in ("sic", "oma"):
        mean = s.direct_los_amp + scenario.M * s.refl_los_amp
    elif role == "nsic":
        if scenario.nsic_mean == "worst":
            mean = np.maximum(s.direct_los_amp - scenario.M * s.refl_los_amp, 0.0)
        else:
            mean = s.direct_los_amp + s.refl_los_amp
    else:
        raise ValueError(f"role: must be 'sic', 'nsic' or 'oma', got {role!r}")
    return mean, var


def perfect_csi_gain(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                     role: str = "sic") -> np.ndarray:
    """Channel power gain of the pure-LoS model (baseline PCSI), shape (B,).

    Aligned roles: (a_d + M a_r)^2 with a_d = sqrt(beta0 d_AG^-alpha),
    a_r = beta0 sqrt(d_AR^-alpha_AR d_RG^-alpha_RG). ``"nsic"`` follows ``nsic_mean``.
    """
    t = np.asarray(t_m, dtype=float)
    u = np.asarray(user_m, dtype=float)
    t, u = np.broadcast_arrays(t, u)
    d_ag = geometry.distance_m(t, u)
    a_d = np.sqrt(scenario.beta0 / d_ag**scenario.alpha_ag)
    if not scenario.use_irs:
        return a_d**2
    d_ar = geometry.distance_m(t, scenario.irs)
    d_rg = geometry.distance_m(u, scenario.irs)
    a_r = np.sqrt(scenario.beta0**2 / (d_ar**scenario.alpha_ar * d_rg**scenario.alpha_rg))
    if role in ("sic", "oma", "pcsi"):
        return (a_d + scenario.M * a_r) ** 2
    if role == "nsic":
        if scenario.nsic_mean == "worst":
            return np.maximum(a_d - scenario.M * a_r, 0.0) ** 2
        return (a_d + a_r) ** 2
    raise ValueError(f"role: must be one of {ROLES}, got {role!r}")


def _user_positions(scenario: Scenario, user: int | ArrayLike) -> np.ndarray:
    if isinstance(user, (int, np.integer)):
        if not 0 <= int(user) < scenario.K:
            raise ValueError(f"user: index {user} out of range 0..{scenario.K - 1}")
        return scenario.users[int(user)]
    return np.asarray(user, dtype=float)


def guaranteed_gain(scenario: Scenario, t_m: ArrayLike, user: int | ArrayLike,
                    role: str) -> np.ndarray:
    """Exact outage-guaranteed effective gain f for UAV positions and a user.

    Parameters
    ----------
    scenario : the scenario (its switches select the model variant).
    t_m : array (B, 3) or (3,), UAV positions (m).
    user : a user index (0-based) or position(s) of shape (3,) or (B, 3) (m).
    role : "sic", "nsic", "oma" or "pcsi".

    Returns
    -------
    array (B,) of f (linear power gain, W/W).
    """
    if role not in ROLES:
        raise ValueError(f"role: must be one of {ROLES}, got {role!r}")
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = _user_positions(scenario, user)
    if role == "pcsi" or scenario.perfect_csi:
        return perfect_csi_gain(scenario, t, u, "sic" if role == "pcsi" else role)
    mean, var = effective_stats(scenario, t, u, role)
    return gain_from_stats(mean, var, scenario.eps(role))


def guaranteed_gain_and_grad(scenario: Scenario, t_m: ArrayLike, user: int | ArrayLike,
                             role: str, step_m: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
    """Exact gain f and its gradient with respect to the UAV position (central differences).

    Returns
    -------
    (f, grad): shapes (B,) and (B, 3) (W/W and W/W per metre).
    """
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = _user_positions(scenario, user)
    b = t.shape[0]
    shifts = np.concatenate([np.zeros((1, 3)), step_m * np.eye(3), -step_m * np.eye(3)])
    pts = (t[None, :, :] + shifts[:, None, :]).reshape(-1, 3)
    uu = np.broadcast_to(u, t.shape) if u.ndim == 2 else u
    uu = np.tile(np.broadcast_to(uu, t.shape), (7, 1))
    f_all = guaranteed_gain(scenario, pts, uu, role).reshape(7, b)
    grad = (f_all[1:4] - f_all[4:7]).T / (2.0 * step_m)
    return f_all[0], grad
