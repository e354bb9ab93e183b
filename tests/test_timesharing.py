"""Time-sharing relaxation of subproblem 1: oracle, certified bound, rounding, proofs."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from irs_casadi.optimizer import feasibility, gains
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.system.scenario import Scenario

DATA = Path(__file__).parent / "data"
USERS7 = ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0), (100.0, 450.0, 0.0), (200.0, 100.0, 0.0),
          (150.0, 350.0, 0.0), (400.0, 400.0, 0.0), (100.0, 250.0, 0.0))


def _random_gains(rng: np.random.Generator, scen: Scenario, scale: float) -> dict:
    base = scale * rng.uniform(0.2, 1.0, (scen.N, scen.K))
    return {"sic": base, "oma": base, "nsic": base * rng.uniform(0.3, 1.0, base.shape)}


def test_weighted_best_split_is_the_maximum_over_the_boundary() -> None:
    rng = np.random.default_rng(1)
    x = np.linspace(0.0, 1.0, 20001)
    for _ in range(20):
        a = 10 ** rng.uniform(-1, 3)
        b = a * rng.uniform(0.01, 1.0)
        w1, w2 = rng.uniform(0, 1, 2)
        val, xs, r1, r2 = timesharing.weighted_best_split(w1, w2, a, b, True)
        g1, g2 = timesharing.boundary_rates(x, a, b, True)
        brute = np.max(w1 * g1 + w2 * g2)
        assert val >= brute - 1e-9 * max(1.0, brute)
        assert val == pytest.approx(w1 * r1 + w2 * r2)
        assert 0.0 <= xs <= 1.0


def test_bound_is_above_every_binary_schedule_and_the_lp_margin() -> None:
    """Exhaustive check on a tiny OMA instance: the LP margin is achievable (<= the best
    time-sharing), the dual bound is above every binary schedule's margin."""
    scen = Scenario(users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)), N=6, T_s=6.0,
                    rmin_bps_hz=(2.0, 3.0))
    rng = np.random.default_rng(3)
    g = _random_gains(rng, scen, 1e3 * scen.noise_w / scen.p_peak_w)
    ts = timesharing.relax(scen, g, allow_noma=False)
    cap = np.log2(1.0 + g["oma"] * scen.p_peak_w / scen.noise_w)        # (N, K)
    best = -np.inf
    for choice in itertools.product(range(scen.K), repeat=scen.N):
        avg = np.array([cap[np.array(choice) == k, k].sum() for k in range(scen.K)]) / scen.N
        best = max(best, float(np.min(avg - scen.rmin)))
    assert ts.bound_bps_hz >= best - 1e-9
    assert ts.margin_bps_hz <= ts.bound_bps_hz + 1e-9
    assert ts.bound_bps_hz - ts.margin_bps_hz <= 1e-5
    rd = timesharing.round_binary(scen, ts)
    # a binary schedule, within the loss of rounding K split slots of the LP
    assert rd.margin_bps_hz <= best + 1e-9
    assert rd.margin_bps_hz >= ts.margin_bps_hz - scen.K * cap.max() / scen.N


def test_infeasible_relaxation_is_reported_with_a_proof() -> None:
    scen = Scenario(N=20, T_s=20.0)
    rng = np.random.default_rng(4)
    g = _random_gains(rng, scen, 1e3 * scen.noise_w / scen.p_peak_w)
    ts = timesharing.relax(scen, g)
    high = scen.replace(rmin_bps_hz=float(np.max(scen.rmin) + ts.bound_bps_hz + 0.05))
    ts_hi = timesharing.relax(high, g)
    assert ts_hi.infeasible
    assert "cannot be met even by time-sharing" in ts_hi.proof_message()
    rd = timesharing.round_binary(high, ts_hi)
    assert rd.status == "infeasible"
    assert rd.schedule.shape == (scen.N, 2)          # still a rounding, for a phase 1


def test_edge_trajectory_gets_a_binary_design_the_heuristic_missed() -> None:
    """The 7-user OMA trajectory of a rejected step (the old code: "infeasible heuristic
    schedule"): the relaxation is feasible with a thin margin and the rounding is binary
    and meets every target at powers <= P_peak."""
    scen = Scenario(users_m=USERS7, bandwidth_hz=1.0)
    traj = np.load(DATA / "binding_oma7_edge_trajectory.npy")
    g = gains.ExactGains(scen).gain_table(traj)
    ts, rd = timesharing.binary_design(scen, g, allow_noma=False)
    assert 0.0 < ts.margin_bps_hz < 0.1
    assert rd.status == "ok", rd.message
    assert np.all(rd.schedule[:, 0] == rd.schedule[:, 1])           # OMA only
    assert np.all(rd.power_w.sum(axis=1) <= scen.p_peak_w * (1 + 1e-9))
    rate = np.log2(1.0 + rd.power_w * g["oma"] / scen.noise_w)
    assert np.all(rate.mean(axis=0) >= scen.rmin - 1e-9)


