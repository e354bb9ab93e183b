"""Flight power: the paper's model and the full rotary-wing model, the positions-only
average and its physical lower bound (PAPER-NOTES 7-9)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from irs_casadi.optimizer import flight_constraints, project_flight_constraints
from irs_casadi.system import flight
from irs_casadi.system.scenario import Scenario, preset


def test_anchor_values(paper_scenario):
    uav = paper_scenario.uav
    assert abs(flight.horizontal_power_w(uav, 12.1, "paper") - 120.0) < 0.05
    assert abs(flight.horizontal_power_w(uav, 0.0, "full") - 168.5) < 0.05     # hover
    assert np.isclose(flight.horizontal_power_w(uav, 0.0, "full"),
                      uav.blade_profile_power_w + uav.induced_power_w, rtol=1e-14)
    v, p = flight.min_power_speed(paper_scenario, "full")
    assert abs(v - 12.0) < 0.05 and abs(p - 119.8) < 0.05
    v, p = flight.min_power_speed(paper_scenario, "paper")
    assert abs(v - 12.1) < 0.05 and abs(p - 120.0) < 0.05


def test_model_formulas(paper_scenario):
    uav = paper_scenario.uav
    v = np.array([0.5, 3.0, 12.0, 25.0])
    blade = 79.86 * (1 + 3 * v**2 / 120.0**2)
    parasite = 0.5 * 0.3 * 1.225 * 0.05 * 0.503 * v**3
    np.testing.assert_allclose(flight.horizontal_power_w(uav, v, "paper"),
                               blade + 88.63 * 4.03 / v + parasite, rtol=1e-13)
    full_induced = 88.63 * np.sqrt(np.sqrt(1 + v**4 / (4 * 4.03**4)) - v**2 / (2 * 4.03**2))
    np.testing.assert_allclose(flight.horizontal_power_w(uav, v, "full"),
                               blade + full_induced + parasite, rtol=1e-12)
    # the paper's model is the high-speed form of the full one
    assert abs(flight.horizontal_power_w(uav, 30.0, "paper")
               - flight.horizontal_power_w(uav, 30.0, "full")) < 0.05
    assert np.isclose(flight.induced_power_paper_w(uav, 12.0), 88.63 * 4.03 / 12.0)
    with pytest.raises(ValueError, match=r"^flight_model"):
        flight.horizontal_power_w(uav, 1.0, "jet")


def test_casadi_matches_numpy(paper_scenario):
    uav = paper_scenario.uav
    x = ca.MX.sym("v", 4)
    v = np.array([1.0, 5.0, 12.0, 29.0])
    for model in ("paper", "full"):
        fn = ca.Function("p", [x], [flight.horizontal_power_w(uav, x, model)])
        np.testing.assert_allclose(np.asarray(fn(v)).ravel(),
                                   flight.horizontal_power_w(uav, v, model), rtol=1e-13)


def test_full_model_convex_right_of_minimizer(paper_scenario):
    """The lower bound uses convexity of P_h on [V*, inf); check it numerically."""
    for model in ("paper", "full"):
        v_star, _ = flight.min_power_speed(paper_scenario, model)
        v = np.linspace(v_star, 60.0, 4001)
        assert np.all(np.diff(flight.horizontal_power_w(paper_scenario.uav, v, model), 2) > 0)


def test_power_with_vertical_term(paper_scenario):
    s = paper_scenario
    v = np.array([[3.0, 4.0, 0.0], [3.0, 4.0, 2.0], [3.0, 4.0, -2.0]])
    p = flight.power_w(s, v)
    ph = flight.horizontal_power_w(s.uav, 5.0, "paper")
    np.testing.assert_allclose(p, [ph, ph + 40.0, ph - 40.0], rtol=1e-13)
    assert np.isclose(flight.power_w(s, [0.0, 0.0, 0.0], "full"), 168.49)
    assert flight.power_w(s, [0.0, 0.0, 0.0], "paper") == np.inf


def _straight(s: Scenario) -> np.ndarray:
    a = np.linspace(0.0, 1.0, s.N)[:, None]
    return (1 - a) * np.asarray(s.t0_m) + a * np.asarray(s.tF_m)


@pytest.mark.parametrize("model", ["paper", "full"])
def test_straight_line_average(model):
    s = Scenario(N=200, flight_model=model)
    traj = _straight(s)
    d = np.linalg.norm(np.asarray(s.tF_m) - np.asarray(s.t0_m))
    v = flight.segment_velocities_mps(s, traj)
    assert v.shape == (s.N - 1, 3)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), d / flight.flight_time_s(s))
    assert np.isclose(flight.average_power(s, traj),
                      flight.horizontal_power_w(s.uav, d / flight.flight_time_s(s), model),
                      rtol=1e-12)


def test_lower_bounds():
    assert abs(flight.lower_bound_w(preset("paper_t100")) - 120.0) < 0.1     # T = 100, N = 1000
    s = Scenario()                                                             # T = 50, N = 500
    assert abs(flight.lower_bound_w(s) - 121.56) < 0.1
    assert abs(flight.lower_bound_w(s) - 121.5) < 0.1
    assert np.isclose(flight.flight_time_s(s), 49.9)
    # the straight line at constant speed attains the bound when D / T' >= V*
    assert np.isclose(flight.average_power(s, _straight(s)), flight.lower_bound_w(s), rtol=1e-12)
    # with a climb the vertical term adds G dz / T'
    up = s.replace(tF_m=(500.0, 500.0, 250.0))
    assert np.isclose(flight.lower_bound_w(up) - flight.lower_bound_w(s),
                      20.0 * 100.0 / 49.9, rtol=1e-6)
    assert abs(flight.lower_bound_w(s.replace(flight_model="full")) - 121.4) < 0.1


def test_descent_and_climb_cannot_beat_the_bound():
    s = Scenario(N=200)
    flat = _straight(s)
    dip = flat.copy()
    dip[1:-1, 2] = 150.0 - 50.0 * np.sin(np.linspace(0.0, np.pi, s.N)[1:-1])   # down and up
    vz_flat = flight.segment_velocities_mps(s, flat)[:, 2]
    vz_dip = flight.segment_velocities_mps(s, dip)[:, 2]
    # the vertical power nets to the same average (zero) as the flat flight
    assert np.isclose(s.uav.weight_n * vz_dip.mean(), s.uav.weight_n * vz_flat.mean(), atol=1e-10)
    assert np.isclose(flight.average_power(s, dip), flight.average_power(s, flat), rtol=1e-12)
    # random wiggly trajectories between the same endpoints stay above the bound
    rng = np.random.default_rng(4)
    bound = flight.lower_bound_w(s)
    for model in ("paper", "full"):
        for _ in range(20):
            traj = flat + np.concatenate([[np.zeros(3)], rng.normal(0, 3.0, (s.N - 2, 3)),
                                          [np.zeros(3)]])
            assert flight.average_power(s, traj, model) >= flight.lower_bound_w(s, model) - 1e-9
    assert flight.average_power(s, flat) >= bound - 1e-9


def test_average_ignores_nonmoving_velocity():
    """Only the N - 1 segment velocities count: the average is a function of positions."""
    s = Scenario(N=50)
    traj = _straight(s)
    v = flight.segment_velocities_mps(s, traj)
    assert np.isclose(flight.average_power(s, traj), np.mean(flight.power_w(s, v)))
    with pytest.raises(ValueError, match=r"^trajectory_m"):
        flight.segment_velocities_mps(s, traj[:1])
    with pytest.raises(ValueError, match=r"^trajectory_m"):
        flight.segment_velocities_mps(s, traj[:, :2])


# ---------------------------------------------------------------------- C9-C14
def test_flight_violation_names_each_constraint():
    s = Scenario(N=20)
    traj = _straight(s)
    assert flight_constraints.is_flyable(s, traj)
    assert all(v == 0.0 for v in flight_constraints.flight_violation(s, traj).values())
    cases = {"start_m": (0, 0, 3.0), "end_m": (s.N - 1, 1, -3.0),
             "box_m": (5, 2, s.tmax[2] + 2.0 - traj[5, 2]),
             "speed_mps": (10, 0, 1.5 * s.vmax_mps * s.tau_s),
             "acc_mps2": (10, 0, 0.6 * s.amax_mps2 * s.tau_s**2)}
    for key, (n, i, d) in cases.items():
        bad = traj.copy()
        bad[n, i] += d
        viol = flight_constraints.flight_violation(s, bad)
        assert viol[key] > 0, (key, viol)
        assert not flight_constraints.is_flyable(s, bad)
    assert flight_constraints.flight_violation(s, traj, traj[0, 2] + 10.0)["altitude_m"] > 0


def test_projection_is_the_closest_flyable_trajectory():
    """The builder's C9-C14 (via the projection): a flyable input comes back unchanged, a
    zigzag comes back flyable, at least as close as any other flyable trajectory tried."""
    s = Scenario(N=40)
    straight = _straight(s)
    out = project_flight_constraints(s, straight)
    np.testing.assert_allclose(out, straight, atol=1e-4)   # IPOPT tol 1e-9 on a scaled objective
    zig = straight.copy()
    zig[1:-1, 0] += 40.0 * (-1.0) ** np.arange(1, s.N - 1)      # C13 violated
    zig[1:-1, 2] = s.tmax[2] + 20.0                              # C12 violated
    assert not flight_constraints.is_flyable(s, zig)
    proj = project_flight_constraints(s, zig)
    assert flight_constraints.is_flyable(s, proj)
    d_proj = np.sum((proj - zig) ** 2)
    for alpha in (0.0, 0.5, 0.9):                                 # flyable alternatives
        other = straight.copy()
        other[1:-1, 2] = s.tmax[2]
        other = straight + alpha * (other - straight)
        if flight_constraints.is_flyable(s, other):
            assert d_proj <= np.sum((other - zig) ** 2) + 1e-6
    flat = project_flight_constraints(
        Scenario(N=40, t0_m=(0.0, 0.0, 100.0), tF_m=(500.0, 500.0, 100.0)), zig, 100.0)
    np.testing.assert_array_equal(flat[:, 2], 100.0)
    with pytest.raises(ValueError, match=r"^N"):
        flight_constraints.add_flight_constraints(ca.Opti(), Scenario(N=2))


def test_a_start_that_does_not_project_becomes_the_straight_line_with_a_warning():
    """amax = 1e-9 m/s^2: IPOPT cannot project the paper's tour onto C9-C14 (iteration
    limit); the run starts from the straight line, which flies (no acceleration), says
    so in its warnings, and its design is certified (before: exit 4, no design)."""
    import irs_casadi as ic
    from irs_casadi.optimizer import initial_trajectories as it

    sc = Scenario(N=20, amax_mps2=1e-9)
    with pytest.raises(RuntimeError, match="projection failed"):
        it.initial_trajectory(sc)
    traj, note = it.initial_or_straight(sc)
    np.testing.assert_allclose(traj, it.straight_trajectory(sc))
    assert "straight line" in note and "projection failed" in note
    assert it.initial_or_straight(Scenario(N=20))[1] is None
    res = ic.optimize(sc, gain="exact", max_iter=2, realizations=200)   # strict: certified
    assert res.solver["status"] == "solved"
    assert any("straight line" in w for w in res.solver["warnings"])
