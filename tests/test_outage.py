"""Outage-guaranteed gains: ncx2 factors, anchors, and Monte-Carlo outage of the FULL
M-element vector channel (channel.sample_effective_channel, element by element) at the
exact gains."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from irs_casadi.system import channel, outage, phase
from irs_casadi.system.scenario import Scenario

N_REAL = 4000
#: the independent proof: one scattered draw per IRS element
ELEMENTS = "elements"


def _std(p: float, n: int) -> float:
    return float(np.sqrt(p * (1.0 - p) / n))


def _mc_outage(h: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Empirical P(|h|^2 < f) per position: h (B, R), f (B,) -> (B,)."""
    return np.mean(np.abs(h) ** 2 < f[:, None], axis=1)


# ---------------------------------------------------------------- closed forms and anchors
def test_ncx2_functions_equal_scipy_stats():
    """``outage.ncx2_cdf`` / ``ncx2_ppf`` (scipy.special, no scipy.stats import) agree
    with ``scipy.stats.ncx2`` to 1e-12 relative, including nc = 0, x = 0 and x = inf."""
    x = np.concatenate([[0.0, np.inf], np.logspace(-10, 3.5, 120)])[:, None]
    nc = np.concatenate([[0.0], np.logspace(-8, 4.5, 80)])[None, :]
    ref = stats.ncx2.cdf(x, 2.0, nc)
    np.testing.assert_allclose(outage.ncx2_cdf(x, 2.0, nc), ref, rtol=1e-12, atol=0)
    for q in (1e-4, 0.01, 0.1, 0.5):
        np.testing.assert_allclose(outage.ncx2_ppf(q, 2.0, nc[:, 1:]),
                                   stats.ncx2.ppf(q, 2.0, nc[:, 1:]), rtol=1e-12, atol=0)


@pytest.mark.parametrize("eps", [1e-4, 0.01, 0.1, 0.5])
def test_rayleigh_closed_form(eps):
    s2 = np.array([1e-15, 0.3, 2.0])
    f = outage.gain_from_stats(np.zeros(3), s2, eps)
    np.testing.assert_allclose(f, -s2 * np.log(1 - eps), rtol=1e-12)
    # the ncx2 branch is continuous with it at vanishing noncentrality
    f_tiny = outage.gain_from_stats(1e-7 * np.sqrt(s2), s2, eps)
    np.testing.assert_allclose(f_tiny, f, rtol=1e-9)


def test_k_factor_10_anchor():
    """Unit mean power with K = 10 and eps = 0.01: f = 0.2408 of the mean power."""
    k = 10.0
    mu, s2 = np.sqrt(k / (k + 1)), 1 / (k + 1)
    f = outage.gain_from_stats(mu, s2, 0.01)
    assert abs(float(f) - 0.2408) < 5e-5
    # scale invariance: f is proportional to the mean power
    f10 = outage.gain_from_stats(np.sqrt(7.0) * mu, 7.0 * s2, 0.01)
    assert np.isclose(f10, 7.0 * f, rtol=1e-12)


def test_gain_inverts_cdf_and_matches_rice():
    rng = np.random.default_rng(0)
    s2 = 10.0 ** rng.uniform(-18, 0, 200)
    kf = 10.0 ** rng.uniform(-3, 4, 200)                   # Rician K factors
    mu = np.sqrt(kf * s2)
    for eps in (1e-3, 0.01, 0.2):
        f = outage.gain_from_stats(mu, s2, eps)
        np.testing.assert_allclose(outage.outage_probability(mu, s2, f), eps, rtol=1e-9)
        # independent distribution: |h| ~ Rice(b = |mu| / sigma, scale = sigma), sigma^2 = s2/2
        sig = np.sqrt(s2 / 2)
        np.testing.assert_allclose(stats.rice.cdf(np.sqrt(f), mu / sig, scale=sig), eps,
                                   rtol=1e-7)


