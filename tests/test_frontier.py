"""The feasibility bracket (issue 20 item 3): bisection logic, validation, CLI, a real case."""

from __future__ import annotations

import math

import numpy as np
import pytest

import irs_casadi as ic
from irs_casadi import frontier as cli
from irs_casadi.workflows import frontier

SMALL = dict(N=20, bandwidth_hz=3e4, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))


def _fake(monkeypatch, threshold, hi=1.2, proof_from=math.inf):
    """Probes reached iff scale <= threshold, proved unreachable from ``proof_from``."""
    probed = []

    def probe(scenario, scheme, options, realizations, seed):
        s = float(scenario.rmin[0] / 3.0)
        probed.append(s)
        if s >= proof_from:
            return frontier.UNREACHABLE, "proof", None
        return (frontier.REACHED, "", ("design", s)) if s <= threshold \
            else (frontier.NOT_REACHED, "", None)

    monkeypatch.setattr(frontier, "upper_end",
                        lambda scen, scheme: (hi, "cell-graph bound" if hi < math.inf else None))
    monkeypatch.setattr(frontier, "probe_result", probe)
    return probed


def _expected(threshold, top, rel_tol):
    """The descent then bisection by hand: (probes, certified end)."""
    probes, best, drops = [], None, 0
    while best is None or top - best > rel_tol * top:
        if best is None:
            mid = top * (1 - min(0.05 * 2**drops, 0.5))
            drops += 1
        else:
            mid = 0.5 * (best + top)
        probes.append(mid)
        if mid <= threshold:
            best = mid
        else:
            top = mid
    return probes, best


def test_descent_from_the_upper_end_then_bisection(monkeypatch):
    probed = _fake(monkeypatch, 0.8)
    b = ic.feasibility_bracket(ic.Scenario(**SMALL), rel_tol=0.01)
    probes, best = _expected(0.8, 1.2, 0.01)
    assert probes[:3] == pytest.approx([1.14, 1.14 * 0.9, 1.14 * 0.9 * 0.8])
    assert probed == pytest.approx(probes)
    assert b.certified_scale == pytest.approx(best) and best <= 0.8
    assert b.unreachable_scale == 1.2 and b.proof == "cell-graph bound"
    assert b.solves == len(probes) and b.stop_reason == "rel_tol"
    assert b.certified_rmin_bps_hz == pytest.approx([3 * best] * 2)
    assert "lies between" in b.message() and "(certified design)" in b.message()
    assert b.to_dict()["certified_scale"] == b.certified_scale
    # every probe is logged in the order run, with its outcome
    assert [q["scale"] for q in b.probes] == pytest.approx(probes)
    assert [q["outcome"] for q in b.probes] == [
        frontier.REACHED if q <= 0.8 else frontier.NOT_REACHED for q in probes]
    assert all(q["wall_time_s"] >= 0 for q in b.probes)
    assert b.to_dict()["probes"] == b.probes


def test_a_probe_whose_certificate_fails_names_the_failed_checks(monkeypatch):
    from irs_casadi.certificate import evaluation
    from irs_casadi.workflows import schemes

    class _Res:
        def __init__(self):
            self.solver, self.certificate = {"status": "solved"}, None

    class _Cert:
        ok = False
        failed = ("C7 non-SIC outage, analytic max", "C5 average rate")

        def to_dict(self):
            return {"ok": False}

    monkeypatch.setattr(schemes, "run_scheme", lambda scen, scheme, opts: _Res())
    monkeypatch.setattr(evaluation, "certify", lambda res, n_real, seed: _Cert())
    outcome, detail, res = frontier.probe_result(ic.Scenario(**SMALL), "ps", None, 10, 0)
    assert outcome == frontier.NOT_REACHED and res is None
    assert detail == "certificate failed: C7 non-SIC outage, analytic max, C5 average rate"


def test_start_scale_is_probed_first_and_failed_scale_bounds_the_search(monkeypatch):
    probed = _fake(monkeypatch, 0.8)
    b = ic.feasibility_bracket(ic.Scenario(**SMALL), rel_tol=0.01, start_scale=0.7,
                               failed_scale=1.0)
    assert probed[:2] == pytest.approx([0.7, 0.85])
    assert 0.8 - 0.01 <= b.certified_scale <= 0.8 and b.unreachable_scale == 1.2
    assert b.failed_scale <= 1.0


