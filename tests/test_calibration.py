"""Calibration of the noise bandwidth (studies.calibration) and the ``paper_calibrated``
preset: the bisection bracket really brackets (ST proved infeasible at R_min = 3.5 above
it, feasible below), the preset lies in the window (infeasible at 3.5, feasible at 3.0),
and ``--preset`` reaches solve, sweep and the studies.

The bracket is re-checked here by calling ``solve_scheduling`` directly on the straight
line's exact gains, not through the study's oracle.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from irs_casadi import sweep
from irs_casadi.optimizer import alternating, gains, scheduling
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.system import CALIBRATED_BANDWIDTH_HZ, PRESETS, Scenario, preset
from irs_casadi.workflows import sweep_spec, sweeps
from studies import _common, calibration


def st_status(scen: Scenario, bandwidth_hz: float, rmin_bps_hz: float) -> tuple[str, str]:
    """(status, message) of subproblem 1 on ST's straight line (exact gains)."""
    traj = initial.straight_trajectory(scen)
    table = gains.ExactGains(scen).gain_table(traj)
    res = scheduling.solve_scheduling(
        scen.replace(bandwidth_hz=bandwidth_hz, rmin_bps_hz=rmin_bps_hz), table,
        alternating.AlternatingSettings().scheduling)
    return res.status, res.message


# ---------------------------------------------------------------------- the preset
def test_preset_exists_validates_and_differs_only_in_bandwidth():
    assert "paper_calibrated" in PRESETS
    cal = preset("paper_calibrated")
    assert cal.bandwidth_hz == CALIBRATED_BANDWIDTH_HZ != Scenario().bandwidth_hz
    assert cal == Scenario().replace(bandwidth_hz=CALIBRATED_BANDWIDTH_HZ)
    assert sweep_spec.preset_overrides("paper_calibrated") == \
        {"bandwidth_hz": CALIBRATED_BANDWIDTH_HZ}
    assert preset("paper_calibrated", N=100).N == 100
    assert preset("paper_calibrated", bandwidth_hz=7.0).bandwidth_hz == 7.0
    assert Scenario.from_dict(cal.to_dict()) == cal
    with pytest.raises(ValueError, match=r"^N"):
        preset("paper_calibrated", N=1)


def test_preset_reproduces_the_statement_st_infeasible_at_3_5_feasible_at_3_0():
    cal = preset("paper_calibrated")          # N = 500, the paper's setting
    status, msg = st_status(cal, cal.bandwidth_hz, 3.5)
    assert status == "infeasible" and "time-sharing bound" in msg, msg
    status, msg = st_status(cal, cal.bandwidth_hz, 3.0)
    assert status == "solved", msg
    # and the literal Table II (1 Hz) does not: ST meets 3.5 there
    assert st_status(Scenario(), 1.0, 3.5)[0] == "solved"


# ---------------------------------------------------------------------- the bisection
def test_bisection_bracket_brackets():
    base = Scenario(N=100)
    oracle = calibration.StOracle(base)
    lo, hi = calibration.threshold_bandwidth(oracle, 3.5, rtol=0.05)
    assert 1.0 < lo < hi <= lo * 1.05
    assert st_status(base, lo, 3.5)[0] == "solved"
    status, msg = st_status(base, hi, 3.5)
    assert status == "infeasible" and "cannot be met" in msg, msg
    # the window: ST still meets 3.0 at the upper end of the 3.5 bracket
    assert st_status(base, hi, 3.0)[0] == "solved"
    # every decision the bisection took is recorded, proved or verified
    assert {e["verdict"] for e in oracle.evaluations} == {"feasible", "infeasible"}


def test_max_common_rate_brackets():
    oracle = calibration.StOracle(Scenario(N=100))
    lo, hi = calibration.max_common_rate(oracle, 300.0, tol=0.02)
    assert 0.0 < lo < hi <= lo + 0.02
    assert oracle(300.0, lo) == "feasible" and oracle(300.0, hi) == "infeasible"


def verdict(ok: bool) -> str:
    return "feasible" if ok else "infeasible"


def test_bisect_refuses_a_non_bracket_and_skips_undecided_points():
    with pytest.raises(ValueError, match="lower end"):
        calibration.bisect(lambda x: verdict(x > 5.0), 1.0, 10.0, 1e-3, log=True)
    with pytest.raises(ValueError, match="upper end"):
        calibration.bisect(lambda x: "feasible", 1.0, 10.0, 1e-3, log=True)
    lo, hi = calibration.bisect(lambda x: verdict(x < 3.0), 1.0, 10.0, 1e-6, log=True)
    assert lo < 3.0 <= hi and hi / lo - 1.0 <= 1e-6
    # an undecided band [2.9, 3.1] narrows nothing: the bracket stays valid around it
    seen: dict[float, str] = {}

    def band(x: float) -> str:
        seen[x] = "undecided" if 2.9 <= x <= 3.1 else verdict(x < 3.0)
        return seen[x]

    lo, hi = calibration.bisect(band, 1.0, 10.0, 1e-6, log=True)
    assert seen[lo] == "feasible" and seen[hi] == "infeasible"
    assert lo < 2.9 and hi > 3.1 and hi / lo < 1.2


