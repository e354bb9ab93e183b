"""Theorem 1: the closed-form phases maximize |E[h_k]| of the SIC/OMA user.

Proved three ways: the phases reach the triangle-inequality bound a_d + M a_r (so
no phase vector can do better), random phase vectors never beat them, and a numerical
optimizer started from several points on a small IRS finds nothing better.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

from irs_casadi.system import channel, phase
from irs_casadi.system.scenario import Scenario


def _paper_phase_shift(s: Scenario, t, user):
    """Eq. ``phase_shift`` written from the paper's symbols (independent of the package)."""
    irs = s.irs
    mx, my = s.irs_elements

    def angles(p):
        dx, dy = abs(irs[0] - p[0]), abs(irs[1] - p[1])
        rho = np.hypot(dx, dy)
        d = np.linalg.norm(p - irs)
        sin_t = abs(p[2] - irs[2]) / d
        return sin_t * dy / rho, sin_t * dx / rho      # sin th cos xi, sin th sin xi

    ux_ra, uy_ra = angles(t)
    ux_rg, uy_rg = angles(user)
    d_ar = np.linalg.norm(t - irs)
    d_rg = np.linalg.norm(user - irs)
    d_ag = np.linalg.norm(t - user)
    k = 2 * np.pi * s.irs_spacing_m / s.wavelength_m
    out = np.empty(mx * my)
    for ix in range(mx):
        for iy in range(my):
            out[ix * my + iy] = (k * ix * (ux_rg - ux_ra) + k * iy * (uy_rg - uy_ra)
                                 + 2 * np.pi / s.wavelength_m * (d_ar + d_rg - d_ag))
    return out


def _positions(s: Scenario) -> np.ndarray:
    rng = np.random.default_rng(7)
    t = rng.uniform(s.tmin + np.array([5, 5, 0]), s.tmax - np.array([5, 5, 0]), size=(5, 3))
    return np.vstack([t, [[0.0, 400.0, 100.0]]])        # plus: directly above the IRS


@pytest.mark.parametrize("elements", [(10, 10), (2, 3)])
def test_matches_paper_equation(elements):
    s = Scenario(irs_elements=elements)
    t = _positions(s)[:5]
    for k in range(s.K):
        got = phase.theorem1_phases_rad(s, t, s.users[k])
        assert got.shape == (5, s.M)
        assert np.all((got >= 0) & (got < 2 * np.pi))
        for b in range(5):
            ref = _paper_phase_shift(s, t[b], s.users[k])
            np.testing.assert_allclose(np.exp(1j * got[b]), np.exp(1j * ref), atol=1e-9)


@pytest.mark.parametrize("elements", [(10, 10), (2, 3)])
def test_reaches_triangle_bound(elements):
    """|mu(phi*)| = a_d + M a_r, the largest value |a_d e^{j.} + a_r sum e^{j.}| can take."""
    s = Scenario(irs_elements=elements, alpha_rg=2.0)
    t = _positions(s)
    for k in range(s.K):
        ph = phase.theorem1_phases_rad(s, t, s.users[k])
        mu = channel.effective_mean(s, t, s.users[k], ph)
        st = channel.link_stats(s, t, s.users[k])
        bound = st.direct_los_amp + s.M * st.refl_los_amp
        np.testing.assert_allclose(np.abs(mu), bound, rtol=1e-10)
        # and the phase of the sum is the direct LoS phase (coherent with the direct path)
        np.testing.assert_allclose(np.exp(1j * np.angle(mu)),
                                   np.exp(1j * st.direct_los_phase_rad), atol=1e-8)


def test_beats_random_phases(strong_irs_scenario):
    s = strong_irs_scenario
    t = _positions(s)
    rng = np.random.default_rng(42)
    n_rand = 2000
    for k in range(s.K):
        best = np.abs(channel.effective_mean(s, t, s.users[k],
                                             phase.theorem1_phases_rad(s, t, s.users[k])))
        rand = rng.uniform(0, 2 * np.pi, (n_rand, s.M))
        for b in range(len(t)):
            mu = np.abs(channel.effective_mean(s, np.repeat(t[b:b + 1], n_rand, 0),
                                               s.users[k], rand))
            assert mu.max() < best[b]
            # the random vectors are a fair competition: they span a visible range
            assert mu.max() - mu.min() > 1e-3 * best[b]
        # small perturbations of the optimum are worse too (it is a strict maximum)
        ph = phase.theorem1_phases_rad(s, t, s.users[k])
        pert = np.abs(channel.effective_mean(s, t, s.users[k],
                                             ph + 0.3 * rng.standard_normal(ph.shape)))
        assert np.all(pert < best)


