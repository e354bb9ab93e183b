"""Issue 20 item 2: continuation in R_min after "no feasible design", and the starts
through the users in other visiting orders."""

from __future__ import annotations

import itertools
import math
import types

import numpy as np
import pytest

import irs_casadi as ic
from irs_casadi.common import vocabulary
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.workflows import continuation, frontier, multistart, schemes

SIX = ((344.2, 194.5, 0.0), (67.5, 360.7, 0.0), (262.7, 155.1, 0.0), (242.9, 444.7, 0.0),
       (467.0, 178.9, 0.0), (285.8, 160.9, 0.0))


def _reach(limit_step, ceiling=math.inf):
    """A fake step solve: reached iff the step from the warm start's scale is at most
    ``limit_step`` and the scale at most ``ceiling``; the result is its scale."""
    tried = []

    def solve(scale, warm):
        tried.append(round(scale, 6))
        ok = scale - warm <= limit_step + 1e-12 and scale <= ceiling
        return (scale, "certified") if ok else (None, "no design")

    return solve, tried


def test_continuation_goes_straight_to_full_targets_when_it_can():
    solve, tried = _reach(1.0)
    found, steps = continuation.continue_to_full(solve, 0.9, 0.9)
    assert found == 1.0 and tried == [1.0] and steps[0]["from_scale"] == 0.9


def test_continuation_halves_failed_steps_and_grows_after_success():
    solve, tried = _reach(0.03)
    found, steps = continuation.continue_to_full(solve, 0.9, 0.9)
    # 1.0 fails (step 0.1), 0.95 fails, 0.925 ok, then step 0.0375 fails, 0.94375 ok ...
    assert tried[:4] == [1.0, 0.95, 0.925, 0.9625]
    assert len(tried) <= continuation.MAX_SOLVES
    assert all(b["from_scale"] < b["scale"] for b in steps)
    solve, tried = _reach(0.06)
    found, _ = continuation.continue_to_full(solve, 0.9, 0.9)
    assert found == 1.0 and tried == [1.0, 0.95, 1.0]


def test_continuation_gives_up_below_the_ceiling():
    solve, tried = _reach(1.0, ceiling=0.97)
    found, steps = continuation.continue_to_full(solve, 0.9, 0.9)
    assert found is None and max(tried) == 1.0 and len(steps) == continuation.MAX_SOLVES
    found, steps = continuation.continue_to_full(solve, 0.9, 0.9, out_of_time=lambda: True)
    assert found is None and steps == []


def _fake_result(scenario, status, init):
    return types.SimpleNamespace(solver={"status": status, "wall_time_s": 1.0},
                                 scenario=scenario, init=init, certificate=None)


def _bracket_fake_run(monkeypatch, base, run_scheme, upper: float):
    """(failed run, bracket_and_continue of it) with ``run_scheme`` faked, every design
    certified and the bracket's upper end at ``upper``."""
    cert = types.SimpleNamespace(ok=True, to_dict=lambda: {"ok": True})
    monkeypatch.setattr(schemes, "run_scheme", run_scheme)
    monkeypatch.setattr(frontier, "upper_end", lambda scen, scheme: (upper, "cell-graph bound"))
    monkeypatch.setattr("irs_casadi.certificate.evaluation.certify", lambda r, **k: cert)
    monkeypatch.setattr(schemes.multistart, "check_start", lambda name: None)
    failed = _fake_result(base, vocabulary.NO_FEASIBLE_DESIGN, None)
    return failed, continuation.bracket_and_continue(failed, base, "ps", 60.0)


