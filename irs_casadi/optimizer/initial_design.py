"""Iteration 0 of Algorithm 3: a first binary design, or why there is none.

In order, each only while there is no design yet (``AlternatingSettings`` documents the
switches):

1. subproblem 1 on the initial trajectory (exact gains); where it is infeasible, the
   proofs for every trajectory (``feasibility.rate_bound_proof``) are tried first;
2. the *direct start* (``direct.coarse_trajectory``), also where communication binds
   (comm power at least ``direct_comm_fraction`` x P_peak): kept when better;
3. the *capacity search* (``capacity.max_common_scale``) and subproblem 1 on its
   trajectory; the scale it reached is part of the message when there is no design;
4. *phase 1* (``restoration.restore_or_exact``).

Where all of them end without a design, the proofs for every trajectory are tried again,
then the finest grids and the branch-and-bound proof (``feasibility.no_design_proof``,
within ``branch_proof_s``). The outcome without a design is a :class:`NoDesign`; "infeasible"
only with a proof.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from irs_casadi.common import interrupt
from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario

from . import capacity, direct, feasibility, restoration
from .gains import GainProvider
from .history import objective, record, sp1_entry
from .initial_trajectories import project_flight_constraints
from .scheduling import SchedulingResult, solve_scheduling, timesharing

if TYPE_CHECKING:
    from .alternating import AlternatingSettings


@dataclass
class NoDesign:
    """Why iteration 0 ended without a design: the trajectory reached, its subproblem-1
    result, the status ("infeasible" with a proof, "no_feasible_design", or subproblem
    1's failure status), the message and the stop reason."""

    trajectory_m: np.ndarray
    sp1: SchedulingResult
    status: str
    message: str
    stop: str


def initial_design(scenario: Scenario, sp2_provider: GainProvider,
                   sp1_provider: GainProvider, traj: np.ndarray,
                   settings: AlternatingSettings, history: list[dict[str, Any]],
                   progress: Callable[[dict[str, Any]], None] | None, t_start: float
                   ) -> tuple[np.ndarray, SchedulingResult] | NoDesign:
    """Iteration 0: subproblem 1 on the initial trajectory, then the direct start, the
    capacity search and phase 1 where needed; the start of phase 2 (trajectory and
    subproblem-1 result), or why there is none."""
    sp1 = solve_scheduling(scenario, sp1_provider.gain_table(traj), settings.scheduling)
    interrupt.check()
    entry = sp1_entry(0, sp1, t_start)
    entry["stage"] = "initial"
    if sp1.status == vocab.SOLVED:
        entry["objective"] = objective(scenario, traj, sp1)
    entry["accepted"] = sp1.status == vocab.SOLVED
    record(history, entry, progress)
    proofs: list[Any] = []

    def proof_for_every_trajectory() -> Any:
        if not proofs:        # computed at most once per run
            proofs.append(feasibility.rate_bound_proof(scenario,
                                                       settings.scheduling.allow_noma))
        return proofs[0]

    if sp1.status == vocab.INFEASIBLE and settings.optimize_trajectory:
        # a proof for this trajectory only: first try one for every trajectory (cheap)
        proof = proof_for_every_trajectory()
        if proof is not None:
            return NoDesign(traj, sp1, vocab.INFEASIBLE, str(proof),
                            "infeasible for every trajectory")
    if settings.optimize_trajectory and settings.direct is not None and (
            sp1.status != vocab.SOLVED
            or sp1.comm_power_w >= settings.direct_comm_fraction * scenario.p_peak_w):
        traj, sp1 = _direct_start(scenario, sp1_provider, traj, sp1, settings, history,
                                  progress)
    cap_note = ""
    if sp1.status not in (vocab.SOLVED, vocab.SOLVER_FAILURE) and settings.optimize_trajectory \
            and settings.capacity is not None:
        traj, sp1, cap_note = _capacity_start(scenario, sp1_provider, traj, sp1, settings,
                                              history, progress)
    if sp1.status not in (vocab.SOLVED, vocab.SOLVER_FAILURE) and settings.optimize_trajectory \
            and settings.phase1 is not None:
        rest = restoration.restore_or_exact(scenario, sp2_provider, sp1_provider, traj,
                                            settings.scheduling.allow_noma,
                                            settings.trajectory, settings.phase1,
                                            _phase1_progress(history, progress))
        if not rest.ok:
            proof = _proof_without_design(scenario, settings, proof_for_every_trajectory)
            if proof is not None:
                return NoDesign(traj, sp1, vocab.INFEASIBLE, str(proof),
                                "phase 1: infeasible for every trajectory")
            return NoDesign(rest.trajectory_m, sp1, vocab.NO_FEASIBLE_DESIGN,
                            f"{rest.message}{cap_note}; no proof of infeasibility for every "
                            f"trajectory applies", "phase 1 found no design")
        traj = rest.trajectory_m
        sp1 = solve_scheduling(scenario, sp1_provider.gain_table(traj), settings.scheduling)
        interrupt.check()
        entry = sp1_entry(0, sp1, t_start)
        entry.update({"stage": "phase 1 result", "accepted": sp1.status == vocab.SOLVED})
        if sp1.status == vocab.SOLVED:
            entry["objective"] = objective(scenario, traj, sp1)
        record(history, entry, progress)
    if sp1.status == vocab.SOLVED:
        return traj, sp1
    if sp1.status == vocab.INFEASIBLE and not settings.optimize_trajectory:
        status, msg = vocab.INFEASIBLE, f"on the scheme's fixed trajectory: {sp1.message}"
    elif sp1.status in (vocab.INFEASIBLE, vocab.ROUNDING_FAILED) and \
            (proof := _proof_without_design(scenario, settings,
                                            proof_for_every_trajectory)) is not None:
        return NoDesign(traj, sp1, vocab.INFEASIBLE, str(proof),
                        "infeasible for every trajectory")
    elif sp1.status in (vocab.INFEASIBLE, vocab.ROUNDING_FAILED):
        status = vocab.NO_FEASIBLE_DESIGN
        msg = (f"no feasible design found (subproblem 1 on the trajectory reached; not a "
               f"proof for every trajectory): {sp1.message}{cap_note}")
    else:
        status, msg = sp1.status, sp1.message
    return NoDesign(traj, sp1, status, msg, "subproblem 1 failed")


def _proof_without_design(scenario: Scenario, settings: AlternatingSettings,
                          every: Callable[[], Any]) -> Any:
    """No design at all: the proof for every trajectory (``every``, cached), else the
    finest grids and the paths split into families (``feasibility.no_design_proof``)."""
    proof = every()
    if proof is None and settings.branch_proof_s > 0:
        proof = feasibility.no_design_proof(scenario, settings.scheduling.allow_noma,
                                            settings.branch_proof_s)
    return proof


def _phase1_progress(history: list[dict[str, Any]],
                     progress: Callable[[dict[str, Any]], None] | None
                     ) -> Callable[[dict[str, Any]], None]:
    def phase1_entry(entry: dict[str, Any]) -> None:
        record(history, {**entry, "stage": "phase 1", "phase1_iteration": entry["iteration"],
                         "iteration": 0, "accepted": False}, progress)
    return phase1_entry


def _direct_start(scenario: Scenario, sp1_provider: GainProvider, traj: np.ndarray,
                  sp1: SchedulingResult, settings: AlternatingSettings,
                  history: list[dict[str, Any]],
                  progress: Callable[[dict[str, Any]], None] | None
                  ) -> tuple[np.ndarray, SchedulingResult]:
    """The direct NLP from ``traj``, rounded by subproblem 1 (recorded as an iteration-0
    entry); returns the better of it and the given start."""
    t0 = time.perf_counter()
    alt = settings.trajectory.fixed_altitude_m
    margin = 0.5 * restoration.slot_rate_bps_hz(scenario, sp1_provider.gain_table(traj))

    def project(sc: Scenario, tr: np.ndarray) -> np.ndarray:
        return project_flight_constraints(sc, tr, alt)

    def coarse_sp1(sc: Scenario, tr: np.ndarray) -> Any:
        g = sp1_provider.gain_table(tr)
        res = solve_scheduling(sc, g, settings.scheduling)
        if res.status == vocab.SOLVED:
            return res
        # no design yet: start the NLP at the relaxation's rounding of largest margin
        # (its status says whether it meets R_min; the NLP only needs the point)
        rd = timesharing.binary_design(sc, g, settings.scheduling.allow_noma)[1]
        return dataclasses.replace(res, status=vocab.SOLVED, schedule=rd.schedule,
                                   rate_bps_hz=rd.rate_bps_hz)

    entry: dict[str, Any] = {"iteration": 0, "stage": "direct start", "accepted": False}
    try:
        noma = settings.scheduling.allow_noma and settings.direct.noma_options
        out, fine = direct.coarse_trajectory(scenario, traj, coarse_sp1, noma, alt, margin,
                                             settings.direct, project)
    except RuntimeError as exc:           # a projection failed: keep the start
        entry["direct"] = {"status": vocab.SOLVER_FAILURE, "message": str(exc)}
        record(history, entry, progress)
        return traj, sp1
    interrupt.check()
    cand = solve_scheduling(scenario, sp1_provider.gain_table(fine), settings.scheduling,
                            warm=sp1 if sp1.status == vocab.SOLVED else None)
    interrupt.check()
    entry.update(sp1_entry(0, cand, t0))
    entry["direct"] = {"status": out.status, "message": out.message,
                       "ipopt_iterations": out.iterations,
                       "relaxed_objective_w": out.objective_w,
                       "slots": int(out.trajectory_m.shape[0]), "rate_margin_bps_hz": margin,
                       "wall_time_s": out.wall_time_s}
    better = False
    if cand.status == vocab.SOLVED:
        entry["objective"] = objective(scenario, fine, cand)
        better = sp1.status != vocab.SOLVED or (entry["objective"]["total_w"]
                                            < objective(scenario, traj, sp1)["total_w"])
    entry["accepted"] = better
    entry["wall_time_s"] = time.perf_counter() - t0
    record(history, entry, progress)
    return (fine, cand) if better else (traj, sp1)


def capacity_note(cap: capacity.CapacityResult) -> str:
    """The clause the no-design message gets from a capacity search ("" without a scale)."""
    if not np.isfinite(cap.scale):
        return ""
    return (f"; the capacity search's best trajectory supports {cap.scale:.4g} x R_min "
            f"(every slot time-shared at peak power, OMA, exact gains; a local optimum)")


def _capacity_start(scenario: Scenario, sp1_provider: GainProvider, traj: np.ndarray,
                    sp1: SchedulingResult, settings: AlternatingSettings,
                    history: list[dict[str, Any]],
                    progress: Callable[[dict[str, Any]], None] | None
                    ) -> tuple[np.ndarray, SchedulingResult, str]:
    """The capacity search from ``traj`` and subproblem 1 on its trajectory (recorded as
    an iteration-0 entry): that trajectory and its design when subproblem 1 finds one
    (the NLP has OMA options only, so a NOMA scheme may find one below scale 1), the
    capacity trajectory without a design when it reached scale 1 (phase 1 starts
    there), else the start; and :func:`capacity_note`."""
    t0 = time.perf_counter()
    alt = settings.trajectory.fixed_altitude_m
    entry: dict[str, Any] = {"iteration": 0, "stage": "capacity search", "accepted": False}
    try:
        cap = capacity.max_common_scale(scenario, traj, alt, settings.capacity)
    except RuntimeError as exc:           # a projection failed: keep the start
        cap = capacity.CapacityResult(vocab.SOLVER_FAILURE, float("nan"), float("nan"), traj,
                                      0, time.perf_counter() - t0, str(exc))
    interrupt.check()
    entry["capacity"] = cap.to_dict()
    out = (traj, sp1)
    if np.isfinite(cap.scale):      # subproblem 1 may pair users (NOMA) beyond c
        cand = solve_scheduling(scenario, sp1_provider.gain_table(cap.trajectory_m),
                                settings.scheduling)
        interrupt.check()
        entry.update(sp1_entry(0, cand, t0))
        if cand.status == vocab.SOLVED:
            entry["objective"] = objective(scenario, cap.trajectory_m, cand)
            entry["accepted"] = True
        if cand.status == vocab.SOLVED or (cap.scale >= 1.0
                                           and cand.status != vocab.SOLVER_FAILURE):
            out = (cap.trajectory_m, cand)
    entry["wall_time_s"] = time.perf_counter() - t0
    record(history, entry, progress)
    return (*out, capacity_note(cap))
