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

``gain_with_phases`` gives the exact gain for any phases actually set (e.g. the non-SIC
user with its partner's phases); ``guaranteed_gain_and_grad`` differentiates f through
the implicit-function derivatives of the quantile (``gain_sensitivities``).
Monte-Carlo proofs of all of this against the full M-element channel: tests/test_outage.py.

The noncentral chi-square CDF and quantile are ``scipy.special.chndtr`` and
``chndtrix`` (``ncx2_cdf``, ``ncx2_ppf``), the functions ``scipy.stats.ncx2`` calls, so
the values are the same while ``scipy.stats`` (seconds to import) is never loaded.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

from irs_casadi.common import backend as _math
from irs_casadi.common import vocabulary as vocab

from . import channel, geometry
from .scenario import Scenario

ROLES = (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA, vocab.ROLE_PCSI)


def ncx2_cdf(x: ArrayLike, df: float, nc: ArrayLike) -> np.ndarray:
    """Noncentral chi-square CDF, equal to ``scipy.stats.ncx2.cdf(x, df, nc)``.

    ``special.chndtr`` for nc > 0, the central ``special.chdtr`` at nc = 0 (as
    ``scipy.stats`` does); 0 for x <= 0.

    Parameters
    ----------
    x : array, argument (>= 0; dimensionless).  df : degrees of freedom (> 0).
    nc : array, noncentrality (>= 0), broadcast against ``x``.
    """
    x, nc = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(nc, dtype=float))
    xp = np.maximum(x, 0.0)
    return np.where(nc > 0, special.chndtr(xp, df, np.where(nc > 0, nc, 1.0)),
                    special.chdtr(df, xp))


def ncx2_ppf(q: float, df: float, nc: ArrayLike) -> np.ndarray:
    """Noncentral chi-square quantile for nc > 0, equal to ``scipy.stats.ncx2.ppf``.

    Parameters
    ----------
    q : probability in (0, 1).  df : degrees of freedom (> 0).
    nc : array, noncentrality (> 0).
    """
    return special.chndtrix(q, df, np.asarray(nc, dtype=float))


def gain_from_stats(mean_abs: ArrayLike, var: ArrayLike, eps: float) -> np.ndarray:
    """Outage-guaranteed gain f with P(|h|^2 < f) = eps for h ~ CN(mu, var).

    f = (var / 2) ncx2.ppf(eps, 2, 2 |mu|^2 / var) (PAPER-NOTES 1); for mu = 0 the
    closed form -var ln(1 - eps) is used, and for var = 0 (a deterministic channel)
    the limit |mu|^2.

    Parameters
    ----------
    mean_abs : array, |mu| (linear amplitude, >= 0).
    var : array, total variance s2 of the scattered part (>= 0, W/W).
    eps : outage probability in (0, 1).

    Returns
    -------
    array of f (linear power gain, W/W), same shape as the broadcast inputs.
    """
    eps = float(eps)
    if not 0.0 < eps < 1.0:
        raise ValueError(f"eps: must lie in (0, 1), got {eps!r}")
    mu, s2 = np.broadcast_arrays(np.asarray(mean_abs, dtype=float),
                                 np.asarray(var, dtype=float))
    if np.any(s2 < 0) or np.any(mu < 0):
        raise ValueError("var: variances and mean magnitudes must be >= 0")
    f = np.empty(mu.shape)
    det = s2 <= 0.0
    f[det] = mu[det] ** 2
    ray = ~det & (mu <= 0.0)
    f[ray] = -s2[ray] * np.log1p(-eps)          # central chi-square, 2 dof
    ric = ~det & ~ray
    if np.any(ric):
        nc = 2.0 * mu[ric] ** 2 / s2[ric]
        f[ric] = 0.5 * s2[ric] * ncx2_ppf(eps, 2.0, nc)
    return f


