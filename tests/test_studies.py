"""The study entry points end to end in their --quick form: data.json holds the expected
runs (solved, or infeasible where the study documents it), the PNGs are drawn, and
``--from DATA`` redraws without solving (an empty cache and a run_sweep that raises).

Every quick study is in the default suite: together they take about 35 s on the
2-core dev machine (N = 40, one shared run cache, serial executor). The full-size
runs (the paper's N = 500 / 1000) are the studies' default CLI, not tests.
"""

from __future__ import annotations

import importlib
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from irs_casadi.workflows import sweeps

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

    monkeypatch.setattr(sweeps, "run_sweep", no_solve)
    monkeypatch.setattr(sweeps, "run_spec", no_solve)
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


#: Algorithm 3 stops at a relative change of 1e-4 (RelativeChange(1e-4)), so two totals
#: of different runs are only ordered up to that share of the total (12 mW at 122 W);
#: measured run-to-run movement under solver-tolerance changes is up to 1.6e-5
#: (``python -m irs_casadi.regression --spread``).
TOTAL_RTOL = 1e-4
#: Communication power moves up to 12 % under solver-tolerance changes at 1 Hz (same
#: measurement), so an ordering claim on comm power needs a margin above that.
COMM_MARGIN = 1.2


def by(rows: list[dict[str, Any]], scheme: str, key: str) -> list[float]:
    """``key`` of one scheme's rows, sorted by the swept value x."""
    sel = sorted((r for r in rows if r["scheme"] == scheme), key=lambda r: r["x"])
    return [r[key] for r in sel]


def assert_increasing(total_w: list[float], comm_w: list[float]) -> None:
    """Totals non-decreasing up to TOTAL_RTOL; comm power up by more than COMM_MARGIN."""
    for a, b in itertools.pairwise(total_w):
        assert b >= a * (1 - TOTAL_RTOL), (total_w, a, b)
    for a, b in itertools.pairwise(comm_w):
        assert b > COMM_MARGIN * a, comm_w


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
        per_slot = np.asarray(r["per_slot"], dtype=float)
        assert per_slot.shape == (40, 3)
        # pooled outage of each user within 3 binomial sigma of eps = 0.01, both ways
        # (an over-powered design fails as well as an under-powered one); the trials of
        # a user are its served slots x the draws per slot
        eps = r["eps"]
        assert eps == 0.01
        trials = np.sum(~np.isnan(per_slot), axis=0) * r["n_real"]
        assert np.all(trials >= 10 * r["n_real"])
        sigma = np.sqrt(eps * (1 - eps) / trials)
        dev = np.abs(np.asarray(r["pooled"]) - eps)
        assert np.all(dev <= 3 * sigma), (r["scheme"], r["pooled"], 3 * sigma)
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
        hist = r["history"]
        totals = [h["objective"]["total_w"] for h in hist if h.get("accepted")]
        assert len(totals) >= 2
        # Algorithm 3 never increases the objective: every accepted step, not just overall
        for a, b in itertools.pairwise(totals):
            assert b <= a + 1e-9, (r["label"], totals)
        # a rejected iterate is one that did not decrease the last accepted objective
        best = np.inf
        for h in hist:
            if h.get("accepted"):
                best = h["objective"]["total_w"]
            else:
                assert h["objective"]["total_w"] >= best - 1e-9, (r["label"], hist)
        assert r["total_w"] == pytest.approx(totals[-1], rel=1e-12, abs=0)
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
    # a higher rate target never costs less; comm power grows by far more than its noise
    rows = [r for r in data["rows"] if r["status"] == "solved"]
    for scheme in ("ps", "st"):
        xs = by(rows, scheme, "x")
        if scheme == "ps":
            assert xs == [1.0, 3.0, 5.0]
        assert_increasing(by(rows, scheme, "total_w"), by(rows, scheme, "comm_w"))
    check_pngs(out, ["rmin.png"])
    check_redraw("rmin", out, tmp_path, monkeypatch, ["rmin.png"])


