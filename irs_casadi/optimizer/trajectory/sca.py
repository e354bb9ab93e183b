"""The SCA loop of subproblem 2 (Algorithm 2) and ``solve_trajectory``.

Each iteration linearizes the model at the current trajectory t_j, solves it inside
the trust region |t - t_j|_inf <= Delta, and accepts a candidate on the TRUE provider
values (network forward pass or exact gain) and the exact flight power, with
backtracking along t_j + alpha (t - t_j) (the flight constraints are convex, so the
segment stays flyable); the trust radius shrinks after a rejection and grows after a
good step. While C5 is violated at the input (elastic C5), a step is accepted when it
reduces the total shortfall (or keeps it and lowers the power); once C5 holds, only
feasible, power-reducing steps are accepted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario, flight

from ..flight_constraints import flight_violation, is_flyable
from .formulations import FORMULATION_CLASSES, probe_curvature, provider_gradients, secant_curvature
from .model import SP2Model
from .settings import TrajectoryResult, TrajectorySettings
from .terms import Eval, Terms, build_terms, check_inputs, evaluate, rates_table

if TYPE_CHECKING:
    from ..gains import GainProvider


def _acceptable(cur: Eval, ev: Eval, elastic: bool, rtol: float, cw: float) -> bool:
    """Acceptance on true values: while C5 is violated, reduce the shortfall (or keep it
    and lower the power); once it holds, keep C5 and lower the power (flight plus
    ``cw`` times communication)."""
    if elastic:
        return ev.shortfall < cur.shortfall - 1e-12 or (
            ev.shortfall <= cur.shortfall and ev.total_w(cw) < cur.total_w(cw))
    return ev.shortfall <= rtol and ev.total_w(cw) < cur.total_w(cw)


def _bigm_summary(returned: dict[str, Any] | None,
                  last: dict[str, Any] | None) -> dict[str, Any] | None:
    """The big-M report of the solve whose solution was returned (else of the last solve),
    with the last solve's report under ``last_solve``."""
    if last is None:
        return None
    out = dict(returned if returned is not None else last)
    out["returned_is_model_solution"] = returned is not None
    out["last_solve"] = dict(last)
    return out


@dataclass
class _Problem:
    """The fixed data of one call."""

    scenario: Scenario
    terms: Terms
    groups: dict[str, np.ndarray]
    provider: GainProvider
    settings: TrajectorySettings
    joint: bool
    cw: float                  # weight of the communication power in the objective
    p_unit: float

    def evaluate(self, traj: np.ndarray, pv: np.ndarray) -> Eval:
        return evaluate(self.scenario, self.terms, self.groups, self.provider, traj, pv)

    def flyable(self, traj: np.ndarray) -> bool:
        return is_flyable(self.scenario, traj, self.settings.fixed_altitude_m)


