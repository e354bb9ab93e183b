"""The solve CLI: every exit status, checks before any heavy work, outputs written in a
safe order, and Ctrl-C / SIGTERM writing nothing (interrupts raised from inside the run
by hooks, never timed)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from irs_casadi import solve
from irs_casadi.common import interrupt
from irs_casadi.optimizer import alternating
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.workflows import schemes

SMALL = ["N=20", "users_m=[[300,150,0],[50,400,0]]"]


def run_cli(args: list[str], tmp_path: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "irs_casadi.solve", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture
def no_solve(monkeypatch):
    """Fail the test if a run starts (bad input must be caught before any heavy work)."""
    def boom(*args, **kwargs):
        raise AssertionError("the optimizer ran although the input was refused")

    monkeypatch.setattr(schemes, "run_scheme", boom)


@pytest.mark.parametrize("args, needle", [
    (["N=1"], "N"),
    (["eps_sic=1.5"], "eps_sic"),
    (["bogus_key=3"], "bogus_key"),
    (["--scheme", "nope"], "scheme"),
    (["--formulation", "cvx"], "formulation"),
    (["--config", "missing.toml"], "missing.toml"),
    (["t0_m=[900,0,150]"], "t0_m"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, needle):
    proc = run_cli(args, tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, needle", [
    (["--max-iter", "0"], "--max-iter"),
    (["--seed", "-1"], "--seed"),
    (["--rel-tol", "0"], "--rel-tol"),
    (["--rel-tol", "nan"], "--rel-tol"),
    (["--time-budget", "-1"], "--time-budget"),
    (["--realizations", "0"], "--realizations"),
    (["N=1e20"], "N: "),
    (["N=10000000"], "N: "),
    (["p_peak_dbm=1e6"], "p_peak_dbm"),
    (["p_peak_dbm=400"], "p_peak_dbm"),
    (["T_s=true"], "T_s"),
    (["irs_elements=[true,true]"], "irs_elements"),
    (["beta0_db=1e6"], "beta0_db"),
    (["N=40.5"], "N"),
])
def test_bad_options_exit_2_before_any_solve(tmp_path, capsys, no_solve, args, needle):
    rc = solve.main([*args, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], err
    assert "np.float64" not in err
    assert not (tmp_path / "o").exists()


def test_bad_output_location_exits_2_before_any_solve(tmp_path, capsys, no_solve):
    (tmp_path / "afile").write_text("x")
    held = tmp_path / "held"
    held.mkdir()
    (held / "result.json").write_text("{}")
    cases = [(tmp_path / "afile", "is a file"),
             (held / "result.json", "is a file"),
             (tmp_path / "new" / "result.json", "folder"),
             (tmp_path / "afile" / "sub", "not a folder"),
             (Path("/proc/irs-casadi-test/o"), "cannot write")]   # unwritable even for root
    for out, needle in cases:
        assert solve.main([*SMALL, "--out", str(out), "--quiet"]) == 2, out
        err = capsys.readouterr().err
        assert "--out" in err and needle in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "new").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_output_folder_exits_2(tmp_path, capsys, no_solve):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert solve.main([*SMALL, "--out", str(ro / "o"), "--quiet"]) == 2
        assert "cannot write" in capsys.readouterr().err
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("args", [["N=40", "T_s=10"], ["N=40", "vmax_mps=1"],
                                  ["--scheme", "st", "N=40", "T_s=10"]])
def test_impossible_geometry_exits_3_before_any_solve(tmp_path, capsys, no_solve, args):
    rc = solve.main([*args, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "infeasible: start-to-end distance" in err and "707.107 m" in err
    assert not (tmp_path / "o").exists()


def test_straight_scheme_with_too_short_T_is_never_solved(monkeypatch):
    from irs_casadi.optimizer import feasibility
    from irs_casadi.system.scenario import Scenario

    monkeypatch.setattr(alternating, "alternate", lambda *a, **k: pytest.fail("solved"))
    with pytest.raises(feasibility.InfeasibleError, match="start-to-end"):
        schemes.run_scheme(Scenario(N=40, T_s=10.0), "st")


def test_infeasible_exits_3_naming_the_user(tmp_path):
    # 40 bit/s/Hz needs SNR 1e12: impossible at 36 dBm anywhere in the box
    proc = run_cli([*SMALL, "rmin_bps_hz=40", "--gain", "exact", "--out", "o"], tmp_path)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "user" in proc.stderr.lower()
    assert not (tmp_path / "o" / "result.json").exists()


def test_solve_small_exact_certifies_and_writes(tmp_path):
    proc = run_cli([*SMALL, "--gain", "exact", "--out", "o", "--realizations", "300",
                    "--max-iter", "3"], tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads((tmp_path / "o" / "result.json").read_text())
    assert data["schema"] == "irs-casadi/result/v1"
    assert data["certificate"]["ok"] is True
    assert data["certificate"]["outage_test"]["alpha"] == pytest.approx(1e-3)
    assert (tmp_path / "o" / "trajectory.png").stat().st_size > 1000
    assert "iter" in proc.stdout and "objective" in proc.stdout
    assert not [p for p in (tmp_path / "o").iterdir() if p.name.startswith(".staging")]


def test_npz_is_moved_before_the_json(tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "result.json").write_text("{}")   # an old result must not survive the npz move
    moves: list[tuple[str, bool]] = []
    real = os.replace

    def recording(src, dst):
        if Path(dst).parent == out:        # the moves into the output folder
            moves.append((Path(dst).name, (out / "result.json").exists()))
        real(src, dst)

    monkeypatch.setattr(solve.os, "replace", recording)
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(out), "--quiet", "--max-iter",
                     "1", "--realizations", "100", "--phases"])
    assert rc == 0, capsys.readouterr().err
    names = [m[0] for m in moves]
    assert names[-1] == "result.json" and sorted(names) == ["result.json", "result.npz",
                                                            "trajectory.png"]
    assert all(not json_there for name, json_there in moves if name != "result.json")
    from irs_casadi.results.result import Result

    assert Result.load(out).phases_rad is not None


def _interrupt_after_first_iteration(monkeypatch, sig: int) -> None:
    real = solve._fmt_progress

    def hooked(entry, t0):
        line = real(entry, t0)
        if entry.get("iteration") == 1:
            signal.raise_signal(sig)     # a real signal, delivered at a known point
        return line

    monkeypatch.setattr(solve, "_fmt_progress", hooked)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_the_run_writes_nothing(tmp_path, monkeypatch, capsys, sig):
    _interrupt_after_first_iteration(monkeypatch, sig)
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(tmp_path / "o"),
                     "--max-iter", "3"])
    assert rc == 130
    assert "nothing written" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL   # handlers restored


def test_swallowed_interrupt_inside_a_solve_writes_nothing(tmp_path, monkeypatch, capsys):
    # IPOPT turns SIGINT into a solver error: only the flag survives; the run must stop
    real = alternating.solve_trajectory

    def swallowing(*args, **kwargs):
        res = real(*args, **kwargs)
        interrupt.request()
        return res

    monkeypatch.setattr(alternating, "solve_trajectory", swallowing)
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(tmp_path / "o"), "--quiet",
                     "--max-iter", "3"])
    assert rc == 130 and "nothing written" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_sigterm_while_writing_leaves_no_staging_folder(tmp_path, monkeypatch, capsys):
    from irs_casadi.figures import plotting

    def term(*args, **kwargs):
        signal.raise_signal(signal.SIGTERM)

    monkeypatch.setattr(plotting, "save_trajectory_png", term)
    out = tmp_path / "o"
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(out), "--quiet", "--max-iter",
                     "1", "--realizations", "100", "--phases"])
    assert rc == 130 and "nothing written" in capsys.readouterr().err
    # no staging folder, no npz, no result.json, no lock (the folder the run created and
    # left empty is removed with its lock)
    assert not out.exists() or list(out.iterdir()) == []


from irs_casadi.certificate import evaluation as _evaluation  # noqa: E402

_REAL_CERTIFY = _evaluation.certify


def _failing_certificate(result, n_real=1000, seed=0):
    import dataclasses

    cert = _REAL_CERTIFY(result, n_real=50, seed=seed)
    checks = list(cert.checks)
    checks[0] = dataclasses.replace(checks[0], passed=False)   # plant a failed check
    return dataclasses.replace(cert, checks=tuple(checks) if isinstance(cert.checks, tuple)
                               else checks)


def test_certificate_failure_exits_4(tmp_path, monkeypatch, capsys):
    from irs_casadi.certificate import evaluation

    monkeypatch.setattr(evaluation, "certify", _failing_certificate)
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(tmp_path / "o"), "--quiet",
                     "--max-iter", "1", "--no-plot"])
    assert rc == 4
    assert "certificate FAILED" in capsys.readouterr().err


def test_solver_failure_exits_4(tmp_path, monkeypatch, capsys):
    real = schemes.run_scheme

    def broken(*args, **kwargs):
        res = real(*args, **kwargs)
        res.solver["status"] = "solver_failure"
        res.solver["message"] = "subproblem 2: planted failure"
        return res

    monkeypatch.setattr(schemes, "run_scheme", broken)
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(tmp_path / "o"), "--quiet",
                     "--max-iter", "1"])
    assert rc == 4
    assert "planted failure" in capsys.readouterr().err
    assert not (tmp_path / "o" / "result.json").exists()


def test_sp2_failure_at_the_first_iteration_writes_the_initial_design(tmp_path, monkeypatch,
                                                                      capsys):
    # what N = 5000 did: SP2 fails in iteration 1; iteration 0 is a design of its own
    real = alternating.solve_trajectory

    def failing(*args, **kwargs):
        import dataclasses

        res = real(*args, **kwargs)
        return dataclasses.replace(res, status="solver_failure",
                                   message="planted SP2 failure")

    monkeypatch.setattr(alternating, "solve_trajectory", failing)
    out = tmp_path / "o"
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(out), "--quiet", "--max-iter",
                     "3", "--realizations", "200", "--no-plot"])
    stdout = capsys.readouterr().out
    assert rc == 0
    assert "warning: subproblem 2 solver_failure at outer iteration 1" in stdout
    assert "initial design (iteration 0" in stdout
    from irs_casadi.results.result import Result

    res = Result.load(out)
    assert res.certificate["ok"] is True
    # issue 9: a failed step is retried (smaller trust region), each rejection recorded
    accepted = [h["accepted"] for h in res.history]
    assert accepted[0] and accepted[1:] and not any(accepted[1:])
    assert all("rejection" in h for h in res.history[1:])
    init = initial.initial_trajectory(res.scenario_obj())
    assert np.allclose(res.trajectory_m, init)


def test_high_rate_default_scenario_solves(tmp_path, capsys):
    # R_min = 4 at N = 500 once ended in "solver failure": an IPOPT acceptable-level step
    # that was not flyable within tolerance counted as a failure instead of an SCA stall.
    # In-process (no subprocess time limit to race against).
    rc = solve.main(["rmin_bps_hz=4", "--out", str(tmp_path / "o"), "--realizations", "100",
                     "--no-plot", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    data = json.loads((tmp_path / "o" / "result.json").read_text())
    assert data["certificate"]["ok"] is True
    assert data["objective"]["total_w"] < 121.7   # the initial detour costs ~158 W


def test_a_second_signal_stops_at_once():
    # the first signal is handled gracefully (it may wait for an IPOPT solve to return);
    # a second one takes the default action
    code = ("import os, signal\n"
            "from irs_casadi.common import interrupt\n"
            "with interrupt.catching_sigint():\n"
            "    try:\n"
            "        os.kill(os.getpid(), signal.SIGTERM)\n"
            "    except KeyboardInterrupt:\n"
            "        print('graceful', flush=True)\n"
            "    assert interrupt.interrupted()\n"
            "    os.kill(os.getpid(), signal.SIGTERM)\n"
            "    print('not reached', flush=True)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.stdout == "graceful\n" and proc.returncode == -signal.SIGTERM, proc
