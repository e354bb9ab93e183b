"""Channel model: the paper's vectors written out independently, the full-vector sampler
against the closed-form mean and variance (M, not M^2), the Rician factor, edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from irs_casadi.system import channel, phase
from irs_casadi.system.scenario import Scenario


def _paper_angles(irs, p):
    """sin(theta) cos(xi), sin(theta) sin(xi) written from the paper's text (Fig. 2)."""
    dx = np.abs(irs[0] - p[:, 0])
    dy = np.abs(irs[1] - p[:, 1])
    d = np.linalg.norm(p - irs, axis=1)
    rho = np.hypot(dx, dy)
    sin_t = np.abs(p[:, 2] - irs[2]) / d
    return sin_t * (dy / rho), sin_t * (dx / rho)


def _row(n, k, u):
    """[1, e^{-j k u}, ..., e^{-j k (n-1) u}] (the paper's steering row)."""
    return np.exp(-1j * k * np.arange(n) * u)


def _paper_vectors(s: Scenario, t, user):
    """h^AR (as printed) and conj(h^RG,LoS) (the Appendix's row), with np.kron."""
    mx, my = s.irs_elements
    k = 2 * np.pi * s.irs_spacing_m / s.wavelength_m
    irs = s.irs
    uxa, uya = _paper_angles(irs, t)
    uxg, uyg = _paper_angles(irs, user)
    d_ar = np.linalg.norm(t - irs, axis=1)
    d_rg = np.linalg.norm(user - irs, axis=1)
    h_ar = np.stack([
        np.sqrt(s.beta0 / d_ar[b] ** s.alpha_ar) * np.exp(-2j * np.pi * d_ar[b] / s.wavelength_m)
        * np.kron(np.conj(_row(mx, k, uxa[b])), np.conj(_row(my, k, uya[b])))
        for b in range(t.shape[0])])
    conj_g_rg = np.stack([
        np.exp(-2j * np.pi * d_rg[b] / s.wavelength_m)
        * np.kron(_row(mx, k, uxg[b]), _row(my, k, uyg[b]))
        for b in range(t.shape[0])])
    return h_ar, conj_g_rg


@pytest.fixture
def rect_scenario() -> Scenario:
    """A non-square IRS so that a swapped Kronecker order would be caught."""
    return Scenario(irs_elements=(3, 4), alpha_rg=2.0)


@pytest.fixture
def generic_points():
    rng = np.random.default_rng(11)
    t = rng.uniform([10, 10, 100], [490, 490, 300], size=(7, 3))
    users = rng.uniform([10, 10, 0], [490, 490, 5], size=(7, 3))
    return t, users


def test_vectors_match_paper(rect_scenario, generic_points):
    s = rect_scenario
    t, users = generic_points
    h_ar, conj_g = _paper_vectors(s, t, users)
    np.testing.assert_allclose(channel.uav_irs_channel(s, t), h_ar, rtol=1e-9, atol=0)
    np.testing.assert_allclose(np.conj(channel.irs_gu_los(s, users)), conj_g, rtol=1e-9)
    # cascaded LoS phase psi_m: conj(g_RG) * h_AR / |h_AR| = exp(j psi)
    psi = channel.cascaded_los_phase_rad(s, t, users)
    np.testing.assert_allclose(np.exp(1j * psi), conj_g * h_ar / np.abs(h_ar), atol=1e-9)