def test_sensitivities_match_finite_differences():
    rng = np.random.default_rng(8)
    s2 = 10.0 ** rng.uniform(-16, -10, 100)
    kf = np.concatenate([[0.0], 10.0 ** rng.uniform(-3, 3.5, 99)])
    mu = np.sqrt(kf * s2)
    eps = 0.01
    f = outage.gain_from_stats(mu, s2, eps)
    dm, dv = outage.gain_sensitivities(mu, s2, f)
    hm = 1e-6 * np.sqrt(s2)
    hv = 1e-6 * s2
    mu_lo = np.maximum(mu - hm, 0.0)
    fd_m = (outage.gain_from_stats(mu + hm, s2, eps)
            - outage.gain_from_stats(mu_lo, s2, eps)) / (mu + hm - mu_lo)
    fd_v = (outage.gain_from_stats(mu, s2 + hv, eps)
            - outage.gain_from_stats(mu, s2 - hv, eps)) / (2 * hv)
    np.testing.assert_allclose(dm[1:], fd_m[1:], rtol=1e-5)
    np.testing.assert_allclose(dv, fd_v, rtol=1e-5, atol=1e-7 * np.abs(f / s2).max())
    assert dm[0] == 0.0 and np.isclose(dv[0], -np.log1p(-eps))     # Rayleigh: f = -s2 ln(1-eps)


def test_degenerate_and_invalid():
    np.testing.assert_allclose(outage.gain_from_stats([0.5, 0.0], [0.0, 0.0], 0.01),
                               [0.25, 0.0])
    for bad in (0.0, 1.0, -0.5, 2.0):
        with pytest.raises(ValueError, match=r"^eps"):
            outage.gain_from_stats(1.0, 1.0, bad)
    with pytest.raises(ValueError, match=r"^var"):
        outage.gain_from_stats(1.0, -1.0, 0.01)


# ---------------------------------------------------------------- Monte-Carlo
def _mc_scenario(base: Scenario, use_irs: bool) -> Scenario:
    # distinct eps per role, so that using the wrong role's eps would fail
    return base.replace(use_irs=use_irs, eps_sic=0.01, eps_nsic=0.02, eps_oma=0.05)


@pytest.mark.parametrize("use_irs", [True, False], ids=["irs", "no_irs"])
@pytest.mark.parametrize("which", ["paper", "strong"])
def test_mc_outage_at_exact_gain(which, use_irs, paper_scenario, strong_irs_scenario,
                                 box_positions_m):
    s = _mc_scenario(paper_scenario if which == "paper" else strong_irs_scenario, use_irs)
    t = box_positions_m
    rng = np.random.default_rng(100 + 10 * use_irs + (which == "strong"))
    n_pool = N_REAL * len(t)
    for k in range(s.K):
        u = s.users[k]
        partner = (k + 1) % s.K
        # SIC and OMA: IRS aligned to this user (Theorem 1)
        h = channel.sample_effective_channel(s, t, u, phase.theorem1_phases_rad(s, t, u),
                                             N_REAL, rng, ELEMENTS)
        for role in ("sic", "oma"):
            eps = s.eps(role)
            out = _mc_outage(h, outage.guaranteed_gain(s, t, k, role))
            assert abs(out.mean() - eps) <= 3 * _std(eps, n_pool), (role, k, out)
            assert np.all(np.abs(out - eps) <= 4 * _std(eps, N_REAL)), (role, k, out)
        # non-SIC: IRS phases actually set for the SIC partner
        ph_p = phase.theorem1_phases_rad(s, t, s.users[partner])
        h = channel.sample_effective_channel(s, t, u, ph_p, N_REAL, rng, ELEMENTS)
        eps = s.eps("nsic")
        exact = _mc_outage(h, outage.gain_with_phases(s, t, u, ph_p, eps))
        assert abs(exact.mean() - eps) <= 3 * _std(eps, n_pool), ("nsic exact", k, exact)
        worst = _mc_outage(h, outage.guaranteed_gain(s, t, k, "nsic"))
        assert worst.mean() <= eps + 3 * _std(eps, n_pool), ("nsic worst", k, worst)
        assert np.all(worst <= eps + 4 * _std(eps, N_REAL)), ("nsic worst", k, worst)