def test_exit5_path_ends_certified_when_the_continuation_reaches_scale_1(monkeypatch):
    """A fake run: solved iff the scale of the targets is <= 0.95, or, warm-started from
    a design, at most 0.06 above its scale; the bracket's design (~0.945) is continued
    to 1."""
    base = ic.Scenario(N=20, bandwidth_hz=3e4, users_m=SIX[:2], rmin_bps_hz=3.0)
    runs = []

    def run_scheme(scen, scheme, options, progress=None):
        s = float(scen.rmin[0] / 3.0)
        warm = getattr(options.init, "scenario", None)
        from_s = 0.0 if warm is None else float(warm.rmin[0] / 3.0)
        runs.append((round(s, 4), round(from_s, 4)))
        ok = s <= 0.95 + 1e-9 or (warm is not None and s - from_s <= 0.06)
        return _fake_result(scen, vocabulary.SOLVED if ok else
                            vocabulary.NO_FEASIBLE_DESIGN, options.init)

    failed, out = _bracket_fake_run(monkeypatch, base, run_scheme, 1.02)
    assert out is not failed and out.solver["status"] == vocabulary.SOLVED
    assert out.scenario is base   # the full targets: the scenario itself
    rec = out.solver["continuation"]
    assert rec["reached"] and rec["from_scale"] >= 0.94 and rec["steps"][-1]["scale"] == 1.0
    assert out.solver["start"].startswith("continuation in R_min")
    # the bracket's certified end is the continuation's design at the full targets, not
    # the probes' (a certified result never says its targets lie above what was certified)
    b = out.solver["feasibility_bracket"]
    assert b["certified_scale"] == 1.0 and b["certified_rmin_bps_hz"] == [3.0, 3.0]
    assert failed.solver["feasibility_bracket"]["certified_scale"] == rec["from_scale"] < 1.0
    assert b["failed_scale"] is None and b["unreachable_scale"] == 1.02
    assert b["message"].startswith("R_min = 3 bit/s/Hz lies between 3 (certified design) "
                                   "and 3.06 (proved unreachable")
    assert runs[-1] == (1.0, round(rec["from_scale"], 4))
    # without a design below scale 1 nothing changes
    monkeypatch.setattr(frontier, "bracket_with_design", lambda *a: (None, None))
    assert continuation.bracket_and_continue(failed, base, "ps", 60.0) is failed


def test_a_certified_step_below_1_raises_the_brackets_certified_end(monkeypatch):
    """A fake run: solved iff the scale is <= 0.95 cold, or warm-started at most 0.02
    above its start and never above 0.975: the continuation does not reach 1, and the
    bracket's certified end is its highest certified step, not the probes' (~0.95)."""
    base = ic.Scenario(N=20, bandwidth_hz=3e4, users_m=SIX[:2], rmin_bps_hz=3.0)

    def run_scheme(scen, scheme, options, progress=None):
        s = float(scen.rmin[0] / 3.0)
        warm = getattr(options.init, "scenario", None)
        from_s = 0.0 if warm is None else float(warm.rmin[0] / 3.0)
        ok = s <= 0.95 + 1e-9 or (warm is not None and s - from_s <= 0.02 and s <= 0.975)
        return _fake_result(scen, vocabulary.SOLVED if ok else
                            vocabulary.NO_FEASIBLE_DESIGN, options.init)

    seen = []
    raised = continuation.certified_end_raised
    monkeypatch.setattr(continuation, "certified_end_raised",
                        lambda b, s: seen.append(dict(b)) or raised(b, s))
    failed, out = _bracket_fake_run(monkeypatch, base, run_scheme, 1.02)
    assert out is failed and out.solver["status"] == vocabulary.NO_FEASIBLE_DESIGN
    failed_scale_before, probes_before = seen[0]["failed_scale"], seen[0]["probes"]
    rec = out.solver["continuation"]
    steps = [st["scale"] for st in rec["steps"] if st["outcome"] == "certified"]
    assert not rec["reached"] and steps and max(steps) > rec["from_scale"]
    b = out.solver["feasibility_bracket"]
    assert b["certified_scale"] == max(steps) <= 0.975 and b["certified_by"] == "continuation"
    assert b["certified_rmin_bps_hz"] == [3.0 * max(steps)] * 2
    # the probes failed between 0.95 and that step: no longer an upper end of anything
    assert failed_scale_before < b["certified_scale"] and b["failed_scale"] is None
    assert b["unreachable_scale"] == 1.02 and b["probes"] == probes_before
    assert f"{3.0 * max(steps):.4g} (certified design)" in b["message"]


