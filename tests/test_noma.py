"""NOMA rates and decoding thresholds: inverses of each other, NumPy and CasADi alike."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from irs_casadi.common import backend as _math
from irs_casadi.system import noma

NOISE_W = 1e-19
LN2 = float(np.log(2.0))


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


def test_small_rates_come_back_from_their_thresholds():
    # log2(1 + x) rounds 1 + x and loses u / x of the rate; log1p keeps it, so the
    # threshold of a small rate is its own gain to a few ulps
    rng = np.random.default_rng(3)
    p = 10.0 ** rng.uniform(-3, 0.5, 200)
    g = NOISE_W * 10.0 ** rng.uniform(-9, -3, 200) / p          # SNR 1e-9 .. 1e-3
    r = noma.rate_direct_bps_hz(p, g, NOISE_W)
    np.testing.assert_allclose(noma.threshold_direct(r, p, NOISE_W), g, rtol=1e-13)
    p_i = p * 10.0 ** rng.uniform(0, 3, 200)
    r_i = noma.rate_interfered_bps_hz(p, p_i, g, NOISE_W)
    np.testing.assert_allclose(noma.threshold_interfered(r_i, p, p_i, NOISE_W), g, rtol=1e-13)
    # the CasADi form is the same formula
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [_math.log2_1p(x)])
    np.testing.assert_allclose(float(f(1e-12)), np.log1p(1e-12) / LN2, rtol=1e-15)


def test_design_nsic_gain_keeps_the_threshold_below_the_gain_near_saturation():
    # the non-SIC user served near its ceiling log2(1 + p / p_i) with a strong
    # interferer: the threshold's denominator cancels to p s2 / (p_i g), so the rate's
    # rounding comes back amplified by p_i g / s2 (the certificate failed K = 8, T = 100 s
    # NI at a relative outage excess of 1.5e-6 this way)
    rng = np.random.default_rng(4)
    n = 4000
    p_peak = 4.0
    p_i = rng.uniform(0.9, 0.999, n) * p_peak
    p = p_peak - p_i
    g = NOISE_W * 10.0 ** rng.uniform(5, 10, n) / p_i             # interferer SNR 1e5 .. 1e10
    rm = noma.RateModel(NOISE_W)
    raw = rm.effective_nsic_gain(g, 2.0 * g)
    thr_raw = rm.threshold_interfered(rm.interfered_bps_hz(p, p_i, raw), p, p_i)
    assert np.any(thr_raw > g * (1 + 1e-9))          # the plain gain overshoots
    design = rm.design_nsic_gain(g, 2.0 * g, p_peak)
    assert np.all(design < g)
    r = rm.interfered_bps_hz(p, p_i, design)
    assert np.all(rm.threshold_interfered(r, p, p_i) <= g)
    # and what it costs: at most eta / ln 2 of the rate, far less near saturation
    eta = 1.0 - design / g
    assert np.all(eta <= noma.MAX_DESIGN_HEADROOM)
    loss = rm.interfered_bps_hz(p, p_i, raw) - r
    assert np.all(loss >= 0) and np.all(loss <= eta / LN2 * rm.interfered_bps_hz(p, p_i, raw))
    # where the stage-I gain is the smaller one, it is the one rounded down
    np.testing.assert_allclose(rm.design_nsic_gain(2.0 * g, g, p_peak), design, rtol=0)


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
    for name, ref in (("sqrt", np.sqrt), ("log2", np.log2), ("exp", np.exp)):
        fn = getattr(_math, name)
        np.testing.assert_allclose(fn(x), ref(x), rtol=1e-15)
        assert _math.is_symbolic(fn(sym))
        np.testing.assert_allclose(np.asarray(ca.Function("f", [sym], [fn(sym)])(x)).ravel(),
                                   ref(x), rtol=1e-14)
    np.testing.assert_array_equal(_math.fmax(x, 1.0), [1.0, 2.0, 8.0])
    f = ca.Function("m", [sym], [_math.fmax(sym, 1.0)])
    np.testing.assert_array_equal(np.asarray(f(x)).ravel(), [1.0, 2.0, 8.0])
    assert not _math.is_symbolic(x) and _math.is_symbolic(ca.DM(1.0))


# ---------------------------------------------------------------------- RateModel
def test_rate_model_validates_noise():
    for bad in (0.0, -1.0, float("nan"), float("inf"), True, "1e-19"):
        with pytest.raises(ValueError, match=r"^noise_w"):
            noma.RateModel(bad)


def test_min_power_inverts_the_rates_and_stage_one_takes_the_min():
    rng = np.random.default_rng(4)
    rm = noma.RateModel(NOISE_W)
    f_sic = 10.0 ** rng.uniform(-17, -14, 40)
    f_nsic = 10.0 ** rng.uniform(-17, -14, 40)
    g = rm.effective_nsic_gain(f_nsic, f_sic)
    np.testing.assert_array_equal(g, np.where(f_nsic < f_sic, f_nsic, f_sic))
    r1, r2 = rng.uniform(0.0, 6.0, 40), rng.uniform(0.0, 4.0, 40)
    p1, p2 = rm.min_power_w(r1, r2, f_sic, g)
    np.testing.assert_allclose(rm.direct_bps_hz(p1, f_sic), r1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rm.interfered_bps_hz(p2, p1, g), r2, rtol=1e-10, atol=1e-12)
    # 1 % less power misses the rate: the powers are minimal, not just sufficient
    assert np.all(rm.interfered_bps_hz(0.99 * p2, p1, g)[r2 > 0.1] < r2[r2 > 0.1])
    assert np.all(rm.direct_bps_hz(0.99 * p1, f_sic)[r1 > 0.1] < r1[r1 > 0.1])
    # r2 = 0 is OMA
    q1, q2 = rm.min_power_w(r1, 0.0 * r2, f_sic, g)
    np.testing.assert_array_equal(q1, p1)
    assert np.all(q2 == 0.0)
    # the normalized form: powers in units of 1/a, total in the convex form
    a, b = f_sic / NOISE_W, g / NOISE_W
    s1, s2 = rm.slot_power_w(r1, r2, a, b)
    np.testing.assert_allclose(s1, p1, rtol=1e-12)
    np.testing.assert_allclose(s2, p2, rtol=1e-12)
    np.testing.assert_allclose(rm.slot_total_power(r1, r2, 1.0 / a, 1.0 / b - 1.0 / a),
                               p1 + p2, rtol=1e-9)


def test_peak_capacity_is_the_rate_at_peak_power():
    rm = noma.RateModel(NOISE_W)
    g = np.array([1e-18, 1e-16, 3e-15])
    cap = rm.peak_capacity_bps_hz(g, 0.5)
    np.testing.assert_allclose(cap, np.log2(1.0 + 0.5 * g / NOISE_W), rtol=1e-15)
    np.testing.assert_array_equal(cap, rm.direct_bps_hz(0.5, g))


def test_rate_model_casadi_matches_numpy():
    rm = noma.RateModel(NOISE_W)
    x = ca.MX.sym("x", 4)
    vals = np.array([0.3, 0.05, 2e-17, 7e-17])
    exprs = [rm.direct_bps_hz(x[0], x[2]), rm.interfered_bps_hz(x[0], x[1], x[3]),
             rm.effective_nsic_gain(x[2], x[3]), rm.peak_capacity_bps_hz(x[2], x[0]),
             *rm.slot_power_w(x[0], x[1], x[2] / NOISE_W, x[3] / NOISE_W),
             rm.slot_total_power(x[0], x[1], x[2], x[3]),
             rm.perspective_rate_bps_hz(x[0], x[1], x[2])]
    got = [float(v) for v in ca.Function("f", [x], exprs)(vals)]
    p, pi_, g1, g2 = vals
    want = [rm.direct_bps_hz(p, g1), rm.interfered_bps_hz(p, pi_, g2), min(g1, g2),
            rm.peak_capacity_bps_hz(g1, p), *rm.slot_power_w(p, pi_, g1 / NOISE_W, g2 / NOISE_W),
            rm.slot_total_power(p, pi_, g1, g2), rm.perspective_rate_bps_hz(p, pi_, g1)]
    np.testing.assert_allclose(got, want, rtol=1e-13)


def test_rate_tangents_are_derivatives_and_upper_bounds():
    rm = noma.RateModel(1.0)
    f = rm.rate_tangents()
    rng = np.random.default_rng(5)
    for _ in range(20):
        s, y, g = rng.uniform(0.05, 1.0), 10 ** rng.uniform(-3, 0), 10 ** rng.uniform(0, 3)
        h, ds, dy = (float(v) for v in f(s, y, g))
        assert h == pytest.approx(s * np.log2(1 + y * g / s), rel=1e-13)
        # hand-derived partials of the perspective (independent of the AD)
        q = s + y * g
        assert ds == pytest.approx(np.log(q / s) / LN2 - y * g / (q * LN2), rel=1e-10)
        assert dy == pytest.approx(s * g / (q * LN2), rel=1e-10)
        # concave: the tangent plane lies above h everywhere
        s2, y2 = rng.uniform(0.01, 1.0, 50), 10 ** rng.uniform(-4, 0, 50)
        h2 = s2 * np.log2(1 + y2 * g / s2)
        assert np.all(h + ds * (s2 - s) + dy * (y2 - y) >= h2 - 1e-12)
    # the vectorized expansion used by the SCA is the same plane
    sv, yv, gv = (ca.MX.sym(n, 3) for n in "syg")
    sl, yl = ca.MX.sym("sl", 3), ca.MX.sym("yl", 3)
    up = ca.Function("u", [sv, yv, gv, sl, yl], [rm.tangent_upper_bound(sv, yv, gv, sl, yl)])
    a = [np.array([0.2, 0.5, 0.9]), np.array([0.1, 0.3, 0.02]), np.array([3.0, 40.0, 800.0]),
         np.array([0.3, 0.5, 0.6]), np.array([0.2, 0.1, 0.05])]
    got = np.asarray(up(*a)).ravel()
    for i in range(3):
        h, ds, dy = (float(v) for v in f(a[3][i], a[4][i], a[2][i]))
        assert got[i] == pytest.approx(h + ds * (a[0][i] - a[3][i]) + dy * (a[1][i] - a[4][i]),
                                       rel=1e-12)
