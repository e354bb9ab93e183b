"""Subproblem 2: trajectory for a fixed schedule and power (affine and big-M SCA)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import nnls

from irs_casadi.optimizer import gains
from irs_casadi.optimizer.trajectory.sca import solve_trajectory
from irs_casadi.optimizer.trajectory.settings import TrajectorySettings
from irs_casadi.surrogate.network import ReluNetwork, stack_inputs
from irs_casadi.system import flight, noma
from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows.schemes import round_robin_oma

USERS2 = ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0))


# ---------------------------------------------------------------------- helpers
def bumped(sc: Scenario, amp_xy_m: float = 100.0, amp_z_m: float = -30.0) -> np.ndarray:
    """A smooth flyable trajectory t0 -> tF bulging sideways (and down) by a half sine."""
    s = np.linspace(0.0, 1.0, sc.N)[:, None]
    t0, tf = np.asarray(sc.t0_m), np.asarray(sc.tF_m)
    d = tf - t0
    perp = np.array([-d[1], d[0], 0.0]) / np.hypot(d[0], d[1])
    b = np.sin(np.pi * s)
    return t0 + s * d + amp_xy_m * b * perp + amp_z_m * b * np.array([0.0, 0.0, 1.0])


def rr_powers(sc: Scenario, traj: np.ndarray, prov, margin: float):
    """OMA round robin with powers that give every user margin * R_min on ``traj``."""
    return round_robin_oma(sc, prov.gain_table(traj)["oma"], margin)

def noma_powers(sc: Scenario, traj: np.ndarray, prov, margin: float):
    """K = 2: NOMA slots [0, 1] alternating with OMA slots of user 1 (rates margin R_min)."""
    n = sc.N
    sched = np.zeros((n, 2), dtype=int)
    sched[0::2] = [0, 1]
    sched[1::2] = [1, 1]
    noma_slots = np.arange(0, n, 2)
    oma_slots = np.arange(1, n, 2)
    p = np.zeros((n, 2))
    r0 = margin * sc.rmin[0] * n / len(noma_slots)
    f_sic = prov.gain(traj[noma_slots], np.zeros(len(noma_slots), int), "sic")
    f_ns = prov.gain(traj[noma_slots], np.ones(len(noma_slots), int), "nsic")
    g = np.minimum(f_sic, f_ns)
    p[noma_slots, 0] = np.expm1(r0 * np.log(2.0)) * sc.noise_w / f_sic
    r1_noma = 1.0
    x = np.expm1(r1_noma * np.log(2.0))
    p[noma_slots, 1] = x * (p[noma_slots, 0] + sc.noise_w / g)
    r1_oma = (margin * sc.rmin[1] * n - r1_noma * len(noma_slots)) / len(oma_slots)
    f_oma = prov.gain(traj[oma_slots], np.ones(len(oma_slots), int), "oma")
    p[oma_slots, 1] = np.expm1(r1_oma * np.log(2.0)) * sc.noise_w / f_oma
    return sched, p


def true_avg_rates(sc: Scenario, sched: np.ndarray, p: np.ndarray, prov, traj: np.ndarray):
    """Average rates (K,) recomputed from the provider's gains (independent of the solver)."""
    tot = np.zeros(sc.K)
    for n in range(sc.N):
        a, b = sched[n]
        if a < 0:
            continue
        t = traj[n:n + 1]
        if a == b:
            tot[a] += noma.rate_direct_bps_hz(p[n, a], prov.gain(t, [a], "oma")[0], sc.noise_w)
        else:
            fs = prov.gain(t, [a], "sic")[0]
            tot[a] += noma.rate_direct_bps_hz(p[n, a], fs, sc.noise_w)
            g = min(fs, prov.gain(t, [b], "nsic")[0])
            tot[b] += noma.rate_interfered_bps_hz(p[n, b], p[n, a], g, sc.noise_w)
    return tot / sc.N


