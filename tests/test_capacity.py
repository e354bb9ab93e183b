"""The capacity search (issue 20 item 2): the largest common scale of the targets a
trajectory supports, time-shared at peak power, and where Algorithm 3 and the
feasibility bracket use it."""

from __future__ import annotations

import types

import numpy as np
import pytest

import irs_casadi as ic
from irs_casadi.common import vocabulary
from irs_casadi.optimizer import capacity, flight_constraints, initial_trajectories
from irs_casadi.optimizer.gains import ExactGains
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.workflows import frontier, schemes

#: two users at a bandwidth where R_min = 3 binds (tests/test_frontier.py): no design
SMALL = dict(N=20, bandwidth_hz=3e4, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))


def _project(sc, traj):
    return initial_trajectories.project_flight_constraints(sc, traj)


def _path_capacity(sc, traj, top):
    """Smallest scale the time-sharing LP refutes on the trajectory's exact OMA gains."""
    gains = ExactGains(sc).gain_table(traj)
    return timesharing.smallest_refuted_scale(sc, {"oma": gains["oma"]}, allow_noma=False,
                                              top=top, steps=14)


@pytest.mark.parametrize("users, n", [(SMALL["users_m"], 20),
                                      (((300.0, 150.0, 0.0), (50.0, 400.0, 0.0),
                                        (450.0, 300.0, 0.0)), 60)])
def test_scale_is_the_time_sharing_capacity_of_its_trajectory(users, n):
    """The NLP's scale is what the time-sharing LP (written independently, on the exact
    gains of ``gains.ExactGains``) finds on the returned trajectory: at most the smallest
    refuted scale, and within one bisection step of it (the shares are optimal for the
    trajectory); the trajectory flies, and beats its start."""
    sc = ic.Scenario(N=n, bandwidth_hz=3e4, users_m=users)
    start = initial_trajectories.initial_trajectory(sc)
    res = capacity.max_common_scale(sc, start, project=_project,
                                    settings=capacity.CapacitySettings(coarse_slot_s=50.0 / 15))
    assert res.status == vocabulary.SOLVED
    assert flight_constraints.is_flyable(sc, res.trajectory_m)
    top = 2.0 * res.scale
    refuted = _path_capacity(sc, res.trajectory_m, top)
    step = top * 2.0**-14
    assert res.scale <= refuted * (1 + 1e-4)
    assert refuted - step <= res.scale * (1 + 1e-4)
    assert res.scale > _path_capacity(sc, start, top)


def test_coarse_grid_then_full_grid():
    """With a coarse grid of fewer slots than N both solves run; the full grid keeps the coarse
    solution's scale up to the discretization (it starts from it, resampled)."""
    sc = ic.Scenario(**SMALL)
    res = capacity.max_common_scale(sc, initial_trajectories.initial_trajectory(sc),
                                    project=_project,
                                    settings=capacity.CapacitySettings(coarse_slot_s=5.0))
    assert np.isfinite(res.coarse_scale) and res.coarse_scale != res.scale
    assert res.scale > 0.9 * res.coarse_scale
    assert res.trajectory_m.shape == (sc.N, 3)
    d = res.to_dict()
    assert d["scale"] == res.scale and "trajectory_m" not in d


THREE = ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0), (450.0, 300.0, 0.0))


