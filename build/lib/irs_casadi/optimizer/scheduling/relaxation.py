"""Subproblem 1 where peak power binds: the time-sharing relaxation, rounded and repaired.

When the dual heuristic's schedule cannot meet the targets even after ``search.repair``
(rounding a time-sharing solution loses rate that no power restores when most slots
run at peak power), the time-sharing relaxation of ``timesharing`` decides:

- relaxation infeasible (its certified dual bound on the common rate margin is < 0):
  "infeasible", a proof for this trajectory (the message names the weights);
- relaxation feasible, binary rounding of largest margin meets every target: that
  schedule, with its exact minimal powers (``power.solve_schedule_power``), starts the
  SCA in place of the heuristic's;
- relaxation feasible, rounding misses a target: "rounding_failed", said distinctly
  (not a proof: a nearby trajectory or a rate margin for subproblem 2 may fix it).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario, Schedule

from . import timesharing
from .power import PowerSolution, solve_schedule_power
from .problem import Problem
from .settings import SchedulingSettings

#: status of a trajectory whose relaxation is feasible but whose rounding is not
ROUNDING_FAILED = vocab.ROUNDING_FAILED


def relaxation_design(scenario: Scenario, gains: dict[str, Any], prob: Problem,
                      settings: SchedulingSettings, p_unit_w: float,
                      lam0: np.ndarray | None, timings: dict[str, float]) -> PowerSolution:
    """Binary design from the time-sharing relaxation, or its verdict.

    Returns a PowerSolution with status "solved" (exact minimal powers of the rounded
    schedule), "infeasible" (the relaxation's proof for this trajectory),
    ``ROUNDING_FAILED`` or "solver_failure" (the power re-solve failed).
    """
    t = time.perf_counter()
    ts, rd = timesharing.binary_design(scenario, gains, settings.allow_noma)
    timings["relaxation_s"] = time.perf_counter() - t
    timings["relaxation_margin_bps_hz"] = float(ts.margin_bps_hz)
    zeros = np.zeros((prob.N, prob.K))
    none = np.full((prob.N, 2), -1)
    if rd.status == vocab.INFEASIBLE:
        return PowerSolution(vocab.INFEASIBLE, f"the time-sharing relaxation is infeasible on "
                             f"this trajectory (a proof for it): {ts.proof_message()}",
                             none, zeros, zeros.copy(), float("nan"))
    if rd.status != "ok":
        return PowerSolution(ROUNDING_FAILED, rd.message, none, zeros, zeros.copy(),
                             float("nan"))
    ps = solve_schedule_power(prob, Schedule.from_array(rd.schedule, prob.K), settings,
                              p_unit_w, lam0=lam0)
    timings["relaxation_power_s"] = time.perf_counter() - t
    if ps.status != vocab.SOLVED:
        # powers at most P_peak meet every target (checked), so the convex re-solve
        # should succeed: a failure here is the solver's
        ps.status = vocab.SOLVER_FAILURE
        ps.message = f"time-sharing rounding ({rd.message}): power re-solve: {ps.message}"
    return ps
