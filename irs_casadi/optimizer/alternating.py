"""Algorithm 3 (Sec. IV-D): alternate subproblem 1 and subproblem 2.

Each outer iteration solves subproblem 2 (trajectory for the current schedule and
power, driven by a gain provider: surrogate, exact or perfect CSI) and then
subproblem 1 (schedule and power for the new trajectory, with the *exact* gains at
that fixed trajectory, so the resource allocation the result reports is outage-exact:
docs/deviations.md). The objective of an iteration is the comm power of its SP1
solution plus the flight power of its positions; an iteration whose objective does
not decrease is rejected and the previous one is kept, so the reported objective
never increases between accepted iterations.

Stopping rules are composable (``RelativeChange(1e-3) | MaxIterations(10) |
TimeBudget(60)``, module ``stopping``); the first one that fires stops the loop and
names itself. The initial trajectories and the projection onto C9-C14 are in
``initial_trajectory``; the recovery from rejected steps and the exact-gain polish in
``recovery``.

Where communication binds (issue 9; ``AlternatingSettings`` documents each switch):

- *Direct start.* When subproblem 1 has no design on the initial trajectory, or its
  comm power is at least ``direct_comm_fraction`` x P_peak, the direct NLP of
  ``direct`` (all slots at once, time-sharing shares, exact gains, coarse slot grid)
  proposes a trajectory; subproblem 1 rounds it and it is kept when better.
- *Capacity search.* If there is still no design, ``capacity`` maximizes the common
  scale of the targets that a trajectory supports OMA time-shared at peak power (exact
  gains) and subproblem 1 runs on that trajectory.
- *Phase 1.* If there is still no design, ``restoration.restore`` maximizes the
  smallest rate margin with subproblem 2 until a binary design meets the targets.
  If that fails, ``feasibility.rate_bound_proof`` is tried: with a proof valid for
  every trajectory the status is "infeasible", otherwise "no_feasible_design" with the
  best margin and the capacity search's scale (not a proof). Iteration 0 (these three
  and the start's design) is ``initial_design``; the history entries are built by
  ``history``.
- *Recovery.* A rejected step does not end phase 2: a trajectory without a binary
  design is retried with a rate margin for subproblem 2 (one slot's rate, doubled up
  to K slots'), any other rejection with a smaller trust region; each rejection and
  its retry settings are recorded in the history (``"rejection"``).
- *Exact-gain polish.* After phase 2 on a surrogate, where comm power is a visible
  share of the total, a few more iterations run with subproblem 2 on the exact gains
  and their gradients (``"sp2_gain": "exact"`` in the history), always in the affine
  formulation (``"sp2_formulation"``; the exact gains have no network for big-M). An
  error inside the polish ends it and keeps the best design so far (a warning).

On the literal Table II (milliwatts of comm power) none of these fires, and the loop
is the paper's Algorithm 3.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from irs_casadi.common import interrupt, validation
from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario, flight

from . import recovery, restoration
from .capacity import CapacitySettings
from .direct import DirectSettings
from .gains import GainProvider
from .history import objective, record, sp1_entry, sp2_summary
from .initial_design import NoDesign, initial_design
from .restoration import RestorationSettings
from .scheduling import SchedulingResult, SchedulingSettings, solve_scheduling
from .stopping import MaxIterations, RelativeChange, StoppingRule, default_stopping, relative_tol
from .trajectory import TrajectoryResult, TrajectorySettings, solve_trajectory


# ---------------------------------------------------------------------- Algorithm 3
@dataclass(frozen=True)
class AlternatingSettings:
    """Settings of Algorithm 3 and of its two subproblems.

    Attributes
    ----------
    scheduling, trajectory : settings of subproblems 1 and 2.
    stopping : the stopping rule of phase 2 (accepted iterations).
    optimize_trajectory : False for the schemes that fix the trajectory (ST).
    recovery : retry a rejected step (subproblem 2 failed, subproblem 1 found no
        design on the new trajectory, or the objective did not decrease) instead of
        stopping: a step whose trajectory has no binary design on the exact gains is
        retried with a rate margin for subproblem 2 (first
        ``restoration.slot_rate_bps_hz``, peak rate / N, then doubled up to K x peak
        rate / N, ``restoration.rounding_cover_bps_hz``; kept for the later steps),
        any other rejected step with the trust radius times ``recovery_shrink``.
    max_rejections : stop after this many rejections in a row.
    recovery_shrink : factor of the trust radius after a rejected step, in (0, 1).
    phase1 : settings of phase 1 (``restoration``) when the initial trajectory has no
        binary design (and the direct start found none); None: no phase 1.
    direct : settings of the direct NLP (``direct.coarse_trajectory``: all slots at
        once, time-sharing, exact gains) that starts phase 2 where communication binds:
        when subproblem 1 has no design on the initial trajectory or its comm power is
        at least ``direct_comm_fraction`` x P_peak; its trajectory is rounded by
        subproblem 1 and kept when better. None: never.
    capacity : settings of the capacity search (``capacity.max_common_scale``: the
        trajectory of largest common scale of the targets, OMA time-shared at peak
        power, exact gains) when neither the start nor the direct start gave a binary
        design: subproblem 1 runs on its trajectory, and phase 1 is not needed when that
        gives a design; otherwise phase 1 runs (from the capacity trajectory when it
        reached scale 1, else from the start) and the scale reached is in the message.
        None: never.
    branch_proof_s : when phase 1 found no design and no bound of every path proves the
        targets unreachable: the cell-graph bound on the finest grids, then the
        branch-and-bound proof within this wall-time budget (s)
        (``feasibility.no_design_proof``: the paths split into families by the UAV's
        position at some times); 0: neither.
    polish : after phase 2 on a surrogate, run up to ``polish_iterations`` more
        iterations with subproblem 2 driven by the exact gains (and their gradients)
        when the communication power is at least ``polish_comm_share`` of the total
        (where communication binds and the surrogate's errors steer subproblem 2 wrong;
        the literal Table II, milliwatts of comm power, skips it).
    """

    scheduling: SchedulingSettings = field(default_factory=SchedulingSettings)
    #: SP2 re-optimizes the powers of the fixed schedule by default (docs/deviations.md);
    #: ``TrajectorySettings(optimize_power=False)`` is the paper's SP2 (powers fixed).
    trajectory: TrajectorySettings = field(
        default_factory=lambda: TrajectorySettings(optimize_power=True))
    stopping: StoppingRule = field(default_factory=default_stopping)
    optimize_trajectory: bool = True
    recovery: bool = True
    max_rejections: int = 3
    recovery_shrink: float = 0.25
    phase1: RestorationSettings | None = field(default_factory=RestorationSettings)
    polish: bool = True
    polish_iterations: int = 2
    polish_comm_share: float = 1e-3
    direct: DirectSettings | None = field(default_factory=DirectSettings)
    direct_comm_fraction: float = 0.25
    capacity: CapacitySettings | None = field(default_factory=CapacitySettings)
    branch_proof_s: float = 30.0

    def __post_init__(self) -> None:
        if not isinstance(self.stopping, StoppingRule):
            raise ValueError(f"stopping: expected a StoppingRule, got {self.stopping!r}")
        for name in ("optimize_trajectory", "recovery", "polish"):
            validation.flag(name, getattr(self, name))
        for name in ("max_rejections", "polish_iterations"):
            validation.integer(name, getattr(self, name), least=0)
        v = self.branch_proof_s
        if not (validation.is_number(v) and 0 <= v < float("inf")):
            raise ValueError(f"branch_proof_s: must be a finite number >= 0, got {v!r}")
        v = self.recovery_shrink
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
            raise ValueError(f"recovery_shrink: must lie in (0, 1), got {v!r}")
        for name in ("polish_comm_share", "direct_comm_fraction"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 1:
                raise ValueError(f"{name}: must lie in [0, 1], got {v!r}")
        if self.direct is not None and not isinstance(self.direct, DirectSettings):
            raise ValueError(f"direct: expected None or DirectSettings, got {self.direct!r}")
        if self.capacity is not None and not isinstance(self.capacity, CapacitySettings):
            raise ValueError(f"capacity: expected None or CapacitySettings, got "
                             f"{self.capacity!r}")
        if self.phase1 is not None and not isinstance(self.phase1, RestorationSettings):
            raise ValueError(f"phase1: expected None or RestorationSettings, got "
                             f"{self.phase1!r}")


@dataclass
class AlternatingOutcome:
    """Best accepted iterate of Algorithm 3 and its history.

    ``status``: "solved"; "infeasible" (with a proof valid for every trajectory, or
    for the scheme's fixed trajectory); "no_feasible_design" (phase 1 found no design;
    not a proof, the message gives the best margin reached); "solver_failure";
    "interrupted".
    """

    trajectory_m: np.ndarray
    scheduling: SchedulingResult
    objective_w: dict[str, float]
    history: list[dict[str, Any]]
    status: str
    message: str
    stop_reason: str
    wall_time_s: float
    warnings: list[str] = field(default_factory=list)


def _no_design(scenario: Scenario, traj: np.ndarray, sp1: SchedulingResult,
               history: list[dict[str, Any]], status: str, message: str, stop: str,
               t_start: float) -> AlternatingOutcome:
    nan = float("nan")
    return AlternatingOutcome(traj, sp1, {"total_w": nan, "comm_w": nan,
                                          "fly_w": flight.average_power(scenario, traj)},
                              history, status, message, stop, time.perf_counter() - t_start)


def alternate(scenario: Scenario, sp2_provider: GainProvider, sp1_provider: GainProvider,
              init_trajectory_m: np.ndarray, settings: AlternatingSettings | None = None,
              progress: Callable[[dict[str, Any]], None] | None = None) -> AlternatingOutcome:
    """Run Algorithm 3 from an initial trajectory: phase 1 if needed, then phase 2.

    Parameters
    ----------
    scenario : the (scheme-adjusted) scenario.
    sp2_provider : gain provider for subproblem 2 (``optimizer.gains``).
    sp1_provider : gain provider whose ``gain_table`` feeds subproblem 1 (exact gains).
    init_trajectory_m : array (N, 3), a flyable initial trajectory (m).
    settings : AlternatingSettings.
    progress : called with each history entry (see ``docs/result-format.md``: ``stage``).
    """
    settings = settings or AlternatingSettings()
    t_start = time.perf_counter()
    history: list[dict[str, Any]] = []
    traj = np.asarray(init_trajectory_m, dtype=float)
    start = initial_design(scenario, sp2_provider, sp1_provider, traj, settings, history,
                           progress, t_start)
    if isinstance(start, NoDesign):
        return _no_design(scenario, start.trajectory_m, start.sp1, history, start.status,
                          start.message, start.stop, t_start)
    traj, sp1 = start
    obj = objective(scenario, traj, sp1)
    state = _Phase2(traj, sp1, obj, [obj["total_w"]], 0, [], t_start)
    stop_reason = "trajectory fixed by the scheme"
    if settings.optimize_trajectory:
        # a step the exact check does not confirm ends the surrogate phase (the exact-gain
        # polish takes over); on exact gains one retry with a smaller trust region
        worse = 0 if recovery.polish_applies(sp2_provider, settings, state.obj, "") else 1
        stop_reason = _phase2(scenario, sp2_provider, sp1_provider, settings, settings.stopping,
                              state, history, progress, "", max_worse=worse)
        if recovery.polish_applies(sp2_provider, settings, state.obj, stop_reason):
            polish = _polish(scenario, sp1_provider, settings, state, history, progress)
            stop_reason = f"{stop_reason}; exact-gain polish: {polish}"
    return AlternatingOutcome(state.traj, state.sp1, state.obj, history, vocab.SOLVED, "",
                              stop_reason, time.perf_counter() - t_start, state.warnings)


def _polish(scenario: Scenario, exact: GainProvider, settings: AlternatingSettings,
            state: _Phase2, history: list[dict[str, Any]],
            progress: Callable[[dict[str, Any]], None] | None) -> str:
    """The exact-gain polish from the best iterate of phase 2; returns its stop reason.

    Subproblem 2 runs in the formulation of ``recovery.polish_settings`` (affine: the
    exact gains have no network for big-M). The polish is an improvement step: an error
    inside it ends it, the best design so far is kept and a warning says why.
    """
    rule = RelativeChange(relative_tol(settings.stopping)) \
        | MaxIterations(settings.polish_iterations)
    state.objectives = [state.obj["total_w"]]
    try:
        return _phase2(scenario, exact, exact, recovery.polish_settings(settings), rule,
                       state, history, progress, vocab.GAIN_EXACT, max_worse=1)
    except Exception as exc:           # never lose the design for an improvement step
        why = f"{type(exc).__name__}: {exc}"
        state.warnings.append(f"exact-gain polish failed at outer iteration {state.it} "
                              f"({why}); the best design before it is returned")
        return f"failed at outer iteration {state.it} ({why})"


@dataclass
class _Phase2:
    """The best accepted iterate of phase 2 and the loop's counters (internal)."""

    traj: np.ndarray
    sp1: SchedulingResult
    obj: dict[str, float]
    objectives: list[float]
    it: int
    warnings: list[str]
    t_start: float


