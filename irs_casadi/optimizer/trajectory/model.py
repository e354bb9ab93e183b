"""The SP2 Opti model: built once per call, re-solved with new parameters in the SCA.

Assembles the flight variables and C9-C14 (``flight_constraints``), the flight power
majorizer (``majorizer``), the formulation's model of u (``formulations``), the
epigraph of the non-SIC user's max(u^nsic, u^sic), the rate rows (``rates``) and C5
with an elastic shortfall, as MX matrix expressions over all slots; solved by IPOPT
(MUMPS) through ``irs_casadi.ipopt``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from irs_casadi.system import Scenario, flight

from .. import ipopt
from ..flight_constraints import add_flight_constraints
from .formulations import FORMULATION_CLASSES
from .majorizer import FlightPowerModel
from .rates import RateRows
from .settings import TrajectorySettings
from .terms import Eval, Terms, selection

if TYPE_CHECKING:
    from ..gains import GainProvider


class SP2Model:
    """One Opti model of subproblem 2.

    Parameters
    ----------
    scenario, terms, groups : the problem (``terms``). provider : the gain provider.
    settings : TrajectorySettings.
    bigm_box_m : per-evaluation big-M bounds (``GainModel.rebuild_box``) or None.
    p_unit_w : power unit of the joint-power variables (W).
    joint : optimize the powers too.
    """

    def __init__(self, scenario: Scenario, terms: Terms, groups: dict[str, np.ndarray],
                 provider: GainProvider, settings: TrajectorySettings,
                 bigm_box_m: tuple[np.ndarray, np.ndarray] | None = None,
                 p_unit_w: float = 1.0, joint: bool = False) -> None:
        self.scenario, self.terms, self.settings = scenario, terms, settings
        self.p_unit, self.joint = float(p_unit_w), joint
        n, k = scenario.N, scenario.K
        p_scale = float(flight.horizontal_power_w(scenario.uav, 0.0, "full"))
        opti = self.opti = ca.Opti()
        self.flight = add_flight_constraints(opti, scenario,
                                             fixed_altitude_m=settings.fixed_altitude_m,
                                             velocity_variables=settings.velocity_variables)
        self.power = FlightPowerModel(opti, scenario, self.flight.velocities,
                                      majorize=settings.flight_majorize,
                                      smoothing_mps=settings.speed_smoothing_mps)
        self.gain = FORMULATION_CLASSES[settings.formulation](
            opti, scenario, terms, groups, provider, settings, self.flight.positions,
            bigm_box_m)
        u_til = self.gain.u_til
        ni = len(terms.i_ev_nsic)
        self.omega = None
        if ni:
            # epigraph of the non-SIC user's max(u^nsic, u^sic), normalized by u_j
            self.omega = opti.variable(1, ni)
            self.rho_n = opti.parameter(1, ni)
            self.rho_s = opti.parameter(1, ni)
            opti.subject_to(self.omega >= self.rho_n * u_til[:, terms.i_ev_nsic.tolist()])
            opti.subject_to(self.omega >= self.rho_s * u_til[:, terms.i_ev_sic.tolist()])
        self.rates = RateRows(opti, scenario, terms, u_til, self.gain.u_lin, self.omega,
                              joint=joint, p_unit_w=self.p_unit)
        tot = ca.MX.zeros(k, 1)
        if self.rates.r_d is not None:
            tot = tot + ca.mtimes(selection(terms.d_user, k), self.rates.r_d.T)
        if self.rates.r_i is not None:
            tot = tot + ca.mtimes(selection(terms.i_user, k), self.rates.r_i.T)
        self.s = opti.variable(k, 1)
        self.s_ub = opti.parameter(k, 1)
        opti.subject_to(opti.bounded(0, self.s, self.s_ub))
        opti.subject_to(tot / n + self.s >= ca.DM(scenario.rmin))                  # C5
        self.w_pen = opti.parameter()
        self.merit = self.power.fly_sum / (n - 1) + self.w_pen * ca.sum1(self.s)
        if joint:
            self.merit = self.merit + (settings.comm_weight * self.p_unit / n) \
                * ca.sum2(self.rates.xp)
        opti.minimize((n - 1) / p_scale * (self.merit + self.gain.penalty))
        self._hess: ca.Function | None = None
        self._attach_solver(warm=False)
        self.solved_once = False
        self.last_sol: tuple[Any, Any] | None = None

    def _attach_solver(self, warm: bool) -> None:
        st = self.settings
        extra: dict[str, Any] = {"constr_viol_tol": 1e-8, "acceptable_tol": 1e-4,
                                 "acceptable_iter": 5}
        # inertia correction (not a tolerance): the Hessian perturbation decays 10x per
        # iteration (IPOPT's default 3x); the first SP2 solve spends most of its
        # iterations regularized (docs/performance.md, "SP2 IPOPT iterations")
        extra.update({"perturb_dec_fact": 0.1})
        # iterative refinement only when IPOPT's residual test asks for it (default: at
        # least one step per linear solve; residual_ratio_max unchanged): the same
        # iterates, 7-13 % of a whole run at N = 1000 and 4000 (docs/performance.md,
        # "Session 7")
        extra["min_refinement_steps"] = 0
        if st.linear_solver == "mumps":
            extra["mumps_pivot_order"] = 2       # AMF: fastest ordering measured here
            # MUMPS's pivot threshold (not a convergence tolerance; IPOPT raises it up
            # to mumps_pivtolmax when a solve is inaccurate): at IPOPT's 1e-6, late
            # iterations of large models (N = 4000) delay so many pivots that the factor
            # grows 14x and one IPOPT iteration takes minutes instead of 0.2 s
            # (docs/performance.md, "Growth with N (fourth attempt)")
            extra["mumps_pivtol"] = 1e-8
        extra.update(dict(st.ipopt_options))
        opts = st.options(warm=warm, extra=extra)
        if st.sign_corrected_hessian and self._hess is None:
            self._hess = ipopt.sign_corrected_hessian(self.opti)
        ipopt.use_ipopt(self.opti, opts, expand=bool(st.expand),
                        plugin={"error_on_fail": False},
                        hess_lag=self._hess if st.sign_corrected_hessian else None)
        self.warm = warm

    def set_point(self, traj: np.ndarray, ev: Eval, du_dt: np.ndarray | None,
                  kappa: np.ndarray | None, delta_m: float, elastic: bool,
                  w_pen: float) -> None:
        """Linearize at ``traj`` (true values ``ev``, gradient ``du_dt`` (E, 3), secant
        curvature ``kappa`` (E,) of u per m^2), trust radius ``delta_m`` (m); C5 elastic
        with weight ``w_pen`` (W per bit/s/Hz) or hard."""
        opti, terms, sc = self.opti, self.terms, self.scenario
        self.flight.set_bounds(opti, *self.flight.trust_bounds(sc, traj, delta_m))
        self.gain.set_point(traj, ev.u, du_dt, kappa)
        if len(terms.i_ev_nsic):
            un, us = ev.u[terms.i_ev_nsic], ev.u[terms.i_ev_sic]
            ui = np.maximum(un, us)
            opti.set_value(self.rho_n, (un / ui)[None, :])
            opti.set_value(self.rho_s, (us / ui)[None, :])
        self.rates.set_point(ev)
        self.flight.set_initial(opti, sc, traj)
        self.power.set_point(traj)
        opti.set_value(self.s_ub, np.full((sc.K, 1), 1e6 if elastic else 0.0))
        opti.set_value(self.w_pen, w_pen)
        short = np.maximum(sc.rmin - ev.avg, 0.0)
        opti.set_initial(self.s, short[:, None] if elastic else np.zeros((sc.K, 1)))
        if self.omega is not None:
            opti.set_initial(self.omega, np.ones((1, len(terms.i_ev_nsic))))

    def solve(self, warm: bool = False) -> dict[str, Any]:
        """One IPOPT solve; the candidate is read from the last iterate even on failure
        (reported as not ok). ``warm`` (with ``settings.warm_start_steady``): start from
        the last successful solve's primal and dual values with IPOPT's warm-start
        options; otherwise cold."""
        opti, st = self.opti, self.settings
        if st.warm_start:
            if self.solved_once and not self.warm:
                self._attach_solver(warm=True)
        elif st.warm_start_steady:
            warm = warm and self.last_sol is not None
            if warm != self.warm:
                self._attach_solver(warm=warm)
            if warm:
                opti.set_initial(opti.x, self.last_sol[0])
                opti.set_initial(opti.lam_g, self.last_sol[1])
        res = ipopt.solve_opti(opti)
        sol = res.last
        out: dict[str, Any] = {"ipopt_status": res.status, "ipopt_iterations": res.iterations,
                               "ipopt_wall_time_s": res.wall_time_s, "ok": res.ok,
                               "warm": bool(self.warm)}
        out["trajectory_m"] = self.flight.trajectory(self.scenario, sol.value(self.flight.x))
        out["model_merit_w"] = float(sol.value(self.merit))
        if self.joint:
            out["pv"] = self.p_unit * np.maximum(
                np.atleast_1d(np.asarray(sol.value(self.rates.xp), dtype=float)).reshape(-1),
                0.0)
        out["model_shortfall_bps_hz"] = float(np.sum(sol.value(self.s)))
        out.update(self.gain.read_solution(sol))
        if st.warm_start and res.ok:
            opti.set_initial(opti.lam_g, sol.value(opti.lam_g))
            self.solved_once = True
        if st.warm_start_steady:
            self.last_sol = (sol.value(opti.x), sol.value(opti.lam_g)) if res.ok else None
        return out
