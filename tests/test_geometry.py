"""Geometry: distances, elevation, the paper's absolute-value UPA angles, edge cases."""

from __future__ import annotations

import numpy as np

from irs_casadi.system import geometry


def test_distance_broadcasts():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 2.0]])
    assert np.allclose(geometry.distance_m(a, [0.0, 0.0, 0.0]), [0.0, 3.0])
    pts = np.zeros((4, 5, 3))
    pts[..., 0] = 3.0
    pts[..., 1] = 4.0
    d = geometry.distance_m(pts, np.zeros(3))
    assert d.shape == (4, 5) and np.allclose(d, 5.0)


def test_elevation():
    user = np.array([300.0, 150.0, 0.0])
    t = np.array([[300.0, 150.0, 150.0],        # directly above: pi/2
                  [400.0, 150.0, 100.0],        # 45 degrees
                  [300.0, 150.0 + 100.0 * np.sqrt(3.0), 100.0],   # 30 degrees
                  [300.0, 150.0, 0.0]])         # at the user: limit pi/2, no NaN
    el = geometry.elevation_rad(t, user)
    np.testing.assert_allclose(el, [np.pi / 2, np.pi / 4, np.pi / 6, np.pi / 2], atol=1e-12)
    # the paper's arcsin(z / d) for ground users; relative height for raised users
    raised = user + np.array([0.0, 0.0, 50.0])
    assert np.isclose(geometry.elevation_rad([400.0, 150.0, 150.0], raised), np.pi / 4)


def test_upa_direction_paper_formula():
    rng = np.random.default_rng(3)
    irs = np.array([0.0, 400.0, 30.0])
    p = rng.uniform([0, 0, 0], [500, 500, 300], size=(50, 3))
    ux, uy = geometry.upa_direction(irs, p)
    dx, dy, dz = (np.abs(irs[i] - p[:, i]) for i in range(3))
    rho = np.hypot(dx, dy)
    d = np.sqrt(rho**2 + dz**2)
    # sin(theta) = |z - H_R| / d; sin(xi) = |x_R - x| / rho; cos(xi) = |y_R - y| / rho
    np.testing.assert_allclose(ux, dz / d * dy / rho, rtol=1e-13)
    np.testing.assert_allclose(uy, dz / d * dx / rho, rtol=1e-13)
    assert np.all(ux >= 0) and np.all(uy >= 0)
    np.testing.assert_allclose(ux**2 + uy**2, (dz / d) ** 2, rtol=1e-12)
    # absolute values: mirror images about the IRS give the same angles
    mirror = 2 * irs - p
    mux, muy = geometry.upa_direction(irs, mirror)
    np.testing.assert_allclose(mux, ux, rtol=1e-12)
    np.testing.assert_allclose(muy, uy, rtol=1e-12)


def test_upa_direction_edge_cases():
    irs = np.array([0.0, 400.0, 30.0])
    above = np.array([[0.0, 400.0, 150.0], [0.0, 400.0, 30.0]])
    ux, uy = geometry.upa_direction(irs, above)
    assert np.all(np.isfinite(ux)) and np.all(np.isfinite(uy))
    # directly above: xi = 0, the limit along x = x_R, so u = (1, 0)
    np.testing.assert_allclose([ux[0], uy[0]], [1.0, 0.0], atol=1e-15)
    near = np.array([0.0, 400.0 + 1e-9, 150.0])
    nux, nuy = geometry.upa_direction(irs, near)
    np.testing.assert_allclose([nux, nuy], [ux[0], uy[0]], atol=1e-9)
    # at the IRS itself: no direction, u = (0, 0)
    assert ux[1] == 0.0 and uy[1] == 0.0