def test_beats_numerical_optimum_small_irs():
    """scipy from several starts on a 2 x 3 IRS: never better, and finds the same value."""
    s = Scenario(irs_elements=(2, 3), alpha_rg=2.0)
    t = _positions(s)
    rng = np.random.default_rng(0)
    for k in range(s.K):
        u = s.users[k]
        for b in range(len(t)):
            tb = t[b:b + 1]
            best = np.abs(channel.effective_mean(s, tb, u, phase.theorem1_phases_rad(s, tb, u)))
            scale = best[0] ** 2

            # |mu(phi)|^2 / best^2 with mu = c + a_r sum_m e^{j(psi_m + phi_m)}, and its gradient
            st = channel.link_stats(s, tb, u)
            c = (st.direct_los_amp * np.exp(1j * st.direct_los_phase_rad))[0]
            a_r = st.refl_los_amp[0]
            psi = channel.cascaded_los_phase_rad(s, tb, u)[0]

            def neg(phi, c=c, a_r=a_r, psi=psi, scale=scale):
                e = a_r * np.exp(1j * (psi + phi))
                mu = c + e.sum()
                return -abs(mu) ** 2 / scale, -2.0 * np.real(np.conj(mu) * 1j * e) / scale

            phi0 = rng.uniform(0, 2 * np.pi, s.M)
            mu0 = channel.effective_mean(s, tb, u, phi0[None, :])[0]
            assert np.isclose(-neg(phi0)[0], abs(mu0) ** 2 / scale, rtol=1e-12)
            found = []
            for _ in range(5):
                res = optimize.minimize(neg, rng.uniform(0, 2 * np.pi, s.M), jac=True,
                                        method="BFGS", options={"gtol": 1e-12})
                found.append(-res.fun)
            assert max(found) <= 1.0 + 1e-9
            assert max(found) > 1.0 - 1e-6                 # the optimizer reaches Theorem 1


def test_printed_delay_sign_would_not_align(strong_irs_scenario):
    """With the printed (h^RG)^H delay e^{+j 2 pi d_RG / lambda} the Theorem-1 phases leave
    the reflected path rotated against the direct one: the Appendix's convention is the one
    Theorem 1 is exact for (docs/deviations.md)."""
    s = strong_irs_scenario
    t = _positions(s)
    u = s.users[1]
    ph = phase.theorem1_phases_rad(s, t, u)
    st = channel.link_stats(s, t, u)
    d_rg = np.linalg.norm(u - s.irs)
    psi_printed = channel.cascaded_los_phase_rad(s, t, u) + 4 * np.pi * d_rg / s.wavelength_m
    mu_printed = (st.direct_los_amp * np.exp(1j * st.direct_los_phase_rad)
                  + st.refl_los_amp * np.sum(np.exp(1j * (psi_printed + ph)), axis=-1))
    assert np.all(np.abs(mu_printed) < st.direct_los_amp + s.M * st.refl_los_amp
                  - 1e-3 * s.M * st.refl_los_amp)


def test_schedule_phases(paper_scenario, box_positions_m):
    s = paper_scenario
    t = box_positions_m
    sched = np.array([[0, 1], [1, 1], [-1, -1], [2, 0], [0, 2], [1, 2]])
    ph = phase.schedule_phases_rad(s, t, sched)
    assert ph.shape == (6, s.M)
    assert np.all(ph[2] == 0.0)
    for n in (0, 1, 3, 4, 5):
        np.testing.assert_allclose(
            ph[n], phase.theorem1_phases_rad(s, t[n], s.users[sched[n, 0]])[0], rtol=1e-13)