def test_end_to_end_matches_matrix_formula(rect_scenario, generic_points):
    s = rect_scenario
    t, users = generic_points
    rng = np.random.default_rng(5)
    b, r, m = t.shape[0], 4, s.M
    dh_ag = rng.standard_normal((b, r)) + 1j * rng.standard_normal((b, r))
    dh_rg = rng.standard_normal((b, r, m)) + 1j * rng.standard_normal((b, r, m))
    phi = rng.uniform(0, 2 * np.pi, (b, m))
    h = channel.end_to_end_channel(s, t, users, phi, dh_ag, dh_rg)
    h_ar, conj_g = _paper_vectors(s, t, users)
    kr = s.kappa_rg
    expected = np.empty((b, r), dtype=complex)
    for i in range(b):
        d_ag = np.linalg.norm(t[i] - users[i])
        el = np.arcsin(t[i, 2] / d_ag) if users[i, 2] == 0 else np.arcsin(
            (t[i, 2] - users[i, 2]) / d_ag)
        kap = s.a1 * np.exp(s.a2 * el)
        d_rg = np.linalg.norm(users[i] - s.irs)
        for j in range(r):
            h_ag = np.sqrt(s.beta0 / d_ag**s.alpha_ag) * (
                np.sqrt(kap / (1 + kap)) * np.exp(-2j * np.pi * d_ag / s.wavelength_m)
                + np.sqrt(1 / (1 + kap)) * dh_ag[i, j])
            h_rg = np.sqrt(s.beta0 / d_rg**s.alpha_rg) * (
                np.sqrt(kr / (1 + kr)) * np.conj(conj_g[i]) + np.sqrt(1 / (1 + kr)) * dh_rg[i, j])
            expected[i, j] = h_ag + np.conj(h_rg) @ np.diag(np.exp(1j * phi[i])) @ h_ar[i]
    np.testing.assert_allclose(h, expected, rtol=1e-9)
    # the mean is the same formula with zero scattering
    mean = channel.effective_mean(s, t, users, phi)
    h0 = channel.end_to_end_channel(s, t, users, phi, np.zeros((b, 1)), np.zeros((b, 1, m)))
    np.testing.assert_allclose(mean, h0[:, 0], rtol=1e-9)


def test_rician_factor_altitude_dependence(paper_scenario):
    s = paper_scenario
    user = s.users[0]
    above = user + np.array([0.0, 0.0, 150.0])
    level = user + np.array([100.0, 0.0, 0.0])                        # elevation 0
    k = channel.rician_factor_ag(s, np.stack([above, level]), user)
    np.testing.assert_allclose(k, [s.kappa_max, s.kappa_min], rtol=1e-12)
    assert np.isclose(10 * np.log10(k[0]), 30.0, atol=0.05)   # Table II kappa_max
    t = np.stack([user + np.array([x, 0.0, 150.0]) for x in (0.0, 50.0, 150.0, 400.0)])
    k = channel.rician_factor_ag(s, t, user)
    assert np.all(np.diff(k) < 0)                            # lower elevation, weaker LoS


def test_link_stats_closed_form(paper_scenario, box_positions_m):
    s = paper_scenario
    t = box_positions_m
    u = s.users[1]
    st = channel.link_stats(s, t, u)
    d_ag = np.linalg.norm(t - u, axis=1)
    kap = s.a1 * np.exp(s.a2 * np.arcsin(t[:, 2] / d_ag))
    a_k = d_ag**3.6 * (1 + kap)
    b_k = np.linalg.norm(t - s.irs, axis=1) ** 2 * np.linalg.norm(u - s.irs) ** 3.6 * (
        1 + s.kappa_rg)
    np.testing.assert_allclose(st.direct_los_amp, np.sqrt(1e-5 * kap / a_k), rtol=1e-12)
    np.testing.assert_allclose(st.direct_scatter_var, 1e-5 / a_k, rtol=1e-12)
    np.testing.assert_allclose(st.refl_los_amp, np.sqrt(1e-10 * s.kappa_rg / b_k), rtol=1e-12)
    np.testing.assert_allclose(st.refl_scatter_var, 1e-10 / b_k, rtol=1e-12)
    v = channel.effective_variance(s, t, u)
    np.testing.assert_allclose(v, 1e-5 / a_k + 100 * 1e-10 / b_k, rtol=1e-12)
    v2 = channel.effective_variance(s.replace(irs_variance="m2"), t, u)
    np.testing.assert_allclose(v2, 1e-5 / a_k + 100**2 * 1e-10 / b_k, rtol=1e-12)
    vni = channel.effective_variance(s.replace(use_irs=False), t, u)
    np.testing.assert_allclose(vni, 1e-5 / a_k, rtol=1e-12)


