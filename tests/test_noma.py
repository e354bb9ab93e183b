"""NOMA rates and decoding thresholds: inverses of each other, NumPy and CasADi alike."""

from __future__ import annotations

import casadi as ca
import numpy as np

from irs_casadi import _math, noma

NOISE_W = 1e-19


def test_direct_rate_and_threshold_are_inverse():
    rng = np.random.default_rng(1)
    p = 10.0 ** rng.uniform(-6, 0.6, 50)
    r = rng.uniform(0.1, 8.0, 50)
    g = noma.threshold_direct(r, p, NOISE_W)
    np.testing.assert_allclose(g, NOISE_W * (2.0**r - 1) / p, rtol=1e-12)
    np.testing.assert_allclose(noma.rate_direct_bps_hz(p, g, NOISE_W), r, rtol=1e-12)
    # above the threshold the rate is decodable, below it is not
    assert np.all(noma.rate_direct_bps_hz(p, 1.01 * g, NOISE_W) > r)
    assert np.all(noma.rate_direct_bps_hz(p, 0.99 * g, NOISE_W) < r)


def test_interfered_rate_and_threshold_are_inverse():
    rng = np.random.default_rng(2)
    r = rng.uniform(0.1, 3.0, 50)
    p_i = 10.0 ** rng.uniform(-6, -2, 50)
    p = p_i * (2.0**r - 1) * rng.uniform(1.5, 20.0, 50)           # decodable: p > p_i (2^r - 1)
    g = noma.threshold_interfered(r, p, p_i, NOISE_W)
    x = 2.0**r - 1
    np.testing.assert_allclose(g, NOISE_W * x / (p - p_i * x), rtol=1e-12)
    np.testing.assert_allclose(noma.rate_interfered_bps_hz(p, p_i, g, NOISE_W), r, rtol=1e-10)
    assert np.all(noma.rate_interfered_bps_hz(p, p_i, 1.01 * g, NOISE_W) > r)
    # the interference-limited rate is capped: log2(1 + p / p_i) at infinite gain
    big = noma.rate_interfered_bps_hz(p, p_i, 1e300, NOISE_W)
    np.testing.assert_allclose(big, np.log2(1 + p / p_i), rtol=1e-12)


def test_threshold_edge_cases():
    assert noma.threshold_direct(0.0, 1.0, NOISE_W) == 0.0
    assert noma.threshold_direct(1.0, 0.0, NOISE_W) == np.inf
    assert noma.threshold_direct(0.0, 0.0, NOISE_W) == 0.0
    # not decodable at any gain when p <= p_i (2^r - 1)
    assert noma.threshold_interfered(1.0, 1.0, 1.0, NOISE_W) == np.inf
    assert noma.threshold_interfered(1.0, 0.5, 1.0, NOISE_W) == np.inf
    assert noma.threshold_interfered(0.0, 0.0, 1.0, NOISE_W) == 0.0


def test_casadi_matches_numpy():
    p, pi_, g = ca.MX.sym("p"), ca.MX.sym("pi"), ca.MX.sym("g")
    f = ca.Function("r", [p, pi_, g], [noma.rate_direct_bps_hz(p, g, NOISE_W),
                                       noma.rate_interfered_bps_hz(p, pi_, g, NOISE_W)])
    vals = (0.3, 0.05, 2e-17)
    r1, r2 = (float(v) for v in f(*vals))
    assert np.isclose(r1, noma.rate_direct_bps_hz(vals[0], vals[2], NOISE_W), rtol=1e-14)
    assert np.isclose(r2, noma.rate_interfered_bps_hz(*vals, NOISE_W), rtol=1e-14)
    assert np.isclose(r1, np.log2(1 + 0.3 * 2e-17 / NOISE_W), rtol=1e-14)


def test_math_helpers_dispatch():
    x = np.array([0.5, 2.0, 8.0])
    sym = ca.MX.sym("x", 3)
    for name, ref in (("sqrt", np.sqrt), ("log", np.log), ("log2", np.log2), ("exp", np.exp)):
        fn = getattr(_math, name)
        np.testing.assert_allclose(fn(x), ref(x), rtol=1e-15)
        assert _math.is_symbolic(fn(sym))
        np.testing.assert_allclose(np.asarray(ca.Function("f", [sym], [fn(sym)])(x)).ravel(),
                                   ref(x), rtol=1e-14)
    np.testing.assert_array_equal(_math.fmax(x, 1.0), [1.0, 2.0, 8.0])
    f = ca.Function("m", [sym], [_math.fmax(sym, 1.0)])
    np.testing.assert_array_equal(np.asarray(f(x)).ravel(), [1.0, 2.0, 8.0])
    assert not _math.is_symbolic(x) and _math.is_symbolic(ca.DM(1.0))