def test_number_of_users_quick(tmp_path: Path, cache: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "nou"
    data = run_quick("number_of_users", out, cache)
    got = {(r["x"], r["scheme"]): r["status"] for r in data["rows"]}
    assert set(got) == {(k, s) for k in (1, 2, 3) for s in ("ps", "oma", "st")}
    assert set(got.values()) == {"solved"}
    rows = data["rows"]
    # more users never cost less, for every scheme
    for scheme in ("ps", "oma", "st"):
        assert by(rows, scheme, "x") == [1, 2, 3]
        assert_increasing(by(rows, scheme, "total_w"), by(rows, scheme, "comm_w"))
    # PS <= OMA: one user is the same problem; with K >= 2 NOMA saves comm power
    ps_t, oma_t = by(rows, "ps", "total_w"), by(rows, "oma", "total_w")
    ps_c, oma_c = by(rows, "ps", "comm_w"), by(rows, "oma", "comm_w")
    assert ps_t[0] == pytest.approx(oma_t[0], rel=TOTAL_RTOL)
    for k in (1, 2):
        assert ps_t[k] <= oma_t[k] * (1 + TOTAL_RTOL), (ps_t, oma_t)
        assert COMM_MARGIN * ps_c[k] < oma_c[k], (ps_c, oma_c)
    check_pngs(out, ["number_of_users.png"])
    check_only_status(out, cache, tmp_path)
    check_redraw("number_of_users", out, tmp_path, monkeypatch, ["number_of_users.png"])


def check_only_status(out: Path, cache: Path, tmp_path: Path) -> None:
    """--only-status reruns exactly the rows of that status (matched by tags) into another
    folder, records the subset, and refuses to overwrite the source or run without --out."""
    from studies import number_of_users

    data = json.loads((out / "data.json").read_text())
    marked = [r for r in data["rows"] if (r["x"], r["scheme"]) in {(2, "oma"), (3, "ps")}]
    for r in marked:
        r["status"] = "no_feasible_design"
    src = tmp_path / "marked" / "data.json"
    src.parent.mkdir()
    src.write_text(json.dumps(data))
    redo = tmp_path / "redo"
    argv = ["--quick", "--cache", str(cache), "--serial", "--only-status",
            "no_feasible_design", "--only-from", str(src)]
    assert number_of_users.main([*argv, "--out", str(redo)]) == 0
    got = json.loads((redo / "data.json").read_text())
    assert sorted((r["x"], r["scheme"]) for r in got["rows"]) == [(2, "oma"), (3, "ps")]
    assert {r["status"] for r in got["rows"]} == {"solved"}
    assert got["subset"] == {"only_status": ["no_feasible_design"], "of": str(src)}
    assert number_of_users.main(argv) == 2                                  # no --out
    assert number_of_users.main([*argv, "--out", str(src.parent)]) == 2     # the source
    assert not (src.parent / "number_of_users.png").exists()


@pytest.mark.parametrize("param, n_values", [("irs_size", 2), ("eps", 2), ("duration", 2),
                                              ("alpha_rg", 2)])
def test_sensitivity_quick(param: str, n_values: int, tmp_path: Path, cache: Path,
                           monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / f"sens-{param}"
    data = run_quick("sensitivity", out, cache, "--param", param)
    assert data["param"] == param
    assert len(data["rows"]) == 2 * n_values
    assert {r["status"] for r in data["rows"]} == {"solved"}
    rows = data["rows"]
    assert sorted({r["scheme"] for r in rows}) == ["ni", "ps"]
    # the direction each parameter must move the power (quick: two values per scheme)
    lo_hi = {s: (by(rows, s, "total_w"), by(rows, s, "comm_w")) for s in ("ps", "ni")}
    ps_t = lo_hi["ps"][0]
    if param == "eps":            # a looser outage target needs less power
        for t, c in lo_hi.values():
            assert t[1] <= t[0] * (1 + TOTAL_RTOL) and COMM_MARGIN * c[1] < c[0], (t, c)
    elif param == "duration":     # the longer flight is slower and closer to 120 W
        for t, _ in lo_hi.values():
            assert t[1] < t[0] * (1 - 0.05), t
    elif param == "alpha_rg":     # a weaker IRS link (larger exponent) does not help PS
        assert ps_t[0] <= ps_t[1] * (1 + TOTAL_RTOL), ps_t
    elif param == "irs_size":     # a larger IRS does not cost PS power
        m = by(rows, "ps", "x")
        big, small = (1, 0) if np.prod(m[1]) > np.prod(m[0]) else (0, 1)
        assert ps_t[big] <= ps_t[small] * (1 + TOTAL_RTOL), (m, ps_t)
    png = [f"sensitivity_{param}.png"]
    check_pngs(out, png)
    check_redraw("sensitivity", out, tmp_path, monkeypatch, png, "--param", param)


def test_frontier_bad_input_is_refused_before_any_solve(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from studies import frontier

    def no_bracket(*_a: Any, **_k: Any) -> None:
        raise AssertionError("bad input must not solve")

    monkeypatch.setattr(frontier.executor, "run_calls", no_bracket)
    for extra in (["--budget", "-1"], ["--scheme", "zz"], ["--slots", "1"]):
        assert frontier.main(["--quick", "--out", str(tmp_path / "f"), *extra]) == 2
    assert not (tmp_path / "f" / "data.json").exists()


def test_frontier_redraws_both_axes_from_data(tmp_path: Path) -> None:
    from studies import frontier

    def row(axis: str, x: float, lo: float | None, hi: float | None) -> dict[str, Any]:
        return {"axis": axis, "x": x, "scheme": "ps",
                "certified_rmin_bps_hz": None if lo is None else 3 * lo,
                "unreachable_rmin_bps_hz": None if hi is None else 3 * hi, "bracket": {}}

    data = {"study": "frontier", "N": 40, "T_s": 50.0, "rows": [
        row("bandwidth", 1e3, 1.2, 1.3), row("bandwidth", 1e4, 0.8, 0.85),
        row("K", 2, 1.1, None), row("K", 4, None, 0.9)],
        "notes": frontier._notes([row("K", 2, 1.1, None), row("K", 4, None, 0.9)])}
    src = tmp_path / "data.json"
    src.write_text(json.dumps(data))
    assert frontier.main(["--from", str(src), "--out", str(tmp_path / "f")]) == 0
    check_pngs(tmp_path / "f", ["frontier.png"])
    caption = (tmp_path / "f" / "frontier.caption.txt").read_text()
    assert "K = 2: no proof of unreachability" in caption
    assert "K = 4: no certified design" in caption


@pytest.mark.slow
def test_frontier_quick_brackets_contain_their_probes(tmp_path: Path) -> None:
    """A real quick frontier (N = 20): every point's lower end is a certified scale below
    its upper end, and the bandwidth axis is non-increasing at both ends where present
    (more noise never supports a larger R_min: both ends are monotone relaxations). The
    budget leaves room for a loaded machine: at 25 s a point once ended without a design
    while another job shared the 2 cores."""
    from studies import frontier

    out = tmp_path / "f"
    assert frontier.main(["--quick", "--slots", "20", "--budget", "40", "--serial",
                          "--out", str(out)]) == 0
    data = json.loads((out / "data.json").read_text())
    assert len(data["rows"]) == 4
    for r in data["rows"]:
        lo, hi = r["certified_rmin_bps_hz"], r["unreachable_rmin_bps_hz"]
        assert lo is not None and hi is not None, r
        assert 0 < lo < hi, r
    bw = sorted((r for r in data["rows"] if r["axis"] == "bandwidth"), key=lambda r: r["x"])
    assert bw[1]["unreachable_rmin_bps_hz"] <= bw[0]["unreachable_rmin_bps_hz"]
    check_pngs(out, ["frontier.png"])


def test_study_runs_get_the_studies_bracket_budget(monkeypatch, tmp_path):
    """A spec without its own ``bracket_budget_s`` runs with the studies' budget
    (``_common.BRACKET_BUDGET_S``, not the CLI's default); one with its own keeps it."""
    import argparse

    from irs_casadi.workflows.options import DEFAULTS
    from studies import _common

    seen = []

    def fake_run_sweep(specs, cache, **kw):
        seen.extend(specs)
        return [sweeps.RunRecord(key=str(i), spec=s.to_dict(), status="solved")
                for i, s in enumerate(specs)]

    monkeypatch.setattr(sweeps, "run_sweep", fake_run_sweep)
    specs = [sweeps.RunSpec(scenario={"N": 40}, scheme="ps", options={"gain": "exact"}),
             sweeps.RunSpec(scenario={"N": 40}, scheme="oma",
                            options={"bracket_budget_s": 12.0})]
    args = argparse.Namespace(subset=None, dask=None, serial=True, cache=tmp_path,
                              workers=1, preset=None)
    _common.run(specs, args)
    assert _common.BRACKET_BUDGET_S != DEFAULTS["bracket_budget_s"]
    assert [s.options.get("bracket_budget_s") for s in seen] == [_common.BRACKET_BUDGET_S, 12.0]
    assert seen[0].options["gain"] == "exact"
