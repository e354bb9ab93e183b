"""``python -m studies.rerun``: the frozen-tree rerun of every figure study in both
regimes. One small study (quick sensitivity to the bandwidth, both regimes) and one that
fails stand in for the study list; the full list is checked as data only."""

from __future__ import annotations

import json

import pytest

from irs_casadi.results import provenance
from studies import rerun


def test_every_figure_study_in_both_regimes():
    labels = {s.label for s in rerun.STUDIES}
    assert labels == {"trajectories", "comm_power_rate", "outage", "convergence", "rmin",
                      "number_of_users", "surrogate_comparison", "calibration",
                      *(f"sensitivity-{p}" for p in rerun.SENSITIVITY_PARAMS)}
    from studies import sensitivity
    assert set(rerun.SENSITIVITY_PARAMS) == set(sensitivity.PARAMS)
    for s in rerun.STUDIES:
        want = ("paper",) if s.label == "calibration" else ("paper", "paper_calibrated")
        assert s.regimes == want, s.label
    # trajectories fills the cache that comm_power_rate and outage reuse
    order = [s.label for s in rerun.STUDIES]
    assert order.index("trajectories") < min(order.index("comm_power_rate"),
                                             order.index("outage"))


@pytest.mark.parametrize("commit", [None, {"sha": "c" * 40, "dirty": True}])
def test_refuses_a_dirty_tree(commit, monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(provenance, "git_commit", lambda *a, **k: commit)

    def no_run(*a, **k):
        raise AssertionError("no study may start on a dirty tree")

    monkeypatch.setattr(rerun.subprocess, "run", no_run)
    assert rerun.main(["--quick", "--results", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: tree:")
    assert "--allow-dirty" in err
    assert not list(tmp_path.iterdir())


def test_unknown_study_is_bad_input(capsys):
    assert rerun.main(["--only", "no_such_study", "--allow-dirty"]) == 2
    assert "no_such_study" in capsys.readouterr().err


def test_study_command_lines(tmp_path):
    args = rerun.parser().parse_args(["--quick", "--dask", "tcp://h:8786"])
    study = rerun.Study("sensitivity-eps", "sensitivity", ("--param", "eps"))
    cal = rerun.study_argv(study, "paper_calibrated", args, tmp_path / "o", tmp_path / "c")
    assert cal[1:] == ["-m", "studies.sensitivity", "--param", "eps", "--out",
                       str(tmp_path / "o"), "--cache", str(tmp_path / "c"), "--preset",
                       "paper_calibrated", "--quick", "--dask", "tcp://h:8786"]
    paper = rerun.study_argv(study, "paper", args, tmp_path / "o", tmp_path / "c")
    assert "--preset" not in paper


def test_quick_rerun_of_one_study(monkeypatch, capsys, tmp_path):
    """Both regimes of one quick study, and a study that fails: data.json in the right
    folders with the preset and the commit, the failure in the table and exit 1."""
    monkeypatch.setattr(rerun, "STUDIES", (
        rerun.Study("sensitivity-bandwidth", "sensitivity", ("--param", "bandwidth")),
        rerun.Study("broken", "no_such_study", regimes=("paper",))))
    results = tmp_path / "results"
    code = rerun.main(["--quick", "--allow-dirty", "--serial", "--results", str(results),
                       "--cache", str(tmp_path / "cache")])
    out = capsys.readouterr().out
    assert code == 1                                   # the broken study failed
    commit = provenance.git_commit()
    for folder, preset in (("sensitivity-bandwidth-quick", None),
                           ("sensitivity-bandwidth-calibrated-quick", "paper_calibrated")):
        data = json.loads((results / folder / "data.json").read_text())
        assert data["preset"] == preset and data["quick"] is True
        assert data["commit"] == commit
        assert (results / folder / "sensitivity_bandwidth.png").is_file()
    summary = json.loads((results / "rerun-quick.json").read_text())
    rows = {r["folder"]: r for r in summary["studies"]}
    assert summary["commit"] == commit
    assert list(rows) == ["sensitivity-bandwidth-quick", "broken-quick",
                          "sensitivity-bandwidth-calibrated-quick"]
    ok = rows["sensitivity-bandwidth-quick"]
    assert ok["exit"] == 0 and ok["runs"] == 4 and ok["solved"] == 4 and ok["other"] == 0
    assert ok["same_commit"] is (commit is not None)
    assert rows["broken-quick"]["exit"] != 0 and rows["broken-quick"]["runs"] is None
    assert "3 study runs, 1 failed" in out
    table = out[out.index("study "):]
    assert "sensitivity-bandwidth-calibrated-quick" in table and "broken-quick" in table


def test_summary_file_per_regime(tmp_path):
    """Two one-regime reruns side by side write two tables, both regimes one."""
    names = {rerun.summary_path(tmp_path, p, q).name
             for p in (("paper",), ("paper_calibrated",), ("paper", "paper_calibrated"))
             for q in (False, True)}
    assert names == {"rerun-paper.json", "rerun-paper_calibrated.json", "rerun.json",
                     "rerun-paper-quick.json", "rerun-paper_calibrated-quick.json",
                     "rerun-quick.json"}