def _phase2(scenario: Scenario, sp2_provider: GainProvider, sp1_provider: GainProvider,
            settings: AlternatingSettings, stopping: StoppingRule, state: _Phase2,
            history: list[dict[str, Any]],
            progress: Callable[[dict[str, Any]], None] | None, tag: str,
            max_worse: int = 1) -> str:
    """Phase 2 (power minimization) from ``state``, with recovery; returns the stop reason.

    A rejected step is recorded in the history with its cause and the recovery taken
    (rate margin or trust radius of the retry, ``recovery.Recovery``).
    """
    rec = recovery.Recovery(settings.trajectory.trust_radius_m)
    while True:
        reason = stopping.reason(state.objectives, time.perf_counter() - state.t_start)
        if reason is not None:
            return reason
        state.it += 1
        step = _step(scenario, sp2_provider, sp1_provider, settings, state, rec, tag)
        entry, cause, sp2 = step.entry, step.cause, step.sp2
        if not cause:
            record(history, entry, progress)
            state.traj, state.sp1, state.obj = step.trajectory_m, step.sp1, step.objective_w
            state.objectives.append(step.objective_w["total_w"])
            rec.accept()
            continue
        # ---- rejected: record it, then recover or stop
        entry["rejection"] = rec.reject(scenario, cause,
                                        lambda: sp1_provider.gain_table(state.traj),
                                        settings.recovery_shrink)
        record(history, entry, progress)
        stop = rec.stop_reason(cause, settings, max_worse)
        if stop and cause.startswith("subproblem 2"):
            # keep the best accepted iterate (at worst iteration 0: SP1 on the flyable
            # initial trajectory, a design of its own) and say why the loop stopped; the
            # certificate decides whether it is written (issue 10, large N)
            state.warnings.append(rec.failure_warning(state.it, sp2.status, sp2.message,
                                                      len(state.objectives) == 1))
        if stop:
            return stop


