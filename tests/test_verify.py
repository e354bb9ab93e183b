"""``python -m irs_casadi.verify``: exit statuses 0 / 4 / 2, one-line errors, --write,
--scenario / --preset, npz references confined to the result's folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from irs_casadi.certificate import objective_w
from irs_casadi.results.result import Result
from irs_casadi.system import noma, outage
from irs_casadi.system.scenario import Scenario


def feasible_result() -> Result:
    """Straight line, OMA alternating two users, powers from the exact gains."""
    sc = Scenario(N=16, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))
    t = np.linspace(sc.t0_m, sc.tF_m, sc.N)
    users = np.arange(sc.N) % 2
    f = outage.guaranteed_gain(sc, t, sc.users[users], "oma")
    p_slot = sc.noise_w * np.expm1(2 * sc.rmin[users] * np.log(2.0)) / f
    power = np.zeros((sc.N, 2))
    rate = np.zeros((sc.N, 2))
    power[np.arange(sc.N), users] = p_slot
    rate[np.arange(sc.N), users] = noma.rate_direct_bps_hz(p_slot, f, sc.noise_w)
    return Result.from_arrays("oma", sc, t, np.stack([users, users], 1), power, rate,
                              objective_w(sc, t, power))


def run_verify(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "irs_casadi.verify", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120, env=env)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("verify")
    feasible_result().save(d / "good")
    bad = feasible_result()
    p = bad.power_w.copy()
    p[3, 1] = 2 * bad.scenario_obj().p_peak_w
    bad.replace(power_w=p).save(d / "bad")
    return d


def test_exit_0_on_a_feasible_result_and_write(saved):
    proc = run_verify(["good/result.json", "--realizations", "300", "--write"], saved)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "certificate: OK" in proc.stdout and "C14 speed" in proc.stdout
    cert = Result.load(saved / "good").certificate
    assert cert["ok"] is True and cert["n_real"] == 300 and cert["seed"] == 0


def test_exit_4_when_a_check_fails(saved):
    proc = run_verify([str(saved / "bad"), "--realizations", "100", "--seed", "3"], saved)
    assert proc.returncode == 4, proc.stdout + proc.stderr   # the same status as solve
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("C4 peak power"))
    assert "FAIL" in line
    assert "Traceback" not in proc.stderr


def _bad_files(d: Path) -> list[tuple[str, str]]:
    (d / "corrupt.json").write_text('{"schema": ')
    doc = json.loads((d / "good" / "result.json").read_text())
    doc["schema"] = "other/v9"
    (d / "schema.json").write_text(json.dumps(doc))
    doc = json.loads((d / "good" / "result.json").read_text())
    doc["power_w"] = doc["power_w"][:-1]
    (d / "shape.json").write_text(json.dumps(doc))
    return [("missing.json", "cannot read"), ("corrupt.json", "corrupt JSON"),
            ("schema.json", "schema"), ("shape.json", "power_w")]


def test_exit_2_on_bad_input_subprocess(saved):
    _bad_files(saved)
    for name, needle in (("missing.json", "cannot read"), ("schema.json", "schema")):
        proc = run_verify([name], saved)
        assert proc.returncode == 2, (name, proc.stdout, proc.stderr)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and needle in lines[0], (name, proc.stderr)
        assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_exit_2_on_bad_input_in_process(saved, capsys):
    from irs_casadi import verify

    for name, needle in _bad_files(saved):
        assert verify.main([str(saved / name)]) == 2, name
        out, err = capsys.readouterr()
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and needle in lines[0] and out == "", (name, err)
    assert verify.main([str(saved / "good"), "--realizations", "0"]) == 2
    assert "--realizations" in capsys.readouterr().err


def _tampered(d: Path) -> Path:
    """The good result with halved rates and its stored R_min edited to 0."""
    good = Result.load(d / "good")
    scen = {**good.scenario, "rmin_bps_hz": 0.0}
    good.replace(scenario=scen, rate_bps_hz=good.rate_bps_hz / 2).save(d / "tampered")
    return d / "tampered"


def test_scenario_option_checks_the_claimed_scenario(saved, capsys):
    from irs_casadi import verify

    tampered = _tampered(saved)
    claimed = saved / "claimed.toml"
    Result.load(saved / "good").scenario_obj().to_toml(claimed)
    # against its own (edited) scenario the tampered result passes ...
    assert verify.main([str(tampered), "--realizations", "100"]) == 0
    capsys.readouterr()
    # ... against the scenario it claims to solve it fails: C5 and the scenario check
    assert verify.main([str(tampered), "--realizations", "100", "--scenario",
                        str(claimed)]) == 4
    out = capsys.readouterr().out
    assert "FAIL" in next(ln for ln in out.splitlines() if ln.startswith("C5 average rate"))
    line = next(ln for ln in out.splitlines() if ln.startswith(verify.SCENARIO_CHECK))
    assert "FAIL" in line and "rmin_bps_hz" in line
    # the untampered result passes against the same claimed scenario
    assert verify.main([str(saved / "good"), "--realizations", "100", "--scenario",
                        str(claimed)]) == 0
    # a preset with other N (and K, users) cannot fit the arrays: a failed check naming
    # the fields, exit 4 as for any other mismatch (issue 18 item 10)
    capsys.readouterr()
    assert verify.main([str(saved / "good"), "--preset", "paper"]) == 4
    line = next(ln for ln in capsys.readouterr().out.splitlines()
                if ln.startswith(verify.SCENARIO_CHECK))
    differing = line.split("differs in ", 1)[1].split(";", 1)[0].split(", ")
    assert "FAIL" in line and {"N", "users_m"} <= set(differing), line
    assert verify.main([str(saved / "good"), "--preset", "nope"]) == 2
    assert "preset" in capsys.readouterr().err


def test_npz_reference_outside_the_folder_is_refused(saved, capsys):
    from irs_casadi import verify

    outside = saved / "outside.npz"
    good = Result.load(saved / "good")
    np.savez(outside, power_w=good.power_w)
    (saved / "inner").mkdir(exist_ok=True)
    doc = json.loads((saved / "good" / "result.json").read_text())
    doc["power_w"] = {"$npz": "../outside.npz", "key": "power_w",
                      "shape": list(good.power_w.shape)}
    (saved / "inner" / "result.json").write_text(json.dumps(doc))
    assert verify.main([str(saved / "inner")]) == 2
    err = capsys.readouterr().err
    assert "outside the result's folder" in err and "power_w" in err
    doc["power_w"]["$npz"] = str(outside)          # an absolute path is refused too
    (saved / "inner" / "result.json").write_text(json.dumps(doc))
    assert verify.main([str(saved / "inner")]) == 2
    assert "outside the result's folder" in capsys.readouterr().err
    # the same reference inside the folder loads
    np.savez(saved / "inner" / "arr.npz", power_w=good.power_w)
    doc["power_w"]["$npz"] = "arr.npz"
    (saved / "inner" / "result.json").write_text(json.dumps(doc))
    assert np.array_equal(Result.load(saved / "inner").power_w, good.power_w)


def test_bad_seed_exits_2(saved, capsys):
    from irs_casadi import verify

    assert verify.main([str(saved / "good"), "--seed", "-1"]) == 2
    assert "--seed" in capsys.readouterr().err
