"""The SCA of subproblem 1 (Algorithm 1) on the paper's ``sub_1_final``.

Relaxed s in [0, 1] (C1b), C2, the big-M rows C17-C20 for p~ = s p, C3, C4, C5 with
the perspective rates (``noma.RateModel.perspective_rate_bps_hz``), the penalty
zeta (s - s^2) upper-bounded by its tangent (``s_up``, sign corrected) and the
non-SIC rate's subtracted concave term by its tangent (``r_up``, derived by CasADi AD:
``noma.RateModel.tangent_upper_bound``). Started at a feasible binary allocation (so
the SCA, a majorization-minimization, cannot end above it); one model per column
structure (``solver.MODEL_CACHE``), re-solved with the linearization points as
parameters. Warm starts within one call; across calls only through the explicit
``warm_duals`` of a previous result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Schedule

from .. import ipopt
from . import solver
from .dual import DualSolution
from .power import PowerSolution
from .problem import UNIT_RATES, Problem
from .settings import SchedulingSettings

P_REGULARIZATION = 1e-2     # weight of sum(p) in the SCA objective, relative to eta


def sparse_ones(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray) -> ca.DM:
    """Constant sparse (nrow, ncol) matrix with ones at (rows, cols)."""
    sp = ca.Sparsity.triplet(nrow, ncol, np.asarray(rows, dtype=int).tolist(),
                             np.asarray(cols, dtype=int).tolist())
    return ca.DM(sp, 1.0)


class ScaModel:
    """The relaxed, convexified problem ``sub_1_final`` over a set of columns.

    A column is one (slot, option) pair; every quantity is a vector over columns
    (``ncol``) or over the NOMA columns (``nn``), and per-slot / per-user sums are
    sparse constant matrices times those vectors (no per-slot Python loop).
    Powers are in units of P_u. Variables: s (C1b), y1 = p~ of the SIC-or-OMA user,
    y2 = p~ of the non-SIC user, p (N K) the user powers of C17-C20.
    """

    def __init__(self, N: int, K: int, col_slot: np.ndarray, col_u1: np.ndarray,
                 col_u2: np.ndarray, active: np.ndarray, settings: SchedulingSettings) -> None:
        ncol = col_slot.size
        nidx = np.flatnonzero(col_u2 >= 0)
        nn = nidx.size
        self.ncol, self.nn, self.nidx = ncol, nn, nidx
        delta = settings.perspective_guard
        opti = ca.Opti()
        s = opti.variable(ncol)
        y1 = opti.variable(ncol)
        p = opti.variable(N * K)
        self.s, self.y1, self.p = s, y1, p
        self.a = opti.parameter(ncol)
        self.s_lin = opti.parameter(ncol)
        self.xp = opti.parameter()
        self.zeta = opti.parameter()
        self.eta = opti.parameter()
        self.rmin = opti.parameter(active.size)
        sg = s + delta
        r_prim = UNIT_RATES.perspective_rate_bps_hz(y1, sg, self.a)     # R~SIC, R~OMA
        S_slot = sparse_ones(N, ncol, col_slot, np.arange(ncol))
        G1 = sparse_ones(ncol, N * K, np.arange(ncol), col_slot * K + col_u1)
        U1 = sparse_ones(active.size, ncol, np.searchsorted(active, col_u1), np.arange(ncol))
        user_rate = ca.mtimes(U1, r_prim)
        power_sum = ca.mtimes(S_slot, y1)
        total = ca.sum1(y1)
        self.y2 = None
        if nn:
            y2 = opti.variable(nn)
            self.y2 = y2
            self.b = opti.parameter(nn)
            self.y1_lin = opti.parameter(nn)
            sgn = sg[nidx.tolist()]
            y1n = y1[nidx.tolist()]
            sn = s[nidx.tolist()]
            r_one = UNIT_RATES.perspective_rate_bps_hz(y1n + y2, sgn, self.b)    # R~I
            # r_up: tangent of the concave R~II at the last point (an upper bound)
            r_two_up = UNIT_RATES.tangent_upper_bound(
                sgn, y1n, self.b, self.s_lin[nidx.tolist()] + delta, self.y1_lin)
            U2 = sparse_ones(active.size, nn, np.searchsorted(active, col_u2[nidx]),
                             np.arange(nn))
            user_rate = user_rate + ca.mtimes(U2, r_one - r_two_up)
            power_sum = power_sum + ca.mtimes(sparse_ones(N, nn, col_slot[nidx],
                                                          np.arange(nn)), y2)
            total = total + ca.sum1(y2)
            G2 = sparse_ones(nn, N * K, np.arange(nn), col_slot[nidx] * K + col_u2[nidx])
            p2sel = ca.mtimes(G2, p)
            opti.subject_to(y2 <= p2sel)                                  # C17
            opti.subject_to(y2 <= sn * self.xp)                           # C18
            opti.subject_to(y2 >= 0)                                      # C19, C3~
            opti.subject_to(y2 >= p2sel - (1.0 - sn) * self.xp)           # C20
        p1sel = ca.mtimes(G1, p)
        opti.subject_to(opti.bounded(0.0, s, 1.0))                        # C1b
        opti.subject_to(ca.mtimes(S_slot, s) <= 1.0)                      # C2
        opti.subject_to(opti.bounded(0.0, p, self.xp))                    # C3
        opti.subject_to(y1 <= p1sel)                                      # C17
        opti.subject_to(y1 <= s * self.xp)                                # C18
        opti.subject_to(y1 >= 0)                                          # C19, C3~
        opti.subject_to(y1 >= p1sel - (1.0 - s) * self.xp)                # C20
        opti.subject_to(power_sum <= self.xp)                             # C4~
        opti.subject_to(user_rate / N >= self.rmin)                       # C5~~
        # s_up: s - s^2 <= s - s_l^2 - 2 s_l (s - s_l)  (tangent of the concave -s^2)
        pen_up = ca.sum1(s - self.s_lin**2 - 2.0 * self.s_lin * (s - self.s_lin))
        self.comm = total / N
        # + eps sum(p): without it a p whose columns are all unused floats freely in
        # [max p~, xp] with almost no barrier curvature, and IPOPT's KKT matrix turns
        # singular (steps of 1e60, Restoration_Failed). It makes p = max over the user's
        # columns of p~, which at a binary point is the served power, so the optimum
        # is unchanged (objective scaled by 1 + eps/eta).
        reg = P_REGULARIZATION * self.eta * ca.sum1(p)
        self.objective = (self.eta * total + self.zeta * pen_up + reg) / N
        opti.minimize(self.objective)
        self.settings = settings
        self.opti = opti
        self.attach(step_rules=True)

    def attach(self, step_rules: bool) -> None:
        """Attach IPOPT: with ``solver.SCA_STEP_OPTIONS`` (the default) or, for the retry
        of a failed subproblem, with IPOPT's own step rules."""
        solver.attach(self.opti, self.settings, warm=self.settings.warm_start,
                      extra=solver.SCA_STEP_OPTIONS if step_rules else None)

    def solve(self) -> tuple[ipopt.SolveOutcome, str | None]:
        """One SCA subproblem: (the IPOPT outcome, the status of a failed first attempt
        or None).

        Every subproblem contains the previous iterate, which is feasible (the first:
        the heuristic's allocation; majorization-minimization), so a failure is IPOPT's,
        not the subproblem's: measured, the adaptive step rules of ``SCA_STEP_OPTIONS``
        stopped at "Infeasible_Problem_Detected" from a feasible start on one machine
        (the same commit converged on another; tests/test_phase1.py,
        docs/performance.md). A failed solve is retried once from the same initial
        values with IPOPT's default step rules; a failure of the retry too is reported
        (never hidden)."""
        out = solver.solve(self.opti)
        if out.ok:
            return out, None
        self.attach(step_rules=False)
        try:
            retry = solver.solve(self.opti)
        finally:
            self.attach(step_rules=True)
        return retry, out.status


