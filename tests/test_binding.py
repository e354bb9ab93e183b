"""Algorithm 3 where communication binds: recovery from rejected steps, verdicts, starts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from irs_casadi import solve
from irs_casadi.common import ExitStatus
from irs_casadi.optimizer import alternating, gains, initial_design
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows import multistart, schemes


def small(**kw) -> Scenario:
    base = dict(N=30, T_s=50.0, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))
    base.update(kw)
    return Scenario(**base)


def _run(scen: Scenario, settings: alternating.AlternatingSettings):
    init = initial.initial_trajectory(scen)
    ex = gains.ExactGains(scen)
    return alternating.alternate(scen, ex, ex, init, settings)


def test_a_rejected_subproblem2_step_is_recovered_with_a_smaller_trust_region(monkeypatch):
    """The first subproblem-2 call fails without moving: the loop records the rejection,
    retries with the trust radius times recovery_shrink, and goes on to accept steps."""
    real = alternating.solve_trajectory
    calls: list[float] = []

    def flaky(scenario, schedule, power_w, provider, init, settings):
        calls.append(settings.trust_radius_m)
        res = real(scenario, schedule, power_w, provider, init, settings)
        if len(calls) == 1:
            return dataclasses.replace(res, status="solver_failure", message="planted",
                                       trajectory_m=np.asarray(init))
        return res

    monkeypatch.setattr(alternating, "solve_trajectory", flaky)
    settings = alternating.AlternatingSettings(
        stopping=alternating.RelativeChange(1e-4) | alternating.MaxIterations(3))
    out = _run(small(), settings)
    assert out.status == "solved"
    rejected = [h for h in out.history if "rejection" in h]
    assert rejected and rejected[0]["rejection"]["cause"] == "subproblem 2 solver_failure"
    assert calls[1] == pytest.approx(calls[0] * settings.recovery_shrink)
    later = out.history[out.history.index(rejected[0]) + 1:]
    assert any(h.get("accepted") for h in later)          # the loop went on
    assert out.objective_w["total_w"] < out.history[0]["objective"]["total_w"]


def test_a_step_without_binary_design_is_retried_with_a_rate_margin(monkeypatch):
    """Subproblem 1 finds no design on the new trajectory once: the retry asks
    subproblem 2 for R_min + one slot's rate (recorded), then the loop continues."""
    real_sp1 = alternating.solve_scheduling
    state = {"n": 0}
    seen: list[np.ndarray] = []
    real_sp2 = alternating.solve_trajectory

    def sp1(scenario, g, settings, warm=None):
        res = real_sp1(scenario, g, settings, warm=warm)
        state["n"] += 1
        if state["n"] == 2:                 # the first call after a subproblem-2 step
            res = dataclasses.replace(res, status="rounding_failed", message="planted")
        return res

    def sp2(scenario, schedule, power_w, provider, init, settings):
        seen.append(scenario.rmin.copy())
        return real_sp2(scenario, schedule, power_w, provider, init, settings)

    monkeypatch.setattr(alternating, "solve_scheduling", sp1)
    monkeypatch.setattr(initial_design, "solve_scheduling", sp1)    # iteration 0
    monkeypatch.setattr(alternating, "solve_trajectory", sp2)
    scen = small()
    settings = alternating.AlternatingSettings(
        stopping=alternating.RelativeChange(1e-4) | alternating.MaxIterations(2))
    out = _run(scen, settings)
    assert out.status == "solved"
    rej = next(h for h in out.history if "rejection" in h)["rejection"]
    assert "rounding_failed" in rej["cause"] and rej["retry_rate_margin_bps_hz"] > 0
    assert np.allclose(seen[0], scen.rmin)
    assert np.allclose(seen[1], scen.rmin + rej["retry_rate_margin_bps_hz"])


def test_exit_3_only_with_a_proof_for_every_trajectory(tmp_path):
    """R_min far above what any reachable position gives: status "infeasible" with the
    reachable-set proof, and the CLI exits 3."""
    scen = small(rmin_bps_hz=12.0)
    out = _run(scen, alternating.AlternatingSettings(
        stopping=alternating.MaxIterations(2), phase1=alternating.RestorationSettings(
            max_iter=1)))
    assert out.status == "infeasible"
    assert "reachable set" in out.message and "no trajectory is feasible" in out.message
    rc = solve.main(["--quiet", "--no-plot", "--gain", "exact", "--out", str(tmp_path / "o"),
                     "N=30", "rmin_bps_hz=12", "users_m=[[300,150,0],[50,400,0]]"])
    assert rc == ExitStatus.INFEASIBLE


