"""The solve CLI: every exit status, outputs, and Ctrl-C writing nothing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SMALL = ["N=20", "users_m=[[300,150,0],[50,400,0]]"]


def run_cli(args: list[str], tmp_path: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "irs_casadi.solve", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.parametrize("args, needle", [
    (["N=1"], "N"),
    (["eps_sic=1.5"], "eps_sic"),
    (["bogus_key=3"], "bogus_key"),
    (["--scheme", "nope"], "scheme"),
    (["--formulation", "cvx"], "formulation"),
    (["--config", "missing.toml"], "missing.toml"),
    (["--max-iter", "0"], "max-iter"),
    (["t0_m=[900,0,150]"], "t0_m"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, needle):
    proc = run_cli(args, tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_bad_config_file_exits_2(tmp_path):
    (tmp_path / "bad.toml").write_text("N = [\n")
    proc = run_cli(["--config", "bad.toml"], tmp_path, timeout=120)
    assert proc.returncode == 2 and "bad.toml" in proc.stderr and "Traceback" not in proc.stderr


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
    assert (tmp_path / "o" / "trajectory.png").stat().st_size > 1000
    assert "iter" in proc.stdout and "objective" in proc.stdout
    assert not [p for p in (tmp_path / "o").iterdir() if p.name.startswith(".staging")]


def test_ctrl_c_writes_nothing(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "irs_casadi.solve", "N=400", "--gain",
                             "exact", "--out", "o"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # wait until the first outer iteration is reported, then interrupt
    deadline = time.time() + 120
    line = ""
    while time.time() < deadline:
        line = proc.stdout.readline()
        if "iter" in line or not line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "nothing written" in err
    assert not (tmp_path / "o" / "result.json").exists()


from irs_casadi import evaluation as _evaluation  # noqa: E402

_REAL_CERTIFY = _evaluation.certify


def _failing_certificate(result, n_real=1000, seed=0):
    import dataclasses

    cert = _REAL_CERTIFY(result, n_real=50, seed=seed)
    checks = list(cert.checks)
    checks[0] = dataclasses.replace(checks[0], passed=False)   # plant a failed check
    return dataclasses.replace(cert, checks=tuple(checks) if isinstance(cert.checks, tuple)
                               else checks)


def test_certificate_failure_exits_4(tmp_path, monkeypatch, capsys):
    from irs_casadi import evaluation, solve

    monkeypatch.setattr(evaluation, "certify", _failing_certificate)
    rc = solve.main([*SMALL, "--gain", "exact", "--out", str(tmp_path / "o"), "--quiet",
                     "--max-iter", "1", "--no-plot"])
    assert rc == 4
    assert "certificate FAILED" in capsys.readouterr().err


def test_solver_failure_exits_4(tmp_path, monkeypatch, capsys):
    from irs_casadi import schemes, solve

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


def test_high_rate_default_scenario_solves(tmp_path):
    # R_min = 4 at N = 500 once ended in "solver failure": an IPOPT acceptable-level step
    # that was not flyable within tolerance counted as a failure instead of an SCA stall.
    proc = run_cli(["rmin_bps_hz=4", "--out", "o", "--realizations", "100", "--no-plot"],
                   tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads((tmp_path / "o" / "result.json").read_text())
    assert data["certificate"]["ok"] is True
    assert data["objective"]["total_w"] < 121.7   # the initial detour costs ~158 W