@dataclass
class _Step:
    """One outer iteration of phase 2 (internal): its history entry, why it is rejected
    ("" when accepted), the subproblem-2 result and the new iterate (None where not
    reached)."""

    entry: dict[str, Any]
    cause: str
    sp2: TrajectoryResult
    trajectory_m: np.ndarray
    sp1: SchedulingResult | None
    objective_w: dict[str, float] | None


def _step(scenario: Scenario, sp2_provider: GainProvider, sp1_provider: GainProvider,
          settings: AlternatingSettings, state: _Phase2, rec: recovery.Recovery,
          tag: str) -> _Step:
    """One outer iteration: subproblem 2, then subproblem 1 on its trajectory."""
    t_iter = time.perf_counter()
    traj_settings = dataclasses.replace(settings.trajectory, trust_radius_m=rec.radius_m)
    margin = rec.margin_bps_hz
    target = restoration.with_rate_margin(scenario, margin) if margin > 0 else scenario
    sp2 = solve_trajectory(target, state.sp1.schedule, state.sp1.power_w, sp2_provider,
                           state.traj, traj_settings)
    interrupt.check()
    entry: dict[str, Any] = {"iteration": state.it, "sp2": sp2_summary(sp2)}
    if tag:
        entry["sp2_gain"] = tag
        entry["sp2_formulation"] = settings.trajectory.formulation
    retry = rec.retry_entry()
    if retry is not None:
        entry["recovery"] = retry
    new_traj = np.asarray(sp2.trajectory_m, dtype=float)
    cause, new_sp1, new_obj = "", None, None
    if sp2.status != vocab.SOLVED:          # never use a failed solve's trajectory
        cause = f"subproblem 2 {sp2.status}"
        rec.sp2_failed(state.it, sp2.message)
    else:
        new_sp1 = solve_scheduling(scenario, sp1_provider.gain_table(new_traj),
                                   settings.scheduling, warm=state.sp1)
        interrupt.check()
        entry["sp1"] = sp1_entry(state.it, new_sp1, t_iter)["sp1"]
        if new_sp1.status != vocab.SOLVED:
            cause = f"subproblem 1 {new_sp1.status} on the new trajectory"
        else:
            new_obj = objective(scenario, new_traj, new_sp1)
            entry["objective"] = new_obj
            if new_obj["total_w"] > state.obj["total_w"]:
                cause = "no decrease in the outer objective"
    entry["wall_time_s"] = time.perf_counter() - t_iter
    entry["accepted"] = not cause
    return _Step(entry, cause, sp2, new_traj, new_sp1, new_obj)