def test_vectorized_equals_rowwise(strong_irs_scenario, box_positions_m):
    s = strong_irs_scenario
    t = box_positions_m
    users = s.users[[0, 1, 2, 0, 1, 2]]
    ph = phase.theorem1_phases_rad(s, t, s.users[1])
    batch = channel.effective_mean(s, t, users, ph)
    rows = [channel.effective_mean(s, t[i:i + 1], users[i:i + 1], ph[i:i + 1])[0]
            for i in range(len(t))]
    np.testing.assert_allclose(batch, rows, rtol=1e-13)


@pytest.mark.parametrize("sampler", ["aggregate", "elements"])
@pytest.mark.parametrize("scenario_name", ["paper", "strong"])
def test_sampled_mean_and_variance_match_closed_form(scenario_name, sampler, paper_scenario,
                                                     strong_irs_scenario):
    s = paper_scenario if scenario_name == "paper" else strong_irs_scenario
    rng = np.random.default_rng(2024)
    t = np.array([[0.0, 400.0, 100.0], [20.0, 380.0, 110.0], [60.0, 420.0, 150.0],
                  [150.0, 300.0, 120.0]])
    user = s.users[1]                                        # the user next to the IRS
    n = 10_000
    for ph in (phase.theorem1_phases_rad(s, t, user),
               rng.uniform(0, 2 * np.pi, (len(t), s.M))):
        h = channel.sample_effective_channel(s, t, user, ph, n, rng, sampler)
        assert h.shape == (len(t), n)
        mu = channel.effective_mean(s, t, user, ph)
        var = channel.effective_variance(s, t, user)
        # mean: each component of the sample mean has std sqrt(var / (2 n))
        err = np.abs(h.mean(axis=1) - mu) / np.sqrt(var / n)
        assert np.all(err < 5.0), err
        # variance: |h - mu|^2 is exponential, its sample mean has relative std 1/sqrt(n)
        var_hat = np.mean(np.abs(h - mu[:, None]) ** 2, axis=1)
        assert np.all(np.abs(var_hat / var - 1.0) < 5.0 / np.sqrt(n)), var_hat / var
        if scenario_name == "strong":
            # the paper's M^2 is far off: the sample rejects it
            var_m2 = channel.effective_variance(s.replace(irs_variance="m2"), t, user)
            assert np.all(var_m2 / var > 1.5)                # the test can discriminate
            assert np.all(np.abs(var_hat / var_m2 - 1.0) > 10.0 / np.sqrt(n))


def test_sampler_no_irs_and_perfect_csi(paper_scenario, box_positions_m):
    t = box_positions_m
    u = paper_scenario.users[2]
    ni = paper_scenario.replace(use_irs=False)
    rng = np.random.default_rng(9)
    h = channel.sample_effective_channel(ni, t, u, None, 8000, rng)
    st = channel.link_stats(ni, t, u)
    np.testing.assert_allclose(np.abs(h.mean(axis=1)), st.direct_los_amp,
                               atol=0, rtol=6 * np.sqrt(1 / 8000 / st.kappa_ag.min()))
    var_hat = np.var(h, axis=1)
    assert np.all(np.abs(var_hat / st.direct_scatter_var - 1) < 5 / np.sqrt(8000))
    # perfect CSI: deterministic pure-LoS channel, aligned phases add M-fold
    pc = paper_scenario.replace(perfect_csi=True)
    ph = phase.theorem1_phases_rad(pc, t, u)
    hp = channel.sample_effective_channel(pc, t, u, ph, 3, rng)
    assert np.all(hp == hp[:, :1])
    d_ag = np.linalg.norm(t - u, axis=1)
    a_d = np.sqrt(pc.beta0 / d_ag**3.6)
    a_r = pc.beta0 / np.sqrt(np.linalg.norm(t - pc.irs, axis=1) ** 2
                             * np.linalg.norm(u - pc.irs) ** 3.6)
    np.testing.assert_allclose(np.abs(hp[:, 0]), a_d + pc.M * a_r, rtol=1e-12)


