"""The certificate's data and its checker: plain values, no solver, no physics.

- :class:`Check`: one line (value, limit, absolute and relative violation, verdict).
- :class:`Certificate`: every check of a design, the objective recomputed from its
  arrays, the outage reports; ``ok``, ``failed``, ``summary()``, ``to_dict()``.
- :class:`Checker`: collects checks against one relative tolerance (used by
  ``evaluation.certify``, which computes what is checked).

Imports no optimizer module (``tests/test_architecture.py``); the certificate's other
modules import this one, never the reverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from irs_casadi.common import jsonable, vocabulary
from irs_casadi.results import versions

if TYPE_CHECKING:
    from .binomial_test import OutageTestResult
    from .montecarlo import OutageReport


@dataclass(frozen=True)
class Check:
    """One line of the certificate.

    Attributes
    ----------
    name : e.g. "C4 peak power".
    value : the worst measured quantity (unit in ``unit``), None when not evaluated.
    limit : the bound it is compared with.
    violation_abs : how far ``value`` lies beyond ``limit`` (>= 0; 0 when it holds).
    violation_rel : ``violation_abs`` over the check's scale (see docs/result-format.md).
    passed : True, False, or None for an informational line.
    unit : unit of value and limit.
    detail : where the worst case is, or why the check was skipped.
    """

    name: str
    value: float | None
    limit: float | None
    violation_abs: float | None
    violation_rel: float | None
    passed: bool | None
    unit: str = ""
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (non-finite numbers become None)."""
        return jsonable({"name": self.name, "value": self.value, "limit": self.limit,
                         "violation_abs": self.violation_abs,
                         "violation_rel": self.violation_rel, "passed": self.passed,
                         "unit": self.unit, "detail": self.detail})


@dataclass(frozen=True)
class Certificate:
    """Constraint, objective and outage checks of a design (``certify``).

    Attributes
    ----------
    checks : the checks, in the order C1..C15, objective, flight bound.
    objective_recomputed : dict total_w, comm_w, fly_w (W) from the arrays.
    outage : the Monte-Carlo report, None if the schedule was invalid.
    analytic_outage : array (N, K) or None, exact per-slot outage.
    n_real, seed, rel_tol : settings of the run.
    wall_time_s : time certify took (s).
    outage_test : the Monte-Carlo outage test (``binomial_test.run``), None if not run.
    """

    checks: tuple[Check, ...]
    objective_recomputed: dict[str, float]
    outage: OutageReport | None
    analytic_outage: np.ndarray | None
    n_real: int
    seed: int
    rel_tol: float
    wall_time_s: float
    outage_test: OutageTestResult | None = None

    @property
    def ok(self) -> bool:
        """True only if no check failed (checks are skipped only after a failed C1)."""
        return all(c.passed is not False for c in self.checks)

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the failed checks."""
        return tuple(c.name for c in self.checks if c.passed is False)

    def check(self, prefix: str) -> Check:
        """The first check whose name starts with ``prefix`` (e.g. "C13")."""
        for c in self.checks:
            if c.name.startswith(prefix):
                return c
        raise KeyError(prefix)

    def summary(self) -> str:
        """A readable table: one line per check (name, value, limit, pass/FAIL/info)."""
        width = max(len(c.name) for c in self.checks)
        lines = [f"{'check':<{width}}  {'value':>13}  {'limit':>13}  {'unit':<8} status",
                 "-" * (width + 48)]
        for c in self.checks:
            status = {True: "pass", False: "FAIL", None: "info"}[c.passed]
            line = (f"{c.name:<{width}}  {_fmt(c.value):>13}  {_fmt(c.limit):>13}  "
                    f"{c.unit:<8} {status}")
            if c.detail and c.passed is not True:
                line += f"  ({c.detail})"
            lines.append(line)
        verdict = "OK" if self.ok else f"FAILED ({len(self.failed)} checks)"
        lines.append(f"certificate: {verdict}  [n_real={self.n_real}, seed={self.seed}, "
                     f"rel_tol={self.rel_tol:g}, {self.wall_time_s:.2f} s]")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict for ``Result.certificate``."""
        out: dict[str, Any] = {
            "schema": vocabulary.CERTIFICATE_SCHEMA, "ok": self.ok, "n_real": self.n_real,
            "seed": self.seed, "rel_tol": self.rel_tol, "wall_time_s": self.wall_time_s,
            "versions": versions(), "objective_recomputed": self.objective_recomputed,
            "checks": [c.to_dict() for c in self.checks], "failed": list(self.failed)}
        if self.outage is not None:
            o = self.outage
            out["outage"] = {
                "pooled_mc": o.pooled, "threshold_pooled": o.threshold_pooled,
                "trials": o.trials, "per_slot_mc_max": np.nanmax(
                    np.where(np.isnan(o.per_slot), -np.inf, o.per_slot), axis=0),
                "analytic_max": None if self.analytic_outage is None else np.nanmax(
                    np.where(np.isnan(self.analytic_outage), -np.inf, self.analytic_outage),
                    axis=0)}
        if self.outage_test is not None:
            out["outage_test"] = self.outage_test.to_dict()
        return jsonable(out)


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.6g}"


class Checker:
    """Collects checks with a shared relative tolerance."""

    def __init__(self, rel_tol: float) -> None:
        self.rel_tol = rel_tol
        self.checks: list[Check] = []

    def upper(self, name: str, value: float, limit: float, scale: float, unit: str = "",
              detail: str = "") -> None:
        """value <= limit, violation relative to ``scale``."""
        self._add(name, value, limit, value - limit, scale, unit, detail)

    def lower(self, name: str, value: float, limit: float, scale: float, unit: str = "",
              detail: str = "") -> None:
        """value >= limit, violation relative to ``scale``."""
        self._add(name, value, limit, limit - value, scale, unit, detail)

    def equal(self, name: str, value: float, limit: float, scale: float, unit: str = "",
              detail: str = "") -> None:
        """value == limit (value reported, limit recomputed)."""
        self._add(name, value, limit, abs(value - limit), scale, unit, detail)

    def info(self, name: str, value: float | None, limit: float | None, unit: str = "",
             detail: str = "") -> None:
        self.checks.append(Check(name, value, limit, None, None, None, unit, detail))

    def skip(self, name: str, detail: str) -> None:
        self.checks.append(Check(name, None, None, None, None, None, "", detail))

    def _add(self, name: str, value: float, limit: float, excess: float, scale: float,
             unit: str, detail: str) -> None:
        value, limit, excess = float(value), float(limit), float(excess)
        viol = max(excess, 0.0) if math.isfinite(excess) else math.inf
        rel = viol / scale if scale > 0 else viol
        passed = bool(math.isfinite(rel) and rel <= self.rel_tol)
        self.checks.append(Check(name, value, limit, viol, rel, passed, unit, detail))