def assert_flyable(sc: Scenario, traj: np.ndarray, tol: float = 1e-6) -> None:
    """C10-C14 checked directly from the positions."""
    np.testing.assert_allclose(traj[0], sc.t0_m, atol=1e-9)
    np.testing.assert_allclose(traj[-1], sc.tF_m, atol=1e-9)
    assert np.all(traj >= np.asarray(sc.tmin) - tol)
    assert np.all(traj <= np.asarray(sc.tmax) + tol)
    v = np.diff(traj, axis=0) / sc.tau_s
    assert np.all(np.sqrt(np.sum(v**2, axis=1)) <= sc.vmax_mps * (1 + tol))
    acc = np.sqrt(np.sum(np.diff(v, axis=0) ** 2, axis=1)) / sc.tau_s
    assert np.all(acc <= sc.amax_mps2 * (1 + tol) + tol)


def assert_reaches_share(sc: Scenario, sched: np.ndarray, p: np.ndarray, prov, init: np.ndarray,
                         res, share: float, settings: TrajectorySettings) -> None:
    """The flight-power decrease of ``res`` is at least ``share`` of the reachable one: the
    decrease reached by restarting the solver three times from its own result (50 SCA
    iterations, tol 1e-9 each), so a loop that stops early is caught even though the
    reference runs the same code."""
    long = dataclasses.replace(settings, max_sca_iter=50, tol=1e-9)
    best = res
    for _ in range(3):
        nxt = solve_trajectory(sc, sched, p, prov, best.trajectory_m, long)
        assert nxt.status == "solved", nxt.message
        best = nxt if nxt.fly_power_w < best.fly_power_w else best
    fly0 = flight.average_power(sc, init)
    reachable = fly0 - best.fly_power_w
    assert reachable > 0.1
    print(f"decrease {fly0 - res.fly_power_w:.4f} W of reachable {reachable:.4f} W")
    assert fly0 - res.fly_power_w >= share * reachable


def fitted_network(sc: Scenario, rng: np.random.Generator, sizes=(8, 6),
                   n: int = 2000) -> ReluNetwork:
    """A small 6-h1-h2-1 network: random ReLU features, output layer fitted by nonnegative
    least squares to the (clipped) exact 1/f of user-role "sic" over the box (u > 0)."""
    t = sc.tmin + (sc.tmax - sc.tmin) * rng.random((n, 3))
    users = rng.integers(0, sc.K, n)
    y = gains.ExactGains(sc).inv_gain(t, users, "sic")
    q = stack_inputs(t, sc.users[users])
    mu, sd = q.mean(0), q.std(0)
    sd[sd == 0] = 1.0
    h = (q - mu) / sd
    ws, bs, n_in = [], [], 6
    for m in sizes:
        w = rng.standard_normal((m, n_in)) * np.sqrt(2.0 / n_in)
        b = 0.3 * rng.standard_normal(m)
        ws.append(w)
        bs.append(b)
        h = np.maximum(h @ w.T + b, 0.0)
        n_in = m
    yref = float(np.median(y))
    coef, _ = nnls(np.hstack([h, np.ones((n, 1))]), np.clip(y / yref, 0.2, 5.0))
    ws.append(coef[None, :-1])
    bs.append(np.array([max(coef[-1], 0.05)]))
    return ReluNetwork(tuple(ws), tuple(bs)).with_affine_io(mu, sd, 0.0, yref)


# ---------------------------------------------------------------------- affine SCA
def test_binding_rates_constraints_hold_and_power_drops() -> None:
    sc = Scenario(N=30, users_m=USERS2, bandwidth_hz=1e6)
    prov = gains.ExactGains(sc)
    init = bumped(sc)
    sched, p = rr_powers(sc, init, prov, 1.01)
    assert np.all(true_avg_rates(sc, sched, p, prov, init) >= sc.rmin)
    res = solve_trajectory(sc, sched, p, prov, init)
    assert res.status == "solved", res.message
    traj = res.trajectory_m
    assert_flyable(sc, traj)
    avg = true_avg_rates(sc, sched, p, prov, traj)
    assert np.all(avg >= sc.rmin - 1e-6)
    np.testing.assert_allclose(res.avg_rates_bps_hz, avg, rtol=1e-9)
    np.testing.assert_allclose(res.rates_bps_hz.mean(axis=0), avg, rtol=1e-9)
    fly = flight.average_power(sc, traj)
    assert res.fly_power_w == pytest.approx(fly, rel=1e-12)
    assert fly < flight.average_power(sc, init) - 0.1
    assert fly >= flight.lower_bound_w(sc) - 1e-9
    # C5 binds: with these powers the straight line is not feasible
    straight = bumped(sc, 0.0, 0.0)
    assert np.any(true_avg_rates(sc, sched, p, prov, straight) < sc.rmin)
    assert np.min(avg - sc.rmin) < 1e-3
    np.testing.assert_allclose(res.velocity_mps[:-1], np.diff(traj, axis=0) / sc.tau_s)
    np.testing.assert_array_equal(res.velocity_mps[-1], res.velocity_mps[-2])
    assert res.history and all("ipopt_status" in h and "trust_radius_m" in h
                               for h in res.history)


