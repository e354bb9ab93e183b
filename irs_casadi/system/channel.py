"""Channel model of Section II-B (paper eqs. ``kappa_k_AG`` to ``channel``).

- UAV-GU link: Rician with the altitude-dependent factor kappa_k^AG = A1 exp(A2 theta).
- UAV-IRS link: pure LoS UPA channel h^AR, path-loss exponent alpha^AR.
- IRS-GU link: Rician UPA channel h_k^RG with fixed factor kappa^RG.
- End-to-end: h_k = h_k^AG + (h_k^RG)^H Phi h^AR (eq. ``channel``).

Phase convention. With phi_m^X = 2 pi Delta / lambda ((m_x - 1) u_x^X + (m_y - 1) u_y^X)
and the paper's (u_x, u_y) of ``geometry.upa_direction``, element m of

- h^AR is   a_AR e^{-j 2 pi d^AR / lambda} e^{+j phi_m^RA}       (as printed), and of
- the conjugated IRS-GU LoS vector (h_k^RG,LoS)^* is e^{-j 2 pi d_k^RG / lambda} e^{-j phi_m^RG}.

The second line is the paper's Appendix (the expression of mu_h from which Theorem 1
is derived): the delay phase of the IRS-GU path has the same sign as every other
propagation delay. Conjugating the printed eq. ``h_k_RG_LoS`` would instead give
e^{+j 2 pi d_k^RG / lambda}, and Theorem 1 would then not align the paths. So the
cascaded LoS path through element m has phase (before the IRS phase phi_m)

    psi_m = -2 pi (d^AR + d_k^RG) / lambda - phi_m^RG + phi_m^RA,

and the direct LoS phase is -2 pi d_k^AG / lambda. Elements are ordered as in the
paper's Kronecker product a_x (x) a_y: index m = (m_x - 1) M_Ry + (m_y - 1).

Shapes: ``t_m`` and ``user_m`` broadcast to (B, 3); per-element arrays are (B, M);
realizations are along the second axis, (B, R).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import backend as _math
from irs_casadi.common import vocabulary as vocab

from . import geometry
from .scenario import Scenario

#: the roles of a served user whose effective channel has a closed form
CHANNEL_ROLES = (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA)

#: Largest number of complex scatter values drawn at once by the sampler.
_SAMPLER_CHUNK_ELEMENTS = 1 << 21


def rician_factor_ag(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Altitude-dependent Rician factor kappa_k^AG = A1 exp(A2 theta_k^AG) (linear).

    Paper eq. ``kappa_k_AG``; theta in radians, A2 = 6.43 dB read as a linear 4.40 per
    radian, so kappa spans [A1, A1 e^{A2 pi/2}] = [0 dB, 30 dB] (Table II).

    Parameters
    ----------
    t_m, user_m : arrays (..., 3), metres.

    Returns
    -------
    array of shape broadcast(t, user)[:-1] (linear).
    """
    return rician_factor_at(scenario, geometry.elevation_rad(t_m, user_m))


def rician_factor_at(scenario: Scenario, theta_rad: Any) -> Any:
    """kappa^AG = A1 exp(A2 theta) at elevation angles ``theta_rad`` (NumPy or CasADi)."""
    return scenario.a1 * _math.exp(scenario.a2 * theta_rad)