@dataclass
class _Loop:
    """State of the SCA loop (Algorithm 2) between iterations."""

    pb: _Problem
    traj: np.ndarray
    cur: Eval
    delta: float
    kappa: np.ndarray
    history: list[dict[str, Any]] = field(default_factory=list)
    a_model: Any = None
    fails: int = 0
    first_kappa: bool = True
    warm_next: bool = False      # the next solve may start from the last one
    status: str = vocab.SOLVED
    message: str = ""
    bigm_last: dict[str, Any] | None = None       # report of the last big-M solve
    bigm_returned: dict[str, Any] | None = None   # ... of the solve that gave the result

    def run(self) -> None:
        """Iterate until convergence, a stall, a failure or the iteration limit."""
        pb, st = self.pb, self.pb.settings
        cls = FORMULATION_CLASSES[st.formulation]
        model = self._model(cls.rebuild_box(pb.scenario, pb.terms, self.traj, st,
                                            st.trust_radius_m))
        stop = "iteration limit"
        for it in range(1, st.max_sca_iter + 1):
            if it > 1:
                box = cls.rebuild_box(pb.scenario, pb.terms, self.traj, st, self.delta)
                if box is not None:
                    model = self._model(box)
            stop = self._iterate(model, it)
            if stop is not None:
                break
        else:
            stop = "iteration limit"
        if self.status == vocab.SOLVED:
            self.message = f"{stop} after {len(self.history)} SCA iterations"

    def _model(self, box: tuple[np.ndarray, np.ndarray] | None) -> SP2Model:
        pb = self.pb
        return SP2Model(pb.scenario, pb.terms, pb.groups, pb.provider, pb.settings, box,
                        pb.p_unit, pb.joint)

    def _iterate(self, model: SP2Model, it: int) -> str | None:
        """One SCA iteration; returns the stop reason, or None to continue."""
        pb, st = self.pb, self.pb.settings
        t_it = time.perf_counter()
        rtol, w, cur = st.rate_tol_bps_hz, st.rate_penalty_w, self.cur
        elastic = cur.shortfall > rtol
        du_dt = None
        if model.gain.uses_gradients and pb.terms.n_ev:
            du_dt = provider_gradients(pb.provider, pb.terms, pb.groups, self.traj, cur.u)
        model.set_point(self.traj, cur, du_dt, self.kappa if st.curvature else None,
                        self.delta, elastic, w)
        rho_it = model.gain.start_iteration(it, self.traj, self.a_model)
        out = model.solve(warm=self.warm_next)
        self.warm_next = False
        entry: dict[str, Any] = {
            "iteration": it, "trust_radius_m": self.delta, "elastic": elastic,
            "ipopt_status": out["ipopt_status"], "ipopt_iterations": out["ipopt_iterations"],
            "ipopt_wall_time_s": out["ipopt_wall_time_s"],
            "model_merit_w": out["model_merit_w"],
            "fly_power_before_w": cur.fly_w, "shortfall_before_bps_hz": cur.shortfall}
        report = model.gain.report(out, rho_it)
        if report is not None:
            self.bigm_last = report
            entry["bigm"] = dict(report)
        cand = out["trajectory_m"]
        if not out["ok"] or not pb.flyable(cand):
            return self._failed(out, entry, it, t_it)
        self.fails = 0
        converged = self._step(out, entry, elastic, du_dt, report is not None)
        entry.update({"objective_w": self.cur.total_w(pb.cw), "fly_power_w": self.cur.fly_w,
                      "comm_power_w": self.cur.comm_w,
                      "shortfall_bps_hz": self.cur.shortfall,
                      "wall_time_s": time.perf_counter() - t_it})
        self.history.append(entry)
        if converged and rho_it is not None and rho_it < st.bigm_rho:
            converged = False      # continuation: not before the final weight
        if converged:
            return "converged (predicted or actual relative decrease <= tol)"
        if self.delta < st.trust_radius_min_m:
            return "trust radius below minimum"
        return None

    def _failed(self, out: dict[str, Any], entry: dict[str, Any], it: int,
                t_it: float) -> str | None:
        """IPOPT failed or its candidate is not flyable: shrink, or stop after two."""
        st, cur = self.pb.settings, self.cur
        self.fails += 1
        entry.update({"accepted": False, "alpha": 0.0, "objective_w": cur.total_w(self.pb.cw),
                      "fly_power_w": cur.fly_w, "shortfall_bps_hz": cur.shortfall,
                      "wall_time_s": time.perf_counter() - t_it})
        self.history.append(entry)
        if self.fails >= 2 or self.delta <= st.trust_radius_min_m:
            if out["ok"]:
                # IPOPT solved the model, but its candidate is not flyable within
                # tolerance (an acceptable-level solution): no step remains, the
                # current iterate stands. A stall of the SCA, not a failure.
                return f"no flyable step in SCA iteration {it} (IPOPT {out['ipopt_status']})"
            self.status = vocab.SOLVER_FAILURE
            self.message = (f"IPOPT failed in SCA iteration {it}: {out['ipopt_status']} "
                            "(best accepted iterate returned)")
            return "solver failure"
        self.delta = max(st.trust_radius_min_m, self.delta * st.trust_shrink)
        return None

    def _step(self, out: dict[str, Any], entry: dict[str, Any], elastic: bool,
              du_dt: np.ndarray | None, has_report: bool) -> bool:
        """Backtracking on true values from the model's candidate; updates the iterate,
        the trust radius and the curvature. Returns whether the loop converged."""
        pb, st, cur = self.pb, self.pb.settings, self.cur
        rtol, w, cw = st.rate_tol_bps_hz, st.rate_penalty_w, pb.cw
        cand = out["trajectory_m"]
        merit_cur = cur.total_w(cw) + (w * cur.shortfall if elastic else 0.0)
        predicted = merit_cur - out["model_merit_w"]
        step = cand - self.traj
        step_inf = float(np.max(np.abs(step)))
        p_step = (out["pv"] - cur.pv) if pb.joint else np.zeros_like(cur.pv)
        accepted, alpha, new = False, 0.0, None
        for a in st.backtrack:
            trial = cand if a == 1.0 else self.traj + a * step
            ev = pb.evaluate(trial, cur.pv + a * p_step)
            if a == 1.0 and du_dt is not None:
                self.kappa = secant_curvature(self.kappa, cur.u, du_dt, ev.u,
                                              step[pb.terms.ev_slot])
            if ev.valid and _acceptable(cur, ev, elastic, rtol, cw):
                accepted, alpha, new = True, a, (trial, ev)
                break
        entry.update({"accepted": accepted, "alpha": alpha, "step_inf_m": step_inf,
                      "predicted_decrease_w": predicted})
        inside = step_inf < 0.99 * self.delta       # the trust region did not bind
        small = predicted <= st.tol * cur.total_w(cw)
        converged = False
        if accepted:
            trial, ev = new
            merit_new = ev.total_w(cw) + (w * ev.shortfall if elastic else 0.0)
            ratio = (merit_cur - merit_new) / predicted if predicted > 0 else 0.0
            rel_change = abs(cur.total_w(cw) - ev.total_w(cw)) / max(ev.total_w(cw), 1e-12)
            self.traj, self.cur = trial, ev
            if alpha == 1.0:
                self.a_model = out.get("a_model")
                delta_before = self.delta
                if has_report:
                    self.bigm_returned = dict(self.bigm_last)
                if ratio > 0.5 and not inside:
                    self.delta = min(st.trust_radius_max_m, self.delta * st.trust_expand)
                # the next model is centred at this solution in a trust region
                # that did not grow: a warm start pays there (not after a growth)
                self.warm_next = self.delta <= delta_before
            else:
                self.a_model = None
                self.bigm_returned = None          # the result is not a model solution
                self.delta = max(st.trust_radius_min_m, alpha * step_inf)
            entry["ratio"] = ratio
            converged = not elastic and ev.shortfall <= rtol and (
                small or (alpha == 1.0 and inside and rel_change <= st.tol))
        else:
            self.a_model = None     # re-linearize the indicators at the true pattern
            if not (self.first_kappa and du_dt is not None):
                self.delta = st.trust_shrink * max(min(self.delta, step_inf), 1e-12)
            converged = not elastic and small
        self.first_kappa = False
        return converged


