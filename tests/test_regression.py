"""Regression against stored trajectories (tests/reference/*.json), anchored by physics.

Regenerate after an intended change: ``python -m irs_casadi.regression --write tests/reference``.
The tolerances are measured (``python -m irs_casadi.regression --spread``: rerun, users
moved by 1e-9 / 1e-6 m, IPOPT tolerances 10x tighter; tolerance = max(floor, 5 x spread),
floors 1e-4 relative on powers) and stored with ``--retolerance``.
Independent anchors: the flight power is never below the physical bound
(``flight.lower_bound_w``, PAPER-NOTES 9) and equals the mean flight power of the stored
positions; the straight baseline flies at the closed form P_h(D/T') of Table I.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from irs_casadi.system import flight, scenario
from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows import regression

REF_DIR = Path(__file__).parent / "reference"
REFS = sorted(REF_DIR.glob("*.json"))
NAMES = [p.stem for p in REFS]


@functools.cache
def result_of(name: str) -> Any:
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    return regression.solve_case(ref["spec"])


def solved(name: str) -> dict:
    return regression.observed(result_of(name))


def test_every_case_has_a_reference():
    assert {p.stem for p in REFS} == set(regression.CASES)


@pytest.mark.parametrize("name", NAMES)
def test_resolve_matches_reference(name):
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    assert ref["spec"] == regression.CASES[name], "reference spec differs from the case"
    fails = regression.compare(ref, solved(name))
    assert not fails, "\n".join(fails)


@pytest.mark.parametrize("name", NAMES)
def test_references_are_tight_and_physical(name):
    """The stored tolerances are the measured ones (not the old 0.25 W / 5 m blanket):
    powers to 1e-4 relative, the flight margin one-sided at the bound."""
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    e = ref["entries"]
    for key in ("objective.total_w", "objective.fly_w"):
        assert e[key]["rtol"] <= 1e-4 and e[key].get("atol", 0.0) == 0.0, key
    assert e["objective.comm_w"]["rtol"] <= 0.1 and e["objective.comm_w"].get("atol", 0) == 0
    margin = e["fly_minus_lower_bound_w"]
    assert margin["min"] == -regression.ROUNDOFF_W and margin["atol"] <= 0.0125
    # the stored value itself is physical
    assert margin["value"] >= -regression.ROUNDOFF_W


@pytest.mark.parametrize("name", NAMES)
def test_flight_power_is_physical(name):
    """Independent of the references: fly_w >= the physical lower bound (only round-off
    below it) and fly_w is the mean flight power of the returned positions."""
    res = result_of(name)
    sc = regression.case_scenario(regression.CASES[name])
    fly = res.objective["fly_w"]
    assert fly >= flight.lower_bound_w(sc) - regression.ROUNDOFF_W
    assert fly == pytest.approx(flight.average_power(sc, res.trajectory_m), rel=1e-9, abs=0)
    assert res.objective["total_w"] == pytest.approx(fly + res.objective["comm_w"],
                                                     rel=1e-12, abs=0)


def _table_i_horizontal_power_w(speed_mps: float) -> float:
    """P_h(V) of the paper's model written out from Table I (PAPER-NOTES 7):
    P_o (1 + 3 V^2 / (Omega r)^2) + P_i v_0 / V + 0.5 d_0 rho s A V^3."""
    p_o, p_i, omega, r, v0 = 79.86, 88.63, 300.0, 0.4, 4.03
    d0, rho, s, area = 0.3, 1.225, 0.05, 0.503
    v = speed_mps
    return (p_o * (1 + 3 * v**2 / (omega * r) ** 2) + p_i * v0 / v
            + 0.5 * d0 * rho * s * area * v**3)


def test_straight_case_flies_the_closed_form():
    """ST flies t0 -> tF at the constant speed D / T' (T' = (N-1) tau, equal altitudes):
    its flight power is P_h(D/T') exactly, which is also the physical bound here."""
    res = result_of("st_k3")
    sc = regression.case_scenario(regression.CASES["st_k3"])
    t0, tf = np.asarray(sc.t0_m), np.asarray(sc.tF_m)
    assert t0[2] == tf[2]
    speed = np.hypot(*(tf[:2] - t0[:2])) / ((sc.N - 1) * sc.T_s / sc.N)
    assert 14.0 < speed < 15.0                     # right of the 12.1 m/s minimizer
    p_closed = _table_i_horizontal_power_w(speed)
    assert res.objective["fly_w"] == pytest.approx(p_closed, rel=1e-12, abs=0)
    ref = regression.load_reference(REF_DIR / "st_k3.json")
    assert ref["entries"]["objective.fly_w"]["value"] == pytest.approx(p_closed, rel=1e-12)
    assert flight.lower_bound_w(sc) == pytest.approx(p_closed, rel=1e-9)
    traj = np.asarray(res.trajectory_m)
    assert np.allclose(traj[:, 2], t0[2], rtol=0, atol=1e-9)
    seg = np.linalg.norm(np.diff(traj, axis=0), axis=1)
    np.testing.assert_allclose(seg / sc.tau_s, speed, rtol=1e-12)


CALIBRATED = ("ps_k3_calibrated", "oma_k3_calibrated_rmin3p5")


@pytest.mark.parametrize("name", CALIBRATED)
def test_calibrated_cases_bind(name):
    """The calibrated cases run at the paper_calibrated preset's bandwidth, where
    communication costs watts (at the literal 1 Hz it is milliwatts): a case that lost
    its preset, or a preset that lost its bandwidth, fails here and in the comparison."""
    sc = regression.case_scenario(regression.CASES[name])
    assert regression.CASES[name]["preset"] == "paper_calibrated"
    assert sc.bandwidth_hz == scenario.CALIBRATED_BANDWIDTH_HZ != Scenario().bandwidth_hz
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    assert ref["entries"]["objective.comm_w"]["value"] > 0.5
    assert result_of(name).objective["comm_w"] > 0.5


def test_calibrated_ps_differs_from_its_1hz_twin():
    """ps_k3_surrogate is ps_k3_calibrated at 1 Hz (same N, scheme, options): its solve
    (the calibrated bandwidth ignored) must fail the calibrated reference on comm power."""
    cal, lit = regression.CASES["ps_k3_calibrated"], regression.CASES["ps_k3_surrogate"]
    assert (cal["scheme"], cal["options"]) == (lit["scheme"], lit["options"])
    assert regression.case_scenario(lit) == regression.case_scenario(cal).replace(
        bandwidth_hz=Scenario().bandwidth_hz)
    ref = regression.load_reference(REF_DIR / "ps_k3_calibrated.json")
    fails = regression.compare(ref, solved("ps_k3_surrogate"))
    assert any(f.startswith("objective.comm_w") for f in fails), fails


def test_calibrated_cases_exercise_the_binding_machinery():
    """What each calibrated case runs of the binding-regime optimizer (issue 9): PS on
    the surrogate ends with the exact-gain polish; OMA at R_min = 3.5 meets a step with
    no binary design and recovers with a rate margin for subproblem 2 (without the
    recovery it stops at the initial 163.5 W, far outside the reference)."""
    ps = result_of("ps_k3_calibrated")
    assert "exact-gain polish" in ps.solver["stop_reason"]
    hist = result_of("oma_k3_calibrated_rmin3p5").history
    rejected = [h for h in hist if "rejection" in h]
    assert rejected and "rounding_failed" in rejected[0]["rejection"]["cause"]
    assert rejected[0]["rejection"]["retry_rate_margin_bps_hz"] > 0
    first = hist.index(rejected[0])
    assert any(h.get("accepted") and h.get("recovery", {}).get("rate_margin_bps_hz", 0) > 0
               for h in hist[first + 1:])


@pytest.mark.parametrize("key", ["objective.total_w", "objective.fly_w", "objective.comm_w",
                                 "fly_minus_lower_bound_w", "trajectory_m"])
def test_perturbed_reference_fails(key):
    """A stored value 1.5 tolerances away from the observed one fails, 0.5 passes."""
    name = NAMES[0]
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    obs = solved(name)
    assert not regression.compare(ref, obs)
    for factor, fails in ((0.5, False), (1.5, True)):
        bad = copy.deepcopy(ref)
        entry = bad["entries"][key]
        entry["value"] = copy.deepcopy(obs[key])
        tol = float(np.ravel(regression.tolerance(entry))[0])
        if isinstance(entry["value"], list):
            entry["value"][0][0] += factor * tol
        else:
            entry["value"] += factor * tol
        got = [f for f in regression.compare(bad, obs) if f.startswith(key)]
        assert bool(got) == fails, (factor, got)


def test_compare_one_sided_bounds_and_columns():
    entry = {"value": 0.001, "atol": 0.0125, "min": -1e-9}
    ref = {"schema": regression.SCHEMA, "entries": {"m": entry,
                                                    "t": {"value": [[0.0, 0.0, 100.0]],
                                                          "atol": [0.5, 0.5, 20.0]}}}
    assert regression.compare(ref, {"m": 0.0, "t": [[0.4, -0.4, 119.0]]}) == []
    below = regression.compare(ref, {"m": -1e-6, "t": [[0.0, 0.0, 100.0]]})
    assert below and "below the bound" in below[0]
    assert regression.compare(ref, {"m": 0.001, "t": [[0.6, 0.0, 100.0]]})[0].startswith("t:")
    assert regression.compare(ref, {"m": np.nan, "t": [[0.0, 0.0, 100.0]]})


def test_compare_exact_entries_and_schema():
    ref = {"schema": regression.SCHEMA, "entries": {"certificate.ok": {"value": True},
                                                    "status": {"value": "solved"}}}
    assert regression.compare(ref, {"certificate.ok": True, "status": "solved"}) == []
    assert regression.compare(ref, {"certificate.ok": False, "status": "solved"})
    with pytest.raises(ValueError, match="schema"):
        regression.compare({"schema": "x", "entries": {}}, {})


@pytest.mark.parametrize("argv", [
    ["{tmp}/nope"],                                     # no such folder
    ["{tmp}/afile"],                                    # a file, not a folder
    ["--write", "{tmp}/afile"],
    ["--case", "ps_k2_exact", "--case", "nope", "{ref}"],   # one unknown case
    ["--spread", "{tmp}/nope"],
], ids=["missing", "file", "write-to-file", "unknown-case", "spread-missing"])
def test_cli_bad_input_is_refused_before_any_solve(argv, tmp_path, capsys, monkeypatch):
    """Exit 2 with one line naming what is wrong, and no case solved first."""
    from irs_casadi import regression as cli

    def no_solve(*a, **k):
        raise AssertionError("a case was solved before the input was checked")

    monkeypatch.setattr(regression, "solve_case", no_solve)
    monkeypatch.setattr(regression, "spread", no_solve)
    (tmp_path / "afile").write_text("x")
    ref = Path(__file__).parent / "reference"
    args = [a.format(tmp=tmp_path, ref=ref) for a in argv]
    assert cli.main(args) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert "nope" in err[0] or "afile" in err[0], err
