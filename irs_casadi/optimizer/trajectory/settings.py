"""Settings and result of subproblem 2 (``TrajectorySettings``, ``TrajectoryResult``)."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from irs_casadi.common import validation
from irs_casadi.common import vocabulary as vocab

from ..ipopt import IpoptSettings

#: SP2 formulations (``formulations.FORMULATION_CLASSES`` implements each one).
FORMULATIONS = vocab.FORMULATIONS
STATUSES = (vocab.SOLVED, vocab.SOLVER_FAILURE, vocab.INFEASIBLE)


# ---------------------------------------------------------------------- settings
@dataclass(frozen=True)
class TrajectorySettings(IpoptSettings):
    """Settings of subproblem 2 (Algorithm 2).

    Attributes
    ----------
    formulation : "affine" (trust-region SCA on the provider's affine model of u) or
        "bigm" (the paper's big-M model of the ReLU network; small N only).
    max_sca_iter : I_2,max, SCA iterations (IPOPT solves) per call.
    tol : epsilon_2: stop (C5 holding) when the model predicts a decrease of the flight
        power of at most tol relative, or a full step inside the trust region changes it
        by at most tol relative.
    trust_radius_m : initial trust radius Delta of |t - t_j|_inf (m).
    trust_radius_min_m, trust_radius_max_m : limits of Delta (m); below the minimum
        the loop stops.
    trust_expand, trust_shrink : factors applied to Delta after a good full step and
        after a rejected step (of the step length actually taken).
    backtrack : step fractions alpha tried along t_j + alpha (t - t_j), decreasing.
    fixed_altitude_m : None, or the altitude (m) every slot flies at (baseline CFA);
        the start and end points must be at that altitude.
    rate_tol_bps_hz : C5 is met when the total shortfall is at most this.
    rate_penalty_w : weight (W per bit/s/Hz) of the elastic C5 shortfall while C5 is
        violated.
    bigm_rho : weight (W of average power per indicator) of the linearized penalty
        sum a (1 - a) of the big-M formulation (the final weight).
    bigm_rho_start : None (the paper: weight ``bigm_rho`` in every iteration), or the
        weight of the first SCA iteration, multiplied by ``bigm_rho_growth`` per
        iteration up to ``bigm_rho`` (continuation: relaxed indicators first, binary at
        the end).
    bigm_rho_growth : factor of the continuation (>= 1).
    bigm_bounds : big-M constants from interval bounds over the flight box ("box",
        PAPER-NOTES 10; one model per call) or over each slot's trust region within the
        box ("trust": most neurons are then provably on or off and get no indicator;
        the model is rebuilt every SCA iteration).
    speed_smoothing_mps : delta of sqrt(v_x^2 + v_y^2 + delta^2) in the model (m/s).
    curvature : add the secant curvature term 0.5 kappa |t - t_j|^2 (kappa >= 0, from
        the affine model's error at the last candidate) to the affine model of u
        ("affine" only); keeps each model convex and makes full steps acceptable where
        u = 1/f bends upward. The first estimate is a radial second difference of
        step ``curvature_probe_m`` (m).
    flight_majorize : model the flight power by its convex majorizer
        B(|v_h|) + I(d_j . v_h) (induced term at the projection of v_h on the current
        direction d_j; tight at t_j), so each SCA model is convex (default); False
        uses the exact, nonconvex P_h(|v_h|).
    expand : expand the MX model to SX before solving (default False: the MX matrix
        model builds faster and evaluates fast enough; never with "bigm", whose network
        would blow up in SX, CASADI-NOTES).
    warm_start : warm-start IPOPT re-solves (dual values, small mu_init). Off by default:
        each re-solve starts at the centre of a new trust region, and the measured
        warm re-solves took more iterations than cold ones.
    warm_start_steady : warm-start (primal and dual values of the last solve,
        ``ipopt.WARM_START_OPTIONS``) only the re-solves that follow a full accepted step
        whose trust region did not grow (the new model is centred at the last solution
        in a region no larger); the others start cold. On by default: the default run's
        SP2 IPOPT iterations 416 -> 275 with the total unchanged to 1e-5 W
        (docs/performance.md). Ignored when ``warm_start`` is on.
    optimize_power : also optimize the transmit powers of the fixed schedule (C3, C4,
        C5 with concave rate bounds in (t, p)); the objective adds ``comm_weight`` times
        the average communication power (the paper's P_comm term). Off by default (the
        paper's subproblem 2 fixes the powers). Either formulation.
    comm_weight : weight of the communication power in the joint objective.
    velocity_variables : keep the velocities as variables tied to the positions by C9
        (default; False substitutes v = diff(t)/tau, which IPOPT handled badly).
    sign_corrected_hessian : give IPOPT the Hessian of the Lagrangian with the
        multipliers of one-sided inequalities given their dual-feasible sign
        (``ipopt.sign_corrected_hessian``; equal to the exact Hessian at every KKT
        point, so tolerances and stopping tests are unchanged). On by default: the
        default run's SP2 IPOPT iterations 275 -> 193, the first solve 121 -> 39
        (docs/performance.md); False gives IPOPT the exact Hessian.
    ipopt_max_iter, ipopt_tol, linear_solver, hsllib : IPOPT settings of each solve
        (``ipopt.IpoptSettings``; defaults 300 and 1e-6).
    ipopt_options : extra IPOPT options, a mapping or (name, value) pairs (stored as a
        sorted tuple of pairs).
    """

    formulation: str = vocab.FORMULATION_AFFINE
    max_sca_iter: int = 10
    tol: float = 1e-4
    trust_radius_m: float = 50.0
    trust_radius_min_m: float = 1e-2
    trust_radius_max_m: float = 1000.0
    trust_expand: float = 2.0
    trust_shrink: float = 0.25
    backtrack: tuple[float, ...] = (1.0, 0.5, 0.25)
    fixed_altitude_m: float | None = None
    rate_tol_bps_hz: float = 1e-6
    rate_penalty_w: float = 1e4
    bigm_rho: float = 100.0
    bigm_rho_start: float | None = 0.01
    bigm_rho_growth: float = 10.0
    bigm_bounds: str = "box"
    speed_smoothing_mps: float = 1e-3
    curvature: bool = True
    curvature_probe_m: float = 10.0
    flight_majorize: bool = True
    velocity_variables: bool = True
    optimize_power: bool = False
    comm_weight: float = 1.0
    expand: bool = False
    warm_start: bool = False
    warm_start_steady: bool = True
    sign_corrected_hessian: bool = True
    ipopt_max_iter: int = 300
    ipopt_options: Any = field(default=())

    def __post_init__(self) -> None:
        super().__post_init__()
        set_ = object.__setattr__
        if self.bigm_bounds not in ("box", "trust"):
            raise ValueError(f"bigm_bounds: must be 'box' or 'trust', got {self.bigm_bounds!r}")
        if self.formulation not in FORMULATIONS:
            raise ValueError(f"formulation: must be one of {FORMULATIONS}, "
                             f"got {self.formulation!r}")
        set_(self, "max_sca_iter", validation.integer("max_sca_iter", self.max_sca_iter))
        for name in ("tol", "trust_radius_m", "trust_radius_min_m", "trust_radius_max_m",
                     "rate_tol_bps_hz", "rate_penalty_w", "bigm_rho", "bigm_rho_growth",
                     "curvature_probe_m", "trust_expand", "trust_shrink",
                     "speed_smoothing_mps", "comm_weight"):
            set_(self, name, validation.positive(name, getattr(self, name)))
        if not self.trust_radius_min_m <= self.trust_radius_m <= self.trust_radius_max_m:
            raise ValueError(f"trust_radius_m: must lie in [trust_radius_min_m, "
                             f"trust_radius_max_m] = [{self.trust_radius_min_m}, "
                             f"{self.trust_radius_max_m}], got {self.trust_radius_m}")
        if self.bigm_rho_growth < 1.0:
            raise ValueError(f"bigm_rho_growth: must be >= 1, got {self.bigm_rho_growth!r}")
        if not (math.isfinite(self.trust_expand) and self.trust_expand >= 1.0):
            raise ValueError(f"trust_expand: must be >= 1, got {self.trust_expand!r}")
        if not (math.isfinite(self.trust_shrink) and 0.0 < self.trust_shrink < 1.0):
            raise ValueError(f"trust_shrink: must lie in (0, 1), got {self.trust_shrink!r}")
        try:
            bt = tuple(float(a) for a in self.backtrack)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"backtrack: expected step fractions, got {self.backtrack!r}") \
                from exc
        if (not bt or bt[0] != 1.0 or any(not 0.0 < a <= 1.0 for a in bt)
                or any(b >= a for a, b in itertools.pairwise(bt))):
            raise ValueError(f"backtrack: must start at 1.0 and decrease within (0, 1], "
                             f"got {self.backtrack!r}")
        set_(self, "backtrack", bt)
        if self.bigm_rho_start is not None:
            v = self.bigm_rho_start
            if not (validation.is_number(v) and math.isfinite(float(v))
                    and 0 < float(v) <= self.bigm_rho):
                raise ValueError(f"bigm_rho_start: expected None or a number in (0, bigm_rho], "
                                 f"got {v!r}")
            set_(self, "bigm_rho_start", float(v))
        if self.fixed_altitude_m is not None:
            v = self.fixed_altitude_m
            if not (validation.is_number(v) and math.isfinite(float(v))):
                raise ValueError(f"fixed_altitude_m: expected None or a finite number, got {v!r}")
            set_(self, "fixed_altitude_m", float(v))
        set_(self, "expand", validation.flag("expand", self.expand))
        if self.expand and self.formulation == vocab.FORMULATION_BIGM:
            raise ValueError("expand: must be false with formulation 'bigm' (CASADI-NOTES)")
        for name in ("flight_majorize", "curvature", "warm_start", "warm_start_steady",
                     "velocity_variables", "optimize_power", "sign_corrected_hessian"):
            set_(self, name, validation.flag(name, getattr(self, name)))
        opts = self.ipopt_options
        try:
            items = opts.items() if hasattr(opts, "items") else tuple(opts)
            pairs = tuple(sorted((str(k), v) for k, v in items))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"ipopt_options: expected a mapping or (name, value) pairs, "
                             f"got {opts!r}") from exc
        set_(self, "ipopt_options", pairs)


# ---------------------------------------------------------------------- result
@dataclass
class TrajectoryResult:
    """Outcome of subproblem 2.

    Attributes
    ----------
    trajectory_m : (N, 3) positions (m), the best accepted iterate.
    velocity_mps : (N, 3) velocities (m/s); row n < N-1 is (t[n+1] - t[n]) / tau, the
        last row repeats row N-2 (never counted in power).
    fly_power_w : ``flight.average_power`` of ``trajectory_m`` (W).
    rates_bps_hz : (N, K) per-slot outage-guaranteed rates at ``trajectory_m`` for the
        fixed powers, from the provider's true values (bit/s/Hz).
    avg_rates_bps_hz : (K,) (1/N) sum_n rates.
    rate_shortfall_bps_hz : total C5 shortfall sum_k max(0, R_min,k - avg rate_k).
    status : "solved" | "solver_failure" | "infeasible".
    message : human-readable reason.
    history : one dict per SCA iteration (IPOPT solve).
    wall_time_s : wall time of the call (s).
    init_fly_power_w : flight power of the input trajectory (W).
    power_w : (N, K) transmit powers (W): the input, or the optimized ones with
        ``optimize_power``.
    comm_power_w : (1/N) sum of ``power_w`` (W).
    bigm : for formulation "bigm", about the last IPOPT solve: ``rho``, number of
        indicators and of neurons fixed by their bounds, ``fractional_fraction`` (share
        with min(a, 1 - a) > 1e-6), ``indicators_binary``, ``max_fractionality``,
        ``max_model_error`` / ``max_model_rel_error`` (max
        |network value in the model - true forward pass| at the model's solution), and
        ``returned_is_model_solution`` (the returned trajectory is that solution); else
        None.
    """

    trajectory_m: np.ndarray
    velocity_mps: np.ndarray
    fly_power_w: float
    rates_bps_hz: np.ndarray
    avg_rates_bps_hz: np.ndarray
    rate_shortfall_bps_hz: float
    status: str
    message: str
    history: list[dict[str, Any]]
    wall_time_s: float
    init_fly_power_w: float
    power_w: np.ndarray
    comm_power_w: float
    bigm: dict[str, Any] | None = None

    @property
    def sca_iterations(self) -> int:
        """Number of SCA iterations (IPOPT solves)."""
        return len(self.history)
