"""The study entry points end to end in their --quick form: data.json holds the expected
runs (solved, or infeasible where the study documents it), the PNGs are drawn, and
``--from DATA`` redraws without solving (an empty cache and a run_sweep that raises).

Every quick study is in the default suite: together they take about 35 s on the
2-core dev machine (N = 40, one shared run cache, serial executor). The full-size
runs (the paper's N = 500 / 1000) are the studies' default CLI, not tests.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from irs_casadi import sweep

PNG_MIN_BYTES = 10_000   # an empty Agg figure is ~5 kB; every study figure has data


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One run cache for the module: studies sharing runs (trajectories, outage,
    comm_power_rate at T = 50 s, N = 40) solve them once."""
    return tmp_path_factory.mktemp("sweep-cache")


def run_quick(name: str, out: Path, cache: Path, *extra: str) -> dict[str, Any]:
    """``python -m studies.<name> --quick --out OUT --cache CACHE``; its data.json."""
    mod = importlib.import_module(f"studies.{name}")
    rc = mod.main(["--quick", "--out", str(out), "--cache", str(cache), "--serial", *extra])
    assert rc == 0
    return json.loads((out / "data.json").read_text())


def check_pngs(out: Path, names: list[str]) -> None:
    for n in names:
        p = out / n
        assert p.is_file(), f"{n} not written"
        assert p.stat().st_size > PNG_MIN_BYTES, f"{n} looks empty"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def check_redraw(name: str, out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                 pngs: list[str], *extra: str) -> None:
    """--from redraws every PNG from data.json alone: no cache, no solve."""

    def no_solve(*_a: Any, **_k: Any) -> None:
        raise AssertionError("--from must not solve")

    monkeypatch.setattr(sweep, "run_sweep", no_solve)
    monkeypatch.setattr(sweep, "run_spec", no_solve)
    empty = tmp_path / "empty-cache"
    redraw = tmp_path / "redraw"
    mod = importlib.import_module(f"studies.{name}")
    rc = mod.main(["--from", str(out / "data.json"), "--out", str(redraw),
                   "--cache", str(empty), *extra])
    assert rc == 0
    assert not empty.exists() or not any(empty.iterdir())
    assert not (redraw / "data.json").exists()
    check_pngs(redraw, pngs)


def statuses(data: dict[str, Any], key: str = "runs") -> list[str]:
    return [r["status"] for r in data[key]]