def test_mc_rejects_paper_variance_and_paper_nsic_mean(strong_irs_scenario, box_positions_m):
    """Where the reflected link matters, the Monte-Carlo tells the readings apart:
    the M variance is right, the paper's M^2 is not; the paper's non-SIC mean a_d + a_r
    breaks the outage guarantee, the worst-case mean keeps it."""
    s = strong_irs_scenario
    t = box_positions_m
    k, partner = 1, 2                                      # user 1 is next to the IRS
    u = s.users[k]
    rng = np.random.default_rng(77)
    n_pool = N_REAL * len(t)
    eps = 0.01
    h = channel.sample_effective_channel(s, t, u, phase.theorem1_phases_rad(s, t, u),
                                         N_REAL, rng, ELEMENTS)
    right = _mc_outage(h, outage.guaranteed_gain(s, t, k, "sic")).mean()
    m2 = _mc_outage(h, outage.guaranteed_gain(s.replace(irs_variance="m2"), t, k, "sic")).mean()
    assert abs(right - eps) <= 3 * _std(eps, n_pool)
    assert m2 < eps - 5 * _std(eps, n_pool)               # M^2 overstates the variance
    # dropping the factors of 2 of the ncx2 (a literal reading of marcum_q_function)
    mean, var = outage.effective_stats(s, t, u, "sic")
    wrong = var * stats.ncx2.ppf(eps, 2, mean**2 / var)
    assert _mc_outage(h, wrong).mean() < eps - 5 * _std(eps, n_pool)
    # non-SIC user with the partner's phases
    h = channel.sample_effective_channel(
        s, t, u, phase.theorem1_phases_rad(s, t, s.users[partner]), N_REAL, rng, ELEMENTS)
    paper = _mc_outage(h, outage.guaranteed_gain(s.replace(nsic_mean="paper"), t, k, "nsic"))
    worst = _mc_outage(h, outage.guaranteed_gain(s, t, k, "nsic"))
    assert paper.mean() > eps + 5 * _std(eps, n_pool)
    assert worst.mean() <= eps


# ---------------------------------------------------------------- roles, variants, API
def test_roles_and_switches(strong_irs_scenario, box_positions_m):
    s = strong_irs_scenario
    t = box_positions_m
    st = channel.link_stats(s, t, s.users[1])
    var = channel.effective_variance(s, t, s.users[1])
    for role, mean in (("sic", st.direct_los_amp + s.M * st.refl_los_amp),
                       ("oma", st.direct_los_amp + s.M * st.refl_los_amp),
                       ("nsic", np.maximum(st.direct_los_amp - s.M * st.refl_los_amp, 0))):
        np.testing.assert_allclose(outage.guaranteed_gain(s, t, 1, role),
                                   outage.gain_from_stats(mean, var, s.eps(role)), rtol=1e-12)
    paper_nsic = s.replace(nsic_mean="paper")
    np.testing.assert_allclose(outage.effective_stats(paper_nsic, t, s.users[1], "nsic")[0],
                               st.direct_los_amp + st.refl_los_amp, rtol=1e-12)
    # the SIC user's (aligned) gain is above the worst-case non-SIC gain
    assert np.all(outage.guaranteed_gain(s, t, 1, "sic") > outage.guaranteed_gain(s, t, 1, "nsic"))
    # no IRS: every role is the direct Rician link
    ni = s.replace(use_irs=False)
    g = [outage.guaranteed_gain(ni, t, 1, r) for r in ("sic", "nsic", "oma")]
    np.testing.assert_allclose(g[0], g[1], rtol=1e-14)
    np.testing.assert_allclose(
        g[0], outage.gain_from_stats(st.direct_los_amp, st.direct_scatter_var, 0.01), rtol=1e-12)
    with pytest.raises(ValueError, match=r"^role"):
        outage.guaranteed_gain(s, t, 1, "boss")
    with pytest.raises(ValueError, match=r"^role"):
        outage.effective_stats(ni, t, s.users[1], "pcsi")
    with pytest.raises(ValueError, match=r"^user"):
        outage.guaranteed_gain(s, t, 3, "sic")