def test_without_an_upper_end_the_scale_doubles(monkeypatch):
    probed = _fake(monkeypatch, 5.0, hi=math.inf)
    b = ic.feasibility_bracket(ic.Scenario(**SMALL), rel_tol=0.05)
    assert probed[:4] == [1.0, 2.0, 4.0, 8.0]
    assert 5.0 * 0.95 <= b.certified_scale <= 5.0
    assert b.unreachable_scale == math.inf and b.to_dict()["unreachable_scale"] is None
    assert "no proof of unreachability" in b.message()


def test_a_probe_with_a_proof_lowers_the_upper_end(monkeypatch):
    _fake(monkeypatch, 0.5, hi=math.inf, proof_from=0.7)
    b = ic.feasibility_bracket(ic.Scenario(**SMALL), rel_tol=0.05, start_scale=0.4)
    assert b.unreachable_scale < 1.0 and b.proof.startswith("probe:")
    assert b.certified_scale <= 0.5 <= b.unreachable_scale


def test_time_budget_stops_the_bisection(monkeypatch):
    _fake(monkeypatch, 0.8)
    b = ic.feasibility_bracket(ic.Scenario(**SMALL), time_budget_s=1e-9)
    assert b.solves == 0 and b.certified_scale is None and b.stop_reason == "time budget"
    assert "no certified design found" in b.message()


@pytest.mark.parametrize("kwargs, field", [
    ({"time_budget_s": 0}, "time_budget_s"), ({"rel_tol": 1.5}, "rel_tol"),
    ({"start_scale": -1.0}, "start_scale"), ({"scheme": "nope"}, "scheme"),
    ({"max_iter": 0}, "max_iter"), ({"realizations": 0}, "realizations"),
    ({"time_budget_s": float("inf")}, "time_budget_s")])
def test_bad_arguments_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        ic.feasibility_bracket(ic.Scenario(**SMALL), **kwargs)


def test_no_target_is_bad_input():
    with pytest.raises(ValueError, match=r"^rmin_bps_hz:"):
        ic.feasibility_bracket(ic.Scenario(**SMALL, rmin_bps_hz=0.0))


@pytest.mark.parametrize("argv, flag", [
    (["--time-budget", "-1"], "--time-budget"), (["--bracket-tol", "2"], "--bracket-tol"),
    (["--scheme", "xx"], "--scheme"), (["--json", "/nonexistent-dir/x.json"], "--json"),
    (["--start-scale", "0"], "--start-scale"), (["N=abc"], "N"),
    (["--preset", "paper", "--config", "x.toml"], "--config")])
def test_cli_bad_input_exits_2(argv, flag, capsys):
    assert cli.main([*argv]) == 2
    assert flag in capsys.readouterr().err


def test_cli_prints_and_writes_the_bracket(monkeypatch, tmp_path, capsys):
    _fake(monkeypatch, 0.8)
    out = tmp_path / "b.json"
    assert cli.main(["N=20", "--json", str(out)]) == 0
    assert "lies between" in capsys.readouterr().out
    assert '"unreachable_scale": 1.2' in out.read_text()
    assert cli.main(["N=20", "--json", str(out)]) == 0      # an earlier bracket: replaced


def test_cli_json_never_replaces_another_file(monkeypatch, tmp_path, capsys):
    _fake(monkeypatch, 0.8)
    other = tmp_path / "notes.json"
    other.write_text('{"mine": 1}')
    assert cli.main(["N=20", "--json", str(other)]) == 2
    assert other.read_text() == '{"mine": 1}'
    assert "--json:" in capsys.readouterr().err


@pytest.mark.slow
def test_real_bracket_is_consistent():
    """K = 2, N = 20 at a bandwidth where R_min binds: both ends hold."""
    from irs_casadi.certificate import evaluation
    from irs_casadi.optimizer import motion_bound
    from irs_casadi.workflows import schemes

    scen = ic.Scenario(**SMALL)
    b = ic.feasibility_bracket(scen, time_budget_s=120, rel_tol=0.05, realizations=200)
    assert b.certified_scale is not None and b.certified_scale <= b.unreachable_scale < 2.0
    assert len(b.probes) == b.solves
    assert max(q["scale"] for q in b.probes if q["outcome"] == frontier.REACHED) \
        == b.certified_scale
    res = schemes.run_scheme(frontier.scaled(scen, b.certified_scale), "ps")
    assert res.solver["status"] == "solved"
    assert evaluation.certify(res, n_real=200).ok
    assert b.proof == "cell-graph bound"
    # the upper end is the bound on the bracket's grids: the proof on those grids fires
    hi = frontier.scaled(scen, b.unreachable_scale * (1 + 1e-6))
    assert motion_bound.motion_proof(hi, settings=frontier.bracket_grids()) is not None
    assert np.all(hi.rmin > scen.rmin)