def test_loose_rates_reach_the_physical_lower_bound() -> None:
    sc = Scenario(N=40, users_m=USERS2)
    prov = gains.ExactGains(sc)
    init = bumped(sc)
    sched, p = rr_powers(sc, init, prov, 3.0)
    res = solve_trajectory(sc, sched, p, prov, init)
    assert res.status == "solved", res.message
    lb = flight.lower_bound_w(sc)
    assert lb <= res.fly_power_w <= lb * 1.001
    assert flight.average_power(sc, init) > lb * 1.005


def test_full_flight_model_and_vertical_term_nets_to_zero() -> None:
    # the end point is 60 m lower: the vertical term is fixed by the endpoints
    sc = Scenario(N=30, users_m=USERS2, tF_m=(500.0, 500.0, 120.0), flight_model="full")
    prov = gains.ExactGains(sc)
    init = bumped(sc, amp_z_m=-10.0)
    sched, p = rr_powers(sc, init, prov, 3.0)
    res = solve_trajectory(sc, sched, p, prov, init)
    assert res.status == "solved", res.message
    v = np.diff(res.trajectory_m, axis=0) / sc.tau_s
    p_h = flight.horizontal_power_w(sc.uav, np.hypot(v[:, 0], v[:, 1]), "full")
    vertical = sc.uav.weight_n * (sc.tF_m[2] - sc.t0_m[2]) / ((sc.N - 1) * sc.tau_s)
    assert res.fly_power_w == pytest.approx(np.mean(p_h) + vertical, rel=1e-12)
    assert res.fly_power_w >= flight.lower_bound_w(sc) - 1e-9
    assert res.fly_power_w <= flight.lower_bound_w(sc) * 1.001


def test_fixed_altitude_keeps_z_constant() -> None:
    sc = Scenario(N=30, users_m=USERS2, bandwidth_hz=1e6, t0_m=(0.0, 0.0, 100.0),
                  tF_m=(500.0, 500.0, 100.0))
    prov = gains.ExactGains(sc)
    init = bumped(sc, amp_z_m=0.0)
    sched, p = rr_powers(sc, init, prov, 1.01)
    res = solve_trajectory(sc, sched, p, prov, init, TrajectorySettings(fixed_altitude_m=100.0))
    assert res.status == "solved", res.message
    np.testing.assert_array_equal(res.trajectory_m[:, 2], 100.0)
    assert np.all(true_avg_rates(sc, sched, p, prov, res.trajectory_m) >= sc.rmin - 1e-6)
    # most of the reachable decrease: at least 99 % of what restarts from the result
    # reach at the same altitude (one SCA step alone gets about 96 %)
    assert_reaches_share(sc, sched, p, prov, init, res, 0.99,
                         TrajectorySettings(fixed_altitude_m=100.0))
    with pytest.raises(ValueError, match=r"^fixed_altitude_m"):
        solve_trajectory(sc, sched, p, prov, init, TrajectorySettings(fixed_altitude_m=150.0))


