"""Gain providers: exact, surrogate (ReLU network) and perfect-CSI gains."""

from __future__ import annotations

import types

import numpy as np
import pytest

from irs_casadi.optimizer import gains
from irs_casadi.surrogate.network import random_network, stack_inputs
from irs_casadi.system import outage
from irs_casadi.system.scenario import Scenario

SC = Scenario(N=20, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0), (100.0, 450.0, 0.0)))


def _positions(rng: np.random.Generator, b: int) -> np.ndarray:
    return SC.tmin + (SC.tmax - SC.tmin) * rng.random((b, 3))


@pytest.mark.parametrize("role", ["sic", "nsic", "oma"])
def test_exact_gain_matches_outage_and_gradient_matches_fd(role: str) -> None:
    rng = np.random.default_rng(1)
    t = _positions(rng, 12)
    users = rng.integers(0, SC.K, 12)
    prov = gains.ExactGains(SC)
    f = prov.gain(t, users, role)
    np.testing.assert_allclose(f, outage.guaranteed_gain(SC, t, SC.users[users], role), rtol=0)
    u, du = prov.inv_gain_affine(t, users, role)
    np.testing.assert_allclose(u, 1.0 / f, rtol=1e-12)
    # independent central differences of 1/f with a much larger step
    h = 0.5
    fd = np.empty_like(du)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd[:, i] = (1.0 / outage.guaranteed_gain(SC, t + e, SC.users[users], role)
                    - 1.0 / outage.guaranteed_gain(SC, t - e, SC.users[users], role)) / (2 * h)
    scale = np.max(np.abs(fd), axis=1, keepdims=True)
    assert np.max(np.abs(du - fd) / scale) < 1e-3
    # the gradient points away from the user (u = 1/f grows with distance) on average
    radial = t - SC.users[users]
    assert np.mean(np.sum(du * radial, axis=1) > 0) > 0.8


def test_perfect_csi_gain_and_gradient() -> None:
    rng = np.random.default_rng(2)
    t = _positions(rng, 10)
    users = rng.integers(0, SC.K, 10)
    prov = gains.PerfectCsiGains(SC)
    f = prov.gain(t, users, "sic")
    np.testing.assert_allclose(f, outage.perfect_csi_gain(SC, t, SC.users[users], "sic"))
    # perfect CSI (no outage margin) is above the outage-guaranteed gain
    assert np.all(f > gains.ExactGains(SC).gain(t, users, "sic"))
    _, du = prov.inv_gain_affine(t, users, "sic")
    h = 1e-2
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (1.0 / prov.gain(t + e, users, "sic") - 1.0 / prov.gain(t - e, users, "sic")) / (2 * h)
        np.testing.assert_allclose(du[:, i], fd, rtol=1e-5, atol=1e-9 * np.max(np.abs(fd)))
    assert prov.network("sic") is None


def test_surrogate_affine_map_is_exact_inside_activation_region() -> None:
    rng = np.random.default_rng(3)
    net = random_network([6, 16, 8, 1], rng)
    prov = gains.SurrogateGains(SC, {"sic": net, "nsic": net, "oma": net})
    t = _positions(rng, 40)
    users = rng.integers(0, SC.K, 40)
    u, du = prov.inv_gain_affine(t, users, "sic")
    q = stack_inputs(t, SC.users[users])
    np.testing.assert_allclose(u, net.forward(q), rtol=1e-12, atol=1e-12)
    step = 1e-3 * rng.standard_normal((40, 3))
    same = np.array([all(np.array_equal(a[i], b[i]) for a, b in
                         zip(net.activation_pattern(q), net.activation_pattern(
                             stack_inputs(t + step, SC.users[users])), strict=True))
                     for i in range(40)])
    assert same.sum() >= 30
    moved = prov.inv_gain(t + step, users, "sic")
    pred = u + np.sum(du * step, axis=1)
    np.testing.assert_allclose(moved[same], pred[same], rtol=1e-9, atol=1e-9)
    assert prov.network("nsic") is net