def _prepare(scenario: Scenario, schedule: ArrayLike, power_w: ArrayLike,
             provider: GainProvider, init_trajectory_m: ArrayLike,
             settings: TrajectorySettings) -> tuple[_Problem, np.ndarray, np.ndarray, Eval]:
    """Validate the inputs; returns the problem, the powers (N, K), the trajectory (N, 3)
    and the true values there."""
    sch, p, traj = check_inputs(scenario, schedule, power_w, init_trajectory_m)
    fixed = settings.fixed_altitude_m
    if fixed is not None:
        if abs(scenario.t0_m[2] - fixed) > 1e-9 or abs(scenario.tF_m[2] - fixed) > 1e-9:
            raise ValueError(f"fixed_altitude_m: {fixed} differs from the start/end altitudes "
                             f"{scenario.t0_m[2]}, {scenario.tF_m[2]}")
        if np.max(np.abs(traj[:, 2] - fixed)) > 1e-6:
            raise ValueError(f"fixed_altitude_m: the input trajectory is not at {fixed} m")
        traj = traj.copy()
        traj[:, 2] = fixed
    joint = settings.optimize_power
    if joint and np.max(np.sum(p, axis=1)) > scenario.p_peak_w * (1 + 1e-9):
        raise ValueError(f"power_w: a slot's total power {np.max(np.sum(p, axis=1)):.4g} W "
                         f"exceeds p_peak_w = {scenario.p_peak_w:.4g} W (C4); optimize_power "
                         "needs a feasible start")
    terms = build_terms(sch, p, include_zero=joint)
    joint = joint and len(terms.pair_slot) > 0      # nothing to optimize when all idle
    p_pos = p[p > 0]
    pb = _Problem(scenario, terms, terms.role_groups(), provider, settings, joint,
                  settings.comm_weight if joint else 0.0,
                  float(np.mean(p_pos)) if p_pos.size else scenario.noise_w)
    cur = pb.evaluate(traj, terms.power_vector(p))
    if not cur.valid:
        raise ValueError("init_trajectory_m: the provider gives a non-positive or non-finite "
                         "inverse gain on the input trajectory")
    if not pb.flyable(traj):
        viol = flight_violation(scenario, traj, fixed)
        raise ValueError(f"init_trajectory_m: violates the flight constraints C10-C14: {viol}")
    return pb, p, traj, cur