def outage_probability(mean_abs: ArrayLike, var: ArrayLike, gain: ArrayLike) -> np.ndarray:
    """P(|h|^2 < gain) for h ~ CN(mu, var): the ncx2 CDF (inverse of ``gain_from_stats``).

    Parameters
    ----------
    mean_abs : array, |mu| (>= 0).
    var : array, total scattered variance (> 0, W/W).
    gain : array, threshold on |h|^2 (W/W).

    Returns
    -------
    array of probabilities, broadcast shape.
    """
    mu, s2, g = np.broadcast_arrays(np.asarray(mean_abs, dtype=float),
                                    np.asarray(var, dtype=float),
                                    np.asarray(gain, dtype=float))
    return ncx2_cdf(2.0 * g / s2, 2.0, 2.0 * mu * mu / s2)


def gain_with_phases(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                     phases_rad: ArrayLike | None, eps: float) -> np.ndarray:
    """Exact outage-guaranteed gain of a user for the IRS phases actually set.

    Uses the exact mean |E[h]| of ``channel.effective_mean`` (e.g. the non-SIC user
    with the phases of its SIC partner) and ``channel.effective_variance``.

    Parameters
    ----------
    t_m, user_m : arrays (B, 3) (or broadcastable), metres.
    phases_rad : array (B, M) or (M,) (rad), or None (all zero).
    eps : outage probability in (0, 1).

    Returns
    -------
    array (B,) of f (W/W).
    """
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    mean = np.abs(channel.effective_mean(scenario, t, user_m, phases_rad))
    var = channel.effective_variance(scenario, t, user_m)
    return gain_from_stats(mean, var, eps)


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
    if role not in channel.CHANNEL_ROLES:
        raise ValueError(f"role: must be 'sic', 'nsic' or 'oma', got {role!r}")
    # the one formula of (|mu|, s2), shared with the optimizer's CasADi gain
    return channel.role_stats(scenario, channel.link_stats(scenario, t_m, user_m), role)


def perfect_csi_gain(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                     role: str = vocab.ROLE_SIC) -> np.ndarray:
    """Channel power gain of the pure-LoS model (baseline PCSI), shape (B,)
    (:func:`perfect_csi_gain_at` of the positions' distances)."""
    t = np.asarray(t_m, dtype=float)
    u = np.asarray(user_m, dtype=float)
    t, u = np.broadcast_arrays(t, u)
    d_ar = geometry.distance_m(t, scenario.irs) if scenario.use_irs else 1.0
    d_rg = geometry.distance_m(u, scenario.irs) if scenario.use_irs else 1.0
    return perfect_csi_gain_at(scenario, geometry.distance_m(t, u), d_ar, d_rg, role)


def perfect_csi_gain_at(scenario: Scenario, d_ag_m: Any, d_ar_m: Any, d_rg_m: Any,
                        role: str = vocab.ROLE_SIC) -> Any:
    """Pure-LoS gain (baseline PCSI) from the distances: the one formula, NumPy arrays
    or CasADi expressions (``direct.gain_expr``).

    Aligned roles: (a_d + M a_r)^2 with a_d = sqrt(beta0 d_AG^-alpha),
    a_r = beta0 sqrt(d_AR^-alpha_AR d_RG^-alpha_RG). ``"nsic"`` follows ``nsic_mean``.
    """
    a_d = _math.sqrt(scenario.beta0 / d_ag_m**scenario.alpha_ag)
    if not scenario.use_irs:
        return a_d**2
    a_r = _math.sqrt(scenario.beta0**2 / (d_ar_m**scenario.alpha_ar * d_rg_m**scenario.alpha_rg))
    if role in (vocab.ROLE_SIC, vocab.ROLE_OMA, vocab.ROLE_PCSI):
        return (a_d + scenario.M * a_r) ** 2
    if role == vocab.ROLE_NSIC:
        if scenario.nsic_mean == "worst":
            return _math.fmax(a_d - scenario.M * a_r, 0.0) ** 2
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
    if role == vocab.ROLE_PCSI or scenario.perfect_csi:
        return perfect_csi_gain(scenario, t, u, vocab.ROLE_SIC if role == vocab.ROLE_PCSI else role)
    mean, var = effective_stats(scenario, t, u, role)
    return gain_from_stats(mean, var, scenario.eps(role))


