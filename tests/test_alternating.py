"""Algorithm 3: stopping rules, initial trajectory, monotone outer objective."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from irs_casadi import alternating, flight, gains
from irs_casadi.scenario import Scenario


def small(**kw) -> Scenario:
    base = dict(N=30, T_s=50.0, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))
    base.update(kw)
    return Scenario(**base)


def test_stopping_rules_compose_and_name_themselves():
    rule = alternating.RelativeChange(1e-3) | alternating.MaxIterations(3)
    assert rule.reason([10.0], 0.0) is None
    assert rule.reason([10.0, 9.0], 0.0) is None
    assert "relative change" in rule.reason([10.0, 9.0, 8.9999], 0.0)
    assert "max iterations 3" in rule.reason([10.0, 9.0, 8.0, 7.0], 0.0)
    budget = alternating.MaxIterations(10) | alternating.TimeBudget(5.0)
    assert budget.reason([1.0, 0.5], 4.9) is None
    assert "time budget" in budget.reason([1.0, 0.5], 5.1)
    with pytest.raises(ValueError, match=r"^tol"):
        alternating.RelativeChange(0.0)
    with pytest.raises(ValueError, match=r"^n"):
        alternating.MaxIterations(0)


def test_visiting_order_is_shortest_path():
    s = Scenario()
    order = alternating.visiting_order(s)
    assert sorted(order) == [0, 1, 2]
    # Table II: from (0,0) the shortest tour passes user 0 first
    assert order == [0, 1, 2]


def test_initial_trajectory_is_flyable_and_passes_users():
    s = small(N=100)
    t = alternating.initial_trajectory(s)
    v = flight.segment_velocities_mps(s, t)
    assert np.allclose(t[0], s.t0_m) and np.allclose(t[-1], s.tF_m)
    assert np.all(np.linalg.norm(v, axis=1) <= s.vmax_mps * (1 + 1e-6))
    dv = np.linalg.norm(np.diff(v, axis=0), axis=1)
    assert np.all(dv <= s.amax_mps2 * s.tau_s * (1 + 1e-5) + 1e-9)
    assert np.all(t >= s.tmin - 1e-6) and np.all(t <= s.tmax + 1e-6)
    # it approaches each user horizontally (projection smooths the corners)
    for u in s.users:
        assert np.min(np.linalg.norm(t[:, :2] - u[:2], axis=1)) < 60.0


def test_straight_trajectory_constant_speed():
    s = small()
    t = alternating.straight_trajectory(s)
    speed = np.linalg.norm(flight.segment_velocities_mps(s, t), axis=1)
    d = np.linalg.norm(np.asarray(s.tF_m) - np.asarray(s.t0_m))
    assert np.allclose(speed, d / flight.flight_time_s(s))


def test_alternating_objective_monotone_and_above_bound():
    s = small()
    init = alternating.initial_trajectory(s)
    exact = gains.ExactGains(s)
    out = alternating.alternate(s, exact, exact, init, alternating.AlternatingSettings(
        stopping=alternating.MaxIterations(4)))
    assert out.status == "solved", out.message
    accepted = [h["objective"]["total_w"] for h in out.history if h.get("accepted")]
    assert len(accepted) >= 2
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(accepted))
    assert out.objective_w["fly_w"] >= flight.lower_bound_w(s) * (1 - 1e-9)
    # the optimizer improves on the detour through all users
    assert accepted[-1] < accepted[0]
    sched = out.scheduling.schedule
    assert sched.shape == (s.N, 2) and np.issubdtype(sched.dtype, np.integer)
