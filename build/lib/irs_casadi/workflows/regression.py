"""Regression against stored results: readable golden JSON with a tolerance per entry.

A reference stores, for one small run (scenario overrides of Table II or of a named
``preset``, scheme, options), the values that must not drift: objective parts, the
certificate verdict, the flight lower-bound margin and a subsampled trajectory, each
with its own tolerance
(``rtol``/``atol``, ``atol`` may be one value per trajectory column; optional one-sided
``min``/``max`` bounds; booleans and strings must match exactly).

The tolerances are measured, not guessed: ``--spread`` re-solves every case under
perturbations that must not change the answer beyond solver accuracy (a second run,
users moved by 1e-9 m and 1e-6 m, IPOPT tolerances 10x tighter in both subproblems) and
prints the spread and the tolerance it implies, ``max(floor, SPREAD_FACTOR x spread)``
with the floors of ``DEFAULT_TOLERANCES``; ``--retolerance`` writes those tolerances into
the reference files and keeps every stored value.

The command line is ``python -m irs_casadi.regression``: regenerate the references
after an intended change with ``--write tests/reference`` (the default cases), check
them with ``python -m irs_casadi.regression tests/reference``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi.common import vocabulary

SCHEMA = vocabulary.REFERENCE_SCHEMA

#: The stored cases: small enough to re-solve in seconds each.
CASES: dict[str, dict[str, Any]] = {
    "ps_k2_exact": {"scenario": {"N": 30, "users_m": [[300, 150, 0], [50, 400, 0]]},
                    "scheme": "ps", "options": {"gain": "exact", "max_iter": 5}},
    "ps_k3_surrogate": {"scenario": {"N": 30}, "scheme": "ps",
                        "options": {"gain": "surrogate", "max_iter": 5}},
    "oma_k2_exact": {"scenario": {"N": 30, "users_m": [[300, 150, 0], [50, 400, 0]]},
                     "scheme": "oma", "options": {"gain": "exact", "max_iter": 5}},
    "cfa_k3_exact": {"scenario": {"N": 30}, "scheme": "cfa",
                     "options": {"gain": "exact", "max_iter": 5}},
    "pcsi_k3": {"scenario": {"N": 30}, "scheme": "pcsi", "options": {"max_iter": 5}},
    "st_k3": {"scenario": {"N": 30}, "scheme": "st", "options": {}},
    "ps_k3_1mhz_exact": {"scenario": {"N": 30, "bandwidth_hz": 1e6, "rmin_bps_hz": 0.05},
                         "scheme": "ps", "options": {"gain": "exact", "max_iter": 5}},
    "ps_k2_fixed_power": {"scenario": {"N": 30, "users_m": [[300, 150, 0], [50, 400, 0]]},
                          "scheme": "ps", "options": {"gain": "exact", "max_iter": 5,
                                                      "sp2_power": "fixed"}},
    # The binding regime (issue 11): the paper_calibrated preset (150 Hz), where comm
    # power is watts. PS on the surrogate runs the exact-gain polish (comm ~1.4 W); OMA
    # at R_min = 3.5 has a step whose trajectory has no binary design, recovered with a
    # rate margin for subproblem 2 (comm ~1.6 W, the UAV leaves the flight floor).
    "ps_k3_calibrated": {"preset": "paper_calibrated", "scenario": {"N": 30},
                         "scheme": "ps", "options": {"gain": "surrogate", "max_iter": 5}},
    "oma_k3_calibrated_rmin3p5": {"preset": "paper_calibrated",
                                  "scenario": {"N": 30, "rmin_bps_hz": 3.5},
                                  "scheme": "oma", "options": {"gain": "exact", "max_iter": 5}},
}
REALIZATIONS = 300
TRAJECTORY_STRIDE = 3


def case_scenario(case: Mapping[str, Any]) -> Any:
    """The Scenario of a case: its ``scenario`` overrides on top of its ``preset``
    (``scenario.preset``, e.g. "paper_calibrated"; Table II when absent)."""
    from irs_casadi.system import Scenario, preset

    base = preset(str(case["preset"])) if case.get("preset") is not None else Scenario()
    return base.replace(**case["scenario"])


def solve_case(case: Mapping[str, Any], ipopt_tol_factor: float = 1.0) -> Any:
    """Solve a case and certify it; returns the Result.

    ``ipopt_tol_factor`` scales the IPOPT tolerance of both subproblems (``--spread``
    uses 0.1: a solve that differs only within solver accuracy).
    """
    from irs_casadi.certificate import evaluation

    from . import schemes
    from .options import run_options

    options = run_options(**case.get("options", {}), ipopt_tol_factor=ipopt_tol_factor)
    result = schemes.run_scheme(case_scenario(case), case["scheme"], options)
    if result.solver.get("status") == vocabulary.SOLVED:
        cert = evaluation.certify(result, n_real=REALIZATIONS, seed=0)
        result.certificate = cert.to_dict()
    return result


def observed(result: Any) -> dict[str, Any]:
    """The compared quantities of a Result.

    ``fly_minus_lower_bound_w`` uses ``flight.lower_bound_w`` of the result's scenario
    (not the bound the solver recorded), so it is >= 0 for every physical trajectory.
    """
    from irs_casadi.system import flight

    cert = result.certificate or {}
    obj = result.objective
    lower_w = flight.lower_bound_w(result.scenario_obj())
    return {
        "status": result.solver.get("status"),
        "objective.total_w": obj.get("total_w"),
        "objective.comm_w": obj.get("comm_w"),
        "objective.fly_w": obj.get("fly_w"),
        "fly_minus_lower_bound_w": obj.get("fly_w", np.nan) - lower_w,
        "certificate.ok": cert.get("ok"),
        "schedule.noma_fraction": float(np.mean(result.schedule[:, 0] != result.schedule[:, 1])),
        "trajectory_m": np.asarray(result.trajectory_m)[::TRAJECTORY_STRIDE].tolist(),
    }


#: Floors of the tolerances (``--spread`` may only widen them, by measurement). Powers:
#: 1e-4 relative; ``fly_minus_lower_bound_w``: the same 1e-4 of the bound's ~122 W, and
#: never below -ROUNDOFF_W (the bound is physical); one slot of 30 of NOMA fraction;
#: 0.5 m per trajectory coordinate.
DEFAULT_TOLERANCES: dict[str, dict[str, Any]] = {
    "objective.total_w": {"rtol": 1e-4},
    "objective.comm_w": {"rtol": 1e-4},
    "objective.fly_w": {"rtol": 1e-4},
    "fly_minus_lower_bound_w": {"atol": 0.0125, "min": None},
    "schedule.noma_fraction": {"atol": 0.05},
    "trajectory_m": {"atol": [0.5, 0.5, 0.5]},
}
#: Round-off allowed below the flight lower bound (W): the ST case flies exactly at the
#: bound and its mean of N - 1 equal powers lands ~1e-14 W either side of it.
ROUNDOFF_W = 1e-9
#: tolerance = max(floor, SPREAD_FACTOR x measured spread)
SPREAD_FACTOR = 5.0


def make_reference(name: str, case: Mapping[str, Any], result: Any) -> dict[str, Any]:
    """A reference document for a solved case."""
    obs = observed(result)
    entries = {key: {"value": value, **_floor(key)} for key, value in obs.items()}
    return {"schema": SCHEMA, "case": name, "spec": dict(case), "entries": entries,
            "realizations": REALIZATIONS}


def compare(reference: Mapping[str, Any], obs: Mapping[str, Any]) -> list[str]:
    """Entries of ``obs`` outside the reference's tolerances (empty list: all match)."""
    if reference.get("schema") != SCHEMA:
        raise ValueError(f"schema: expected {SCHEMA!r}, got {reference.get('schema')!r}")
    failures = []
    for key, entry in reference["entries"].items():
        want, got = entry["value"], obs.get(key)
        if "rtol" in entry or "atol" in entry:
            if got is None or want is None:
                if got != want:
                    failures.append(f"{key}: expected {want!r}, got {got!r}")
                continue
            w, g = np.asarray(want, dtype=float), np.asarray(got, dtype=float)
            if w.shape != g.shape:
                failures.append(f"{key}: shape {g.shape} != reference {w.shape}")
                continue
            tol = np.broadcast_to(tolerance(entry), w.shape)
            err = np.abs(g - w)
            if not np.all(err <= tol):           # NaN fails too
                i = int(np.nanargmax(np.where(np.isnan(err), np.inf, err - tol)))
                failures.append(f"{key}: |{g.ravel()[i]:.6g} - {w.ravel()[i]:.6g}| = "
                                f"{err.ravel()[i]:.3g} > tolerance {tol.ravel()[i]:.3g}")
            lo, hi = entry.get("min"), entry.get("max")
            if lo is not None and not np.all(g >= lo):
                failures.append(f"{key}: {np.min(g):.6g} below the bound {lo:.6g}")
            if hi is not None and not np.all(g <= hi):
                failures.append(f"{key}: {np.max(g):.6g} above the bound {hi:.6g}")
        elif got != want:
            failures.append(f"{key}: expected {want!r}, got {got!r}")
    return failures


