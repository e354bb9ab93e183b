"""Channel model of Section II-B (paper eqs. ``kappa_k_AG`` to ``channel``).

- UAV-GU link: Rician with the altitude-dependent factor kappa_k^AG = A1 exp(A2 theta).
- UAV-IRS link: pure LoS UPA channel, path-loss exponent alpha^AR.
- IRS-GU link: Rician UPA channel with fixed factor kappa^RG.
- End-to-end: h_k = h_k^AG + (h_k^RG)^H Phi h^AR.

Phase convention. The paper's printed steering vectors and its Appendix disagree in
the sign of the UAV-IRS array phase; we use the Appendix's (the one Theorem 1 is
derived from): element m of the cascaded LoS path has phase

    psi_m = -2 pi (d^AR + d_k^RG) / lambda - phi_m^RG + phi_m^RA,

with phi_m^X = 2 pi Delta / lambda ((m_x - 1) u_x^X + (m_y - 1) u_y^X) and the
paper's (u_x, u_y) of ``geometry.upa_direction``. The direct LoS phase is
-2 pi d_k^AG / lambda. Elements are ordered as in the paper's Kronecker product
a_x (x) a_y: index m = m_x * M_Ry + m_y (0-based).

Shapes: ``t_m`` and ``user_m`` broadcast to (B, 3); per-element arrays are (B, M).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi import geometry
from irs_casadi.scenario import Scenario


def rician_factor_ag(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Altitude-dependent Rician factor kappa_k^AG = A1 exp(A2 theta_k^AG) (linear).

    Paper eq. ``kappa_k_AG``. Shape broadcast(t, user)[:-1].
    """
    return scenario.a1 * np.exp(scenario.a2 * geometry.elevation_rad(t_m, user_m))


