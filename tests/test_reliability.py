"""Issue 18 (reliability) on the command lines and the API: overrides anywhere, a key
given twice, one-line messages in plain numbers, options that have nothing to act on,
every API option checked before any solve, the start recorded in the result, multistart
progress, and the lock of an output folder."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import types

import numpy as np
import pytest

import irs_casadi as ic
from irs_casadi import solve
from irs_casadi.common import vocabulary
from irs_casadi.workflows import api, multistart, out_lock, run_options, schemes

SMALL = ["N=20", "users_m=[[300,150,0],[50,400,0]]"]


@pytest.fixture
def no_solve(monkeypatch):
    """Fail the test if a run starts (bad input must be caught before any heavy work)."""
    def boom(*args, **kwargs):
        raise AssertionError("the optimizer ran although the input was refused")

    monkeypatch.setattr(schemes, "run_scheme", boom)


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_overrides_on_both_sides_of_a_flag_are_parsed(tmp_path, capsys, no_solve):
    # the user lies outside the area: the scenario check (not argparse) refuses it
    rc = solve.main(["N=40", "--no-plot", "users_m=[[1000,0,0],[50,400,0]]", "--quiet",
                     "--out", str(tmp_path / "o")])
    line = _one_line_error(capsys)
    assert rc == 2 and "unrecognized" not in line and line.startswith("error: users_m"), line
    # ... in plain numbers, never np.float64(...)
    assert "[1000.0, 0.0, 0.0]" in line and "np." not in line, line


def test_cfa_outside_the_altitude_box_names_the_scheme(tmp_path, capsys, no_solve):
    # the start and end the user gave are inside the box; the scheme's 100 m is not
    rc = solve.main(["--scheme", "cfa", *SMALL, "tmin_m=[0,0,120]", "t0_m=[0,0,150]",
                     "tF_m=[500,500,150]", "--quiet", "--out", str(tmp_path / "o")])
    line = _one_line_error(capsys)
    assert rc == 2 and line.startswith("error: scheme cfa:"), line
    assert "100 m" in line and "[120, 300] m" in line, line
    assert not (tmp_path / "o").exists()


def test_a_key_given_twice_is_refused(tmp_path, capsys, no_solve):
    rc = solve.main(["N=40", "N=50", "--quiet", "--out", str(tmp_path / "o")])
    line = _one_line_error(capsys)
    assert rc == 2 and "N: given twice" in line and "N=40" in line and "N=50" in line, line


@pytest.mark.parametrize("args, flag", [
    (["--scheme", "st", "--init", "straight"], "--init"),
    (["--scheme", "st", "--starts", "2"], "--starts"),
    (["--dask", "local"], "--dask"),
    (["--dask", "tcp://127.0.0.1:9", "--starts", "1"], "--dask"),
])
def test_an_option_with_nothing_to_act_on_is_refused(tmp_path, capsys, no_solve, args, flag):
    rc = solve.main([*args, *SMALL, "--quiet", "--out", str(tmp_path / "o")])
    line = _one_line_error(capsys)
    assert rc == 2 and line.startswith(f"error: {flag}:"), line


@pytest.mark.parametrize("content, needle", [("not json", "corrupt JSON"),
                                             ('{"schema": 1}', "schema")])
def test_a_corrupt_saved_start_is_refused_before_the_run(tmp_path, capsys, no_solve,
                                                         content, needle):
    saved = tmp_path / "start.json"
    saved.write_text(content)
    out = tmp_path / "o"
    rc = solve.main(["--init", str(saved), *SMALL, "--out", str(out)])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, captured.err
    assert lines[0].startswith("error: --init:") and needle in lines[0], lines[0]
    assert captured.out == "" and not out.exists()    # no header printed, nothing made


def _fake_result(status: str, message: str = "", total_w: float = 1.0) -> object:
    return types.SimpleNamespace(solver={"status": status, "message": message,
                                         "wall_time_s": 0.5},
                                 objective={"total_w": total_w})


def test_no_design_message_says_it_once(tmp_path, capsys, monkeypatch):
    msg = "no feasible design found: the best binary margin reached is -0.1 bit/s/Hz"
    monkeypatch.setattr(schemes, "run_scheme",
                        lambda *a, **k: _fake_result(vocabulary.NO_FEASIBLE_DESIGN, msg))
    rc = solve.main([*SMALL, "--quiet", "--bracket-budget", "0", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 5 and err.count("no feasible design found") == 1, err
    assert api.with_prefix("no feasible design found", "margin -1") == \
        "no feasible design found: margin -1"


def test_missing_surrogate_suggests_the_exact_gains(tmp_path):
    from irs_casadi.surrogate import load_for_scenario

    with pytest.raises(ValueError, match="--gain exact"):
        load_for_scenario(ic.Scenario(eps_sic=1e-6), vocabulary.ROLE_SIC)


# ------------------------------------------------------------------------ the API
def test_api_options_are_checked_before_any_solve_naming_the_option(no_solve):
    scen = ic.Scenario(N=40)
    for kwargs, name in [({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"),
                         ({"progress": 5}, "progress"), ({"init": 123}, "init"),
                         ({"models_dir": 123}, "models_dir"), ({"strict": "yes"}, "strict"),
                         ({"dask": "local"}, "dask"), ({"dask": 3, "starts": 2}, "dask"),
                         ({"init": "straight"}, None)]:
        scheme = "st" if name is None else "ps"
        with pytest.raises(ValueError, match=rf"^{name or 'init'}: "):
            ic.optimize(scen, scheme, **kwargs)


def test_api_init_accepts_a_result(monkeypatch):
    seen = []

    def record(_scen, _scheme, options, *_a, **_k):
        seen.append(options)
        raise RuntimeError("stop after recording")

    monkeypatch.setattr(schemes, "run_scheme", record)
    sc = ic.Scenario(N=20)
    earlier = schemes.exact_outage_oma_design(sc, 0.005)
    with pytest.raises(api.SolverFailureError):
        ic.optimize(sc, init=earlier)
    assert seen[0].init is earlier
    traj = multistart.start_trajectory(sc, earlier)
    assert traj.shape == (sc.N, 3)
    assert multistart.start_record(earlier)["source"] == "Result"


# ------------------------------------------------------------ the recorded start
def test_the_start_is_recorded_with_its_source_and_hash(tmp_path):
    sc = ic.Scenario(N=20)
    saved = schemes.exact_outage_oma_design(sc, 0.005).save(tmp_path / "warm")
    rec = multistart.start_record(str(tmp_path / "warm"))
    assert rec["name"] == "result" and rec["source"] == str(saved.resolve())
    assert rec["sha256"] == hashlib.sha256(saved.read_bytes()).hexdigest()
    assert multistart.start_record(None) == {"name": "paper"}
    assert multistart.start_record("paper@200") == {"name": "paper@200"}


def test_build_result_records_the_start(monkeypatch, tmp_path):
    """``result.settings["start"]`` of a one-start run (a multistart's winner is a
    one-start run too)."""
    sc = ic.Scenario(N=20)
    saved = schemes.exact_outage_oma_design(sc, 0.005).save(tmp_path / "warm")
    opts = run_options(init=str(saved))
    outcome = types.SimpleNamespace(
        trajectory_m=np.linspace(sc.t0_m, sc.tF_m, sc.N),
        objective_w={"total_w": 1.0, "comm_w": 0.0, "fly_w": 1.0},
        scheduling=types.SimpleNamespace(schedule=np.zeros((sc.N, 2), int),
                                         power_w=np.zeros((sc.N, sc.K)),
                                         rate_bps_hz=np.zeros((sc.N, sc.K))),
        history=[], status="solved", message="", stop_reason="", warnings=())
    res = schemes.build_result(schemes.get_scheme("ps"), sc, opts, outcome, 1.0)
    assert res.settings["start"]["sha256"] == hashlib.sha256(saved.read_bytes()).hexdigest()
    json.dumps(res.settings)   # JSON-ready


def _fake_runner(scenario, scheme_name, options):
    total = {"paper": 3.0, "straight": 2.0}[options.init]
    return _fake_result(vocabulary.SOLVED, total_w=total)


def test_multistart_reports_each_start_and_the_winner(capsys):
    seen: list[dict] = []
    out = multistart.run_starts(ic.Scenario(N=20), "ps", schemes.RunOptions(),
                                ["paper", "straight"], _fake_runner,
                                executor=vocabulary.EXECUTOR_SERIAL, progress=seen.append)
    assert [e["stage"] for e in seen] == ["start", "start", "best start"]
    assert seen[-1]["start"] == "straight" == out.solver["best_start"]
    lines = [solve._fmt_progress(e, 0.0) for e in seen]
    assert "start 1/2 (paper): solved" in lines[0] and "best start: straight" in lines[-1]


# ------------------------------------------------------------------ the out lock
def test_a_folder_in_use_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys,
                                                                monkeypatch):
    out = tmp_path / "o"
    monkeypatch.setattr(schemes, "run_scheme",
                        lambda *a, **k: _fake_result(vocabulary.NO_FEASIBLE_DESIGN, "m"))
    with out_lock.hold(out):   # a live holder (this process)
        rc = solve.main([*SMALL, "--quiet", "--bracket-budget", "0", "--out", str(out)])
        line = _one_line_error(capsys)
        assert rc == 2 and "--out" in line and "in use" in line and str(os.getpid()) in line
    assert not out.exists()   # created by the lock, left empty: removed
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out.mkdir()
    (out / out_lock.LOCK_NAME).write_text(f"{dead.pid}\n")
    # taken over
    assert solve.main([*SMALL, "--quiet", "--bracket-budget", "0", "--out", str(out)]) == 5
    assert not (out / out_lock.LOCK_NAME).exists()   # released at exit


@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_bracket_budget_names_zero_as_off(value, capsys, tmp_path):
    """A bad --bracket-budget is refused before any solve, the message saying 0 is off."""
    assert solve.main([*SMALL, "--quiet", "--bracket-budget", value, "--out",
                       str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --bracket-budget: must be 0 (off)") and "\n" not in err
    assert not (tmp_path / "o" / "result.json").exists()