def tolerance(entry: Mapping[str, Any]) -> np.ndarray:
    """``atol + rtol |value|`` of a reference entry (``atol`` may be per column)."""
    w = np.abs(np.asarray(entry["value"], dtype=float))
    return np.asarray(entry.get("atol", 0.0), dtype=float) + entry.get("rtol", 0.0) * w


def _floor(key: str) -> dict[str, Any]:
    """The floor tolerance of an entry (``min`` of the flight margin: -ROUNDOFF_W)."""
    tol = dict(DEFAULT_TOLERANCES.get(key, {}))
    if "min" in tol:
        tol["min"] = -ROUNDOFF_W
    return tol


def load_reference(path: Path) -> dict[str, Any]:
    """Read a reference JSON file."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read reference ({exc})") from exc


#: The perturbations of ``--spread``: (label, user shift (m), IPOPT tolerance factor).
PERTURBATIONS: tuple[tuple[str, float, float], ...] = (
    ("rerun", 0.0, 1.0), ("users +1e-9 m", 1e-9, 1.0), ("users +1e-6 m", 1e-6, 1.0),
    ("ipopt tol x0.1", 0.0, 0.1))


def _shifted(case: Mapping[str, Any], shift_m: float) -> dict[str, Any]:
    """The case with every user moved by (shift, -shift, 0) m."""
    import copy

    out = copy.deepcopy(dict(case))
    if shift_m:
        users = np.asarray(case_scenario(out).users_m, dtype=float)
        out["scenario"]["users_m"] = (users + shift_m * np.array([1.0, -1.0, 0.0])).tolist()
    return out


def spread(reference: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Re-solve a reference's case under PERTURBATIONS.

    Returns the largest deviation from the stored value per numeric entry (per column
    for the trajectory) and one line per perturbation for the report.
    """
    dev: dict[str, Any] = {}
    lines = []
    for label, shift_m, factor in PERTURBATIONS:
        obs = observed(solve_case(_shifted(reference["spec"], shift_m), factor))
        fails = compare(reference, obs)
        lines.append(f"  {label:15s} " + ("ok" if not fails else "; ".join(fails)))
        for key, entry in reference["entries"].items():
            if "rtol" not in entry and "atol" not in entry:
                continue
            err = np.abs(np.asarray(obs[key], dtype=float)
                         - np.asarray(entry["value"], dtype=float))
            err = err.max(axis=0) if err.ndim == 2 else err
            dev[key] = np.maximum(dev.get(key, 0.0), err)
    return dev, lines


def measured_tolerances(reference: Mapping[str, Any], dev: Mapping[str, Any]
                        ) -> dict[str, dict[str, Any]]:
    """``max(floor, SPREAD_FACTOR x spread)`` per entry, in the floor's form (rtol or atol)."""
    out = {}
    for key, d in dev.items():
        tol = _floor(key)
        value = np.abs(np.asarray(reference["entries"][key]["value"], dtype=float))
        wide = SPREAD_FACTOR * np.asarray(d, dtype=float)
        if "rtol" in tol and "atol" not in tol:
            scale = float(np.max(value)) if value.size else 0.0
            need = float(np.max(wide)) / scale if scale > 0 else 0.0
            tol["rtol"] = float(f"{max(tol['rtol'], need):.2g}")
        else:
            floor = np.asarray(tol["atol"], dtype=float)
            atol = np.maximum(floor, wide)
            tol["atol"] = ([float(f"{a:.3g}") for a in atol] if atol.ndim
                           else float(f"{float(atol):.3g}"))
        out[key] = tol
    return out