def gain_sensitivities(mean_abs: ArrayLike, var: ArrayLike,
                       gain: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Partial derivatives of the exact gain f(|mu|, s2) (implicit function theorem).

    With F(x; lam) the ncx2 CDF (2 dof), x = 2f/s2, lam = 2|mu|^2/s2 and
    dF/dlam = -f_4(x; lam) (the 4-dof density), F(x; lam) = eps gives

        df/d|mu| = 2 R sqrt(f),   df/ds2 = f/s2 - R |mu| sqrt(f)/s2,

    with R = I_1(z)/I_0(z), z = 2 |mu| sqrt(f)/s2 (R = 0 at mu = 0: Rayleigh).

    Parameters
    ----------
    mean_abs : array, |mu| (>= 0).
    var : array, s2 (> 0, W/W).
    gain : array, f = ``gain_from_stats(mean_abs, var, eps)`` (W/W).

    Returns
    -------
    (df_dmean, df_dvar): arrays of the broadcast shape.
    """
    mu, s2, f = np.broadcast_arrays(np.asarray(mean_abs, dtype=float),
                                    np.asarray(var, dtype=float),
                                    np.asarray(gain, dtype=float))
    sf = np.sqrt(f)
    z = 2.0 * mu * sf / s2
    ratio = np.where(z > 0, special.ive(1, z) / special.ive(0, np.where(z > 0, z, 1.0)), 0.0)
    return 2.0 * ratio * sf, f / s2 - ratio * mu * sf / s2


def guaranteed_gain_and_grad(scenario: Scenario, t_m: ArrayLike, user: int | ArrayLike,
                             role: str, step_m: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
    """Exact gain f and its gradient with respect to the UAV position.

    The quantile is solved once; the gradient is the chain rule through
    ``gain_sensitivities`` with central differences (step ``step_m``) of the smooth
    closed-form |mu|(t) and s2(t). Perfect-CSI gains are differenced directly.

    Parameters
    ----------
    t_m : array (B, 3) or (3,), UAV positions (m).
    user : index, (3,) or (B, 3) position(s) (m).
    role : "sic", "nsic", "oma" or "pcsi".
    step_m : finite-difference step (m, > 0).

    Returns
    -------
    (f, grad): shapes (B,) and (B, 3) (W/W and W/W per metre).
    """
    if role not in ROLES:
        raise ValueError(f"role: must be one of {ROLES}, got {role!r}")
    if not step_m > 0:
        raise ValueError(f"step_m: must be > 0, got {step_m!r}")
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = np.atleast_2d(_user_positions(scenario, user))
    t, u = np.broadcast_arrays(t, u)
    b = t.shape[0]
    shifts = np.concatenate([np.zeros((1, 3)), step_m * np.eye(3), -step_m * np.eye(3)])
    pts = (t[None, :, :] + shifts[:, None, :]).reshape(-1, 3)
    uu = np.tile(u, (7, 1))
    if role == vocab.ROLE_PCSI or scenario.perfect_csi:
        f_all = guaranteed_gain(scenario, pts, uu, role).reshape(7, b)
        return f_all[0], (f_all[1:4] - f_all[4:7]).T / (2.0 * step_m)
    mean, var = effective_stats(scenario, pts, uu, role)
    mean, var = mean.reshape(7, b), var.reshape(7, b)
    f = gain_from_stats(mean[0], var[0], scenario.eps(role))
    d_mean = (mean[1:4] - mean[4:7]).T / (2.0 * step_m)          # (B, 3)
    d_var = (var[1:4] - var[4:7]).T / (2.0 * step_m)
    df_dmean, df_dvar = gain_sensitivities(mean[0], var[0], f)
    return f, df_dmean[:, None] * d_mean + df_dvar[:, None] * d_var
