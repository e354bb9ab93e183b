"""``studies.report``: side-by-side claim numbers read from study data, and the
provenance of the committed study data (issue 11: every study in both regimes from one
commit)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from studies import report, rerun

RESULTS = Path(__file__).resolve().parents[1] / "studies" / "results"


def _row(scheme: str, x: float, status: str = "solved", total: float = 122.0,
         comm: float = 1e-3) -> dict:
    solved = status == "solved"
    return {"key": f"{scheme}{x}", "status": status, "scheme": scheme, "x": x,
            "group": scheme.upper(), "total_w": total if solved else None,
            "comm_w": comm if solved else None, "certified": solved, "tags": {}}


def _write(folder: Path, data: dict) -> None:
    folder.mkdir(parents=True)
    (folder / "data.json").write_text(json.dumps(data))


def test_st_claim_and_orders_from_the_rmin_data(tmp_path):
    """ST feasible at 3.0 and infeasible from 3.5 in one regime only; PS below OMA at
    both R_min in one regime, at one in the other."""
    cal = [_row("st", 3.0), _row("st", 3.5, "infeasible"), _row("st", 4.0, "infeasible"),
           _row("ps", 3.0, total=123.0), _row("oma", 3.0, total=124.0),
           _row("ps", 3.5, total=123.5), _row("oma", 3.5, total=125.0)]
    lit = [_row("st", 3.0), _row("st", 3.5), _row("st", 4.0, "infeasible"),
           _row("ps", 3.0, total=121.0), _row("oma", 3.0, total=121.5),
           _row("ps", 3.5, total=121.9), _row("oma", 3.5, total=121.8)]
    _write(tmp_path / "rmin", {"rows": lit})
    _write(tmp_path / "rmin-calibrated", {"rows": cal})
    text = report.section_rmin(lambda n, s: report.load(tmp_path, n, s, False))
    checks = next(b for b in text.split("\n\n") if "ST infeasible for R_min" in b).splitlines()
    lit_row = next(r for r in checks if r.startswith("| Table II"))
    cal_row = next(r for r in checks if r.startswith("| calibrated"))
    assert lit_row.split(" | ")[1] == "does not hold"
    assert cal_row.split(" | ")[1] == "holds"
    assert lit_row.split(" | ")[3] == "1 of 2" and cal_row.split(" | ")[3] == "2 of 2"
    assert "| 3.5 |" in text and "infeasible" in text


def test_trajectory_statistics():
    """A 3-slot path: 10 m then 20 m in 1 s slots, altitude 100, 150, 200 m."""
    q = [[0.0, 0.0, 100.0], [6.0, 8.0, 150.0], [6.0, 28.0, 200.0]]
    run = {"arrays": {"trajectory_m": q, "scenario": {"T_s": 3.0, "N": 3}}}
    st = report.trajectory_stats(run)
    assert st["path_m"] == pytest.approx(30.0)
    assert st["v_mean_mps"] == pytest.approx(15.0) and st["v_max_mps"] == pytest.approx(20.0)
    assert (st["z_min_m"], st["z_med_m"], st["z_max_m"]) == (100.0, 150.0, 200.0)


def test_noma_statistics():
    """Two NOMA slots (users 1+0, 0+2) and one OMA slot; the non-SIC user gets more
    power in one of the two NOMA slots."""
    sched = [[1, 0], [0, 2], [2, 2]]
    power = np.array([[0.2, 0.1, 0.0], [0.3, 0.0, 0.1], [0.0, 0.0, 0.5]])
    st = report.noma_stats({"arrays": {"schedule": sched, "power_w": power.tolist()}})
    assert st["noma_slots"] == 2 and st["slots"] == 3
    assert st["weak_more"] == pytest.approx(0.5)
    assert st["top_pair"][2] == 1


def test_missing_results_folder_is_bad_input(tmp_path, capsys):
    assert report.main(["--results", str(tmp_path / "nope")]) == 2
    assert "--results" in capsys.readouterr().err


def _committed_study_folders() -> list[tuple[Path, str]]:
    out = []
    for study in rerun.STUDIES:
        for preset in study.regimes:
            out.append((RESULTS / f"{study.label}{rerun.REGIMES[preset]}", preset))
    return out


def test_committed_study_data_are_from_one_clean_commit():
    """Every figure study's data.json, in both regimes, exists, names its preset and
    records one and the same clean commit (issue 11 item 3)."""
    shas = set()
    for folder, preset in _committed_study_folders():
        data = json.loads((folder / "data.json").read_text())
        assert data["preset"] == (None if preset == "paper" else preset), folder.name
        commit = data.get("commit")
        assert commit and not commit["dirty"], folder.name
        shas.add(commit["sha"])
        for run in report.runs_of(data):
            assert run.get("commit") in (None, commit), f"{folder.name}: {run.get('key')}"
    assert len(shas) == 1, shas


def test_report_reads_every_committed_study():
    """The report over the committed data has a number in both regimes for the
    claims the docs quote (no "-" column for a regime)."""
    text = report.report(RESULTS)
    assert "commit unknown" not in text
    rmin_checks = text.split("## Power against R_min")[1].split("## ")[0]
    assert "| Table II | does not hold |" in rmin_checks     # literal Table II: ST feasible
    assert "| calibrated | holds |" in rmin_checks          # the calibration's point


def test_generated_tables_match_the_committed_data():
    """docs/reproduction-tables.md is the report of the committed data, not stale."""
    docs = RESULTS.parents[1] / "docs" / "reproduction-tables.md"
    assert docs.read_text() == report.report(RESULTS), (
        "regenerate: python -m studies.report --out docs/reproduction-tables.md")


@pytest.mark.parametrize("spec", sorted((RESULTS.parent / "specs").glob("*.toml")),
                         ids=lambda p: p.name)
def test_shipped_sweep_specs_are_valid(spec):
    """The sweep files the docs quote validate (as `irs_casadi.sweep` checks them before
    any run) and give PS and NI on exact gains."""
    from irs_casadi.workflows import sweep_spec
    specs = sweep_spec.specs_from_toml(spec, preset="paper_calibrated")
    sweep_spec.validate_specs(specs)
    assert sorted(s.scheme for s in specs) == ["ni", "ps"]
    assert all(s.options.get("gain") == "exact" and s.scenario["alpha_rg"] == 2.0
               for s in specs)