def test_exit5_bracket_probes_inherit_the_starts(monkeypatch: pytest.MonkeyPatch) -> None:
    """A run with several starts (``--starts``) brackets with that many starts per probe,
    at least ``BRACKET_STARTS`` (a single start misses designs other starts find at the
    edge); a scheme with a fixed trajectory keeps one."""
    import types

    from irs_casadi.common import vocabulary
    from irs_casadi.system import Scenario

    seen = []

    def fake_probe(scenario, scheme, options, realizations, seed):
        seen.append(options.starts)
        return frontier.NOT_REACHED, "no design", None

    monkeypatch.setattr(frontier, "probe_result", fake_probe)
    monkeypatch.setattr(frontier, "upper_end", lambda sc, sch: (1.2, "cell-graph bound"))
    failed = types.SimpleNamespace(solver={"status": vocabulary.NO_FEASIBLE_DESIGN})
    frontier.attach_bracket(failed, Scenario(N=20), "ps", 2.0, starts=3, init="paper")
    assert seen and set(seen) == {3}
    seen.clear()
    frontier.attach_bracket(failed, Scenario(N=20), "ps", 2.0)
    assert seen and set(seen) == {frontier.BRACKET_STARTS}
    seen.clear()
    frontier.attach_bracket(failed, Scenario(N=20), "st", 2.0)   # one trajectory: one start
    assert seen and set(seen) == {1}


def test_st_bracket_is_on_its_own_trajectory():
    """st flies one fixed line: its upper end is the time-sharing relaxation on the exact
    gains along that line (a proof for every schedule and power there), far below the
    bound for every trajectory; the certified end lies under it, and a design a little
    above the upper end is refused by subproblem 1 on that line."""
    from irs_casadi.optimizer import scheduling
    from irs_casadi.workflows import schemes

    scen = ic.Scenario(N=40, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))
    b = ic.feasibility_bracket(scen, "st", time_budget_s=60, rel_tol=0.01, realizations=200)
    assert b.proof == frontier.ON_SCHEME_TRAJECTORY
    assert b.certified_scale is not None and b.certified_scale <= b.unreachable_scale
    assert b.unreachable_scale - b.certified_scale <= 0.01 * b.unreachable_scale
    assert "proved unreachable on the scheme's trajectory" in b.message()
    # the proof holds: the relaxation on the line refutes a scale just above the end
    sch = schemes.get_scheme("st")
    line = schemes.fixed_trajectory(sch, sch.scenario(scen))
    table = schemes.sp1_gains(scen).gain_table(line)
    above = frontier.scaled(scen, b.unreachable_scale * (1 + 1e-6))
    assert scheduling.timesharing.relax(above, table, True).infeasible
    # ... and the probe there ends infeasible on that trajectory (a proof, exit 3)
    res = schemes.run_scheme(frontier.scaled(scen, b.unreachable_scale * 1.01), "st")
    assert res.solver["status"] == "infeasible", res.solver.get("message")


def test_a_proof_on_sts_trajectory_is_named_as_such():
    """A bracket of st whose upper end is at most 1 turns the run infeasible with a
    message that says which trajectory the proof covers."""
    b = frontier.FeasibilityBracket(
        scheme="st", rmin_bps_hz=[3.0], certified_scale=0.9, unreachable_scale=0.95,
        certified_rmin_bps_hz=[2.7], unreachable_rmin_bps_hz=[2.85], failed_scale=math.inf,
        proof=frontier.ON_SCHEME_TRAJECTORY, solves=2, wall_time_s=1.0, stop_reason="rel_tol")
    text = frontier.proved_by_bracket(b)
    assert "on the scheme's trajectory" in text and "no trajectory is feasible" not in text
    ps = frontier.FeasibilityBracket(**{**b.__dict__, "scheme": "ps",
                                        "proof": "cell-graph bound"})
    assert "for every trajectory" in frontier.proved_by_bracket(ps)
    assert "for every trajectory" in ps.message()
    assert "on the scheme's trajectory" in b.message()