def keep_mask(prob: Problem, dual: DualSolution, settings: SchedulingSettings,
              init_choice: np.ndarray) -> np.ndarray:
    """Options kept per slot in the SCA model (see ``max_options_per_slot``, ``prune_margin``)."""
    keep = np.ones((prob.N, prob.n_opt), dtype=bool)
    lagr = dual.lagr
    if settings.prune_margin is not None:
        pbar = max(float((dual.pi * dual.power).sum(axis=1).mean()), 1e-300)
        best = np.minimum(lagr.min(axis=1, keepdims=True), 0.0)
        keep &= lagr <= best + settings.prune_margin * pbar
    limit = settings.max_options_per_slot
    if limit is not None and limit < prob.n_opt:
        order = np.argsort(lagr, axis=1, kind="stable")[:, :limit]
        top = np.zeros_like(keep)
        np.put_along_axis(top, order, True, axis=1)
        keep &= top
    on = init_choice >= 0
    keep[np.flatnonzero(on), init_choice[on]] = True      # the starting point's columns
    return keep


def initial_point(prob: Problem, init: PowerSolution, init_choice: np.ndarray,
                  col_slot: np.ndarray, col_opt: np.ndarray,
                  p_unit: float) -> tuple[np.ndarray, ...]:
    """(s, y1, y2, p) of a binary allocation on the columns (units of p_unit)."""
    u1, u2 = prob.opt_u1[col_opt], prob.opt_u2[col_opt]
    s0 = (init_choice[col_slot] == col_opt).astype(float)
    pw = init.power_w / p_unit
    y1 = s0 * pw[col_slot, u1]
    y2 = s0 * np.where(u2 >= 0, pw[col_slot, np.maximum(u2, 0)], 0.0)
    return s0, y1, y2, pw.reshape(-1).copy()