@pytest.mark.parametrize("max_iter", [12, 20])
def test_a_stopped_solve_gives_a_flyable_trajectory_and_the_scale_it_supports(max_iter):
    """At IPOPT's iteration limit the last iterate may leave C9-C14 (at 20 iterations
    here it does: C13; bench_edge seed 5 case 13 crashed on such a start): the
    trajectory returned flies all the same, and its scale is one it supports, at most
    its time-sharing capacity (the LP on the exact gains)."""
    sc = ic.Scenario(N=60, bandwidth_hz=3e4, users_m=THREE)
    status, scale, traj, share, _, message = capacity.solve_capacity(
        sc, initial_trajectories.initial_trajectory(sc),
        settings=capacity.CapacitySettings(ipopt_max_iter=max_iter))
    assert status == vocabulary.SOLVER_FAILURE and "Maximum_Iterations" in message
    assert flight_constraints.is_flyable(sc, traj)
    assert np.isfinite(scale) and share.shape == (3, sc.N)
    assert scale <= _path_capacity(sc, traj, 2.0) * (1 + 1e-4)
    # the scale is that of the returned trajectory with the returned shares (rates from
    # the NumPy gains of ExactGains; before the fix the rates came from a second solve)
    assert scale == pytest.approx(capacity.supported_scale(sc, _exact_rates(sc, traj), share),
                                  rel=1e-6)


def _exact_rates(sc, traj):
    """Peak-power OMA rates (K, N) of every user along a trajectory, NumPy."""
    f = ExactGains(sc).gain_table(traj)["oma"]
    return np.log2(1.0 + sc.p_peak_w * np.asarray(f).reshape(sc.N, sc.K).T / sc.noise_w)


def test_trajectory_rates_are_the_rates_of_that_trajectory():
    """``trajectory_rates`` on a trajectory no NLP produced equals the NumPy rates, and
    ``best_shares`` reaches the time-sharing capacity there (the independent LP
    bisection of ``timesharing.smallest_refuted_scale``, within its step)."""
    sc = ic.Scenario(N=60, bandwidth_hz=3e4, users_m=THREE)
    traj = initial_trajectories.initial_trajectory(sc)
    traj[1:-1, :2] += 20.0 * np.sin(np.arange(1, sc.N - 1))[:, None]
    traj = _project(sc, traj)
    rates = capacity.trajectory_rates(sc, traj)
    assert rates.shape == (3, sc.N)
    np.testing.assert_allclose(rates, _exact_rates(sc, traj), rtol=1e-6)
    c, share = capacity.best_shares(sc, rates)
    assert share.shape == (3, sc.N) and np.all(share.sum(axis=0) <= 1.0 + 1e-9)
    refuted = _path_capacity(sc, traj, 2.0)
    assert refuted - 2.0 * 2.0**-14 <= c * (1 + 1e-4) and c <= refuted * (1 + 1e-4)
    assert c > capacity.supported_scale(sc, rates, np.full((3, sc.N), 1.0 / 3)) * 1.05


def test_the_search_never_ends_below_its_resampled_start(monkeypatch):
    """A full-grid solve that ends lower than where it started (seen: Table II, K = 8,
    T = 100 s, NI at 0.97 from 0.988) leaves the resampled coarse solution in place,
    with its full-grid scale, and says so."""
    sc = ic.Scenario(**SMALL)
    real = capacity.solve_capacity

    def worse_on_the_full_grid(scen, traj, *args, **kwargs):
        out = real(scen, traj, *args, **kwargs)
        if scen.N < sc.N:
            return out
        return (out[0], 0.5 * out[1], out[2], out[3], out[4], out[5])

    monkeypatch.setattr(capacity, "solve_capacity", worse_on_the_full_grid)
    res = capacity.max_common_scale(sc, initial_trajectories.initial_trajectory(sc),
                                    project=_project,
                                    settings=capacity.CapacitySettings(coarse_slot_s=5.0))
    assert "below its start: the start kept" in res.message
    want = capacity.best_shares(sc, capacity.trajectory_rates(sc, res.trajectory_m))[0]
    assert res.scale == pytest.approx(want, rel=1e-9)
    assert res.scale > 0.9 * res.coarse_scale


