"""Regression against stored results: readable golden JSON with a tolerance per entry.

A reference stores, for one small run (scenario overrides, scheme, options), the
values that must not drift: objective parts, the certificate verdict, the flight
lower-bound margin and a subsampled trajectory, each with its own tolerance
(``rtol``/``atol``; booleans and strings must match exactly).

Regenerate the references after an intended change with
``python -m irs_casadi.regression --write tests/reference`` (the default cases), and
check them with ``python -m irs_casadi.regression tests/reference``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

SCHEMA = "irs-casadi/reference/v1"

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
}
REALIZATIONS = 300
TRAJECTORY_STRIDE = 3


def solve_case(case: Mapping[str, Any]) -> Any:
    """Solve a case and certify it; returns the Result."""
    from irs_casadi import alternating, evaluation, schemes
    from irs_casadi.scenario import Scenario

    opts = dict(case.get("options", {}))
    stopping = (alternating.RelativeChange(opts.get("rel_tol", 1e-4))
                | alternating.MaxIterations(opts.get("max_iter", 10)))
    options = schemes.RunOptions(
        formulation=opts.get("formulation", "affine"), gain=opts.get("gain", "surrogate"),
        alternating=alternating.AlternatingSettings(stopping=stopping),
        sp2_power=opts.get("sp2_power", "joint"))
    result = schemes.run_scheme(Scenario().replace(**case["scenario"]), case["scheme"], options)
    if result.solver.get("status") == "solved":
        cert = evaluation.certify(result, n_real=REALIZATIONS, seed=0)
        result.certificate = cert.to_dict()
    return result


def observed(result: Any) -> dict[str, Any]:
    """The compared quantities of a Result."""
    cert = result.certificate or {}
    obj = result.objective
    return {
        "status": result.solver.get("status"),
        "objective.total_w": obj.get("total_w"),
        "objective.comm_w": obj.get("comm_w"),
        "objective.fly_w": obj.get("fly_w"),
        "fly_minus_lower_bound_w": obj.get("fly_w", np.nan) - result.solver["lower_bound_fly_w"],
        "certificate.ok": cert.get("ok"),
        "schedule.noma_fraction": float(np.mean(result.schedule[:, 0] != result.schedule[:, 1])),
        "trajectory_m": np.asarray(result.trajectory_m)[::TRAJECTORY_STRIDE].tolist(),
    }


DEFAULT_TOLERANCES: dict[str, dict[str, float]] = {
    "objective.total_w": {"rtol": 2e-3},
    "objective.comm_w": {"rtol": 5e-2, "atol": 1e-6},
    "objective.fly_w": {"rtol": 2e-3},
    "fly_minus_lower_bound_w": {"atol": 0.3},
    "schedule.noma_fraction": {"atol": 0.15},
    "trajectory_m": {"atol": 5.0},
}


def make_reference(name: str, case: Mapping[str, Any], result: Any) -> dict[str, Any]:
    """A reference document for a solved case."""
    obs = observed(result)
    entries = {key: {"value": value, **DEFAULT_TOLERANCES.get(key, {})}
               for key, value in obs.items()}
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
            tol = entry.get("atol", 0.0) + entry.get("rtol", 0.0) * np.abs(w)
            err = np.abs(g - w)
            if np.any(err > tol):
                i = int(np.argmax(err - tol))
                tol_i = np.ravel(tol)[i % tol.size]
                failures.append(f"{key}: |{g.ravel()[i]:.6g} - {w.ravel()[i]:.6g}| = "
                                f"{err.ravel()[i]:.3g} > tolerance {tol_i:.3g}")
        elif got != want:
            failures.append(f"{key}: expected {want!r}, got {got!r}")
    return failures


def load_reference(path: Path) -> dict[str, Any]:
    """Read a reference JSON file."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read reference ({exc})") from exc


def main(argv: list[str] | None = None) -> int:
    """Check (default) or rewrite (--write) the stored references."""
    p = argparse.ArgumentParser(prog="python -m irs_casadi.regression")
    p.add_argument("folder", type=Path, nargs="?", default=Path("tests/reference"))
    p.add_argument("--write", action="store_true", help="regenerate the references")
    p.add_argument("--case", action="append", help="only these cases")
    args = p.parse_args(argv)
    names = args.case or list(CASES)
    bad = 0
    for name in names:
        if name not in CASES:
            print(f"error: case: unknown case {name!r}", file=sys.stderr)
            return 2
        result = solve_case(CASES[name])
        path = args.folder / f"{name}.json"
        if args.write:
            args.folder.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(make_reference(name, CASES[name], result), indent=1)
                            + "\n")
            print(f"wrote {path}")
            continue
        fails = compare(load_reference(path), observed(result))
        bad += bool(fails)
        print(f"{name}: {'ok' if not fails else 'DRIFT'}")
        for f in fails:
            print(f"  {f}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