def test_trajectories_quick(tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "trajectories"
    data = run_quick("trajectories", out, cache)
    assert sorted(r["scheme"] for r in data["runs"]) == ["oma", "ps", "st"]
    assert statuses(data) == ["solved"] * 3
    for r in data["runs"]:
        traj = np.asarray(r["arrays"]["trajectory_m"])
        assert traj.shape == (40, 3)
        assert r["certified"] is True
        # ST flies the straight line at the start altitude
        if r["scheme"] == "st":
            assert np.allclose(traj[:, 2], traj[0, 2])
    pngs = ["birdseye.png", "altitude.png", "3d.png"]
    check_pngs(out, pngs)
    check_redraw("trajectories", out, tmp_path, monkeypatch, pngs)


def test_comm_power_rate_quick(tmp_path: Path, cache: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "cpr"
    data = run_quick("comm_power_rate", out, cache)
    assert [r["scheme"] for r in data["runs"]] == ["ps", "oma"]
    assert statuses(data) == ["solved"] * 2
    for r in data["runs"]:
        a = r["arrays"]
        rate = np.asarray(a["rate_bps_hz"])
        sched = np.asarray(a["schedule"])
        assert rate.shape == (40, 3) and sched.shape == (40, 2)
        if r["scheme"] == "oma":
            assert np.all(sched[:, 0] == sched[:, 1])
    check_pngs(out, ["comm_power_rate.png"])
    check_redraw("comm_power_rate", out, tmp_path, monkeypatch, ["comm_power_rate.png"])


def test_outage_quick(tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "outage"
    data = run_quick("outage", out, cache)
    assert [r["scheme"] for r in data["runs"]] == ["ps", "oma", "ni"]
    assert statuses(data) == ["solved"] * 3
    for r in data["runs"]:
        assert np.asarray(r["per_slot"], dtype=float).shape == (40, 3)
        # pooled outage near the tolerated eps = 0.01 (MC noise: N = 40 slots x 300 draws)
        assert all(0.0 <= p <= 0.03 for p in r["pooled"])
    check_pngs(out, ["outage.png"])
    check_redraw("outage", out, tmp_path, monkeypatch, ["outage.png"])


def test_sensitivity_bandwidth_quick(tmp_path: Path, cache: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "sens"
    data = run_quick("sensitivity", out, cache, "--param", "bandwidth")
    rows = data["rows"]
    assert sorted((r["x"], r["scheme"]) for r in rows) == [
        (1.0, "ni"), (1.0, "ps"), (100.0, "ni"), (100.0, "ps")]
    assert [r["status"] for r in rows] == ["solved"] * 4
    comm = {(r["x"], r["scheme"]): r["comm_w"] for r in rows}
    # 100 Hz of noise bandwidth: 20 dB more noise, (much) more transmit power
    assert comm[(100.0, "ps")] > 10 * comm[(1.0, "ps")]
    png = ["sensitivity_bandwidth.png"]
    check_pngs(out, png)
    check_redraw("sensitivity", out, tmp_path, monkeypatch, png, "--param", "bandwidth")


def test_convergence_quick(tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "convergence"
    data = run_quick("convergence", out, cache)
    labels = [r["label"] for r in data["runs"]]
    assert labels[:5] == ["PS, T=50 s, M=100", "PS, T=100 s, M=100", "PS, T=50 s, M=50",
                          "NI, T=50 s", "CFA, T=50 s"] and "PCSI, T=50 s" in labels
    assert labels[-3:] == ["K=1", "K=2", "K=3"]
    assert statuses(data) == ["solved"] * len(labels)
    for r in data["runs"]:
        totals = [h["objective"]["total_w"] for h in r["history"] if h.get("accepted")]
        assert len(totals) >= 2
        assert totals[-1] <= totals[0] + 1e-9   # Algorithm 3 never increases the objective
    pngs = ["convergence.png", "converge_diff_k.png"]
    check_pngs(out, pngs)
    check_redraw("convergence", out, tmp_path, monkeypatch, pngs)


def test_rmin_quick(tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "rmin"
    data = run_quick("rmin", out, cache)
    got = {(r["x"], r["scheme"]): r["status"] for r in data["rows"]}
    assert set(got) == {(x, s) for x in (1.0, 3.0, 5.0) for s in ("ps", "st")}
    # PS is feasible everywhere; ST may be infeasible at high R_min (documented)
    assert all(got[(x, "ps")] == "solved" for x in (1.0, 3.0, 5.0))
    assert all(st in ("solved", "infeasible") for (_, s), st in got.items() if s == "st")
    check_pngs(out, ["rmin.png"])
    check_redraw("rmin", out, tmp_path, monkeypatch, ["rmin.png"])


def test_number_of_users_quick(tmp_path: Path, cache: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "nou"
    data = run_quick("number_of_users", out, cache)
    got = {(r["x"], r["scheme"]): r["status"] for r in data["rows"]}
    assert set(got) == {(k, s) for k in (1, 2, 3) for s in ("ps", "oma", "st")}
    assert set(got.values()) == {"solved"}
    check_pngs(out, ["number_of_users.png"])
    check_redraw("number_of_users", out, tmp_path, monkeypatch, ["number_of_users.png"])


@pytest.mark.parametrize("param, n_values", [("irs_size", 2), ("eps", 2), ("duration", 2),
                                              ("alpha_rg", 2)])
def test_sensitivity_quick(param: str, n_values: int, tmp_path: Path, cache: Path,
                           monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / f"sens-{param}"
    data = run_quick("sensitivity", out, cache, "--param", param)
    assert data["param"] == param
    assert len(data["rows"]) == 2 * n_values
    assert {r["status"] for r in data["rows"]} == {"solved"}
    png = [f"sensitivity_{param}.png"]
    check_pngs(out, png)
    check_redraw("sensitivity", out, tmp_path, monkeypatch, png, "--param", param)
