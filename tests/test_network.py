"""ReluNetwork: NumPy forward, CasADi MX form, affine map, interval bounds."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from irs_casadi.surrogate.network import ReluNetwork, random_network, stack_inputs

LO6 = np.array([0.0, 0.0, 100.0, 0.0, 0.0, 0.0])
HI6 = np.array([500.0, 500.0, 300.0, 500.0, 500.0, 0.0])


@pytest.fixture
def scaled_net() -> ReluNetwork:
    """A 6-200-100-1 network with realistic input/output scaling folded in."""
    rng = np.random.default_rng(7)
    net = random_network([6, 200, 100, 1], rng)
    half = np.where(HI6 > LO6, 0.5 * (HI6 - LO6), 1.0)
    return net.with_affine_io(0.5 * (HI6 + LO6), half, 0.0, 3.0e15)


def _box_points(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(LO6, HI6, (n, 6))


def test_casadi_matches_numpy(scaled_net: ReluNetwork) -> None:
    rng = np.random.default_rng(1)
    q = _box_points(rng, 257)
    f = scaled_net.casadi_function(q.shape[0])
    y_ca = np.asarray(f(q.T)).ravel()
    y_np = scaled_net.forward(q)
    np.testing.assert_allclose(y_ca, y_np, rtol=1e-9, atol=1e-9 * np.max(np.abs(y_np)))
    # expression over a symbolic batch, evaluated through an MX function with one column
    Q = ca.MX.sym("Q", 6, 1)
    g = ca.Function("g", [Q], [scaled_net.casadi_expr(Q)])
    assert float(g(q[3])) == pytest.approx(y_np[3], rel=1e-9)


def test_with_affine_io_is_exact() -> None:
    rng = np.random.default_rng(2)
    net = random_network([3, 8, 5, 1], rng)
    off, sc = np.array([1.0, -2.0, 3.0]), np.array([2.0, 0.5, 4.0])
    folded = net.with_affine_io(off, sc, 7.0, -3.0)
    q = rng.normal(size=(50, 3))
    np.testing.assert_allclose(folded.forward(q), -3.0 * net.forward((q - off) / sc) + 7.0,
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match=r"^in_scale"):
        net.with_affine_io(off, np.array([1.0, 0.0, 1.0]), 0.0, 1.0)


def test_affine_map_inside_region_and_gradient(scaled_net: ReluNetwork) -> None:
    rng = np.random.default_rng(3)
    q0 = _box_points(rng, 20)
    jac, c = scaled_net.affine_map(q0)
    # same value at the point itself
    np.testing.assert_allclose(np.einsum("bi,bi->b", jac, q0) + c, scaled_net.forward(q0),
                               rtol=1e-9)
    # nearby points with the same activation pattern lie on the same affine piece
    checked = 0
    for b in range(q0.shape[0]):
        q1 = q0[b] + 1e-3 * rng.standard_normal((30, 6))
        same = np.all([np.all(m1 == m0[b], axis=1) for m1, m0 in zip(
            scaled_net.activation_pattern(q1), scaled_net.activation_pattern(q0), strict=True)],
            axis=0)
        if np.any(same):
            np.testing.assert_allclose(q1[same] @ jac[b] + c[b], scaled_net.forward(q1[same]),
                                       rtol=1e-9)
            checked += int(same.sum())
    assert checked > 100
    # points with another pattern are generally not on the piece (the test can fail)
    far = q0[0] + np.array([200.0, -150.0, 80.0, 100.0, 50.0, 0.0])
    assert abs(far @ jac[0] + c[0] - scaled_net.forward(far)[0]) > 1e-6 * abs(c[0])
    # gradient = central finite differences where both steps stay in the region
    h = 1e-4
    n_fd = 0
    for b in range(10):
        for i, e in enumerate(np.eye(6)):
            qp, qm = q0[b] + h * e, q0[b] - h * e
            if not all(np.array_equal(a, m) for a, m in zip(
                    scaled_net.activation_pattern(qp), scaled_net.activation_pattern(qm),
                    strict=True)):
                continue
            fd = (scaled_net.forward(qp) - scaled_net.forward(qm))[0] / (2 * h)
            assert fd == pytest.approx(jac[b, i], rel=1e-6, abs=1e-9 * np.max(np.abs(jac[b])))
            n_fd += 1
    assert n_fd >= 50


def test_interval_bounds_contain_preactivations(scaled_net: ReluNetwork) -> None:
    rng = np.random.default_rng(4)
    q = _box_points(rng, 100_000)
    bounds = scaled_net.interval_bounds(LO6, HI6)
    pre = scaled_net.preactivations(q)
    assert len(bounds) == len(pre) == 2
    for (zl, zu), z in zip(bounds, pre, strict=True):
        assert zl.shape == zu.shape == (z.shape[1],)
        tol_l, tol_u = 1e-9 * np.abs(zl), 1e-9 * np.abs(zu)
        assert np.all(z >= zl[None, :] - tol_l) and np.all(z <= zu[None, :] + tol_u)
    # layer-1 bounds are tight: attained at box corners
    zu1 = bounds[0][1]
    w1, b1 = scaled_net.weights[0], scaled_net.biases[0]
    corner_hi = np.where(w1 > 0, HI6, LO6)         # maximizer per neuron
    np.testing.assert_allclose(np.einsum("ij,ij->i", w1, corner_hi) + b1, zu1, rtol=1e-12)
    # per-row boxes give the same as the single box when the rows repeat
    zl_b, zu_b = scaled_net.interval_bounds(np.tile(LO6, (3, 1)), np.tile(HI6, (3, 1)))[1]
    np.testing.assert_allclose(zl_b[1], bounds[1][0])
    np.testing.assert_allclose(zu_b[2], bounds[1][1])


def test_interval_bounds_hand_built() -> None:
    # x in [-1, 2];  z1 = [x, -2x + 1] in [-1, 2] x [-3, 3];  a = relu(z1) in [0, 2] x [0, 3]
    # z2 = a1 - a2 + 0.5 in [-2.5, 2.5] and z2' = 2 a1 + a2 - 1 in [-1, 6]
    net = ReluNetwork((np.array([[1.0], [-2.0]]), np.array([[1.0, -1.0], [2.0, 1.0]]),
                       np.array([[1.0, 1.0]])),
                      (np.array([0.0, 1.0]), np.array([0.5, -1.0]), np.array([0.0])))
    (l1, u1), (l2, u2) = net.interval_bounds([-1.0], [2.0])
    np.testing.assert_array_equal(l1, [-1.0, -3.0])
    np.testing.assert_array_equal(u1, [2.0, 3.0])
    np.testing.assert_array_equal(l2, [-2.5, -1.0])
    np.testing.assert_array_equal(u2, [2.5, 6.0])
    (act1, inact1), (act2, inact2) = net.stable_neurons([0.6], [2.0])
    # x in [0.6, 2]: z1 = x > 0 always on, -2x + 1 <= -0.2 always off;
    # then z2 = a1 + 0.5 in [1.1, 2.5] and z2' = 2 a1 - 1 in [0.2, 3]: both always on
    np.testing.assert_array_equal(act1, [True, False])
    np.testing.assert_array_equal(inact1, [False, True])
    np.testing.assert_array_equal(act2, [True, True])
    np.testing.assert_array_equal(inact2, [False, False])
    with pytest.raises(ValueError, match="lo must be <= hi"):
        net.interval_bounds([1.0], [0.0])


def test_validation_and_shapes() -> None:
    with pytest.raises(ValueError, match=r"^weights\[1\]"):
        ReluNetwork((np.ones((4, 6)), np.ones((1, 3))), (np.ones(4), np.ones(1)))
    with pytest.raises(ValueError, match=r"^weights\[-1\]"):
        ReluNetwork((np.ones((4, 6)), np.ones((2, 4))), (np.ones(4), np.ones(2)))
    with pytest.raises(ValueError, match="non-finite"):
        ReluNetwork((np.full((1, 2), np.nan),), (np.zeros(1),))
    net = random_network([6, 200, 100, 1], np.random.default_rng(0))
    assert net.hidden_sizes == (200, 100)
    assert net.n_parameters == 6 * 200 + 200 + 200 * 100 + 100 + 101
    q = stack_inputs(np.zeros((4, 3)), np.array([1.0, 2.0, 0.0]))
    assert q.shape == (4, 6) and np.all(q[:, 4] == 2.0)
    assert net.forward(q[0]).shape == (1,)