def test_noma_rates_use_the_min_of_nsic_and_sic_gains() -> None:
    # the SIC user (50, 400) is the farther one along the trajectory: SIC stage I
    # (its own gain, decoding the partner's message) limits the non-SIC user's rate
    sc = Scenario(N=30, users_m=USERS2[::-1], bandwidth_hz=1e6)
    prov = gains.ExactGains(sc)
    init = bumped(sc, amp_xy_m=-100.0)
    sched, p = noma_powers(sc, init, prov, 1.01)
    assert np.all(true_avg_rates(sc, sched, p, prov, init) >= sc.rmin)
    res = solve_trajectory(sc, sched, p, prov, init)
    assert res.status == "solved", res.message
    traj = res.trajectory_m
    assert_flyable(sc, traj)
    assert np.all(true_avg_rates(sc, sched, p, prov, traj) >= sc.rmin - 1e-6)
    n = np.arange(0, sc.N, 2)
    fs = prov.gain(traj[n], np.zeros(len(n), int), "sic")
    fn = prov.gain(traj[n], np.ones(len(n), int), "nsic")
    assert np.all(fs < 0.9 * fn)          # stage I binds in every NOMA slot
    expected = noma.rate_interfered_bps_hz(p[n, 1], p[n, 0], np.minimum(fs, fn), sc.noise_w)
    np.testing.assert_allclose(res.rates_bps_hz[n, 1], expected, rtol=1e-10)
    # the non-SIC user's C5 binds, so the stage-I-limited rates shape the trajectory
    assert true_avg_rates(sc, sched, p, prov, traj)[1] - sc.rmin[1] < 1e-3
    assert_reaches_share(sc, sched, p, prov, init, res, 0.99, TrajectorySettings())


def test_restores_rates_when_the_provider_is_more_pessimistic_than_the_design() -> None:
    sc = Scenario(N=30, users_m=USERS2, bandwidth_hz=1e6)
    exact = gains.ExactGains(sc)

    class Pessimistic(gains.ExactGains):
        """Exact gains 3 % lower (a surrogate that differs from the design gains)."""

        def gain(self, t_m, users, role):
            return 0.97 * super().gain(t_m, users, role)

        def inv_gain_affine(self, t_m, users, role):
            u, du = super().inv_gain_affine(t_m, users, role)
            return u / 0.97, du / 0.97

    prov = Pessimistic(sc)
    init = bumped(sc)
    sched, p = rr_powers(sc, init, exact, 1.0)
    assert np.any(true_avg_rates(sc, sched, p, prov, init) < sc.rmin)
    res = solve_trajectory(sc, sched, p, prov, init)
    assert res.history[0]["elastic"]
    assert res.status == "solved", res.message
    assert res.rate_shortfall_bps_hz <= 1e-6
    assert np.all(true_avg_rates(sc, sched, p, prov, res.trajectory_m) >= sc.rmin - 1e-6)
    assert_flyable(sc, res.trajectory_m)


def test_unreachable_rates_are_reported_infeasible() -> None:
    sc = Scenario(N=20, users_m=USERS2, bandwidth_hz=1e6)
    prov = gains.ExactGains(sc)
    init = bumped(sc)
    sched, p = rr_powers(sc, init, prov, 1.0)
    p = 0.01 * p            # 20 dB less power: R_min cannot be met anywhere
    res = solve_trajectory(sc, sched, p, prov, init, TrajectorySettings(max_sca_iter=4))
    assert res.status == "infeasible"
    assert res.rate_shortfall_bps_hz > 0.1
    assert_flyable(sc, res.trajectory_m)


def test_settings_and_input_validation() -> None:
    with pytest.raises(ValueError, match=r"^formulation"):
        TrajectorySettings(formulation="milp")
    with pytest.raises(ValueError, match=r"^max_sca_iter"):
        TrajectorySettings(max_sca_iter=0)
    with pytest.raises(ValueError, match=r"^trust_radius_m"):
        TrajectorySettings(trust_radius_m=1e-6)
    with pytest.raises(ValueError, match=r"^backtrack"):
        TrajectorySettings(backtrack=(0.5, 1.0))
    with pytest.raises(ValueError, match=r"^ipopt_options"):
        TrajectorySettings(ipopt_options=3)
    st = TrajectorySettings(ipopt_options={"max_cpu_time": 5.0})
    assert st.ipopt_options == (("max_cpu_time", 5.0),)
    sc = Scenario(N=10, users_m=USERS2)
    prov = gains.ExactGains(sc)
    init = bumped(sc)
    sched, p = rr_powers(sc, init, prov, 1.5)
    with pytest.raises(ValueError, match=r"^schedule"):
        solve_trajectory(sc, sched[:5], p, prov, init)
    with pytest.raises(ValueError, match=r"^power_w"):
        solve_trajectory(sc, sched, -p, prov, init)
    bad = init.copy()
    bad[5, 0] += 100.0
    with pytest.raises(ValueError, match=r"^init_trajectory_m"):
        solve_trajectory(sc, sched, p, prov, bad)
    with pytest.raises(ValueError, match=r"^formulation"):
        solve_trajectory(sc, sched, p, prov, init, TrajectorySettings(formulation="bigm"))