def test_infeasible_trajectory_is_a_proof_for_that_trajectory() -> None:
    scen = Scenario(bandwidth_hz=1000.0)
    traj = np.load(DATA / "binding_oma1k_infeasible_trajectory.npy")
    g = gains.ExactGains(scen).gain_table(traj)
    ts = timesharing.relax(scen, g, allow_noma=False)
    assert ts.infeasible and ts.bound_bps_hz < 0


def test_gain_upper_bounds_hold_on_random_flyable_points() -> None:
    scen = Scenario(N=40, T_s=20.0)
    ub = feasibility.gain_upper_bounds(scen)
    rng = np.random.default_rng(5)
    lo, hi = feasibility.distance_bounds_m(scen, scen.users[0])
    # random points of each slot's reachable set (rejection sampling in the box)
    step = scen.tau_s * scen.vmax_mps
    exact = gains.ExactGains(scen)
    for n in rng.choice(scen.N, 8, replace=False):
        pts = rng.uniform(scen.tmin, scen.tmax, (4000, 3))
        ok = (np.linalg.norm(pts - scen.t0_m, axis=1) <= n * step) & \
             (np.linalg.norm(pts - scen.tF_m, axis=1) <= (scen.N - 1 - n) * step)
        pts = pts[ok][:50]
        if pts.size == 0:
            continue
        d = np.linalg.norm(pts - scen.users[0], axis=1)
        assert np.all(d >= lo[n] - 1e-9) and np.all(d <= hi[n] + 1e-9)
        for role in ("sic", "nsic", "oma"):
            f = exact.gain(pts, np.full(len(pts), 0), role)
            assert np.all(f <= ub[role][n, 0] * (1 + 1e-12))


def test_rate_bound_proof_for_every_trajectory() -> None:
    # R_min far above what any position gives: a proof; the default scenario: none
    assert feasibility.rate_bound_proof(Scenario(N=50, T_s=50.0, rmin_bps_hz=12.0)) is not None
    assert feasibility.rate_bound_proof(Scenario(N=50, T_s=50.0)) is None
    # N = 60, T = 200 s, R_min = 7 is feasible (a hovering route passes): no false proof
    assert feasibility.rate_bound_proof(Scenario(N=60, T_s=200.0, rmin_bps_hz=7.0)) is None


def test_settings_validate() -> None:
    with pytest.raises(ValueError, match="tol_bps_hz"):
        timesharing.TimeSharingSettings(tol_bps_hz=0.0)
    with pytest.raises(ValueError, match="max_rounds"):
        timesharing.TimeSharingSettings(max_rounds=0)


def test_subproblem1_returns_a_binary_design_where_the_heuristic_fails() -> None:
    """solve_scheduling on the edge trajectory: the old verdict was "infeasible heuristic
    schedule"; now the relaxation's rounding gives a verified binary design."""
    from irs_casadi.optimizer.scheduling.settings import SchedulingSettings
    from irs_casadi.optimizer.scheduling.solve import solve_scheduling

    scen = Scenario(users_m=USERS7)
    g = gains.ExactGains(scen).gain_table(np.load(DATA / "binding_oma7_edge_trajectory.npy"))
    res = solve_scheduling(scen, g, SchedulingSettings(allow_noma=False, method="dual",
                                                       local_search_evals=0))
    assert res.status == "solved", res.message
    assert "relaxation_s" in res.timings_s          # the relaxation made the design
    assert np.all(res.rate_bps_hz.mean(axis=0) >= scen.rmin * (1 - 1e-9))
    assert np.all(res.power_w.sum(axis=1) <= scen.p_peak_w * (1 + 1e-9))


def test_subproblem1_proof_on_an_infeasible_trajectory_names_it() -> None:
    from irs_casadi.optimizer.scheduling.settings import SchedulingSettings
    from irs_casadi.optimizer.scheduling.solve import solve_scheduling

    scen = Scenario(bandwidth_hz=1000.0)
    g = gains.ExactGains(scen).gain_table(
        np.load(DATA / "binding_oma1k_infeasible_trajectory.npy"))
    res = solve_scheduling(scen, g, SchedulingSettings(allow_noma=False, method="dual"))
    assert res.status == "infeasible"
    assert "at peak power in every slot" in res.message