def element_index(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(m_x - 1, m_y - 1) of every IRS element in Kronecker order, each of shape (M,)."""
    mx, my = scenario.irs_elements
    ix, iy = np.meshgrid(np.arange(mx), np.arange(my), indexing="ij")
    return ix.ravel().astype(float), iy.ravel().astype(float)


def upa_phase_rad(scenario: Scenario, u_x: ArrayLike, u_y: ArrayLike) -> np.ndarray:
    """Array phase phi_m = 2 pi Delta / lambda ((m_x-1) u_x + (m_y-1) u_y).

    Parameters
    ----------
    u_x, u_y : arrays (...,), spatial frequencies (dimensionless).

    Returns
    -------
    array (..., M), radians.
    """
    ix, iy = element_index(scenario)
    k = 2.0 * np.pi * scenario.irs_spacing_m / scenario.wavelength_m
    ux = np.asarray(u_x, dtype=float)[..., None]
    uy = np.asarray(u_y, dtype=float)[..., None]
    return k * (ix * ux + iy * uy)


@dataclass(frozen=True)
class LinkStats:
    """Deterministic parts of the UAV-GU and cascaded UAV-IRS-GU links; arrays of shape (B,)
    (CasADi expressions (1, B) from :func:`link_stats_at` on expressions).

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
    return link_stats_at(scenario, geometry.distance_m(t, u), geometry.elevation_rad(t, u),
                         geometry.distance_m(t, scenario.irs),
                         geometry.distance_m(u, scenario.irs))


def link_stats_at(scenario: Scenario, d_ag_m: Any, theta_ag_rad: Any, d_ar_m: Any,
                  d_rg_m: Any) -> LinkStats:
    """Link statistics from the distances and the elevation: the one formula.

    NumPy arrays give arrays; CasADi expressions give expressions (``direct.gain_expr``
    builds the exact gain of the optimizer on it), so both use the same path loss,
    Rician split and IRS terms.

    Parameters
    ----------
    d_ag_m : UAV-GU distances (m); theta_ag_rad : elevation theta_k^AG (rad), same shape.
    d_ar_m : UAV-IRS distances (m); d_rg_m : IRS-GU distances (m) (broadcast).
    """
    beta0 = scenario.beta0
    kappa = rician_factor_at(scenario, theta_ag_rad)
    a_k = d_ag_m**scenario.alpha_ag * (1.0 + kappa)
    b_k = d_ar_m**scenario.alpha_ar * d_rg_m**scenario.alpha_rg * (1.0 + scenario.kappa_rg)
    return LinkStats(
        direct_los_amp=_math.sqrt(beta0 * kappa / a_k),
        direct_scatter_var=beta0 / a_k,
        direct_los_phase_rad=-2.0 * np.pi * d_ag_m / scenario.wavelength_m,
        refl_los_amp=_math.sqrt(beta0**2 * scenario.kappa_rg / b_k),
        refl_scatter_var=beta0**2 / b_k,
        kappa_ag=kappa,
    )


def scatter_variance(scenario: Scenario, stats: LinkStats) -> Any:
    """Total variance of h_k's scattered part: beta0/A_k + M beta0^2/B_k (NumPy or CasADi).

    PAPER-NOTES 2 (``irs_variance="m2"`` gives the paper's M^2); without the IRS:
    beta0/A_k. Any unit-modulus IRS phases give the same variance.
    """
    if not scenario.use_irs:
        return stats.direct_scatter_var
    m_factor = scenario.M if scenario.irs_variance == "m" else scenario.M**2
    return stats.direct_scatter_var + m_factor * stats.refl_scatter_var


def role_stats(scenario: Scenario, stats: LinkStats, role: str) -> tuple[Any, Any]:
    """Closed-form (|mu|, sigma^2) of the effective channel of a user in a role.

    "sic", "oma": IRS aligned to this user, |mu| = a_d + M a_r; "nsic" (aligned to the
    partner): max(a_d - M a_r, 0) with ``nsic_mean="worst"`` (a lower bound over every
    partner), a_d + a_r with the paper's ``"paper"``. Without the IRS: a_d. NumPy or
    CasADi alike (``outage.effective_stats``, ``direct.gain_expr``).
    """
    if role not in CHANNEL_ROLES:
        raise ValueError(f"role: must be 'sic', 'nsic' or 'oma', got {role!r}")
    var = scatter_variance(scenario, stats)
    los, refl = stats.direct_los_amp, stats.refl_los_amp
    if not scenario.use_irs:
        return los, var
    if role in (vocab.ROLE_SIC, vocab.ROLE_OMA):
        return los + scenario.M * refl, var
    if scenario.nsic_mean == "worst":        # nsic, lower bound over every partner
        return _math.fmax(los - scenario.M * refl, 0.0), var
    return los + refl, var                   # nsic, the paper's marcum_q_function_3


def uav_irs_channel(scenario: Scenario, t_m: ArrayLike) -> np.ndarray:
    """Pure-LoS UAV-IRS channel h^AR (paper, equation after ``h_k_AG``).

    Element m: sqrt(beta0 / d_AR^alpha_AR) e^{-j 2 pi d_AR / lambda} e^{+j phi_m^RA}.

    Parameters
    ----------
    t_m : array (B, 3), UAV positions, metres.

    Returns
    -------
    complex array (B, M) (sqrt of W/W).
    """
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    d_ar = geometry.distance_m(t, scenario.irs)
    ux, uy = geometry.upa_direction(scenario.irs, t)
    amp = np.sqrt(scenario.beta0 / d_ar**scenario.alpha_ar)
    delay = np.exp(-2j * np.pi * d_ar / scenario.wavelength_m)
    return (amp * delay)[:, None] * np.exp(1j * upa_phase_rad(scenario, ux, uy))


def irs_gu_los(scenario: Scenario, user_m: ArrayLike) -> np.ndarray:
    """LoS part h_k^RG,LoS of the IRS-GU channel, unit-modulus entries.

    Element m: e^{+j 2 pi d_RG / lambda} e^{+j phi_m^RG}, so that its conjugate (the
    vector that enters (h^RG)^H) carries the delay e^{-j 2 pi d_RG / lambda} of the
    paper's Appendix (see the module docstring).

    Parameters
    ----------
    user_m : array (B, 3), user positions, metres.

    Returns
    -------
    complex array (B, M).
    """
    u = np.atleast_2d(np.asarray(user_m, dtype=float))
    d_rg = geometry.distance_m(u, scenario.irs)
    ux, uy = geometry.upa_direction(scenario.irs, u)
    return np.exp(1j * (2.0 * np.pi * d_rg / scenario.wavelength_m)[:, None]
                  + 1j * upa_phase_rad(scenario, ux, uy))


def cascaded_los_phase_rad(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Phase psi_m of the cascaded LoS path through element m (before the IRS phase).

    Parameters
    ----------
    t_m, user_m : arrays (..., 3), metres (broadcast).

    Returns
    -------
    array (..., M), radians. See the module docstring for the convention.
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
    """Complex mean E[h_k] of the end-to-end channel for given IRS phases.

    Parameters
    ----------
    t_m, user_m : arrays (B, 3) (or broadcastable), metres.
    phases_rad : array (B, M) or (M,), IRS phases (rad); None means all zero.
        Ignored when the scenario has no IRS.

    Returns
    -------
    complex array (B,) (sqrt of W/W).
    """
    s = link_stats(scenario, t_m, user_m)
    mean = s.direct_los_amp * np.exp(1j * s.direct_los_phase_rad)
    if scenario.use_irs:
        psi = cascaded_los_phase_rad(scenario, t_m, user_m)
        phi = 0.0 if phases_rad is None else np.asarray(phases_rad, dtype=float)
        arr = np.sum(np.exp(1j * (psi + phi)), axis=-1)
        mean = mean + s.refl_los_amp * arr
    return mean


def effective_variance(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """Total variance of h_k's scattered part (any unit-modulus phases).

    beta0/A_k + M beta0^2/B_k (PAPER-NOTES 2; ``irs_variance="m2"`` gives the paper's
    M^2). Without the IRS: beta0/A_k.

    Parameters
    ----------
    t_m, user_m : arrays (B, 3) (or broadcastable), metres.

    Returns
    -------
    array (B,) (W/W).
    """
    return scatter_variance(scenario, link_stats(scenario, t_m, user_m))


def _direct_channel(scenario: Scenario, t: np.ndarray, u: np.ndarray,
                    dh_ag: np.ndarray) -> np.ndarray:
    """h_k^AG = sqrt(beta0 / d^alpha) (sqrt(kappa/(1+kappa)) LoS + sqrt(1/(1+kappa)) dh_ag),
    complex (B, R), for positions t, u (B, 3) m and scattered parts dh_ag (B, R)."""
    kappa = rician_factor_ag(scenario, t, u)[:, None]
    d_ag = geometry.distance_m(t, u)
    scale = np.sqrt(scenario.beta0 / d_ag**scenario.alpha_ag)[:, None]
    los_ag = np.exp(-2j * np.pi * d_ag / scenario.wavelength_m)[:, None]
    return scale * (np.sqrt(kappa / (1.0 + kappa)) * los_ag + np.sqrt(1.0 / (1.0 + kappa)) * dh_ag)


def _cascade_parts(scenario: Scenario, t: np.ndarray, u: np.ndarray,
                   phases_rad: ArrayLike | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The deterministic parts of the cascaded link (h_k^RG)^H Phi h^AR.

    Returns
    -------
    w : complex (B, M), Phi h^AR (sqrt of W/W): the scattered part of the cascade is
        sum_m conj(dh_m) w_m.
    amp_rg : (B, 1), sqrt(beta0 / d_RG^alpha_RG) (the IRS-GU path loss).
    los : complex (B, 1), sum_m conj(h_m^RG,LoS) w_m (the cascaded LoS sum).
    """
    b, m = t.shape[0], scenario.M
    phi = np.zeros((b, m)) if phases_rad is None else np.broadcast_to(
        np.asarray(phases_rad, dtype=float), (b, m))
    w = np.exp(1j * phi) * uav_irs_channel(scenario, t)           # Phi h^AR, (B, M)
    d_rg = geometry.distance_m(u, scenario.irs)
    amp_rg = np.sqrt(scenario.beta0 / d_rg**scenario.alpha_rg)[:, None]
    g_rg = irs_gu_los(scenario, u)                                  # (B, M)
    los = np.sum(np.conj(g_rg) * w, axis=-1)[:, None]               # (B, 1)
    return w, amp_rg, los


def _positions(t_m: ArrayLike, user_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = np.atleast_2d(np.asarray(user_m, dtype=float))
    return np.broadcast_arrays(t, u)


def end_to_end_channel(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                       phases_rad: ArrayLike | None, dh_ag: ArrayLike,
                       dh_rg: ArrayLike | None) -> np.ndarray:
    """h_k = h_k^AG + (h_k^RG)^H Phi h^AR for given scattered components (eq. ``channel``).

    Parameters
    ----------
    t_m, user_m : arrays (B, 3), metres.
    phases_rad : array (B, M) or (M,) of IRS phases (rad), or None (all zero).
    dh_ag : complex array (B, R), the scattered part Delta h_k^AG of each realization.
    dh_rg : complex array (B, R, M), Delta h_k^RG per element (None without the IRS).

    Returns
    -------
    complex array (B, R) (sqrt of W/W).
    """
    t, u = _positions(t_m, user_m)
    h = _direct_channel(scenario, t, u, np.asarray(dh_ag))
    if not scenario.use_irs:
        return h
    if dh_rg is None:
        raise ValueError("dh_rg: required when the scenario has an IRS")
    w, amp_rg, los = _cascade_parts(scenario, t, u, phases_rad)
    # sum_m conj(dh[b, r, m]) w[b, m] as one batched matrix product (B, R)
    scat = np.conj(np.matmul(np.asarray(dh_rg), np.conj(w)[:, :, None])[..., 0])
    return h + _cascade(scenario, amp_rg, los, scat)


def end_to_end_channel_aggregate(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                                 phases_rad: ArrayLike | None, dh_ag: ArrayLike,
                                 z_rg: ArrayLike | None) -> np.ndarray:
    """h_k as ``end_to_end_channel``, the cascade's scattered sum drawn as one variable.

    With the phases and positions fixed, sum_m conj(dh_m) w_m with dh_m iid CN(0, 1) is
    exactly CN(0, sum_m |w_m|^2) (w = Phi h^AR, built as in ``end_to_end_channel``), so
    it is sqrt(sum_m |w_m|^2) z with z ~ CN(0, 1): the same distribution of h_k as the
    element-by-element channel, from one draw per realization instead of M.

    Parameters and result as ``end_to_end_channel``, with ``z_rg`` a complex array
    (B, R) of CN(0, 1) draws in place of ``dh_rg`` (None without the IRS).
    """
    t, u = _positions(t_m, user_m)
    h = _direct_channel(scenario, t, u, np.asarray(dh_ag))
    if not scenario.use_irs:
        return h
    if z_rg is None:
        raise ValueError("z_rg: required when the scenario has an IRS")
    w, amp_rg, los = _cascade_parts(scenario, t, u, phases_rad)
    std = np.sqrt(np.sum(w.real * w.real + w.imag * w.imag, axis=-1))[:, None]   # (B, 1)
    return h + _cascade(scenario, amp_rg, los, std * np.asarray(z_rg))


def _cascade(scenario: Scenario, amp_rg: np.ndarray, los: np.ndarray,
             scat: np.ndarray) -> np.ndarray:
    """amp_rg (sqrt(kappa_RG/(1+kappa_RG)) LoS + sqrt(1/(1+kappa_RG)) scattered), (B, R)."""
    kr = scenario.kappa_rg
    return amp_rg * (np.sqrt(kr / (1.0 + kr)) * los + np.sqrt(1.0 / (1.0 + kr)) * scat)


def sample_effective_channel(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                             phases_rad: ArrayLike | None, n_real: int,
                             rng: np.random.Generator,
                             sampler: str = vocab.SAMPLER_AGGREGATE) -> np.ndarray:
    """Draw realizations of h_k = h^AG + (h^RG)^H Phi h^AR of the vector channel.

    ``sampler="elements"``: every IRS element gets its own CN(0, 1) scattered component
    (``end_to_end_channel``). ``"aggregate"`` (default): the cascade's scattered sum is
    one CN(0, sum_m |w_m|^2) draw per realization (``end_to_end_channel_aggregate``),
    the same distribution of h_k from M times fewer normals; the LoS terms are summed
    element by element in both. Perfect-CSI scenarios are pure LoS (no scattering).
    Draws are made in chunks of realizations to bound memory.

    Parameters
    ----------
    t_m, user_m : arrays (B, 3), metres.
    phases_rad : array (B, M) of IRS phases, or None (IRS phases 0).
    n_real : number of realizations R per position (>= 1).
    rng : numpy Generator (the only source of randomness).
    sampler : ``vocabulary.SAMPLERS``: "aggregate" or "elements".

    Returns
    -------
    complex array (B, R) (sqrt of W/W).
    """
    check_sampler(sampler)
    if int(n_real) < 1:
        raise ValueError(f"n_real: must be >= 1, got {n_real!r}")
    n_real = int(n_real)
    t, u = _positions(t_m, user_m)
    b = t.shape[0]
    if scenario.perfect_csi:
        return np.repeat(perfect_csi_mean(scenario, t, u, phases_rad)[:, None], n_real, axis=1)
    elements = sampler == vocab.SAMPLER_ELEMENTS
    chunk = max(1, _SAMPLER_CHUNK_ELEMENTS // max(1, b * draws_per_realization(scenario,
                                                                                sampler)))
    out = np.empty((b, n_real), dtype=complex)
    for start in range(0, n_real, chunk):
        r = min(chunk, n_real - start)
        dh_ag = _cn(rng, (b, r))
        if elements:
            dh_rg = _cn(rng, (b, r, scenario.M)) if scenario.use_irs else None
            h = end_to_end_channel(scenario, t, u, phases_rad, dh_ag, dh_rg)
        else:
            z_rg = _cn(rng, (b, r)) if scenario.use_irs else None
            h = end_to_end_channel_aggregate(scenario, t, u, phases_rad, dh_ag, z_rg)
        out[:, start:start + r] = h
    return out


def check_sampler(sampler: str) -> str:
    """``sampler`` if it is one of ``vocabulary.SAMPLERS``, else ``ValueError("sampler: ...")``."""
    if sampler not in vocab.SAMPLERS:
        raise ValueError(f"sampler: must be one of {', '.join(vocab.SAMPLERS)}, "
                         f"got {sampler!r}")
    return sampler


def draws_per_realization(scenario: Scenario, sampler: str) -> int:
    """Complex normals drawn per realization of one (slot, user): 1 + M for "elements"
    with the IRS, 2 for "aggregate" with the IRS, 1 without it."""
    if not scenario.use_irs:
        return 1
    return 1 + scenario.M if sampler == vocab.SAMPLER_ELEMENTS else 2


def perfect_csi_mean(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                     phases_rad: ArrayLike | None) -> np.ndarray:
    """Pure-LoS channel (baseline PCSI): all links LoS, no Rician split.

    Parameters
    ----------
    t_m, user_m : arrays (B, 3), metres.
    phases_rad : array (B, M) or (M,), IRS phases (rad), or None (all zero).

    Returns
    -------
    complex array (B,) (sqrt of W/W).
    """
    t, u = _positions(t_m, user_m)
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
    z = rng.standard_normal((*shape, 2))       # same draws as (re, im) pairs
    return z.view(np.complex128)[..., 0] * np.sqrt(0.5)