def solve_trajectory(scenario: Scenario, schedule: ArrayLike, power_w: ArrayLike,
                     provider: GainProvider, init_trajectory_m: ArrayLike,
                     settings: TrajectorySettings | None = None) -> TrajectoryResult:
    """Subproblem 2: trajectory for a fixed schedule (and fixed or joint powers).

    Parameters
    ----------
    scenario : the scenario.
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user] per slot; [-1, -1] idle
        (or a ``schedule.Schedule``).
    power_w : array (N, K), transmit powers (W): fixed, or the start of ``optimize_power``.
    provider : a ``gains.GainProvider`` (exact, surrogate or perfect-CSI gains).
    init_trajectory_m : array (N, 3), a flyable trajectory (C9-C14) (m).
    settings : TrajectorySettings.

    Returns
    -------
    TrajectoryResult. ``trajectory_m`` is the best accepted iterate: it satisfies
    C10-C14, and C5 at the provider's values whenever ``status == "solved"``.

    Raises
    ------
    ValueError on malformed inputs, or when ``fixed_altitude_m`` disagrees with the
    endpoints or the input trajectory.
    """
    settings = settings or TrajectorySettings()
    t_start = time.perf_counter()
    pb, p, traj, cur = _prepare(scenario, schedule, power_w, provider, init_trajectory_m,
                                settings)
    init_fly = cur.fly_w
    loop = _Loop(pb, traj, cur, settings.trust_radius_m, np.zeros(pb.terms.n_ev),
                 first_kappa=settings.curvature)
    if scenario.N >= 3:
        if settings.curvature and FORMULATION_CLASSES[settings.formulation].uses_gradients \
                and pb.terms.n_ev:
            loop.kappa = probe_curvature(scenario, pb.terms, pb.groups, provider, traj, cur.u,
                                         settings.curvature_probe_m)
        loop.run()
    else:
        loop.message = "N = 2: the trajectory is fixed by its endpoints"
    traj, cur, status, message = loop.traj, loop.cur, loop.status, loop.message
    if status == vocab.SOLVED and cur.shortfall > settings.rate_tol_bps_hz:
        status = vocab.INFEASIBLE
        message = (f"C5 shortfall {cur.shortfall:.3g} bit/s/Hz remains at the provider's "
                   f"values ({message})")
    v = flight.segment_velocities_mps(scenario, traj)
    return TrajectoryResult(
        trajectory_m=traj, velocity_mps=np.vstack([v, v[-1:]]),
        fly_power_w=float(flight.average_power(scenario, traj)),
        rates_bps_hz=rates_table(scenario, pb.terms, cur), avg_rates_bps_hz=cur.avg.copy(),
        rate_shortfall_bps_hz=float(cur.shortfall), status=status, message=message,
        history=loop.history, wall_time_s=time.perf_counter() - t_start,
        init_fly_power_w=init_fly,
        power_w=(pb.terms.power_matrix(cur.pv, scenario.N, scenario.K) if pb.joint
                 else p.copy()),
        comm_power_w=float(cur.comm_w),
        bigm=_bigm_summary(loop.bigm_returned, loop.bigm_last))