def test_oracle_never_counts_an_undecided_solve(monkeypatch: pytest.MonkeyPatch):
    oracle = calibration.StOracle(Scenario(N=20))
    real = scheduling.solve_scheduling

    def stub(status: str, message: str) -> Any:
        def fake(*a: Any, **k: Any) -> Any:
            return dataclasses.replace(real(*a, **k), status=status, message=message)
        return fake

    monkeypatch.setattr(scheduling, "solve_scheduling", stub("solver_failure", "stub"))
    assert oracle(1.0, 3.0) == "undecided"
    # a schedule's own shortfall is no proof for the trajectory
    monkeypatch.setattr(scheduling, "solve_scheduling",
                        stub("infeasible", "heuristic schedule: user 0 cannot be met with "
                                           "this schedule"))
    assert oracle(1.0, 3.0) == "undecided"
    assert [e["verdict"] for e in oracle.evaluations] == ["undecided", "undecided"]


def test_round_up_2sig():
    assert calibration.round_up_2sig(144.96) == 150.0
    assert calibration.round_up_2sig(150.0) == 150.0
    assert calibration.round_up_2sig(0.1231) == 0.13
    assert calibration.round_up_2sig(67.91) == 68.0


# ---------------------------------------------------------------------- --preset everywhere
def test_studies_run_specs_from_the_preset(monkeypatch: pytest.MonkeyPatch):
    seen: list[sweep_spec.RunSpec] = []

    def fake_run_sweep(specs: Any, *_a: Any, **_k: Any) -> list[sweeps.RunRecord]:
        seen.extend(specs)
        return [sweeps.RunRecord(key="k", spec=s.to_dict(), status="infeasible") for s in specs]

    monkeypatch.setattr(sweeps, "run_sweep", fake_run_sweep)
    args = argparse.Namespace(preset="paper_calibrated", dask=None, serial=True,
                              cache=Path("unused"), workers=None)
    specs = [sweep_spec.RunSpec(scenario={"N": 40}),
                  sweep_spec.RunSpec(scenario={"bandwidth_hz": 3.0})]
    _common.run(specs, args)
    assert [dict(s.scenario) for s in seen] == [{"bandwidth_hz": 150.0, "N": 40},
                                                {"bandwidth_hz": 3.0}]
    assert _common.base_scenario(args) == preset("paper_calibrated")
    assert _common.base_scenario(argparse.Namespace(preset=None)) == Scenario()


def test_study_cli_rejects_an_unknown_preset(tmp_path: Path, capsys: pytest.CaptureFixture):
    from studies import rmin

    rc = rmin.main(["--quick", "--preset", "nope", "--out", str(tmp_path / "o"),
                    "--cache", str(tmp_path / "c"), "--serial"])
    assert rc == 2
    assert "preset" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_sweep_file_and_cli_take_the_preset(tmp_path: Path):
    spec = tmp_path / "s.toml"
    spec.write_text('[base]\nN = 40\n[grid]\nrmin_bps_hz = [1.0, 2.0]\nschemes = ["st"]\n')
    specs = sweep_spec.specs_from_toml(spec, preset="paper_calibrated")
    assert all(s.scenario["bandwidth_hz"] == 150.0 and s.scenario["N"] == 40 for s in specs)
    spec.write_text('[base]\npreset = "paper_calibrated"\nbandwidth_hz = 9.0\n'
                    '[grid]\nN = [40]\n')
    specs = sweep_spec.specs_from_toml(spec)
    assert [dict(s.scenario) for s in specs] == [{"bandwidth_hz": 9.0, "N": 40}]
    spec.write_text('[base]\npreset = "nope"\n')
    assert sweep.main([str(spec), "--cache", str(tmp_path / "c")]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("rmin, code", [(3.5, 3), (3.0, 0)])
def test_solve_cli_st_on_the_calibrated_preset(tmp_path: Path, rmin: float, code: int):
    """The acceptance commands (~20-40 s each): exit 3 with the time-sharing proof on
    ST's trajectory at 3.5, exit 0 (certified) at 3.0."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-m", "irs_casadi.solve", "--preset",
                           "paper_calibrated", "--scheme", "st", f"rmin_bps_hz={rmin}",
                           "--no-plot", "--quiet", "--realizations", "200",
                           "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == code, proc.stderr
    if code == 3:
        assert "time-sharing bound" in proc.stderr
    else:
        res = json.loads((tmp_path / "o" / "result.json").read_text())
        assert res["scenario"]["bandwidth_hz"] == 150.0


@pytest.mark.slow
def test_calibration_study_quick(tmp_path: Path):
    """``python -m studies.calibration --quick`` end to end (N = 50, two readings)."""
    out = tmp_path / "o"
    assert calibration.main(["--quick", "--out", str(out)]) == 0
    data = json.loads((out / "data.json").read_text())
    lo, hi = data["b_star_bracket_hz"]
    assert lo < hi <= lo * 1.021
    assert [e["label"] for e in data["readings"]] == [calibration.READINGS[0][0],
                                                     calibration.READINGS[2][0]]
    for e in data["readings"]:
        assert e["b35_bracket_hz"][1] < e["b30_bracket_hz"][0]   # a non-empty window
    assert (out / "calibration.png").stat().st_size > 10_000
    assert calibration.main(["--from", str(out / "data.json"), "--out", str(tmp_path / "r")]) == 0