def test_perfect_csi_gain(paper_scenario, box_positions_m):
    s = paper_scenario
    t = box_positions_m
    for k in range(s.K):
        u = s.users[k]
        ph = phase.theorem1_phases_rad(s, t, u)
        expect = np.abs(channel.perfect_csi_mean(s, t, u, ph)) ** 2
        np.testing.assert_allclose(outage.perfect_csi_gain(s, t, u), expect, rtol=1e-9)
        np.testing.assert_allclose(outage.guaranteed_gain(s, t, k, "pcsi"), expect, rtol=1e-9)
        pc = s.replace(perfect_csi=True)
        np.testing.assert_allclose(outage.guaranteed_gain(pc, t, k, "sic"), expect, rtol=1e-9)
        ni = s.replace(use_irs=False)
        d = np.linalg.norm(t - u, axis=1)
        np.testing.assert_allclose(outage.perfect_csi_gain(ni, t, u), 1e-5 / d**3.6, rtol=1e-12)
        # the outage-guaranteed gain is below the perfect-CSI gain (fading costs margin)
        assert np.all(outage.guaranteed_gain(s, t, k, "sic") < expect)


def test_vectorized_and_broadcast(paper_scenario, box_positions_m):
    s = paper_scenario
    t = box_positions_m
    users = s.users[[0, 1, 2, 2, 1, 0]]
    batch = outage.guaranteed_gain(s, t, users, "sic")
    rows = [outage.guaranteed_gain(s, t[i], users[i], "sic")[0] for i in range(len(t))]
    np.testing.assert_allclose(batch, rows, rtol=1e-13)
    np.testing.assert_allclose(outage.guaranteed_gain(s, t, 1, "sic"),
                               outage.guaranteed_gain(s, t, s.users[1], "sic"), rtol=0)
    # one UAV position, many users
    one = outage.guaranteed_gain(s, t[2], users, "sic")
    assert one.shape == (6,)
    np.testing.assert_allclose(one, outage.guaranteed_gain(s, np.repeat(t[2:3], 6, 0), users,
                                                           "sic"), rtol=0)


def test_gradient(paper_scenario, box_positions_m):
    s = paper_scenario
    t = box_positions_m + np.array([1.0, 1.0, 0.5])
    for role in ("sic", "nsic"):
        f, g = outage.guaranteed_gain_and_grad(s, t, 0, role)
        np.testing.assert_allclose(f, outage.guaranteed_gain(s, t, 0, role), rtol=0)
        h = 1e-3
        ref = np.stack([(outage.guaranteed_gain(s, t + h * e, 0, role)
                         - outage.guaranteed_gain(s, t - h * e, 0, role)) / (2 * h)
                        for e in np.eye(3)], axis=1)
        scale = np.linalg.norm(ref, axis=1, keepdims=True)
        assert np.all(np.abs(g - ref) <= 1e-5 * scale)
    # right above the user, descending increases the gain: d f / d z < 0
    u = s.users[0]
    f, g = outage.guaranteed_gain_and_grad(s, u + np.array([0.0, 0.0, 150.0]), 0, "sic")
    assert g[0, 2] < 0
    # broadcasting: one position, a batch of users
    f, g = outage.guaranteed_gain_and_grad(s, t[0], s.users, "sic")
    assert f.shape == (3,) and g.shape == (3, 3)
    with pytest.raises(ValueError, match=r"^step_m"):
        outage.guaranteed_gain_and_grad(s, t, 0, "sic", step_m=0.0)


def test_edge_positions(paper_scenario):
    s = paper_scenario
    t = np.array([[300.0, 150.0, 100.0], [0.0, 400.0, 100.0], [0.0, 400.0, 300.0]])
    for role in ("sic", "nsic", "oma", "pcsi"):
        f = outage.guaranteed_gain(s, t, 0, role)
        assert np.all(np.isfinite(f)) and np.all(f > 0)