def test_no_design_without_a_proof_is_not_called_infeasible():
    """With the direct start, the capacity search and phase 1 switched off, an
    infeasible start gives "no_feasible_design" (a proof for one trajectory only), never
    "infeasible"; the capacity search alone finds a design from the same start."""
    scen = small(bandwidth_hz=1e4)
    straight = initial.straight_trajectory(scen)
    ex = gains.ExactGains(scen)
    settings = alternating.AlternatingSettings(direct=None, phase1=None, capacity=None,
                                               stopping=alternating.MaxIterations(2))
    sp1 = alternating.solve_scheduling(scen, ex.gain_table(straight), settings.scheduling)
    assert sp1.status == "infeasible"           # the straight line misses the targets
    out = alternating.alternate(scen, ex, ex, straight, settings)
    assert out.status == "no_feasible_design"
    assert "not a proof for every trajectory" in out.message
    with_capacity = dataclasses.replace(settings, capacity=alternating.CapacitySettings())
    out = alternating.alternate(scen, ex, ex, straight, with_capacity)
    assert out.status == "solved"
    entry = next(h for h in out.history if h.get("stage") == "capacity search")
    assert entry["accepted"] and entry["capacity"]["scale"] >= 1.0


def test_default_scenario_runs_none_of_the_binding_machinery():
    """Literal Table II (comm power in milliwatts): no direct start, no phase 1, no
    rejection, no exact polish; the history is the paper's loop."""
    scen = small()
    out = _run(scen, alternating.AlternatingSettings(stopping=alternating.MaxIterations(3)))
    stages = {h.get("stage") for h in out.history} - {None}
    assert stages == {"initial"}
    assert not any("rejection" in h or h.get("sp2_gain") for h in out.history)


def test_starts_and_init_options_validate(tmp_path):
    assert multistart.default_starts(3) == ["paper", "straight", "paper@200"]
    assert multistart.default_starts(2, "straight") == ["straight", "paper"]
    with pytest.raises(ValueError, match="init"):
        schemes.RunOptions(init="nowhere.json")
    with pytest.raises(ValueError, match="starts"):
        schemes.RunOptions(starts=0)
    scen = small()
    traj = multistart.start_trajectory(scen, "paper@200")
    assert traj.shape == (scen.N, 3) and np.allclose(traj[[0, -1]], [scen.t0_m, scen.tF_m])
    assert np.max(traj[:, 2]) > 150.0


def test_multistart_keeps_the_best_start_and_lists_every_outcome():
    opts = schemes.RunOptions(gain="exact", starts=2, executor="serial",
                              alternating=alternating.AlternatingSettings(
                                  stopping=alternating.MaxIterations(1)))
    res = schemes.run_scheme(small(), "ps", opts)
    table = res.solver["starts"]
    assert [t["start"] for t in table] == ["paper", "straight"]
    solved = [t["total_w"] for t in table if t["status"] == "solved"]
    assert res.objective["total_w"] == pytest.approx(min(solved))
    assert res.solver["best_start"] in ("paper", "straight")


def test_init_from_a_saved_result_warm_starts(tmp_path):
    scen = small()
    first = schemes.run_scheme(scen, "ps", schemes.RunOptions(
        gain="exact", alternating=alternating.AlternatingSettings(
            stopping=alternating.MaxIterations(2))))
    first.save(tmp_path / "r")
    again = schemes.run_scheme(scen, "ps", schemes.RunOptions(
        gain="exact", init=str(tmp_path / "r"), alternating=alternating.AlternatingSettings(
            stopping=alternating.MaxIterations(1))))
    # the warm start begins where the first run ended: iteration 0 is (about) its design
    assert again.history[0]["objective"]["total_w"] <= first.objective["total_w"] * (1 + 1e-3)
    assert again.objective["total_w"] <= first.objective["total_w"] * (1 + 1e-3)