def element_index(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(m_x - 1, m_y - 1) of every IRS element in Kronecker order, each shape (M,)."""
    mx, my = scenario.irs_elements
    ix, iy = np.meshgrid(np.arange(mx), np.arange(my), indexing="ij")
    return ix.ravel().astype(float), iy.ravel().astype(float)


def upa_phase_rad(scenario: Scenario, u_x: ArrayLike, u_y: ArrayLike) -> np.ndarray:
    """Array phase phi_m = 2 pi Delta / lambda ((m_x-1) u_x + (m_y-1) u_y), shape (..., M)."""
    ix, iy = element_index(scenario)
    k = 2.0 * np.pi * scenario.irs_spacing_m / scenario.wavelength_m
    ux = np.asarray(u_x, dtype=float)[..., None]
    uy = np.asarray(u_y, dtype=float)[..., None]
    return k * (ix * ux + iy * uy)


@dataclass(frozen=True)
class LinkStats:
    """Deterministic parts of the UAV-GU and cascaded UAV-IRS-GU links; arrays of shape (B,).

    Attributes
    ----------
    direct_los_amp : sqrt(beta0 kappa / A_k), A_k = d_AG^alpha_AG (1 + kappa) (sqrt W/W)
    direct_scatter_var : beta0 / A_k, variance of the direct scattered part
    direct_los_phase_rad : -2 pi d_AG / lambda
    refl_los_amp : sqrt(beta0^2 kappa_RG / B_k) per IRS element, B_k = d_AR^a d_RG^a (1+kappa_RG)
    refl_scatter_var : beta0^2 / B_k, scattered variance per IRS element
    kappa_ag : Rician factor of the direct link (linear)
    """

    direct_los_amp: np.ndarray
    direct_scatter_var: np.ndarray
    direct_los_phase_rad: np.ndarray
    refl_los_amp: np.ndarray
    refl_scatter_var: np.ndarray
    kappa_ag: np.ndarray


def link_stats(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> LinkStats:
    """Per-position link statistics (paper eqs. ``h_k_AG``, ``optimal_effective_channel``).

    Parameters
    ----------
    t_m : array (..., 3), UAV positions in metres.
    user_m : array (..., 3), user positions in metres (broadcast against ``t_m``).
    """
    t = np.asarray(t_m, dtype=float)
    u = np.asarray(user_m, dtype=float)
    t, u = np.broadcast_arrays(t, u)
    beta0 = scenario.beta0
    d_ag = geometry.distance_m(t, u)
    kappa = rician_factor_ag(scenario, t, u)
    a_k = d_ag**scenario.alpha_ag * (1.0 + kappa)
    d_ar = geometry.distance_m(t, scenario.irs)
    d_rg = geometry.distance_m(u, scenario.irs)
    b_k = d_ar**scenario.alpha_ar * d_rg**scenario.alpha_rg * (1.0 + scenario.kappa_rg)
    return LinkStats(
        direct_los_amp=np.sqrt(beta0 * kappa / a_k),
        direct_scatter_var=beta0 / a_k,
        direct_los_phase_rad=-2.0 * np.pi * d_ag / scenario.wavelength_m,
        refl_los_amp=np.sqrt(beta0**2 * scenario.kappa_rg / b_k),
        refl_scatter_var=beta0**2 / b_k,
        kappa_ag=kappa,
    )


def cascaded_los_phase_rad(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Phase psi_m of the cascaded LoS path through element m (before the IRS phase).

    Shape (..., M). See the module docstring for the convention.
    """
    t = np.asarray(t_m, dtype=float)
    u = np.asarray(user_m, dtype=float)
    t, u = np.broadcast_arrays(t, u)
    d_ar = geometry.distance_m(t, scenario.irs)
    d_rg = geometry.distance_m(u, scenario.irs)
    ux_ra, uy_ra = geometry.upa_direction(scenario.irs, t)
    ux_rg, uy_rg = geometry.upa_direction(scenario.irs, u)
    base = -2.0 * np.pi * (d_ar + d_rg) / scenario.wavelength_m
    return (base[..., None] - upa_phase_rad(scenario, ux_rg, uy_rg)
            + upa_phase_rad(scenario, ux_ra, uy_ra))


def effective_mean(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                   phases_rad: ArrayLike | None) -> np.ndarray:
    """Complex mean E[h_k] of the end-to-end channel for given IRS phases, shape (B,).

    ``phases_rad`` has shape (B, M) (or (M,)); ignored when the scenario has no IRS.
    """
    s = link_stats(scenario, t_m, user_m)
    mean = s.direct_los_amp * np.exp(1j * s.direct_los_phase_rad)
    if scenario.use_irs and phases_rad is not None:
        psi = cascaded_los_phase_rad(scenario, t_m, user_m)
        arr = np.sum(np.exp(1j * (psi + np.asarray(phases_rad, dtype=float))), axis=-1)
        mean = mean + s.refl_los_amp * arr
    return mean


def effective_variance(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Total variance of h_k's scattered part (any unit-modulus phases), shape (B,).

    beta0/A_k + M beta0^2/B_k (PAPER-NOTES 2; ``irs_variance="m2"`` gives the paper's
    M^2). Without the IRS: beta0/A_k.
    """
    s = link_stats(scenario, t_m, user_m)
    if not scenario.use_irs:
        return s.direct_scatter_var
    m_factor = scenario.M if scenario.irs_variance == "m" else scenario.M**2
    return s.direct_scatter_var + m_factor * s.refl_scatter_var


def sample_effective_channel(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                             phases_rad: ArrayLike | None, n_real: int,
                             rng: np.random.Generator) -> np.ndarray:
    """Draw realizations of h_k = h^AG + (h^RG)^H Phi h^AR from the full vector channel.

    Every IRS element gets its own CN(0, 1) scattered component (the closed form is
    not used). Perfect-CSI scenarios are pure LoS (no scattering).

    Parameters
    ----------
    t_m, user_m : arrays (B, 3), metres.
    phases_rad : array (B, M) of IRS phases, or None (IRS phases 0).
    n_real : number of realizations R per position.
    rng : numpy Generator (the only source of randomness).

    Returns
    -------
    complex array (B, R).
    """
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = np.atleast_2d(np.asarray(user_m, dtype=float))
    t, u = np.broadcast_arrays(t, u)
    b = t.shape[0]
    s = link_stats(scenario, t, u)
    if scenario.perfect_csi:
        return np.repeat(perfect_csi_mean(scenario, t, u, phases_rad)[:, None], n_real, axis=1)
    kappa = s.kappa_ag[:, None]
    scale = np.sqrt(scenario.beta0 / geometry.distance_m(t, u) ** scenario.alpha_ag)[:, None]
    dh_ag = _cn(rng, (b, n_real))
    h = scale * (np.sqrt(kappa / (1 + kappa)) * np.exp(1j * s.direct_los_phase_rad)[:, None]
                 + np.sqrt(1 / (1 + kappa)) * dh_ag)
    if scenario.use_irs:
        m = scenario.M
        phi = np.zeros((b, m)) if phases_rad is None else np.broadcast_to(
            np.asarray(phases_rad, dtype=float), (b, m))
        d_ar = geometry.distance_m(t, scenario.irs)
        d_rg = geometry.distance_m(u, scenario.irs)
        kr = scenario.kappa_rg
        # conj(h_RG,m) * h_AR,m, LoS part per element: unit phasor exp(j psi_m)
        psi = cascaded_los_phase_rad(scenario, t, u)
        ux_ra, uy_ra = geometry.upa_direction(scenario.irs, t)
        g_ar = np.exp(-2j * np.pi * d_ar / scenario.wavelength_m)[:, None] * np.exp(
            1j * upa_phase_rad(scenario, ux_ra, uy_ra))          # (B, M), |.| = 1
        amp_ar = np.sqrt(scenario.beta0 / d_ar**scenario.alpha_ar)[:, None]
        amp_rg = np.sqrt(scenario.beta0 / d_rg**scenario.alpha_rg)[:, None]
        dh_rg = _cn(rng, (b, n_real, m))                          # (B, R, M)
        # conj(h_RG) = amp_rg [sqrt(kr/(1+kr)) conj(g_RG) + sqrt(1/(1+kr)) conj(dh)];
        # conj(g_RG) g_AR = exp(j psi) by construction.
        los = np.sqrt(kr / (1 + kr)) * np.exp(1j * (psi + phi))           # (B, M)
        scat_w = np.exp(1j * phi) * g_ar                                    # (B, M)
        refl = (amp_ar * amp_rg) * (
            np.sum(los, axis=-1)[:, None]
            + np.sqrt(1 / (1 + kr)) * np.einsum("brm,bm->br", np.conj(dh_rg), scat_w))
        h = h + refl
    return h


def perfect_csi_mean(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                     phases_rad: ArrayLike | None) -> np.ndarray:
    """Pure-LoS channel (baseline PCSI): all links LoS, no Rician split. Shape (B,)."""
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = np.atleast_2d(np.asarray(user_m, dtype=float))
    t, u = np.broadcast_arrays(t, u)
    d_ag = geometry.distance_m(t, u)
    h = np.sqrt(scenario.beta0 / d_ag**scenario.alpha_ag) * np.exp(
        -2j * np.pi * d_ag / scenario.wavelength_m)
    if scenario.use_irs:
        m = scenario.M
        phi = np.zeros((t.shape[0], m)) if phases_rad is None else np.broadcast_to(
            np.asarray(phases_rad, dtype=float), (t.shape[0], m))
        d_ar = geometry.distance_m(t, scenario.irs)
        d_rg = geometry.distance_m(u, scenario.irs)
        amp = np.sqrt(scenario.beta0**2 / (d_ar**scenario.alpha_ar * d_rg**scenario.alpha_rg))
        psi = cascaded_los_phase_rad(scenario, t, u)
        h = h + amp * np.sum(np.exp(1j * (psi + phi)), axis=-1)
    return h


def _cn(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """CN(0, 1) samples of a given shape."""
    z = rng.standard_normal((*shape, 2))
    return (z[..., 0] + 1j * z[..., 1]) * np.sqrt(0.5)
