"""The feasibility bracket (issue 20): how far the rate targets can be pushed.

For a scenario and a scheme, :func:`feasibility_bracket` brackets the largest common
scale s of the rate targets (s R_min for every user) that some design meets:

- the lower end, ``certified_scale``: the largest scale probed at which a full run of
  the scheme (``schemes.run_scheme``) is solved *and* certified (``certify``); probes
  descend from the upper end (5 %, 10 %, 20 %, ... below the smallest scale not
  reached) until one is reached, then bisect; each probe a whole run on the scenario
  with ``rmin_bps_hz`` scaled; after an exit 5 the first probe is just below the scale
  the run's capacity search reached (``CAPACITY_DROP``);
- the upper end, ``unreachable_scale``: the smallest scale proved unreachable for every
  trajectory: the cell-graph bound (``motion_bound.max_common_scale_upper_bound`` on
  grids of 100, 200 and 300 cells per side, blocks of 6 and 12 cells: a bracket is worth
  finer grids), the
  per-slot time-sharing bound (``feasibility.gain_upper_bounds``) if it is lower, or a
  probe whose run ends "infeasible" (a proof). For st, whose trajectory is fixed, the
  upper end is for that trajectory: the time-sharing relaxation on the exact gains along
  it (``ON_SCHEME_TRAJECTORY``), and a probe's "infeasible on the scheme's fixed
  trajectory"; the message then says "proved unreachable on the scheme's trajectory".

A probe that finds no design is not a proof: it only narrows the bisection
(``failed_scale``). The bisection stops when the gap between the certified end and the
smallest scale not reached is at most ``rel_tol`` of it, or at the time budget.

>>> b = feasibility_bracket(Scenario(N=40, bandwidth_hz=1e3))   # doctest: +SKIP
>>> print(b.message())                                           # doctest: +SKIP
R_min = 3 bit/s/Hz lies between 2.43 (certified design) and 2.61 (proved unreachable ...)
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from irs_casadi.common import InfeasibleError, interrupt, validation, vocabulary
from irs_casadi.system import Scenario

from .options import DEFAULTS, check_option, run_options

#: outcomes of a probe
REACHED, UNREACHABLE, NOT_REACHED = "reached", "unreachable", "not reached"
#: bisection steps of the per-slot (time-sharing) bound
_TS_STEPS = 12
#: scale probed first when there is no upper end and no start
_FIRST_SCALE = 1.0
#: at most this many doublings above a reached scale without an upper end
_MAX_DOUBLINGS = 20
#: the bisection gives up below this scale without a certified design
_MIN_SCALE = 1e-3
#: before any design: probes 5 %, 10 %, 20 %, ... (at most 50 %) below the smallest
#: scale not reached (the cell-graph bound is within 3-6 % of the designs found,
#: ``benchmarks/bench_proof.py``); then a bisection
_FIRST_DROP, _MAX_DROP = 0.05, 0.5


def bracket_grids() -> Any:
    """The grids of the cell-graph bound at the bracket's upper end (the finest the
    toolkit computes: 1.7 m cells)."""
    from irs_casadi.optimizer import motion_bound

    return motion_bound.finest_settings()


@dataclasses.dataclass(frozen=True)
class FeasibilityBracket:
    """Both ends of the feasibility bracket of the common scale of the rate targets.

    Attributes
    ----------
    scheme : the scheme probed.
    rmin_bps_hz : list (K,), the scenario's targets (bit/s/Hz), scale 1.
    certified_scale : largest scale reached by a certified design, None if none.
    unreachable_scale : smallest scale proved unreachable for every trajectory the
        scheme may fly (st: its one straight line; inf: no proof).
    certified_rmin_bps_hz, unreachable_rmin_bps_hz : list (K,) of the targets at both
        ends (None when that end is missing).
    failed_scale : smallest scale whose probe found no design (no proof; inf if none).
    proof : which bound gives the upper end ("cell-graph bound", "time-sharing bound",
        ``ON_SCHEME_TRAJECTORY``, "probe: ..." or None).
    solves : number of probes (full runs); wall_time_s : total wall time (s).
    stop_reason : "rel_tol", "time budget", "no upper end" or "no certified design".
    probes : list of {"scale", "outcome", "detail", "wall_time_s"}, one per probe in
        the order run: what each full run gave ("reached", "unreachable" or "not
        reached") and why (e.g. "certificate failed: C7 non-SIC outage, analytic max").
    """

    scheme: str
    rmin_bps_hz: list[float]
    certified_scale: float | None
    unreachable_scale: float
    certified_rmin_bps_hz: list[float] | None
    unreachable_rmin_bps_hz: list[float] | None
    failed_scale: float
    proof: str | None
    solves: int
    wall_time_s: float
    stop_reason: str
    probes: list[dict[str, Any]] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (inf becomes None), with ``message``."""
        out = dataclasses.asdict(self)
        for key in ("unreachable_scale", "failed_scale"):
            if not math.isfinite(out[key]):
                out[key] = None
        out["message"] = self.message()
        return out

    def message(self) -> str:
        """One sentence: where R_min lies between both ends of the bracket."""
        return bracket_message(dataclasses.asdict(self))


def _fmt(values: Any) -> str:
    vals = [float(v) for v in values]
    if len(set(vals)) == 1:
        return f"{vals[0]:.4g}"
    return "[" + ", ".join(f"{v:.4g}" for v in vals) + "]"


def _on_its_trajectory(scheme: Any) -> bool:
    """The scheme flies one fixed trajectory (st): its proofs cover that one only."""
    from . import schemes

    return scheme in schemes.SCHEMES and not schemes.SCHEMES[scheme].optimize_trajectory


def _proved_for(d: dict[str, Any]) -> str:
    """What the upper end's proof covers: every trajectory, or the one of a scheme that
    does not optimize it (st)."""
    return ("on the scheme's trajectory" if _on_its_trajectory(d.get("scheme"))
            else "for every trajectory")


def bracket_message(d: dict[str, Any]) -> str:
    """The sentence of a bracket's dict (``FeasibilityBracket.to_dict``, also as read
    back from ``result.json``)."""
    rmin = d["rmin_bps_hz"]
    lo, hi = d.get("certified_scale"), d.get("unreachable_scale")
    hi = math.inf if hi is None else float(hi)
    low = ("no certified design found" if lo is None
           else f"{_fmt(np.multiply(rmin, lo))} (certified design)")
    high = ("no proof of unreachability" if not math.isfinite(hi)
            else f"{_fmt(np.multiply(rmin, hi))} (proved unreachable {_proved_for(d)})")
    if lo is not None and lo <= 1.0 <= hi:
        text = f"lies between {low} and {high}"
    else:
        text = f"is outside the bracket: largest reached {low}, smallest {high}"
    return (f"R_min = {_fmt(rmin)} bit/s/Hz {text} "
            f"({d.get('solves', 0)} solves, {float(d.get('wall_time_s', 0.0)):.0f} s)")


def scaled(scenario: Scenario, scale: float) -> Scenario:
    """The scenario with every rate target multiplied by ``scale``."""
    return scenario.replace(rmin_bps_hz=tuple(float(scale * r) for r in scenario.rmin))


#: the upper end's bound for a scheme with one fixed trajectory (st)
ON_SCHEME_TRAJECTORY = "time-sharing bound on the scheme's trajectory"


def upper_end(scenario: Scenario, scheme: str) -> tuple[float, str | None]:
    """(smallest scale proved unreachable for every trajectory the scheme may fly, name
    of the bound). A scheme with one fixed trajectory (st): the smaller of that and the
    time-sharing relaxation on the exact gains along its trajectory, which bounds the
    scheme's every schedule and power there (``ON_SCHEME_TRAJECTORY``)."""
    from irs_casadi.optimizer import feasibility, motion_bound

    from . import schemes

    sch = schemes.get_scheme(scheme)
    scen = sch.scenario(scenario)
    if not np.any(scen.rmin > 0) or feasibility.flight_geometry_proof(scen) is not None:
        return math.inf, None
    hi = motion_bound.max_common_scale_upper_bound(scen, allow_noma=sch.allow_noma,
                                                   settings=bracket_grids())
    name = "cell-graph bound" if math.isfinite(hi) else None
    ts = _timesharing_end(scen, hi)
    if ts < hi:
        hi, name = ts, "time-sharing bound"
    traj = schemes.fixed_trajectory(sch, scen)
    if traj is not None:
        own = _timesharing_end(scen, hi, schemes.sp1_gains(scen).gain_table(traj),
                               allow_noma=sch.allow_noma)
        if own < hi:
            hi, name = own, ON_SCHEME_TRAJECTORY
    return hi, name


def _timesharing_end(scenario: Scenario, hi: float, gains: Any = None,
                     allow_noma: bool = True) -> float:
    """Smallest scale (to ``_TS_STEPS`` bisection steps) at which the time-sharing
    relaxation proves the targets unreachable, if below ``hi``; else inf. ``gains``:
    {"sic", "nsic", "oma"} -> (N, K), default the per-slot upper bounds over the
    reachable positions (``feasibility.gain_upper_bounds``: every trajectory)."""
    from irs_casadi.optimizer import feasibility, scheduling

    bounds = feasibility.gain_upper_bounds(scenario) if gains is None else gains
    top = hi if math.isfinite(hi) else 1.0
    return scheduling.timesharing.smallest_refuted_scale(scenario, bounds,
                                                         allow_noma=allow_noma, top=top,
                                                         steps=_TS_STEPS)


def probe(scenario: Scenario, scheme: str, options: Any, realizations: int,
          seed: int) -> tuple[str, str]:
    """(outcome, detail) of one full run at ``scenario``'s targets: REACHED (solved and
    certified), UNREACHABLE (a proof for every trajectory) or NOT_REACHED."""
    return probe_result(scenario, scheme, options, realizations, seed)[:2]


def probe_result(scenario: Scenario, scheme: str, options: Any, realizations: int,
                 seed: int) -> tuple[str, str, Any]:
    """:func:`probe` and the run's Result when REACHED (certificate attached), else None."""
    from irs_casadi.certificate import evaluation

    from . import schemes

    try:
        result = schemes.run_scheme(scenario, scheme, options)
    except InfeasibleError as exc:
        return UNREACHABLE, str(exc), None
    except RuntimeError as exc:
        interrupt.check()
        return NOT_REACHED, f"solver failure: {exc}", None
    interrupt.check()
    status = result.solver.get("status")
    if status == vocabulary.INFEASIBLE:   # a proof for every trajectory the scheme flies
        return UNREACHABLE, str(result.solver.get("message")), None
    if status != vocabulary.SOLVED:
        return NOT_REACHED, str(status), None
    cert = evaluation.certify(result, n_real=realizations, seed=seed)
    result.certificate = cert.to_dict()
    return (REACHED, "certified", result) if cert.ok else \
        (NOT_REACHED, f"certificate failed: {', '.join(cert.failed)}", None)


def _check(scenario: Any, scheme: str, time_budget_s: float, rel_tol: float,
           start_scale: float | None, failed_scale: float | None) -> Scenario:
    from irs_casadi.system import preset

    from . import schemes

    scen = Scenario() if scenario is None else preset(scenario) \
        if isinstance(scenario, str) else scenario
    if not isinstance(scen, Scenario):
        raise ValueError(f"scenario: expected a Scenario, a preset name or None, got "
                         f"{type(scenario).__name__}")
    schemes.get_scheme(scheme)
    validation.positive("time_budget_s", time_budget_s)
    validation.positive("rel_tol", rel_tol)
    if not rel_tol < 1.0:
        raise ValueError(f"rel_tol: must be < 1, got {rel_tol!r}")
    for name, value in (("start_scale", start_scale), ("failed_scale", failed_scale)):
        if value is not None:
            validation.positive(name, value)
    if not np.any(scen.rmin > 0):
        raise ValueError("rmin_bps_hz: no user has a rate target; there is nothing to bracket")
    return scen


def feasibility_bracket(scenario: Scenario | str | None = None,
                        scheme: str = vocabulary.SCHEME_PS, *, time_budget_s: float = 300.0,
                        rel_tol: float = 0.01, start_scale: float | None = None,
                        failed_scale: float | None = None,
                        realizations: int = DEFAULTS["realizations"], seed: int = DEFAULTS["seed"],
                        on_reached: Any = None, **options: Any) -> FeasibilityBracket:
    """Bracket the largest common scale of the rate targets a certified design reaches.

    Parameters
    ----------
    scenario : a ``Scenario``, a preset name or None (Table II).
    scheme : the scheme probed ("ps", "oma", ...).
    time_budget_s : wall-time budget (s) of the whole bracket (> 0); each probe's outer
        loop gets what remains.
    rel_tol : stop when (smallest scale not reached - certified scale) <= rel_tol times
        the former (0 < rel_tol < 1).
    start_scale : a scale probed first (where the caller found a design, or, after an
        exit 5, just below the scale its capacity search reached).
    failed_scale : a scale where the caller's run found no design (not probed again).
    realizations, seed : the certificate of each probe.
    on_reached : None, or called as ``on_reached(scale, result)`` with each probe's
        certified Result (e.g. to keep the design at the certified end).
    options : the run options of every probe (``options.run_options``).

    Raises
    ------
    ValueError naming the argument, before any solve.
    """
    t0 = time.perf_counter()
    scen = _check(scenario, scheme, time_budget_s, rel_tol, start_scale, failed_scale)
    check_option("realizations", realizations)
    check_option("seed", seed)
    if "time_budget_s" in options:
        raise ValueError("time_budget_s: the bracket's budget; not a probe option here")
    run_options(**options)   # checks every option before any work
    hi, proof = upper_end(scen, scheme)
    state = {"lo": None, "hi": hi, "fail": math.inf if failed_scale is None
             else float(failed_scale), "proof": proof, "solves": 0}
    log: list[dict[str, Any]] = []

    def run(s: float) -> bool:
        t_probe = time.perf_counter()
        left = time_budget_s - (t_probe - t0)
        opts = run_options(**options, time_budget_s=max(left, 1.0))
        outcome, detail, result = probe_result(scaled(scen, s), scheme, opts, realizations,
                                               seed)
        state["solves"] += 1
        log.append({"scale": float(s), "outcome": outcome, "detail": str(detail),
                    "wall_time_s": time.perf_counter() - t_probe})
        if outcome == REACHED and on_reached is not None:
            on_reached(s, result)
        if outcome == REACHED:
            state["lo"] = s if state["lo"] is None else max(state["lo"], s)
        elif outcome == UNREACHABLE and s < state["hi"]:
            state["hi"], state["proof"] = s, f"probe: {detail}"
        else:
            state["fail"] = min(state["fail"], s)
        return outcome == REACHED

    reason = _bisect(run, state, rel_tol, start_scale,
                     lambda: time.perf_counter() - t0 >= time_budget_s)
    lo, hi = state["lo"], state["hi"]
    return FeasibilityBracket(
        scheme=scheme, rmin_bps_hz=[float(r) for r in scen.rmin], certified_scale=lo,
        unreachable_scale=hi,
        certified_rmin_bps_hz=None if lo is None else [float(lo * r) for r in scen.rmin],
        unreachable_rmin_bps_hz=None if not math.isfinite(hi)
        else [float(hi * r) for r in scen.rmin],
        failed_scale=state["fail"], proof=state["proof"], solves=state["solves"],
        wall_time_s=time.perf_counter() - t0, stop_reason=reason, probes=log)


def _bisect(run: Any, state: dict[str, Any], rel_tol: float, start: float | None,
            out_of_time: Any) -> str:
    """Probe scales (``run(s) -> reached``) until the gap between the certified end
    ``state["lo"]`` and the smallest scale not reached is within ``rel_tol``."""
    if not math.isfinite(state["hi"]) and start is None and not math.isfinite(state["fail"]):
        start = _FIRST_SCALE
    top = min(state["hi"], state["fail"])
    if start is not None and start < top and not out_of_time():
        run(float(start))
    doublings = drops = 0
    while not out_of_time():
        top = min(state["hi"], state["fail"])
        lo = state["lo"]
        if not math.isfinite(top):   # reached everything so far, no upper end
            if doublings >= _MAX_DOUBLINGS:
                return "no upper end"
            doublings += 1
            run(2.0 * (lo or _FIRST_SCALE))
            continue
        if lo is not None and top - lo <= rel_tol * top:
            return "rel_tol"
        if lo is None and top <= _MIN_SCALE:
            return "no certified design"
        if lo is None:      # descend from the top: designs come within a few % of it
            run(top * (1.0 - min(_FIRST_DROP * 2.0 ** drops, _MAX_DROP)))
            drops += 1
        else:
            run(0.5 * (lo + top))
    return "time budget"


#: the exit-5 bracket's probes run at least this many starts (the scheme's default and
#: the straight line, in parallel processes): on bench_edge case 2 the straight start
#: certifies 0.97 x R_min where the default start stops at 0.95, and the bracket narrowed
#: from [0.950, 1.006] to [0.981, 1.006] in the same budget (docs/performance.md)
BRACKET_STARTS = 2

#: the run options a probe of the exit-5 bracket (and a continuation step) inherits from
#: the failed run: with several starts, every probe runs them all
INHERITED = ("formulation", "gain", "sp2_power", "max_iter", "models_dir",
             "allow_model_mismatch", "starts", "dask")


#: the exit-5 bracket first probes this far below the scale the failed run's capacity
#: search reached (``optimizer.capacity``; time-shared, so a binary schedule on its
#: trajectory loses about K slots' rate), where that lies above the first default probe
#: (the OMA capacity search can lie below what a NOMA scheme reaches: bench_edge case 2,
#: 0.950 against certified 0.981); each probe's own capacity search, from the same start,
#: finds that trajectory again
CAPACITY_DROP = 0.01


def capacity_scale(result: Any) -> float | None:
    """The largest scale a run's capacity searches reached (its history's "capacity
    search" entries), None when it ran none or none gave a point."""
    scales = [float(e["capacity"]["scale"]) for e in getattr(result, "history", None) or []
              if e.get("stage") == "capacity search"
              and math.isfinite(float(e.get("capacity", {}).get("scale", math.nan)))]
    return max(scales) if scales else None


def attach_bracket(result: Any, scenario: Scenario, scheme: str, budget_s: float | None,
                   **options: Any) -> FeasibilityBracket | None:
    """After a run that ended "no_feasible_design": compute the bracket within
    ``budget_s`` seconds (None or 0: off), the failed run's scale 1 not probed again,
    and store it in ``result.solver["feasibility_bracket"]``. When its upper end is at
    most 1 (its finer grids, or a probe's proof, show some scale s <= 1 of the targets
    unreachable for every trajectory; larger targets are only harder), the run becomes
    "infeasible", its message naming that proof."""
    return bracket_with_design(result, scenario, scheme, budget_s, options)[0]


def bracket_with_design(result: Any, scenario: Scenario, scheme: str,
                         budget_s: float | None, options: dict[str, Any]
                         ) -> tuple[FeasibilityBracket | None, Any]:
    """:func:`attach_bracket` and the certified Result at its certified end (or None)."""
    if not budget_s or result.solver.get("status") != vocabulary.NO_FEASIBLE_DESIGN:
        return None, None
    from . import schemes

    kept = {k: v for k, v in options.items() if k in INHERITED}
    start_scale = None
    if schemes.get_scheme(scheme).optimize_trajectory:
        kept["starts"] = max(int(kept.get("starts") or 1), BRACKET_STARTS)
        cap = capacity_scale(result)
        if cap is not None and 1.0 - _FIRST_DROP < cap * (1.0 - CAPACITY_DROP) < 1.0:
            start_scale = cap * (1.0 - CAPACITY_DROP)    # above the first default probe
    best: dict[str, Any] = {}

    def keep(s: float, res: Any) -> None:
        if "scale" not in best or s > best["scale"]:
            best.update(scale=s, result=res)

    bracket = feasibility_bracket(scenario, scheme, time_budget_s=float(budget_s),
                                  start_scale=start_scale, failed_scale=1.0, on_reached=keep,
                                  **kept)
    result.solver["feasibility_bracket"] = bracket.to_dict()
    if bracket.unreachable_scale <= 1.0:
        result.solver["status"] = vocabulary.INFEASIBLE
        result.solver["message"] = proved_by_bracket(bracket)
    return bracket, best.get("result")


def proved_by_bracket(bracket: FeasibilityBracket) -> str:
    """The message of a run proved infeasible by its bracket's upper end (<= 1)."""
    rmin = bracket.unreachable_rmin_bps_hz or []
    covered = _proved_for({"scheme": bracket.scheme})
    end = ("no design on that trajectory is feasible" if _on_its_trajectory(bracket.scheme)
           else "no trajectory is feasible")
    return (f"{bracket.proof}: even {bracket.unreachable_scale:.6g} x R_min (R_min = "
            f"{[round(float(r), 4) for r in rmin]} bit/s/Hz) is proved unreachable "
            f"{covered} (the feasibility bracket's upper end; every larger target is "
            f"unreachable too), so the targets are; {end}")