def test_exit5_path_ends_infeasible_when_the_bracket_proves_a_scale_below_1(monkeypatch):
    """A fake run: solved iff the scale is <= 0.9; the bracket's upper end (its finer
    grids) is 0.995: the run becomes "infeasible", the proof named, no continuation."""
    base = ic.Scenario(N=20, bandwidth_hz=3e4, users_m=SIX[:2], rmin_bps_hz=3.0)
    runs = []

    def run_scheme(scen, scheme, options, progress=None):
        s = float(scen.rmin[0] / 3.0)
        runs.append(s)
        return _fake_result(scen, vocabulary.SOLVED if s <= 0.9 else
                            vocabulary.NO_FEASIBLE_DESIGN, options.init)

    failed, out = _bracket_fake_run(monkeypatch, base, run_scheme, 0.995)
    assert out is failed and out.solver["status"] == vocabulary.INFEASIBLE
    msg = out.solver["message"]
    assert msg.startswith("cell-graph bound: even 0.995 x R_min (R_min = [2.985, 2.985]")
    assert "continuation" not in out.solver and max(runs) < 0.995
    assert out.solver["feasibility_bracket"]["unreachable_scale"] == 0.995
    # an upper end above 1 leaves the run undecided (no design reached scale 1 here)
    monkeypatch.setattr(frontier, "upper_end", lambda scen, scheme: (1.0001, "cell-graph bound"))
    again = _fake_result(base, vocabulary.NO_FEASIBLE_DESIGN, None)
    out = continuation.bracket_and_continue(again, base, "ps", 60.0)
    assert out.solver["status"] == vocabulary.NO_FEASIBLE_DESIGN


def test_tour_orders_are_permutations_and_differ():
    scen = ic.Scenario(users_m=SIX)
    paper = initial.visiting_order(scen)
    orders = {name: initial.tour_order(scen, name) for name in initial.TOURS}
    for o in orders.values():
        assert sorted(o) == list(range(scen.K))
    assert orders["tour2"] != paper
    assert initial._path_length(scen, orders["2opt"]) <= \
        initial._path_length(scen, orders["nearest"]) + 1e-9
    assert len({tuple(o) for o in orders.values()} | {tuple(paper)}) >= 3
    shortest = sorted(initial._path_length(scen, p)
                      for p in itertools.permutations(range(scen.K)))
    assert initial._path_length(scen, orders["tour2"]) == pytest.approx(shortest[1])
    with pytest.raises(ValueError, match=r"^tour"):
        initial.tour_order(scen, "bogus")


def test_tour_starts_are_drawn_by_starts_and_fly():
    assert multistart.default_starts(10)[6:] == list(multistart.TOUR_STARTS)
    assert multistart.default_starts(6) == ["paper", "straight", "paper@200", "reverse",
                                            "paper@150", "paper@300"]
    with pytest.raises(ValueError, match=r"^starts"):
        schemes.RunOptions(starts=11)
    scen = ic.Scenario(N=40, users_m=SIX[:4], T_s=80.0)
    paper = multistart.start_trajectory(scen, "paper")
    for name in multistart.TOUR_STARTS:
        multistart.check_start(name)
        traj = multistart.start_trajectory(scen, name)
        assert traj.shape == (scen.N, 3) and np.all(np.isfinite(traj))
    assert not np.allclose(multistart.start_trajectory(scen, "tour2"), paper)


def test_phase1_retries_on_exact_gains_after_the_surrogate_fails(monkeypatch):
    from irs_casadi.optimizer import gains, restoration

    calls = []

    def restore(scen, sp2, sp1, traj, allow_noma, traj_settings, settings, progress):
        calls.append((sp2, traj_settings.formulation if traj_settings else None))
        ok = sp2 is sp1
        return restoration.Restoration(ok, np.asarray(traj) + len(calls), None,
                                       0.01 if ok else -0.1, -0.1, [{"i": len(calls)}],
                                       "after 1 phase-1 iterations")

    monkeypatch.setattr(restoration, "restore", restore)
    scen = ic.Scenario(N=10)
    exact, surrogate = gains.ExactGains(scen), object()
    ts = restoration.TrajectorySettings(formulation="bigm")
    out = restoration.restore_or_exact(scen, surrogate, exact, np.zeros((10, 3)), True, ts)
    assert out.ok and calls == [(surrogate, "bigm"), (exact, "affine")]
    assert len(out.history) == 2 and "after 2 " in out.message
    assert np.all(out.trajectory_m == 3)   # the retry started from the first one's best (1)
    calls.clear()
    out = restoration.restore_or_exact(scen, exact, exact, np.zeros((10, 3)), True, ts)
    assert out.ok and len(calls) == 1   # already on exact gains: no retry
