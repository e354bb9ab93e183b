"""Algorithm 3: stopping rules, initial trajectory, monotone outer objective."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from irs_casadi.optimizer import MaxIterations, TimeBudget, alternating, gains
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.system import flight
from irs_casadi.system.scenario import Scenario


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
    budget = MaxIterations(10) | TimeBudget(5.0)
    assert budget.reason([1.0, 0.5], 4.9) is None
    assert "time budget" in budget.reason([1.0, 0.5], 5.1)
    with pytest.raises(ValueError, match=r"^tol"):
        alternating.RelativeChange(0.0)
    with pytest.raises(ValueError, match=r"^n"):
        alternating.MaxIterations(0)


def _tour_length_m(s: Scenario, order) -> float:
    """Horizontal length (m) of t0 -> users in ``order`` -> tF, written out here."""
    pts = [np.asarray(s.t0_m)[:2], *(s.users[k, :2] for k in order), np.asarray(s.tF_m)[:2]]
    return float(sum(np.hypot(*(b - a)) for a, b in itertools.pairwise(pts)))


def _brute_force_orders(s: Scenario) -> list[tuple[float, tuple[int, ...]]]:
    """Every visiting order with its tour length (m), shortest first (vectorized)."""
    perms = np.array(list(itertools.permutations(range(s.K))))
    ends = np.broadcast_to
    pts = np.concatenate([ends(np.asarray(s.t0_m)[:2], (len(perms), 1, 2)), s.users[perms, :2],
                          ends(np.asarray(s.tF_m)[:2], (len(perms), 1, 2))], axis=1)
    lengths = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1)
    best = np.argsort(lengths, kind="stable")[:2]
    # the two shortest, re-measured with the plain loop above
    return [(_tour_length_m(s, perms[i]), tuple(int(k) for k in perms[i])) for i in best]


# K = 5 (exhaustive branch): the shortest tour is (1, 3, 2, 0, 4), 124 m shorter than the
# greedy nearest-neighbour tour (2, 0, 4, 3, 1) and >= 20 m shorter than any other tour.
USERS_K5 = ((340.0, 200.0, 0.0), (80.0, 350.0, 0.0), (260.0, 160.0, 0.0),
            (240.0, 430.0, 0.0), (450.0, 180.0, 0.0))
# K = 8 (nearest-neighbour branch): a layout where greedy finds the brute-force optimum
# (3, 4, 7, 6, 5, 0, 2, 1), 28 m shorter than the runner-up.
USERS_K8 = ((140.0, 270.0, 0.0), (220.0, 450.0, 0.0), (40.0, 360.0, 0.0), (300.0, 30.0, 0.0),
            (350.0, 30.0, 0.0), (370.0, 260.0, 0.0), (450.0, 50.0, 0.0), (410.0, 50.0, 0.0))


@pytest.mark.parametrize("users_m, expected", [
    (USERS_K5, [1, 3, 2, 0, 4]),
    (USERS_K8, [3, 4, 7, 6, 5, 0, 2, 1]),
])
def test_visiting_order_is_shortest_path(users_m, expected):
    s = Scenario(users_m=users_m)
    order = initial.visiting_order(s)
    assert sorted(order) == list(range(s.K))
    tours = _brute_force_orders(s)
    assert tuple(expected) == tours[0][1] and tours[1][0] - tours[0][0] > 10.0
    assert order == expected, (order, _tour_length_m(s, order), tours[0])
    # relabelling the users relabels the order (it depends on positions, not indices)
    perm = np.random.default_rng(len(users_m)).permutation(s.K)
    s2 = Scenario(users_m=tuple(users_m[i] for i in perm))
    assert [int(perm[k]) for k in initial.visiting_order(s2)] == expected


def test_visiting_order_table_ii():
    s = Scenario()
    assert initial.visiting_order(s) == list(_brute_force_orders(s)[0][1])
    assert initial.visiting_order(s) == [0, 1, 2]


def test_initial_trajectory_is_flyable_and_passes_users():
    s = small(N=100)
    t = initial.initial_trajectory(s)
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
    t = initial.straight_trajectory(s)
    speed = np.linalg.norm(flight.segment_velocities_mps(s, t), axis=1)
    d = np.linalg.norm(np.asarray(s.tF_m) - np.asarray(s.t0_m))
    assert np.allclose(speed, d / flight.flight_time_s(s))


def test_alternating_objective_monotone_and_above_bound():
    s = small()
    init = initial.initial_trajectory(s)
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