def test_surrogate_accepts_duck_typed_objects_and_guards_sign() -> None:
    rng = np.random.default_rng(4)
    net = random_network([6, 8, 1], rng)
    holder = types.SimpleNamespace(network=net)
    prov = gains.SurrogateGains(SC, {"sic": holder})
    t = _positions(rng, 200)
    users = np.zeros(200, dtype=int)
    u = prov.inv_gain(t, users, "sic")
    assert np.any(u <= 0) and np.any(u > 0)      # random weights: both signs occur
    with pytest.raises(ValueError, match=r"^role"):
        prov.gain(t, users, "sic")
    ok = u > 0
    np.testing.assert_allclose(prov.gain(t[ok], users[ok], "sic"), 1.0 / u[ok])
    with pytest.raises(ValueError, match=r"^role"):
        prov.inv_gain(t, users, "nsic")           # no surrogate for that role
    with pytest.raises(ValueError, match=r"^surrogates"):
        gains.SurrogateGains(SC, {"sic": object()})
    with pytest.raises(ValueError, match=r"^role"):
        gains.SurrogateGains(SC, {"pcsi": net})


def test_gain_table_shapes_and_values() -> None:
    rng = np.random.default_rng(5)
    traj = _positions(rng, 7)
    prov = gains.ExactGains(SC)
    table = prov.gain_table(traj)
    assert set(table) == {"sic", "nsic", "oma"}
    for role, arr in table.items():
        assert arr.shape == (7, SC.K)
        for k in range(SC.K):
            np.testing.assert_allclose(arr[:, k], outage.guaranteed_gain(SC, traj, k, role))
    np.testing.assert_array_equal(table["oma"], table["sic"])      # eps_oma == eps_sic
    # a different OMA outage target gives a different OMA gain
    sc2 = SC.replace(eps_oma=0.05)
    t2 = gains.ExactGains(sc2).gain_table(traj)
    assert np.all(t2["oma"] > t2["sic"])
    # the non-SIC user's gain (IRS aligned elsewhere) is never above the aligned one
    assert np.all(table["nsic"] <= table["sic"] * (1 + 1e-12))
    # surrogate table: three different networks, each shifted so that u > 0 on traj
    # (random weights give both signs), checked entry by entry against 1 / forward
    nets = {}
    for role in ("sic", "nsic", "oma"):
        raw = random_network([6, 8, 1], rng)
        u_raw = raw.forward(stack_inputs(np.repeat(traj, SC.K, 0), np.tile(SC.users, (7, 1))))
        nets[role] = raw.with_affine_io(np.zeros(6), np.ones(6), 1.0 - float(u_raw.min()), 1.0)
    st = gains.SurrogateGains(SC, nets)
    st_table = st.gain_table(traj)
    assert set(st_table) == {"sic", "nsic", "oma"}
    for role, arr in st_table.items():
        assert arr.shape == (7, SC.K)
        for n in range(7):
            for k in range(SC.K):
                q = stack_inputs(traj[n:n + 1], SC.users[k:k + 1])
                u_nk = float(nets[role].forward(q)[0])
                assert u_nk >= 1.0 - 1e-9
                assert arr[n, k] == pytest.approx(1.0 / u_nk, rel=1e-12, abs=0)
    # distinct networks: the roles' tables are not copies of each other
    assert not np.allclose(st_table["nsic"], st_table["sic"], rtol=1e-6, atol=0)
    assert not np.allclose(st_table["oma"], st_table["sic"], rtol=1e-6, atol=0)


def test_input_validation() -> None:
    prov = gains.ExactGains(SC)
    with pytest.raises(ValueError, match=r"^role"):
        prov.gain(np.zeros((1, 3)) + 100, [0], "foo")
    with pytest.raises(ValueError, match=r"^users"):
        prov.gain(np.zeros((1, 3)) + 100, [SC.K], "sic")
    with pytest.raises(ValueError, match=r"^t_m"):
        prov.gain(np.zeros((2, 2)), [0, 0], "sic")
    with pytest.raises(ValueError, match=r"^step_m"):
        gains.ExactGains(SC, step_m=0.0)


def test_from_models_loads_each_role_once(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(6)
    calls: list[str] = []

    def load_for_scenario(scenario, role, models_dir=None, allow_mismatch=False):
        calls.append(role)
        serves = ("sic", "oma") if role == "sic" else (role,)
        return types.SimpleNamespace(network=random_network([6, 4, 1], rng), serves=serves)

    from irs_casadi.surrogate import artefact
    monkeypatch.setattr(artefact, "load_for_scenario", load_for_scenario)
    prov = gains.SurrogateGains.from_models(SC, models_dir="nowhere")
    assert calls == ["sic", "nsic"]
    assert prov.network("oma") is prov.network("sic")
    assert isinstance(prov, gains.GainProvider)