# ---------------------------------------------------------------------- big-M vs affine
def test_bigm_matches_the_forward_pass_and_the_affine_formulation() -> None:
    rng = np.random.default_rng(7)
    sc = Scenario(N=10, users_m=USERS2, bandwidth_hz=1e6)
    net = fitted_network(sc, rng)
    prov = gains.SurrogateGains(sc, {"sic": net, "nsic": net, "oma": net})
    init = bumped(sc)
    sched, p = noma_powers(sc, init, prov, 1.02)
    assert np.all(true_avg_rates(sc, sched, p, prov, init) >= sc.rmin)
    aff = solve_trajectory(sc, sched, p, prov, init)
    big = solve_trajectory(sc, sched, p, prov, init,
                           TrajectorySettings(formulation="bigm", bigm_rho=100.0))
    for res in (aff, big):
        assert res.status == "solved", res.message
        assert_flyable(sc, res.trajectory_m)
        assert np.all(true_avg_rates(sc, sched, p, prov, res.trajectory_m) >= sc.rmin - 1e-6)
        assert res.fly_power_w < flight.average_power(sc, init)
    info = big.bigm
    assert info["rho"] == 100.0 and info["n_indicators"] > 0
    assert info["indicators_binary"], info
    assert info["max_model_rel_error"] < 1e-5, info
    diff = (big.fly_power_w - aff.fly_power_w) / aff.fly_power_w
    print(f"bigm {big.fly_power_w:.4f} W vs affine {aff.fly_power_w:.4f} W ({100 * diff:+.3f} %)")
    # the flight power can move by at most 1.7 % here (input to the physical bound); the
    # two formulations model the same network and must agree far closer than that
    assert abs(diff) < 1e-3
    # big-M constants over the trust region: far fewer indicators, same validity
    tight = solve_trajectory(sc, sched, p, prov, init,
                             TrajectorySettings(formulation="bigm", bigm_bounds="trust"))
    assert tight.status == "solved", tight.message
    assert tight.bigm["n_indicators"] < info["n_indicators"]
    assert tight.bigm["indicators_binary"]
    assert np.all(true_avg_rates(sc, sched, p, prov, tight.trajectory_m) >= sc.rmin - 1e-6)
    assert tight.fly_power_w < flight.average_power(sc, init)


# ---------------------------------------------------------------------- joint powers
def test_optimize_power_trades_comm_power_for_flight_power() -> None:
    sc = Scenario(N=30, users_m=USERS2)
    prov = gains.ExactGains(sc)
    init = bumped(sc)
    sched, p = noma_powers(sc, init, prov, 1.0)       # C5 tight: the minimal-power design
    fixed = solve_trajectory(sc, sched, p, prov, init)
    joint = solve_trajectory(sc, sched, p, prov, init, TrajectorySettings(optimize_power=True))
    assert joint.status == "solved", joint.message
    pw = joint.power_w
    assert pw.shape == (sc.N, sc.K)
    served = np.zeros_like(pw, dtype=bool)
    served[np.arange(sc.N), sched[:, 0]] = True
    served[np.arange(sc.N), sched[:, 1]] = True
    assert np.all(pw[~served] == 0.0) and np.all(pw >= 0.0)                    # C3
    assert np.all(pw.sum(axis=1) <= sc.p_peak_w * (1 + 1e-9))                   # C4
    assert np.all(true_avg_rates(sc, sched, pw, prov, joint.trajectory_m) >= sc.rmin - 1e-6)
    assert_flyable(sc, joint.trajectory_m)
    assert joint.comm_power_w == pytest.approx(pw.sum() / sc.N, rel=1e-12)
    total_fixed = fixed.fly_power_w + p.sum() / sc.N
    total_joint = joint.fly_power_w + joint.comm_power_w
    assert total_joint < total_fixed - 0.1
    assert joint.fly_power_w < fixed.fly_power_w - 0.1   # the fixed powers held it back
    np.testing.assert_array_equal(fixed.power_w, p)
    with pytest.raises(ValueError, match=r"^power_w"):     # C4 violated by the start
        solve_trajectory(sc, sched, p * 1e4, prov, init, TrajectorySettings(optimize_power=True))


