"""Continuation in R_min (issue 20 item 2): from a certified design at a lower scale of
the rate targets to the full targets, within one solve.

When a run ends with no feasible design, the feasibility bracket
(``frontier.feasibility_bracket``) finds the largest scale s_lo < 1 of the targets at
which a full run is solved and certified. :func:`continue_to_full` then raises the
targets from s_lo towards 1 in adaptive steps, each run warm-started from the previous
step's solved result (``RunOptions.init`` = that ``Result``): first straight to 1; a
step that finds no design is halved, a step that succeeds is kept and the next one
grows by ``GROWTH``. Only a run at scale 1 that is solved *and* certified ends it with
a design (the caller reports it as the run's result, ``solver["continuation"]`` says
how it was reached); anything else leaves the run undecided, as before.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

from irs_casadi.common import InfeasibleError, interrupt, vocabulary

from . import frontier
from .options import DEFAULTS, run_options

#: at most this many continuation solves
MAX_SOLVES = 6
#: a step shorter than this (in scale) is not tried
MIN_STEP = 1e-3
#: a successful step's successor is this much longer
GROWTH = 1.5

#: ``solve(scale, warm_start) -> (result or None, outcome text)``: a certified run at
#: ``scale`` of the targets, warm-started from ``warm_start`` (a Result)
StepSolve = Callable[[float, Any], tuple[Any, str]]


def continue_to_full(solve: StepSolve, lo: float, design: Any, *,
                     out_of_time: Callable[[], bool] = lambda: False,
                     max_solves: int = MAX_SOLVES) -> tuple[Any, list[dict[str, Any]]]:
    """Raise the scale of the targets from ``lo`` (``design``: a certified Result there)
    to 1 in adaptive steps; (the certified Result at scale 1 or None, the steps tried:
    ``{"scale", "from_scale", "outcome"}`` each)."""
    cur, warm, step = float(lo), design, 1.0 - float(lo)
    steps: list[dict[str, Any]] = []
    while len(steps) < max_solves and step >= MIN_STEP and not out_of_time():
        target = min(1.0, cur + step)
        result, outcome = solve(target, warm)
        interrupt.check()
        steps.append({"scale": target, "from_scale": cur, "outcome": outcome})
        if result is None:
            step = 0.5 * (target - cur)
            continue
        if target >= 1.0:
            return result, steps
        cur, warm = target, result
        step = min(1.0 - cur, GROWTH * step)
    return None, steps


def step_solver(scenario: Any, scheme: str, options: Any, realizations: int,
                seed: int) -> StepSolve:
    """The ``solve`` of :func:`continue_to_full` for a scenario and scheme: a full run
    (``schemes.run_scheme``) at the scaled targets from the warm start, then its
    certificate (attached to the Result)."""
    from irs_casadi.certificate import evaluation

    from . import schemes

    def solve(scale: float, warm: Any) -> tuple[Any, str]:
        opts = dataclasses.replace(options, init=warm, starts=1)
        scen = scenario if scale >= 1.0 else frontier.scaled(scenario, scale)
        try:
            result = schemes.run_scheme(scen, scheme, opts)
        except (RuntimeError, InfeasibleError) as exc:
            interrupt.check()
            return None, f"no design: {exc}"
        status = result.solver.get("status")
        if status != vocabulary.SOLVED:
            return None, str(status)
        cert = evaluation.certify(result, n_real=realizations, seed=seed)
        result.certificate = cert.to_dict()
        return (result, "certified") if cert.ok else (None, "certificate failed")

    return solve


def rescue(result: Any, scenario: Any, scheme: str, bracket: Any, design: Any,
           budget_s: float, options: Any, realizations: int, seed: int) -> Any:
    """After an exit-5 run whose bracket certified ``design`` at ``bracket.certified_scale``
    < 1: the continuation to scale 1 within ``budget_s`` seconds. Returns the certified
    Result at the full targets (``solver["continuation"]`` and ``solver["start"]`` say
    how it was reached; the failed run's bracket with its certified end at scale 1,
    :func:`certified_end_raised`), or None (the steps are recorded in
    ``result.solver["continuation"]``, and a step certified above ``bracket``'s certified
    end raises that end of ``result.solver["feasibility_bracket"]``)."""
    lo = bracket.certified_scale
    if design is None or lo is None or not lo < 1.0:
        return None
    t0 = time.perf_counter()
    found, steps = continue_to_full(
        step_solver(scenario, scheme, options, realizations, seed), lo, design,
        out_of_time=lambda: time.perf_counter() - t0 >= budget_s)
    record = {"from_scale": float(lo), "steps": steps, "reached": found is not None,
              "wall_time_s": time.perf_counter() - t0}
    if found is None:
        result.solver["continuation"] = record
        top = max((st["scale"] for st in steps if st["outcome"] == "certified"), default=lo)
        if top > lo:   # a certified step above the probes' certified end
            result.solver["feasibility_bracket"] = certified_end_raised(
                result.solver.get("feasibility_bracket"), top)
        return None
    found.solver["continuation"] = record
    found.solver["start"] = f"continuation in R_min from scale {lo:.4g}"
    found.solver["feasibility_bracket"] = certified_end_raised(
        result.solver.get("feasibility_bracket"), 1.0)
    return found


def certified_end_raised(bracket: dict[str, Any] | None,
                         scale: float) -> dict[str, Any] | None:
    """The failed run's bracket (dict) once a continuation step was solved and certified
    at ``scale`` (above the probes' certified end; 1: the full targets): its certified end
    is ``scale`` (``certified_by``: "continuation"), a probe's failure at or below it no
    longer bounds anything and is dropped, its message says so; the probes are kept."""
    if not bracket:
        return bracket
    out = dict(bracket)
    out["certified_scale"] = float(scale)
    out["certified_rmin_bps_hz"] = [float(scale * r) for r in out["rmin_bps_hz"]]
    out["certified_by"] = "continuation"
    failed = out.get("failed_scale")
    if failed is not None and float(failed) <= scale:
        out["failed_scale"] = None
    out["message"] = frontier.bracket_message(out)
    return out


def bracket_and_continue(result: Any, scenario: Any, scheme: str,
                         budget_s: float | None, realizations: int = DEFAULTS["realizations"],
                         seed: int = DEFAULTS["seed"], **options: Any) -> Any:
    """After a run that ended "no_feasible_design": its bracket (``frontier.attach_bracket``),
    then the continuation in R_min from the bracket's certified design towards the full
    targets (:func:`rescue`, within another ``budget_s`` seconds). Returns the
    certified Result at the full targets the continuation reached (solved, certificate
    attached), else ``result`` (bracket and continuation steps recorded in it); a
    bracket whose upper end is at most 1 has made ``result`` "infeasible"
    (``frontier.bracket_with_design``), and no continuation runs."""
    bracket, design = frontier.bracket_with_design(result, scenario, scheme, budget_s,
                                                   options)
    if bracket is None or result.solver.get("status") == vocabulary.INFEASIBLE:
        return result
    kept = {k: v for k, v in options.items() if k in frontier.INHERITED}
    found = rescue(result, scenario, scheme, bracket, design, float(budget_s),
                                run_options(**kept), realizations, seed)
    return result if found is None else found
