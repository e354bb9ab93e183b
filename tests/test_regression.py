"""Regression against stored trajectories (tests/reference/*.json).

Regenerate after an intended change: ``python -m irs_casadi.regression --write tests/reference``.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path

import pytest

from irs_casadi import regression

REF_DIR = Path(__file__).parent / "reference"
REFS = sorted(REF_DIR.glob("*.json"))


@functools.cache
def solved(name: str) -> dict:
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    return regression.observed(regression.solve_case(ref["spec"]))


def test_every_case_has_a_reference():
    assert {p.stem for p in REFS} == set(regression.CASES)


@pytest.mark.parametrize("name", [p.stem for p in REFS])
def test_resolve_matches_reference(name):
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    assert ref["spec"] == regression.CASES[name], "reference spec differs from the case"
    fails = regression.compare(ref, solved(name))
    assert not fails, "\n".join(fails)


@pytest.mark.parametrize("key, factor", [("objective.total_w", 3.0),
                                         ("objective.fly_w", 3.0), ("trajectory_m", 3.0)])
def test_perturbed_reference_fails(key, factor):
    name = REFS[0].stem
    ref = regression.load_reference(REF_DIR / f"{name}.json")
    obs = solved(name)
    assert not regression.compare(ref, obs)
    bad = copy.deepcopy(ref)
    entry = bad["entries"][key]
    tol = entry.get("atol", 0.0) + entry.get("rtol", 0.0) * abs(
        entry["value"] if not isinstance(entry["value"], list) else entry["value"][1][0])
    if isinstance(entry["value"], list):
        entry["value"][1][0] += factor * tol
    else:
        entry["value"] += factor * tol
    fails = regression.compare(bad, obs)
    assert fails and fails[0].startswith(key)


def test_compare_exact_entries_and_schema():
    ref = {"schema": regression.SCHEMA, "entries": {"certificate.ok": {"value": True},
                                                    "status": {"value": "solved"}}}
    assert regression.compare(ref, {"certificate.ok": True, "status": "solved"}) == []
    assert regression.compare(ref, {"certificate.ok": False, "status": "solved"})
    with pytest.raises(ValueError, match="schema"):
        regression.compare({"schema": "x", "entries": {}}, {})