def test_sampler_is_seeded_and_chunked(strong_irs_scenario, box_positions_m, monkeypatch):
    s = strong_irs_scenario
    t = box_positions_m[:2]
    h1 = channel.sample_effective_channel(s, t, s.users[0], None, 50, np.random.default_rng(1))
    h2 = channel.sample_effective_channel(s, t, s.users[0], None, 50, np.random.default_rng(1))
    np.testing.assert_array_equal(h1, h2)
    # tiny chunks: same shape, still correct statistics (checked on the variance)
    monkeypatch.setattr(channel, "_SAMPLER_CHUNK_ELEMENTS", 1000)
    h3 = channel.sample_effective_channel(s, t, s.users[0], None, 4000,
                                          np.random.default_rng(2))
    assert h3.shape == (2, 4000)
    var = channel.effective_variance(s, t, s.users[0])
    mu = channel.effective_mean(s, t, s.users[0], None)
    var_hat = np.mean(np.abs(h3 - mu[:, None]) ** 2, axis=1)
    assert np.all(np.abs(var_hat / var - 1) < 5 / np.sqrt(4000))
    with pytest.raises(ValueError, match=r"^n_real"):
        channel.sample_effective_channel(s, t, s.users[0], None, 0, np.random.default_rng(0))


def test_edge_positions_are_finite(paper_scenario):
    s = paper_scenario
    u = s.users[0]
    t = np.array([[u[0], u[1], 100.0],                        # directly above the user
                  [s.irs[0], s.irs[1], 100.0]])               # directly above the IRS
    for arr in (channel.effective_mean(s, t, u, phase.theorem1_phases_rad(s, t, u)),
                channel.effective_variance(s, t, u),
                channel.sample_effective_channel(s, t, u, None, 10, np.random.default_rng(0))):
        assert np.all(np.isfinite(arr))


def _ks_p(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest two-sample Kolmogorov-Smirnov p-value over Re h, Im h and |h|^2."""
    from scipy import stats

    return min(stats.ks_2samp(f(a), f(b)).pvalue
               for f in (np.real, np.imag, lambda h: np.abs(h) ** 2))


@pytest.mark.parametrize("irs_variance", ["m", "m2"])
def test_aggregate_sampler_has_the_elements_distribution(strong_irs_scenario, irs_variance):
    """The cascade's scatter drawn once per realization, CN(0, sum_m |w_m|^2), has the
    distribution of the element-by-element channel (two-sample KS on Re h, Im h, |h|^2),
    whatever ``irs_variance`` says (the variance comes from w, never from
    ``scatter_variance``); the same test rejects a variance off by a factor of M.
    alpha_AG = 5 makes the direct link weak, so the cascade's scatter dominates h."""
    s = strong_irs_scenario.replace(irs_variance=irs_variance, alpha_ag=5.0)
    t = np.array([[60.0, 420.0, 150.0], [0.0, 400.0, 100.0]])
    user = s.users[1]                                          # next to the IRS
    n = 20_000
    ph = np.random.default_rng(5).uniform(0.0, 2.0 * np.pi, (len(t), s.M))
    h_el = channel.sample_effective_channel(s, t, user, ph, n, np.random.default_rng(6),
                                            "elements")
    h_ag = channel.sample_effective_channel(s, t, user, ph, n, np.random.default_rng(7))
    for i in range(len(t)):
        assert _ks_p(h_el[i], h_ag[i]) > 1e-3, i
    # power: the aggregate channel with sum_m |w_m|^2 scaled by M or 1/M is rejected
    rng = np.random.default_rng(8)
    dh_ag = channel._cn(rng, (len(t), n))
    z = channel._cn(rng, (len(t), n))
    for factor in (s.M, 1.0 / s.M):
        wrong = channel.end_to_end_channel_aggregate(s, t, user, ph, dh_ag, np.sqrt(factor) * z)
        for i in range(len(t)):
            assert _ks_p(h_el[i], wrong[i]) < 1e-6, (factor, i)


def test_sampler_names_are_checked(paper_scenario, box_positions_m):
    with pytest.raises(ValueError, match=r"^sampler: must be one of aggregate, elements"):
        channel.sample_effective_channel(paper_scenario, box_positions_m, paper_scenario.users[0],
                                         None, 10, np.random.default_rng(0), "element")