def test_supported_scale_makes_the_shares_feasible():
    """Shares are clipped to [0, 1] and each slot's scaled to sum at most 1."""
    sc = ic.Scenario(N=2, users_m=((100.0, 0.0, 0.0), (0.0, 100.0, 0.0)), rmin_bps_hz=1.0)
    rate = np.array([[2.0, 2.0], [4.0, 4.0]])
    share = np.array([[1.5, -0.5], [1.5, 1.0]])      # slot 0: (1, 1) -> (0.5, 0.5)
    assert capacity.supported_scale(sc, rate, share) == pytest.approx(min(0.5, 3.0))
    assert np.isnan(capacity.supported_scale(sc, rate * np.nan, share))


@pytest.mark.parametrize("kwargs, field", [({"coarse_slot_s": 0.0}, "coarse_slot_s"),
                                           ({"fine": 1}, "fine"),
                                           ({"flight_weight_per_w": -1.0},
                                            "flight_weight_per_w"),
                                           ({"flight_weight_per_w": float("inf")},
                                            "flight_weight_per_w")])
def test_settings_name_the_bad_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        capacity.CapacitySettings(**kwargs)


def test_exit5_run_records_the_capacity_search():
    """Where no design is found the history has the capacity search and the message its
    scale, which the exit-5 bracket reads (``frontier.capacity_scale``)."""
    res = schemes.run_scheme(ic.Scenario(**SMALL), "ps")
    assert res.solver["status"] == vocabulary.NO_FEASIBLE_DESIGN
    entries = [h for h in res.history if h.get("stage") == "capacity search"]
    assert len(entries) == 1
    scale = entries[0]["capacity"]["scale"]
    assert 0.5 < scale < 1.0
    assert f"{scale:.4g} x R_min" in res.solver["message"]
    assert frontier.capacity_scale(res) == scale


def _bracket_first_probe(monkeypatch, history):
    probed = []

    def fake_probe(scenario, scheme, options, realizations, seed):
        probed.append(float(scenario.rmin[0] / 3.0))
        return frontier.NOT_REACHED, "no design", None

    monkeypatch.setattr(frontier, "probe_result", fake_probe)
    monkeypatch.setattr(frontier, "upper_end", lambda sc, sch: (1.2, "cell-graph bound"))
    failed = types.SimpleNamespace(solver={"status": vocabulary.NO_FEASIBLE_DESIGN},
                                   history=history)
    frontier.attach_bracket(failed, ic.Scenario(N=20), "ps", 0.5)
    return probed[0]


def test_bracket_starts_below_the_capacity_scale(monkeypatch):
    """The exit-5 bracket probes first ``CAPACITY_DROP`` below the scale the capacity
    search reached, where that is above the first default probe (5 % below 1)."""
    entry = {"stage": "capacity search", "capacity": {"scale": 0.99}}
    assert _bracket_first_probe(monkeypatch, [entry]) == pytest.approx(
        0.99 * (1 - frontier.CAPACITY_DROP))
    entry["capacity"]["scale"] = 0.9
    assert _bracket_first_probe(monkeypatch, [entry]) == pytest.approx(0.95)
    assert _bracket_first_probe(monkeypatch, []) == pytest.approx(0.95)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_cell_graph_bound_lies_above_the_capacity_search(seed):
    """Soundness of the motion-aware bound against an independent search (issue 20
    item 5): on seeded random small scenarios (K = 2-3 users, N = 30) no trajectory the
    capacity search finds supports more than the cell-graph bound allows."""
    from irs_casadi.optimizer import motion_bound

    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 4))
    users = tuple((float(x), float(y), 0.0) for x, y in rng.uniform(0.0, 500.0, (k, 2)))
    sc = ic.Scenario(N=30, T_s=float(rng.uniform(40.0, 80.0)), users_m=users,
                     bandwidth_hz=float(10 ** rng.uniform(3.5, 4.5)))
    res = capacity.max_common_scale(sc, initial_trajectories.initial_trajectory(sc),
                                    project=_project)
    assert np.isfinite(res.scale) and res.scale > 0
    bound = motion_bound.max_common_scale_upper_bound(
        sc, allow_noma=False, settings=motion_bound.MotionSettings(refine=()))
    assert res.scale <= bound