@dataclass
class ScaRun:
    """Outcome of :func:`run_sca` (powers in units of p_unit)."""

    status: str
    message: str
    history: list[dict[str, Any]]
    s: np.ndarray                 # final s over the columns
    col_slot: np.ndarray
    col_opt: np.ndarray
    relaxed_comm: float           # relaxed communication power
    duals: tuple[tuple, np.ndarray] | None = field(default=None)   # (key, lam_g)


def _model(prob: Problem, settings: SchedulingSettings, col_slot: np.ndarray,
           col_opt: np.ndarray) -> tuple[tuple, ScaModel]:
    """The cached SCA model of this column structure and its key."""
    N, K = prob.N, prob.K
    active = np.flatnonzero(prob.rmin > 0)
    key = ("sca", N, K, col_slot.tobytes(), col_opt.tobytes(), prob.opt_u1.tobytes(),
           prob.opt_u2.tobytes(), settings.perspective_guard, settings.warm_start,
           solver.solver_key(settings))
    model = solver.MODEL_CACHE.get(key, lambda: ScaModel(
        N, K, col_slot, prob.opt_u1[col_opt], prob.opt_u2[col_opt], active, settings))
    return key, model


def run_sca(prob: Problem, init: PowerSolution, dual: DualSolution,
            settings: SchedulingSettings, p_unit: float, timings: dict[str, float],
            warm_duals: tuple[tuple, np.ndarray] | None = None) -> ScaRun:
    """Algorithm 1 on the columns kept from the heuristic, started at ``init`` (binary).

    ``warm_duals``: (key, lam_g) of a previous result; used only when the key equals
    this call's model structure (and ``settings.warm_start``), else the duals start
    at 0 as in a freshly built model.
    """
    N = prob.N
    t = time.perf_counter()
    init_choice = prob.choice(Schedule.from_array(init.schedule, prob.K))
    col_slot, col_opt = np.nonzero(keep_mask(prob, dual, settings, init_choice))
    key, model = _model(prob, settings, col_slot, col_opt)
    timings["sca_build_s"] = time.perf_counter() - t
    opti = model.opti
    nidx = model.nidx
    opti.set_value(model.a, p_unit * prob.gam_a[col_slot, col_opt])
    if model.nn:
        opti.set_value(model.b, p_unit * prob.gam_b[col_slot[nidx], col_opt[nidx]])
    opti.set_value(model.xp, prob.p_peak_w / p_unit)
    opti.set_value(model.zeta, settings.zeta)
    opti.set_value(model.eta, settings.eta)
    opti.set_value(model.rmin, prob.rmin[np.flatnonzero(prob.rmin > 0)])
    # initial point: the heuristic's binary schedule with its exact powers (feasible,
    # so the SCA, a majorization-minimization, can only improve on it). Every initial
    # value, primal and dual, is set here: nothing of a previous call survives.
    s0, y1, y2, p0 = initial_point(prob, init, init_choice, col_slot, col_opt, p_unit)
    s_lin, y_lin = s0, y1[nidx]
    opti.set_initial(model.s, s0)
    opti.set_initial(model.y1, y1)
    opti.set_initial(model.p, p0)
    if model.nn:
        opti.set_initial(model.y2, y2[nidx])
    use_warm = settings.warm_start and warm_duals is not None and warm_duals[0] == key
    opti.set_initial(opti.lam_g, warm_duals[1] if use_warm else 0.0)
    run = ScaRun(vocab.SOLVED, "", [], s0, col_slot, col_opt, float("nan"))
    # Algorithm 1 starts from the initial objective value (binary start: no penalty)
    prev = settings.eta * init.comm_power_w / p_unit
    t_sca = time.perf_counter()
    for it in range(1, settings.max_sca_iter + 1):
        ti = time.perf_counter()
        opti.set_value(model.s_lin, s_lin)
        if model.nn:
            opti.set_value(model.y1_lin, y_lin)
        out, first = model.solve()
        entry = {"iteration": it, "ipopt_status": out.status, "ipopt_iter": out.iterations,
                 "wall_time_s": time.perf_counter() - ti}
        if first is not None:
            entry["retried_after"] = first
        run.history.append(entry)
        if not out.ok:
            run.status = (vocab.INFEASIBLE if out.status in solver.INFEASIBLE_STATUSES
                          else vocab.SOLVER_FAILURE)
            run.message = f"IPOPT: {out.status} in SCA iteration {it}" + (
                "" if first is None else
                f" (retried with IPOPT's default step rules after {first})")
            break
        sol = out.sol
        run.s = np.clip(np.asarray(sol.value(model.s)).reshape(-1), 0.0, 1.0)
        y1v = np.asarray(sol.value(model.y1)).reshape(-1)
        run.relaxed_comm = comm = float(sol.value(model.comm))
        pen = float(np.sum(run.s - run.s**2)) / N
        obj = settings.eta * comm + settings.zeta * pen
        frac = float(np.max(np.minimum(run.s, 1.0 - run.s))) if run.s.size else 0.0
        entry.update({"objective_w": obj * p_unit, "comm_power_w": comm * p_unit,
                      "penalty": pen, "max_frac": frac})
        opti.set_initial(opti.x, sol.value(opti.x))     # next SCA iteration starts here
        if settings.warm_start:
            lam = np.asarray(sol.value(opti.lam_g)).reshape(-1)
            opti.set_initial(opti.lam_g, lam)
            run.duals = (key, lam)
        s_lin = run.s
        y_lin = np.maximum(y1v[nidx], 0.0)
        if abs(obj - prev) <= settings.tol * abs(obj):
            break
        prev = obj
    timings["sca_s"] = time.perf_counter() - t_sca
    return run