def test_bigm_optimizes_powers_like_the_affine_formulation() -> None:
    rng = np.random.default_rng(7)
    sc = Scenario(N=10, users_m=USERS2)
    net = fitted_network(sc, rng)
    prov = gains.SurrogateGains(sc, {"sic": net, "nsic": net, "oma": net})
    init = bumped(sc)
    sched, p = noma_powers(sc, init, prov, 1.0)         # C5 tight: minimal powers
    out = {}
    for form in ("affine", "bigm"):
        for joint in (False, True):
            res = solve_trajectory(sc, sched, p, prov, init,
                                   TrajectorySettings(formulation=form, optimize_power=joint))
            assert res.status == "solved", res.message
            assert_flyable(sc, res.trajectory_m)
            pw = res.power_w
            assert np.all(pw >= 0) and np.all(pw[p == 0] == 0)                        # C2, C3
            assert np.all(pw.sum(axis=1) <= sc.p_peak_w * (1 + 1e-9))                 # C4
            assert np.all(true_avg_rates(sc, sched, pw, prov, res.trajectory_m)
                          >= sc.rmin - 1e-6)                                          # C5
            out[form, joint] = res.fly_power_w + res.comm_power_w
            big = res
    assert big.bigm["indicators_binary"] and big.bigm["max_model_rel_error"] < 1e-5
    assert np.any(np.abs(big.power_w - p) > 1e-3 * p.max())     # the powers did move
    assert out["bigm", True] < out["bigm", False]                # and it paid off
    assert abs(out["bigm", True] - out["affine", True]) < 1e-3 * out["affine", True]


@pytest.mark.parametrize("joint", [False, True])
def test_sign_corrected_hessian_gives_the_same_design(joint, monkeypatch) -> None:
    # IPOPT with the sign-corrected Hessian (default) and with the exact one reach the
    # same SP2 design: only the search path differs (ipopt.sign_corrected_hessian)
    from irs_casadi.optimizer import ipopt
    if joint:          # joint powers need a C4-feasible start: the minimal-power design
        sc = Scenario(N=30, users_m=USERS2)
        prov, init = gains.ExactGains(sc), bumped(sc)
        sched, p = noma_powers(sc, init, prov, 1.0)
    else:              # fixed powers where C5 binds
        sc = Scenario(N=30, users_m=USERS2, bandwidth_hz=1e6)
        prov, init = gains.ExactGains(sc), bumped(sc)
        sched, p = rr_powers(sc, init, prov, 1.01)
    passed = []
    use = ipopt.use_ipopt

    def spy(opti, options, **kw):
        passed.append(kw.get("hess_lag"))
        return use(opti, options, **kw)

    monkeypatch.setattr(ipopt, "use_ipopt", spy)
    out = {}
    for project in (False, True):
        passed.clear()
        st = TrajectorySettings(sign_corrected_hessian=project, optimize_power=joint)
        res = solve_trajectory(sc, sched, p, prov, init, st)
        assert res.status == "solved", res.message
        assert passed and all((h is not None) == project for h in passed)
        out[project] = res
    assert out[True].fly_power_w == pytest.approx(out[False].fly_power_w, rel=1e-6)
    assert_flyable(sc, out[True].trajectory_m)
    with pytest.raises(ValueError, match=r"^sign_corrected_hessian"):
        TrajectorySettings(sign_corrected_hessian="yes")
