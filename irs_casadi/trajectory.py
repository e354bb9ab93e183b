"""Subproblem 2 (Sec. IV-C, Algorithm 2): 3D trajectory for a fixed schedule and power.

Problem (schedule s and powers p fixed; the communication power is a constant here):

    minimize   (1/(N-1)) sum_{n<N} P_fly(v[n]),   v[n] = (t[n+1] - t[n]) / tau
    subject to t[1] = t0, t[N] = tF (C10, C11), tmin <= t[n] <= tmax (C12),
               ||v[n+1] - v[n]|| <= amax tau (C13), ||v[n]|| <= vmax (C14),
               (1/N) sum_n r_k[n] >= R_min,k for every user k (C5),

with the outage-guaranteed rates at the fixed powers and u = 1/f at the new position:
SIC / OMA user k: r = log2(1 + p_k / (u_k s2)); non-SIC user k' of slot [k, k']:
r = log2(1 + p_k' / (p_k + u s2)), u = max(u_k'^nsic, u_k^sic) (own decoding and
SIC stage I, PAPER-NOTES 5). Only the velocities that move the UAV between positions
count (PAPER-NOTES 8), so the vertical term nets to G (z_F - z_0) / ((N-1) tau).

SCA (Algorithm 2). At the current trajectory t_j each rate is replaced by its tangent
in u at the true u_j (``data_rate_lower_bound``, a global lower bound because the
rate is convex in u), and u by a model of the gain source:

- ``formulation="affine"`` (default): u(t) ~ u_j + du/dt_j (t - t_j)
  + 0.5 kappa_j |t - t_j|^2 from the provider's value and gradient (for a ReLU
  surrogate: its local affine map, exact inside the activation region) plus a secant
  curvature kappa_j >= 0 (``curvature``; u = 1/f bends upward, so a purely affine
  model overestimates the rates), inside the trust region |t - t_j|_inf <= Delta.
- ``formulation="bigm"``: the paper's big-M model of the ReLU network (C23, C26-C33)
  with relaxed indicators and the SCA-linearized penalties C24a/C25a
  (``indicator_upper_bound``) of weight ``bigm_rho``; big-M constants from interval
  arithmetic over the flight box with the user fixed (PAPER-NOTES 10); neurons that
  the bounds prove always on or off get no indicator. Small N only.

Both give convex models: the rate tangents are linear and decreasing in u, the model
of u is convex in t, the non-smooth max of the non-SIC user is an epigraph variable,
and the flight power is the convex majorizer B(|v_h|) + I(nu) with
nu <= d_j . v_h, nu >= delta (``flight_majorize``): blade and parasite power B at the
(smoothed) horizontal speed, the decreasing convex induced term I at the projection of
v_h on the current direction d_j (tight at t_j); this is the paper's slack nu with
C21 linearized (``velocity_lower_bound``), for either ``scenario.flight_model``. The
velocities are variables tied to the positions by C9 (linear equalities), which keeps
the stiff C13 rows well conditioned. Each model is one Opti (built once per call, MX
matrix expressions over all slots, parameters changed with ``set_value``) solved by
IPOPT (MUMPS). Candidates are accepted on the TRUE provider values (network forward
pass or exact gain) and the exact flight power, with backtracking along
t_j + alpha (t - t_j) (the flight constraints are convex, so the segment stays
flyable); the trust radius shrinks after a rejection and grows after a good step.

C5 at the input. If the input trajectory violates C5 at the provider's values (e.g. a
surrogate that differs slightly from the exact gains the powers were designed on),
C5 is made elastic: a per-user shortfall s_k >= 0 enters the objective with weight
``rate_penalty_w`` (W per bit/s/Hz), and a step is accepted when it reduces the total
shortfall (or keeps it and lowers the power). Once the shortfall is zero, C5 is hard
and only feasible, power-reducing steps are accepted, so the returned trajectory is
never worse in flight power than the input unless restoring C5 required it. A
shortfall left at the end gives status "infeasible".
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from irs_casadi import flight, noma
from irs_casadi.network import ReluNetwork, stack_inputs
from irs_casadi.scenario import Scenario

FORMULATIONS = ("affine", "bigm")
STATUSES = ("solved", "solver_failure", "infeasible")
_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_FEAS_TOL = 1e-6          # relative tolerance of the NumPy flight-constraint check
_FRACTIONAL_TOL = 1e-6    # an indicator a is fractional when min(a, 1 - a) > this
_U_LIN_FLOOR = 0.05       # joint powers: the affine model of u / u_j stays above this


# ---------------------------------------------------------------------- settings
@dataclass(frozen=True)
class TrajectorySettings:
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
    optimize_power : also optimize the transmit powers of the fixed schedule (C3, C4,
        C5 with concave rate bounds in (t, p)); the objective adds ``comm_weight`` times
        the average communication power (the paper's P_comm term). Off by default (the
        paper's subproblem 2 fixes the powers). "affine" only.
    comm_weight : weight of the communication power in the joint objective.
    velocity_variables : keep the velocities as variables tied to the positions by C9
        (default; False substitutes v = diff(t)/tau, which IPOPT handled badly).
    linear_solver : IPOPT linear solver ("mumps"; "ma27"/"ma57" need ``hsllib``).
    hsllib : path of a user's HSL library, optional.
    ipopt_max_iter, ipopt_tol : IPOPT max_iter and tol per solve.
    ipopt_options : extra IPOPT options, a mapping or (name, value) pairs (stored as a
        sorted tuple of pairs).
    """

    formulation: str = "affine"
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
    linear_solver: str = "mumps"
    hsllib: str | None = None
    ipopt_max_iter: int = 300
    ipopt_tol: float = 1e-6
    ipopt_options: Any = field(default=())

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.optimize_power and self.formulation != "affine":
            raise ValueError("optimize_power: needs formulation 'affine'")
        if self.bigm_bounds not in ("box", "trust"):
            raise ValueError(f"bigm_bounds: must be 'box' or 'trust', got {self.bigm_bounds!r}")
        if self.formulation not in FORMULATIONS:
            raise ValueError(f"formulation: must be one of {FORMULATIONS}, "
                             f"got {self.formulation!r}")
        for name in ("max_sca_iter", "ipopt_max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {v!r}")
            set_(self, name, int(v))
        for name in ("tol", "trust_radius_m", "trust_radius_min_m", "trust_radius_max_m",
                     "rate_tol_bps_hz", "rate_penalty_w", "bigm_rho", "bigm_rho_growth",
                     "curvature_probe_m", "trust_expand", "trust_shrink",
                     "speed_smoothing_mps", "comm_weight",
                     "ipopt_tol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"{name}: expected a number, got {v!r}")
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {v!r}")
            set_(self, name, float(v))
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
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not (math.isfinite(float(v)) and 0 < float(v) <= self.bigm_rho):
                raise ValueError(f"bigm_rho_start: expected None or a number in (0, bigm_rho], "
                                 f"got {v!r}")
            set_(self, "bigm_rho_start", float(v))
        if self.fixed_altitude_m is not None:
            v = self.fixed_altitude_m
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(float(v)):
                raise ValueError(f"fixed_altitude_m: expected None or a finite number, got {v!r}")
            set_(self, "fixed_altitude_m", float(v))
        if not isinstance(self.expand, (bool, np.bool_)):
            raise ValueError(f"expand: expected true or false, got {self.expand!r}")
        if self.expand and self.formulation == "bigm":
            raise ValueError("expand: must be false with formulation 'bigm' (CASADI-NOTES)")
        for name in ("flight_majorize", "curvature", "warm_start", "velocity_variables",
                     "optimize_power"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name}: expected true or false, got {getattr(self, name)!r}")
            set_(self, name, bool(getattr(self, name)))
        if not isinstance(self.linear_solver, str) or not self.linear_solver:
            raise ValueError(f"linear_solver: expected a name, got {self.linear_solver!r}")
        if self.hsllib is not None and not isinstance(self.hsllib, str):
            raise ValueError(f"hsllib: expected None or a path, got {self.hsllib!r}")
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


# ---------------------------------------------------------------------- rate tangents
def rate_direct_slope(p_w: ArrayLike, u: ArrayLike, noise_w: float) -> np.ndarray:
    """d/du of log2(1 + p / (u s2)) (bit/s/Hz per unit of u = 1/f), NumPy.

    Parameters
    ----------
    p_w : array (B,), powers (W).
    u : array (B,), inverse gains (> 0).
    """
    p = np.asarray(p_w, dtype=float)
    uu = np.asarray(u, dtype=float)
    return -p / (uu * (uu * noise_w + p) * math.log(2.0))


def rate_interfered_slope(p_w: ArrayLike, p_interf_w: ArrayLike, u: ArrayLike,
                          noise_w: float) -> np.ndarray:
    """d/du of log2(1 + p / (p_i + u s2)) (bit/s/Hz per unit of u), NumPy.

    Parameters
    ----------
    p_w, p_interf_w : arrays (B,), the user's and the interferer's powers (W).
    u : array (B,), inverse gains (> 0).
    """
    p = np.asarray(p_w, dtype=float)
    pi = np.asarray(p_interf_w, dtype=float)
    us = np.asarray(u, dtype=float) * noise_w
    return noise_w / math.log(2.0) * (1.0 / (p + pi + us) - 1.0 / (pi + us))


# ---------------------------------------------------------------------- problem data
@dataclass
class _Terms:
    """The (slot, user, role) gain evaluations and rate terms a schedule uses.

    Powers are a vector over the served (slot, user) pairs (``pair_slot``,
    ``pair_user``); rate terms refer to it by index.
    """

    ev_slot: np.ndarray        # (E,) slots of the gain evaluations
    ev_user: np.ndarray        # (E,) users
    ev_role: np.ndarray        # (E,) roles ("sic" | "nsic" | "oma")
    pair_slot: np.ndarray      # (P,) served (slot, user) pairs
    pair_user: np.ndarray      # (P,)
    d_ev: np.ndarray           # (D,) evaluation index of each direct rate term
    d_user: np.ndarray         # (D,)
    d_pair: np.ndarray         # (D,) pair index of the term's power
    i_ev_nsic: np.ndarray      # (I,) evaluation index of u^nsic of the non-SIC user
    i_ev_sic: np.ndarray       # (I,) evaluation index of u^sic of the SIC partner
    i_user: np.ndarray         # (I,)
    i_pair: np.ndarray         # (I,) pair index of the non-SIC user's power
    i_spair: np.ndarray        # (I,) pair index of the SIC partner's power (interference)

    def power_vector(self, power_w: np.ndarray) -> np.ndarray:
        """Powers (P,) of the served pairs from an (N, K) array (W)."""
        return np.asarray(power_w, dtype=float)[self.pair_slot, self.pair_user]

    def power_matrix(self, pv: np.ndarray, n: int, k: int) -> np.ndarray:
        """(N, K) power array (W) from the pair powers (P,); zero elsewhere."""
        out = np.zeros((n, k))
        out[self.pair_slot, self.pair_user] = pv
        return out


def _check_inputs(scenario: Scenario, schedule: ArrayLike, power_w: ArrayLike,
                  init_trajectory_m: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n, k = scenario.N, scenario.K
    sch = np.asarray(schedule)
    if sch.shape != (n, 2):
        raise ValueError(f"schedule: expected shape ({n}, 2), got {sch.shape}")
    if sch.dtype.kind == "f":
        if not np.all(sch == np.round(sch)):
            raise ValueError("schedule: entries must be integers")
    elif sch.dtype.kind not in "iu":
        raise ValueError(f"schedule: expected integers, got dtype {sch.dtype}")
    sch = sch.astype(int)
    if np.any(sch < -1) or np.any(sch >= k):
        raise ValueError(f"schedule: entries must lie in -1..{k - 1}")
    if np.any((sch[:, 0] < 0) != (sch[:, 1] < 0)):
        raise ValueError("schedule: an idle slot must be [-1, -1]")
    p = np.asarray(power_w, dtype=float)
    if p.shape != (n, k):
        raise ValueError(f"power_w: expected shape ({n}, {k}), got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("power_w: powers must be finite and >= 0")
    t = np.asarray(init_trajectory_m, dtype=float)
    if t.shape != (n, 3) or not np.all(np.isfinite(t)):
        raise ValueError(f"init_trajectory_m: expected finite shape ({n}, 3), got {t.shape}")
    return sch, p, t


def _build_terms(schedule: np.ndarray, power_w: np.ndarray, include_zero: bool) -> _Terms:
    """Gain evaluations and rate terms of a schedule; terms whose power is zero are left
    out unless ``include_zero`` (powers optimized)."""
    n_idx = np.arange(schedule.shape[0])
    s0, s1 = schedule[:, 0], schedule[:, 1]
    oma = (s0 >= 0) & (s0 == s1)
    nomas = (s0 >= 0) & (s0 != s1)
    ev: dict[tuple[int, int, str], int] = {}
    pairs: dict[tuple[int, int], int] = {}

    def ev_index(slot: int, user: int, role: str) -> int:
        key = (int(slot), int(user), role)
        if key not in ev:
            ev[key] = len(ev)
        return ev[key]

    for slot in n_idx[s0 >= 0]:
        for user in {int(s0[slot]), int(s1[slot])}:
            pairs[(int(slot), user)] = len(pairs)
    d_ev, d_user, d_pair = [], [], []
    for role, mask in (("oma", oma), ("sic", nomas)):
        for slot in n_idx[mask]:
            user = s0[slot]
            if include_zero or power_w[slot, user] > 0:
                d_ev.append(ev_index(slot, user, role))
                d_user.append(user)
                d_pair.append(pairs[(int(slot), int(user))])
    i_n, i_s, i_user, i_pair, i_spair = [], [], [], [], []
    for slot in n_idx[nomas]:
        k_sic, k_ns = s0[slot], s1[slot]
        if include_zero or power_w[slot, k_ns] > 0:
            i_n.append(ev_index(slot, k_ns, "nsic"))
            i_s.append(ev_index(slot, k_sic, "sic"))
            i_user.append(k_ns)
            i_pair.append(pairs[(int(slot), int(k_ns))])
            i_spair.append(pairs[(int(slot), int(k_sic))])
    keys = list(ev)
    pkeys = list(pairs)
    as_int = lambda x: np.asarray(x, dtype=int)  # noqa: E731
    return _Terms(
        ev_slot=as_int([kk[0] for kk in keys]), ev_user=as_int([kk[1] for kk in keys]),
        ev_role=np.asarray([kk[2] for kk in keys], dtype=object),
        pair_slot=as_int([kk[0] for kk in pkeys]), pair_user=as_int([kk[1] for kk in pkeys]),
        d_ev=as_int(d_ev), d_user=as_int(d_user), d_pair=as_int(d_pair),
        i_ev_nsic=as_int(i_n), i_ev_sic=as_int(i_s), i_user=as_int(i_user),
        i_pair=as_int(i_pair), i_spair=as_int(i_spair))


def _role_groups(terms: _Terms) -> dict[str, np.ndarray]:
    """Evaluation indices per role (only roles that occur)."""
    out = {}
    for role in ("sic", "nsic", "oma"):
        idx = np.flatnonzero(terms.ev_role == role)
        if idx.size:
            out[role] = idx
    return out


def _selection(users: np.ndarray, k: int) -> ca.DM:
    """Sparse (K, len(users)) 0/1 matrix summing terms per user."""
    m = len(users)
    if m == 0:
        return ca.DM(k, 0)
    return ca.DM(ca.Sparsity.triplet(k, m, users.tolist(), list(range(m))), 1.0)


# ---------------------------------------------------------------------- true evaluation
@dataclass
class _Eval:
    """True values at one trajectory."""

    fly_w: float
    comm_w: float              # (1/N) sum of the powers (W)
    pv: np.ndarray             # (P,) pair powers (W)
    u: np.ndarray              # (E,) inverse gains
    valid: bool                # every u > 0 and finite
    d_rate: np.ndarray         # (D,)
    i_rate: np.ndarray         # (I,)
    avg: np.ndarray            # (K,)
    shortfall: float

    def total_w(self, comm_weight: float) -> float:
        """Flight power plus weighted communication power (W)."""
        return self.fly_w + comm_weight * self.comm_w


def _evaluate(scenario: Scenario, terms: _Terms, groups: dict[str, np.ndarray],
              provider: Any, traj: np.ndarray, pv: np.ndarray) -> _Eval:
    u = np.empty(len(terms.ev_slot))
    for role, idx in groups.items():
        u[idx] = provider.inv_gain(traj[terms.ev_slot[idx]], terms.ev_user[idx], role)
    valid = bool(np.all(np.isfinite(u)) and np.all(u > 0))
    s2 = scenario.noise_w
    with np.errstate(divide="ignore", invalid="ignore"):
        uu = np.where(u > 0, u, np.nan)
        d_rate = noma.rate_direct_bps_hz(pv[terms.d_pair], 1.0 / uu[terms.d_ev], s2)
        ui = np.maximum(uu[terms.i_ev_nsic], uu[terms.i_ev_sic])
        i_rate = noma.rate_interfered_bps_hz(pv[terms.i_pair], pv[terms.i_spair], 1.0 / ui, s2)
    k, n = scenario.K, scenario.N
    tot = np.bincount(terms.d_user, weights=d_rate, minlength=k) \
        + np.bincount(terms.i_user, weights=i_rate, minlength=k)
    avg = tot / n
    shortfall = float(np.sum(np.maximum(scenario.rmin - avg, 0.0))) if valid else math.inf
    fly = flight.average_power(scenario, traj)
    comm = float(np.sum(pv)) / n
    return _Eval(fly, comm, pv.copy(), u, valid, d_rate, i_rate, avg, shortfall)


def _rates_table(scenario: Scenario, terms: _Terms, ev: _Eval) -> np.ndarray:
    out = np.zeros((scenario.N, scenario.K))
    d_slot = terms.ev_slot[terms.d_ev]
    out[d_slot, terms.d_user] = ev.d_rate
    i_slot = terms.ev_slot[terms.i_ev_nsic]
    out[i_slot, terms.i_user] = ev.i_rate
    return out


def flight_violation(scenario: Scenario, trajectory_m: ArrayLike,
                     fixed_altitude_m: float | None = None) -> dict[str, float]:
    """Largest violation of C10-C14 (and of the fixed altitude) of a trajectory, NumPy.

    Returns
    -------
    dict "start_m", "end_m", "box_m", "acc_mps2", "speed_mps", "altitude_m": the
    largest violation of each constraint in its unit (0 when satisfied).
    """
    t = np.asarray(trajectory_m, dtype=float)
    v = flight.segment_velocities_mps(scenario, t)
    out = {
        "start_m": float(np.max(np.abs(t[0] - scenario.t0_m))),
        "end_m": float(np.max(np.abs(t[-1] - scenario.tF_m))),
        "box_m": float(max(np.max(scenario.tmin - t), np.max(t - scenario.tmax), 0.0)),
        "speed_mps": float(max(np.max(np.linalg.norm(v, axis=1)) - scenario.vmax_mps, 0.0)),
        "acc_mps2": 0.0, "altitude_m": 0.0,
    }
    if len(v) >= 2:
        acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / scenario.tau_s
        out["acc_mps2"] = float(max(np.max(acc) - scenario.amax_mps2, 0.0))
    if fixed_altitude_m is not None:
        out["altitude_m"] = float(np.max(np.abs(t[:, 2] - fixed_altitude_m)))
    return out


def _flyable(scenario: Scenario, traj: np.ndarray, fixed_alt: float | None) -> bool:
    viol = flight_violation(scenario, traj, fixed_alt)
    scale = {"start_m": 1e-6, "end_m": 1e-6, "box_m": 1e-6, "altitude_m": 1e-6,
             "speed_mps": _FEAS_TOL * scenario.vmax_mps,
             "acc_mps2": _FEAS_TOL * scenario.amax_mps2 + 1e-6}
    return all(viol[key] <= scale[key] for key in viol)


# ---------------------------------------------------------------------- directions
def _unit_directions(scenario: Scenario, traj: np.ndarray) -> np.ndarray:
    """Unit horizontal directions (2, N-1) of the segment velocities; for a (near-)hovering
    segment the start-to-end direction (or +x)."""
    v = np.diff(traj[:, :2], axis=0)
    norm = np.linalg.norm(v, axis=1)
    fallback = np.asarray(scenario.tF_m[:2], dtype=float) - np.asarray(scenario.t0_m[:2])
    fb_norm = float(np.linalg.norm(fallback))
    fallback = fallback / fb_norm if fb_norm > 0 else np.array([1.0, 0.0])
    d = np.where(norm[:, None] > 1e-9, v / np.maximum(norm, 1e-300)[:, None], fallback)
    return d.T


# ---------------------------------------------------------------------- the Opti model
class _Model:
    """One Opti model per call, re-solved with new parameters in the SCA loop."""

    def __init__(self, scenario: Scenario, terms: _Terms, groups: dict[str, np.ndarray],
                 provider: Any, settings: TrajectorySettings,
                 bigm_box_m: tuple[np.ndarray, np.ndarray] | None = None,
                 p_unit_w: float = 1.0, joint: bool = False) -> None:
        self.scenario, self.terms, self.groups = scenario, terms, groups
        self.bigm_box_m = bigm_box_m
        self.p_unit = float(p_unit_w)
        self.joint = joint
        self.settings = settings
        n, k, tau = scenario.N, scenario.K, scenario.tau_s
        self.n_int = n - 2
        self.p_scale = float(flight.horizontal_power_w(scenario.uav, 0.0, "full"))
        self.obj_factor = (n - 1) / self.p_scale
        opti = ca.Opti()
        self.opti = opti
        fixed = settings.fixed_altitude_m
        self.n_free_rows = 2 if fixed is not None else 3
        self.x = opti.variable(self.n_free_rows, self.n_int)
        if fixed is not None:
            xint = ca.vertcat(self.x, ca.DM.ones(1, self.n_int) * fixed)
        else:
            xint = self.x
        self.T = ca.horzcat(ca.DM(scenario.t0_m), xint, ca.DM(scenario.tF_m))
        self.lb = opti.parameter(self.n_free_rows, self.n_int)
        self.ub = opti.parameter(self.n_free_rows, self.n_int)
        opti.subject_to(opti.bounded(self.lb, self.x, self.ub))
        # flight constraints and power (positions only)
        if settings.velocity_variables:
            # C9 as linear equalities: keeps the stiff C13 rows (scale amax tau^2 in
            # positions) out of the position variables
            self.V = opti.variable(3, n - 1)
            opti.subject_to(ca.vec(self.T[:, 1:] - self.T[:, :-1] - tau * self.V) == 0)
            V = self.V
        else:
            self.V = None
            V = (self.T[:, 1:] - self.T[:, :-1]) / tau
        opti.subject_to(ca.sum1(V * V) / scenario.vmax_mps**2 <= 1)
        if n >= 3:
            dV = V[:, 1:] - V[:, :-1]
            opti.subject_to(ca.sum1(dV * dV) / (scenario.amax_mps2 * tau) ** 2 <= 1)
        delta = settings.speed_smoothing_mps
        speed = ca.sqrt(V[0, :] * V[0, :] + V[1, :] * V[1, :] + delta * delta)
        uav, fm = scenario.uav, scenario.flight_model
        self.dir_h = None
        if settings.flight_majorize:
            # P_h(|v_h|) <= B(|v_h|) + I(d_j . v_h) with d_j the unit direction of v_j:
            # the induced term I is decreasing and convex, |v_h| >= d_j . v_h (tight at
            # v_j), so the model is a convex majorizer of the flight power (the role of
            # the paper's slack nu with C21 linearized, velocity_lower_bound).
            # nu is a variable with a simple bound so that IPOPT never evaluates the
            # induced term at nu <= 0 (where 1/nu is not convex).
            self.dir_h = opti.parameter(2, n - 1)
            self.nu = opti.variable(1, n - 1)
            opti.subject_to(opti.bounded(delta, self.nu, np.inf))                  # C22
            opti.subject_to(self.nu <= ca.sum1(self.dir_h * V[:2, :]))              # C21
            p_h = (flight.blade_parasite_power_w(uav, speed)
                   + flight.induced_power_w(uav, self.nu, fm))
        else:
            p_h = flight.horizontal_power_w(uav, speed, fm)
        self.fly_sum = ca.sum2(p_h) + uav.weight_n * ca.sum2(V[2, :])
        # normalized models u~_e(T) of the gain evaluations
        n_ev = len(terms.ev_slot)
        self.bigm_parts: list[dict[str, Any]] = []
        self.penalty = ca.MX(0)
        if settings.formulation == "affine":
            self.g_lin = opti.parameter(3, n_ev)
            self.h_lin = opti.parameter(1, n_ev)
            self.kappa = opti.parameter(1, n_ev)
            self.t_lin = opti.parameter(3, n_ev)
            if n_ev:
                Tsel = self.T[:, terms.ev_slot.tolist()]
                dT = Tsel - self.t_lin
                self.u_lin = self.h_lin + ca.sum1(self.g_lin * Tsel)
                u_til = self.u_lin + 0.5 * self.kappa * ca.sum1(dT * dT)
            else:
                self.u_lin = u_til = ca.MX(1, 0)
        else:
            u_til = self._bigm(provider, n_ev)
        self.u_til = u_til
        nd, ni = len(terms.d_ev), len(terms.i_ev_nsic)
        self.omega = None
        if ni:
            # epigraph of the non-SIC user's max(u^nsic, u^sic), normalized by u_j
            self.omega = opti.variable(1, ni)
            self.rho_n = opti.parameter(1, ni)
            self.rho_s = opti.parameter(1, ni)
            opti.subject_to(self.omega >= self.rho_n * u_til[:, terms.i_ev_nsic.tolist()])
            opti.subject_to(self.omega >= self.rho_s * u_til[:, terms.i_ev_sic.tolist()])
        if self.joint:
            r_d, r_i = self._joint_rates(nd, ni, n)
        else:
            # rate tangents in u at u_j (data_rate_lower_bound): r = r0 + w (u~ - 1)
            self.r0_d = opti.parameter(1, nd)
            self.w_d = opti.parameter(1, nd)
            self.r0_i = opti.parameter(1, ni)
            self.w_i = opti.parameter(1, ni)
            r_d = self.r0_d + self.w_d * (u_til[:, terms.d_ev.tolist()] - 1) if nd else None
            r_i = self.r0_i + self.w_i * (self.omega - 1) if ni else None
        tot = ca.MX.zeros(k, 1)
        if nd:
            tot = tot + ca.mtimes(_selection(terms.d_user, k), r_d.T)
        if ni:
            tot = tot + ca.mtimes(_selection(terms.i_user, k), r_i.T)
        self.s = opti.variable(k, 1)
        self.s_ub = opti.parameter(k, 1)
        opti.subject_to(opti.bounded(0, self.s, self.s_ub))
        self.rmin = scenario.rmin
        opti.subject_to(tot / n + self.s >= ca.DM(self.rmin))
        self.w_pen = opti.parameter()
        self.merit = self.fly_sum / (n - 1) + self.w_pen * ca.sum1(self.s)
        if self.joint:
            self.merit = self.merit + (settings.comm_weight * self.p_unit / n) * ca.sum2(self.xp)
        opti.minimize(self.obj_factor * (self.merit + self.penalty))
        self._solver_opts(warm=False)
        self.solved_once = False

    # -------------------------------------------------------------- joint powers
    def _joint_rates(self, nd: int, ni: int, n: int) -> tuple[Any, Any]:
        """Concave lower bounds of the rates in (t, p) (``optimize_power``).

        Direct: log2(1 + p / (s2 u)) = log2(s2 u + p) - log2(s2 u)
        >= log2(s2 u_j u~_lin + p) - log2(s2 u_j) - (u~ - 1) / ln 2, using the affine
        model (a lower bound of the convex one) inside the increasing log and the tangent
        of the convex -log2(u). Interfered: log2(p' + p_s + s2 u) - log2(p_s + s2 u), the
        first term with the active affine model, the second by its tangent plane in
        (p_s, u). Powers in units of ``p_unit`` (x = p / p_unit).
        """
        opti, terms, sc = self.opti, self.terms, self.scenario
        n_pairs = len(terms.pair_slot)
        self.xp = opti.variable(1, n_pairs)
        opti.subject_to(opti.bounded(0, self.xp, np.inf))                           # C3
        slots = np.unique(terms.pair_slot)
        row = np.searchsorted(slots, terms.pair_slot)
        a_peak = ca.DM(ca.Sparsity.triplet(len(slots), n_pairs, row.tolist(),
                                           list(range(n_pairs))), 1.0)
        opti.subject_to(ca.mtimes(a_peak, self.xp.T) <= sc.p_peak_w / self.p_unit)  # C4
        if len(terms.ev_slot):
            opti.subject_to(self.u_lin >= _U_LIN_FLOOR)
        ln2 = math.log(2.0)
        r_d = r_i = None
        if nd:
            self.a_d = opti.parameter(1, nd)          # p_unit / (s2 u_j)
            u_lin_d = self.u_lin[:, terms.d_ev.tolist()]
            u_d = self.u_til[:, terms.d_ev.tolist()]
            r_d = ca.log(u_lin_d + self.a_d * self.xp[:, terms.d_pair.tolist()]) / ln2 \
                - (u_d - 1) / ln2
        if ni:
            self.gam = opti.parameter(1, ni)          # s2 u_j / p_unit
            self.xs_j = opti.parameter(1, ni)         # SIC partner's power at the point
            self.mu_n = opti.parameter(1, ni)         # weights of the active affine model
            self.mu_s = opti.parameter(1, ni)
            ell = self.mu_n * self.u_lin[:, terms.i_ev_nsic.tolist()] \
                + self.mu_s * self.u_lin[:, terms.i_ev_sic.tolist()]
            x_ns = self.xp[:, terms.i_pair.tolist()]
            x_s = self.xp[:, terms.i_spair.tolist()]
            den = self.xs_j + self.gam
            r_i = ca.log(x_ns + x_s + self.gam * ell) / ln2 - ca.log(den) / ln2 \
                - ((x_s - self.xs_j) + self.gam * (self.omega - 1)) / (den * ln2)
        return r_d, r_i

    def _set_joint_point(self, ev: _Eval) -> None:
        opti, terms, s2 = self.opti, self.terms, self.scenario.noise_w
        u, pv = ev.u, ev.pv
        if len(terms.d_ev):
            opti.set_value(self.a_d, (self.p_unit / (s2 * u[terms.d_ev]))[None, :])
        if len(terms.i_ev_nsic):
            un, us = u[terms.i_ev_nsic], u[terms.i_ev_sic]
            ui = np.maximum(un, us)
            act_n = un >= us
            opti.set_value(self.gam, (s2 * ui / self.p_unit)[None, :])
            opti.set_value(self.xs_j, (pv[terms.i_spair] / self.p_unit)[None, :])
            opti.set_value(self.mu_n, np.where(act_n, un / ui, 0.0)[None, :])
            opti.set_value(self.mu_s, np.where(act_n, 0.0, us / ui)[None, :])
        opti.set_initial(self.xp, (pv / self.p_unit)[None, :])

    # -------------------------------------------------------------- big-M network
    def _bigm(self, provider: Any, n_ev: int) -> ca.MX:
        sc, terms, opti = self.scenario, self.terms, self.opti
        pieces = []
        order = []
        rho = self.rho_par = opti.parameter()
        n_all = len(terms.ev_slot)
        if self.bigm_box_m is None:          # the flight box (PAPER-NOTES 10)
            lo_all = np.broadcast_to(np.asarray(sc.tmin, dtype=float), (n_all, 3)).copy()
            hi_all = np.broadcast_to(np.asarray(sc.tmax, dtype=float), (n_all, 3)).copy()
        else:                                # per evaluation: trust region within the box
            lo_all, hi_all = (np.array(a, dtype=float) for a in self.bigm_box_m)
        if self.settings.fixed_altitude_m is not None:
            lo_all[:, 2] = hi_all[:, 2] = self.settings.fixed_altitude_m
        for role, idx in self.groups.items():
            net = provider.network(role)
            if not isinstance(net, ReluNetwork):
                raise ValueError(f"formulation: 'bigm' needs a ReLU network for role "
                                 f"{role!r}; provider {getattr(provider, 'name', provider)!r} "
                                 "has none (use formulation='affine')")
            if net.n_inputs != 6 or not net.hidden_sizes:
                raise ValueError(f"formulation: network of {role!r} must take 6 inputs and "
                                 "have at least one hidden layer")
            b = len(idx)
            users_m = sc.users[terms.ev_user[idx]]                       # (B, 3)
            lo = np.concatenate([lo_all[idx], users_m], axis=1)
            hi = np.concatenate([hi_all[idx], users_m], axis=1)
            bounds = net.interval_bounds(lo, hi)
            Tsel = self.T[:, terms.ev_slot[idx].tolist()]
            w1 = net.weights[0]
            const1 = (users_m @ w1[:, 3:].T + net.biases[0]).T           # (h1, B)
            z = ca.mtimes(ca.DM(w1[:, :3]), Tsel) + ca.DM(const1)
            layers = []
            x_last = None
            for li, (zl, zu) in enumerate(bounds):
                h = zl.shape[1]
                zl_t, zu_t = zl.T, zu.T                                   # (h, B)
                on = (zl_t >= 0).ravel(order="F")
                free = ((zl_t < 0) & (zu_t > 0)).ravel(order="F")
                idx_on = np.flatnonzero(on)
                idx_free = np.flatnonzero(free)
                zvec = ca.vec(z)
                xvec = ca.MX.zeros(h * b, 1)
                if idx_on.size:
                    p_on = ca.DM(ca.Sparsity.triplet(h * b, idx_on.size, idx_on.tolist(),
                                                     list(range(idx_on.size))), 1.0)
                    xvec = xvec + ca.mtimes(p_on, zvec[idx_on.tolist()])
                part: dict[str, Any] = {"n_free": int(idx_free.size), "shape": (h, b),
                                        "idx_free": idx_free, "on": on}
                if idx_free.size:
                    nf = int(idx_free.size)
                    xf = opti.variable(nf, 1)
                    af = opti.variable(nf, 1)
                    aj = opti.parameter(nf, 1)
                    zf = zvec[idx_free.tolist()]
                    lf = ca.DM(zl_t.ravel(order="F")[idx_free])
                    uf = ca.DM(zu_t.ravel(order="F")[idx_free])
                    opti.subject_to(opti.bounded(0, af, 1))                # C24b / C25b
                    opti.subject_to(xf >= zf)                              # C26 / C30
                    opti.subject_to(xf >= 0)                               # C27 / C31
                    opti.subject_to(xf <= af * uf)                         # C28 / C32
                    opti.subject_to(xf <= zf - (1 - af) * lf)              # C29 / C33
                    p_free = ca.DM(ca.Sparsity.triplet(h * b, nf, idx_free.tolist(),
                                                       list(range(nf))), 1.0)
                    xvec = xvec + ca.mtimes(p_free, xf)
                    # C24a / C25a linearized at a_j (indicator_upper_bound), as a penalty
                    self.penalty = self.penalty + rho * ca.sum1(af * (1 - 2 * aj) + aj * aj)
                    part.update({"x": xf, "a": af, "a_j": aj})
                x = ca.reshape(xvec, h, b)
                part["z"] = z
                layers.append(part)
                if li + 1 < len(net.weights) - 1:
                    z = ca.mtimes(ca.DM(net.weights[li + 1]), x) \
                        + ca.repmat(ca.DM(net.biases[li + 1]), 1, b)
                else:
                    x_last = x
            u_model = ca.mtimes(ca.DM(net.weights[-1]), x_last) + float(net.biases[-1][0])
            inv_uj = opti.parameter(1, b)
            pieces.append(u_model * inv_uj)
            order.append(idx)
            self.bigm_parts.append({"role": role, "idx": idx, "net": net, "layers": layers,
                                    "u_model": u_model, "inv_uj": inv_uj})
        if not pieces:
            return ca.MX(1, 0)
        u_cat = ca.horzcat(*pieces)
        perm = np.concatenate(order)
        inv = np.empty(n_ev, dtype=int)
        inv[perm] = np.arange(n_ev)
        return u_cat[:, inv.tolist()]

    # -------------------------------------------------------------- solver
    def _solver_opts(self, warm: bool) -> None:
        st = self.settings
        ip: dict[str, Any] = {"print_level": 0, "sb": "yes", "linear_solver": st.linear_solver,
                              "max_iter": st.ipopt_max_iter, "tol": st.ipopt_tol,
                              "constr_viol_tol": 1e-8, "acceptable_tol": 1e-4,
                              "acceptable_iter": 5}
        if st.linear_solver == "mumps":
            ip["mumps_pivot_order"] = 2      # AMF: fastest ordering measured here
        if st.hsllib:
            ip["hsllib"] = st.hsllib
        if warm:
            ip.update({"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
                       "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-6})
        ip.update(dict(st.ipopt_options))
        self.opti.solver("ipopt", {"print_time": False, "expand": bool(st.expand),
                                   "error_on_fail": False, "detect_simple_bounds": True}, ip)
        self.warm = warm

    def set_point(self, traj: np.ndarray, ev: _Eval, du_dt: np.ndarray | None,
                  kappa: np.ndarray | None, delta_m: float, elastic: bool,
                  w_pen: float) -> None:
        """Linearize at ``traj`` (true values ``ev``, gradient ``du_dt`` (E, 3), secant
        curvature ``kappa`` (E,) of u per m^2)."""
        opti, terms, sc = self.opti, self.terms, self.scenario
        s2 = sc.noise_w
        xi = traj[1:-1, : self.n_free_rows].T
        lo = np.asarray(sc.tmin)[: self.n_free_rows, None]
        hi = np.asarray(sc.tmax)[: self.n_free_rows, None]
        opti.set_value(self.lb, np.minimum(np.maximum(lo, xi - delta_m), xi))
        opti.set_value(self.ub, np.maximum(np.minimum(hi, xi + delta_m), xi))
        u = ev.u
        if self.settings.formulation == "affine" and len(u):
            g = (du_dt / u[:, None]).T                              # (3, E)
            tsel = traj[terms.ev_slot].T
            opti.set_value(self.g_lin, g)
            opti.set_value(self.h_lin, (1.0 - np.sum(g * tsel, axis=0))[None, :])
            opti.set_value(self.t_lin, tsel)
            kap = np.zeros(len(u)) if kappa is None else kappa / u
            opti.set_value(self.kappa, kap[None, :])
        for part in self.bigm_parts:
            opti.set_value(part["inv_uj"], (1.0 / u[part["idx"]])[None, :])
        pv = ev.pv
        if len(terms.i_ev_nsic):
            un, us = u[terms.i_ev_nsic], u[terms.i_ev_sic]
            ui = np.maximum(un, us)
            opti.set_value(self.rho_n, (un / ui)[None, :])
            opti.set_value(self.rho_s, (us / ui)[None, :])
        if self.joint:
            self._set_joint_point(ev)
        else:
            ud = u[terms.d_ev]
            opti.set_value(self.r0_d, ev.d_rate[None, :])
            opti.set_value(self.w_d, (rate_direct_slope(pv[terms.d_pair], ud, s2)
                                      * ud)[None, :])
            if len(terms.i_ev_nsic):
                opti.set_value(self.r0_i, ev.i_rate[None, :])
                opti.set_value(self.w_i, (rate_interfered_slope(
                    pv[terms.i_pair], pv[terms.i_spair], ui, s2) * ui)[None, :])
        if self.V is not None:
            opti.set_initial(self.V, np.diff(traj, axis=0).T / sc.tau_s)
        if self.dir_h is not None:
            d = _unit_directions(sc, traj)
            opti.set_value(self.dir_h, d)
            ell = np.sum(d * np.diff(traj[:, :2], axis=0).T, axis=0) / sc.tau_s
            nu0 = np.maximum(ell, 2 * self.settings.speed_smoothing_mps)
            opti.set_initial(self.nu, nu0[None, :])
        opti.set_value(self.s_ub, np.full((sc.K, 1), 1e6 if elastic else 0.0))
        opti.set_value(self.w_pen, w_pen)
        # initial primal values
        opti.set_initial(self.x, xi)
        short = np.maximum(sc.rmin - ev.avg, 0.0)
        opti.set_initial(self.s, short[:, None] if elastic else np.zeros((sc.K, 1)))
        if self.omega is not None:
            opti.set_initial(self.omega, np.ones((1, len(terms.i_ev_nsic))))

    def set_bigm_point(self, traj: np.ndarray, a_model: list[list[np.ndarray]] | None) -> None:
        """Indicator linearization points (the model's last values, full column-major
        (h * B,) vectors per layer so they survive a change of the free set, or the true
        activation pattern at ``traj``) and initial values of the big-M variables."""
        terms, sc = self.terms, self.scenario
        for pi_, part in enumerate(self.bigm_parts):
            idx, net = part["idx"], part["net"]
            q = stack_inputs(traj[terms.ev_slot[idx]], sc.users[terms.ev_user[idx]])
            pre = net.preactivations(q)                            # list of (B, h)
            for li, lay in enumerate(part["layers"]):
                if not lay["n_free"]:
                    continue
                zf = pre[li].T.ravel(order="F")[lay["idx_free"]]
                pattern = (zf > 0).astype(float)
                aj = pattern if a_model is None else a_model[pi_][li][lay["idx_free"]]
                self.opti.set_value(lay["a_j"], aj[:, None])
                self.opti.set_initial(lay["a"], pattern[:, None])
                self.opti.set_initial(lay["x"], np.maximum(zf, 0.0)[:, None])

    def solve(self) -> dict[str, Any]:
        opti = self.opti
        if self.settings.warm_start and self.solved_once and not self.warm:
            self._solver_opts(warm=True)
        t0 = time.perf_counter()
        try:
            sol = opti.solve()
        except RuntimeError:  # failure: read the last iterate, reported as not ok
            sol = opti.debug
        wall = time.perf_counter() - t0
        stats = opti.stats()
        status = str(stats.get("return_status", "unknown"))
        out = {"ipopt_status": status, "ipopt_iterations": int(stats.get("iter_count", -1)),
               "ipopt_wall_time_s": wall, "ok": status in _IPOPT_OK}
        x = np.asarray(sol.value(self.x), dtype=float).reshape(self.n_free_rows, self.n_int)
        traj = np.empty((self.scenario.N, 3))
        traj[0], traj[-1] = self.scenario.t0_m, self.scenario.tF_m
        traj[1:-1, : self.n_free_rows] = x.T
        if self.n_free_rows == 2:
            traj[1:-1, 2] = self.settings.fixed_altitude_m
        out["trajectory_m"] = traj
        out["model_merit_w"] = float(sol.value(self.merit))
        if self.joint:
            out["pv"] = self.p_unit * np.maximum(
                np.atleast_1d(np.asarray(sol.value(self.xp), dtype=float)).reshape(-1), 0.0)
        out["model_shortfall_bps_hz"] = float(np.sum(sol.value(self.s)))
        if self.bigm_parts:
            out["a_free"], out["a_model"] = [], []
            for part in self.bigm_parts:
                frees, fulls = [], []
                for lay in part["layers"]:
                    full = lay["on"].astype(float)
                    af = None
                    if lay["n_free"]:
                        af = np.atleast_1d(np.asarray(sol.value(lay["a"]), dtype=float))
                        full[lay["idx_free"]] = af
                    frees.append(af)
                    fulls.append(full)
                out["a_free"].append(frees)
                out["a_model"].append(fulls)
            out["u_model"] = [np.atleast_1d(np.asarray(sol.value(part["u_model"]), dtype=float))
                              for part in self.bigm_parts]
        if self.settings.warm_start and out["ok"]:
            opti.set_initial(opti.lam_g, sol.value(opti.lam_g))
            self.solved_once = True
        return out


# ---------------------------------------------------------------------- the SCA loop
def _bigm_report(model: _Model, out: dict[str, Any], scenario: Scenario, terms: _Terms,
                 rho: float) -> dict[str, Any]:
    a_all = [a for part in out.get("a_free", []) for a in part if a is not None]
    a_cat = np.concatenate(a_all) if a_all else np.zeros(0)
    dist = np.minimum(a_cat, 1.0 - a_cat) if a_cat.size else np.zeros(1)
    frac = float(np.mean(dist > _FRACTIONAL_TOL)) if a_cat.size else 0.0
    err, rel = 0.0, 0.0
    traj = out["trajectory_m"]
    for part, u_mod in zip(model.bigm_parts, out.get("u_model", []), strict=True):
        idx = part["idx"]
        q = stack_inputs(traj[terms.ev_slot[idx]], scenario.users[terms.ev_user[idx]])
        true = part["net"].forward(q)
        diff = np.abs(u_mod.reshape(-1) - true)
        err = max(err, float(np.max(diff)))
        rel = max(rel, float(np.max(diff / np.maximum(np.abs(true), 1e-300))))
    n_ind = int(a_cat.size)
    n_fixed = sum(int(np.prod(lay["shape"])) - lay["n_free"]
                  for part in model.bigm_parts for lay in part["layers"])
    return {"rho": rho, "n_indicators": n_ind, "n_fixed_neurons": n_fixed,
            "fractional_fraction": frac, "indicators_binary": frac == 0.0,
            "max_fractionality": float(np.max(dist)),
            "max_model_error": err, "max_model_rel_error": rel}


def _probe_curvature(scenario: Scenario, terms: _Terms, groups: dict[str, np.ndarray],
                     provider: Any, traj: np.ndarray, u: np.ndarray, h_m: float) -> np.ndarray:
    """Initial curvature estimate (E,) of u per m^2: the second difference
    (u(t + h r) + u(t - h r) - 2 u(t)) / h^2 along the user-to-UAV direction r, floored
    at 0 (for u ~ d^alpha the radial direction is the most curved one)."""
    t = traj[terms.ev_slot]
    r = t - scenario.users[terms.ev_user]
    r = r / np.maximum(np.linalg.norm(r, axis=1), 1e-9)[:, None]
    up = np.empty(len(u))
    dn = np.empty(len(u))
    for role, idx in groups.items():
        up[idx] = provider.inv_gain(t[idx] + h_m * r[idx], terms.ev_user[idx], role)
        dn[idx] = provider.inv_gain(t[idx] - h_m * r[idx], terms.ev_user[idx], role)
    kap = (up + dn - 2.0 * u) / (h_m * h_m)
    return np.where(np.isfinite(kap), np.maximum(kap, 0.0), 0.0)


def _trust_box(scenario: Scenario, terms: _Terms, traj: np.ndarray,
               delta_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per gain evaluation (E, 3) lower and upper corners of the trust region within the
    flight box (the big-M bounds of ``bigm_bounds="trust"``)."""
    t = traj[terms.ev_slot]
    lo = np.minimum(np.maximum(np.asarray(scenario.tmin), t - delta_m), t)
    hi = np.maximum(np.minimum(np.asarray(scenario.tmax), t + delta_m), t)
    return lo, hi


def _acceptable(cur: _Eval, ev: _Eval, elastic: bool, rtol: float, cw: float) -> bool:
    """Acceptance on true values: while C5 is violated, reduce the shortfall (or keep it
    and lower the power); once it holds, keep C5 and lower the power (flight plus
    ``cw`` times communication)."""
    if elastic:
        return ev.shortfall < cur.shortfall - 1e-12 or (
            ev.shortfall <= cur.shortfall and ev.total_w(cw) < cur.total_w(cw))
    return ev.shortfall <= rtol and ev.total_w(cw) < cur.total_w(cw)


def _secant_curvature(kappa: np.ndarray, u_j: np.ndarray, du_dt: np.ndarray,
                      u_c: np.ndarray, step_m: np.ndarray) -> np.ndarray:
    """Curvature estimate (per m^2) of u along the last step: the error of the affine model
    at the candidate, 2 (u_c - u_j - g . dt) / |dt|^2, floored at 0 (kept where the
    evaluation did not move or the candidate's value is invalid).

    Parameters
    ----------
    kappa : (E,) previous estimates. u_j, u_c : (E,) values at t_j and at the candidate.
    du_dt : (E, 3) gradients at t_j. step_m : (E, 3) displacement of each evaluation (m).
    """
    d2 = np.sum(step_m * step_m, axis=1)
    err = u_c - u_j - np.sum(du_dt * step_m, axis=1)
    ok = (d2 > 1e-12) & np.isfinite(u_c) & (u_c > 0)
    out = kappa.copy()
    out[ok] = np.maximum(2.0 * err[ok] / d2[ok], 0.0)
    return out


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


def solve_trajectory(scenario: Scenario, schedule: ArrayLike, power_w: ArrayLike,
                     provider: Any, init_trajectory_m: ArrayLike,
                     settings: TrajectorySettings | None = None) -> TrajectoryResult:
    """Subproblem 2: trajectory for a fixed schedule and power (Algorithm 2).

    Parameters
    ----------
    scenario : the scenario.
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user] per slot; [-1, -1] idle.
    power_w : array (N, K), transmit powers (W), fixed.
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
    sch, p, traj = _check_inputs(scenario, schedule, power_w, init_trajectory_m)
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
    terms = _build_terms(sch, p, include_zero=joint)
    joint = joint and len(terms.pair_slot) > 0      # nothing to optimize when all idle
    groups = _role_groups(terms)
    cur = _evaluate(scenario, terms, groups, provider, traj, terms.power_vector(p))
    init_fly = cur.fly_w
    cw = settings.comm_weight if joint else 0.0
    p_pos = p[p > 0]
    p_unit = float(np.mean(p_pos)) if p_pos.size else scenario.noise_w
    history: list[dict[str, Any]] = []
    rtol = settings.rate_tol_bps_hz
    if not cur.valid:
        raise ValueError("init_trajectory_m: the provider gives a non-positive or non-finite "
                         "inverse gain on the input trajectory")
    if not _flyable(scenario, traj, fixed):
        viol = flight_violation(scenario, traj, fixed)
        raise ValueError(f"init_trajectory_m: violates the flight constraints C10-C14: {viol}")

    status, message = "solved", ""
    bigm_last: dict[str, Any] | None = None        # report of the last big-M solve
    bigm_returned: dict[str, Any] | None = None    # ... of the solve that gave the result
    if scenario.N >= 3:
        box = (_trust_box(scenario, terms, traj, settings.trust_radius_m)
               if settings.formulation == "bigm" and settings.bigm_bounds == "trust" else None)
        model = _Model(scenario, terms, groups, provider, settings, box, p_unit, joint)
        delta = settings.trust_radius_m
        a_model = None
        kappa = np.zeros(len(terms.ev_slot))
        if settings.curvature and settings.formulation == "affine" and len(terms.ev_slot):
            kappa = _probe_curvature(scenario, terms, groups, provider, traj, cur.u,
                                     settings.curvature_probe_m)
        fails = 0
        stop = "iteration limit"
        w = settings.rate_penalty_w
        first_kappa = settings.curvature   # no curvature estimate yet: a rejected first
        # step is retried with the same radius and the secant curvature it measured
        for it in range(1, settings.max_sca_iter + 1):
            t_it = time.perf_counter()
            elastic = cur.shortfall > rtol
            du_dt = None
            if settings.formulation == "affine" and len(terms.ev_slot):
                du_dt = np.empty((len(terms.ev_slot), 3))
                for role, idx in groups.items():
                    u_r, g_r = provider.inv_gain_affine(traj[terms.ev_slot[idx]],
                                                        terms.ev_user[idx], role)
                    du_dt[idx] = g_r
                    cur.u[idx] = u_r
            if it > 1 and settings.formulation == "bigm" and settings.bigm_bounds == "trust":
                model = _Model(scenario, terms, groups, provider, settings,
                               _trust_box(scenario, terms, traj, delta), p_unit, joint)
            model.set_point(traj, cur, du_dt, kappa if settings.curvature else None, delta,
                            elastic, w)
            rho_it = settings.bigm_rho
            if model.bigm_parts:
                if settings.bigm_rho_start is not None:
                    rho_it = min(settings.bigm_rho, settings.bigm_rho_start
                                 * settings.bigm_rho_growth ** (it - 1))
                model.opti.set_value(model.rho_par, rho_it)
                model.set_bigm_point(traj, a_model)
            out = model.solve()
            entry: dict[str, Any] = {
                "iteration": it, "trust_radius_m": delta, "elastic": elastic,
                "ipopt_status": out["ipopt_status"], "ipopt_iterations": out["ipopt_iterations"],
                "ipopt_wall_time_s": out["ipopt_wall_time_s"],
                "model_merit_w": out["model_merit_w"],
                "fly_power_before_w": cur.fly_w, "shortfall_before_bps_hz": cur.shortfall}
            if model.bigm_parts:
                bigm_last = _bigm_report(model, out, scenario, terms, rho_it)
                entry["bigm"] = dict(bigm_last)
            cand = out["trajectory_m"]
            if not out["ok"] or not _flyable(scenario, cand, fixed):
                fails += 1
                entry.update({"accepted": False, "alpha": 0.0,
                              "objective_w": cur.total_w(cw),
                              "fly_power_w": cur.fly_w, "shortfall_bps_hz": cur.shortfall,
                              "wall_time_s": time.perf_counter() - t_it})
                history.append(entry)
                if fails >= 2 or delta <= settings.trust_radius_min_m:
                    if out["ok"]:
                        # IPOPT solved the model, but its candidate is not flyable within
                        # tolerance (an acceptable-level solution): no step remains, the
                        # current iterate stands. A stall of the SCA, not a failure.
                        stop = (f"no flyable step in SCA iteration {it} "
                                f"(IPOPT {out['ipopt_status']})")
                        break
                    status = "solver_failure"
                    message = (f"IPOPT failed in SCA iteration {it}: {out['ipopt_status']} "
                               "(best accepted iterate returned)")
                    stop = "solver failure"
                    break
                delta = max(settings.trust_radius_min_m, delta * settings.trust_shrink)
                continue
            fails = 0
            merit_cur = cur.total_w(cw) + (w * cur.shortfall if elastic else 0.0)
            predicted = merit_cur - out["model_merit_w"]
            step = cand - traj
            step_inf = float(np.max(np.abs(step)))
            p_step = (out["pv"] - cur.pv) if joint else np.zeros_like(cur.pv)
            accepted, alpha, new = False, 0.0, None
            for a in settings.backtrack:
                trial = cand if a == 1.0 else traj + a * step
                ev = _evaluate(scenario, terms, groups, provider, trial, cur.pv + a * p_step)
                if a == 1.0 and du_dt is not None:
                    kappa = _secant_curvature(kappa, cur.u, du_dt, ev.u,
                                              step[terms.ev_slot])
                if ev.valid and _acceptable(cur, ev, elastic, rtol, cw):
                    accepted, alpha, new = True, a, (trial, ev)
                    break
            entry.update({"accepted": accepted, "alpha": alpha, "step_inf_m": step_inf,
                          "predicted_decrease_w": predicted})
            converged = False
            inside = step_inf < 0.99 * delta       # the trust region did not bind
            small = predicted <= settings.tol * cur.total_w(cw)
            if accepted:
                trial, ev = new
                merit_new = ev.total_w(cw) + (w * ev.shortfall if elastic else 0.0)
                ratio = (merit_cur - merit_new) / predicted if predicted > 0 else 0.0
                rel_change = abs(cur.total_w(cw) - ev.total_w(cw)) / max(ev.total_w(cw), 1e-12)
                traj, cur = trial, ev
                if alpha == 1.0:
                    a_model = out.get("a_model")
                    if model.bigm_parts:
                        bigm_returned = dict(bigm_last)
                    if ratio > 0.5 and not inside:
                        delta = min(settings.trust_radius_max_m, delta * settings.trust_expand)
                else:
                    a_model = None
                    bigm_returned = None          # the result is not a model solution
                    delta = max(settings.trust_radius_min_m, alpha * step_inf)
                entry["ratio"] = ratio
                converged = not elastic and cur.shortfall <= rtol and (
                    small or (alpha == 1.0 and inside and rel_change <= settings.tol))
            else:
                a_model = None     # re-linearize the indicators at the true pattern
                if not (first_kappa and du_dt is not None):
                    delta = settings.trust_shrink * max(min(delta, step_inf), 1e-12)
                converged = not elastic and small
            first_kappa = False
            entry.update({"objective_w": cur.total_w(cw), "fly_power_w": cur.fly_w,
                          "comm_power_w": cur.comm_w, "shortfall_bps_hz": cur.shortfall,
                          "wall_time_s": time.perf_counter() - t_it})
            history.append(entry)
            if converged and rho_it < settings.bigm_rho:
                converged = False      # continuation: not before the final weight
            if converged:
                stop = "converged (predicted or actual relative decrease <= tol)"
                break
            if delta < settings.trust_radius_min_m:
                stop = "trust radius below minimum"
                break
        if status == "solved":
            message = f"{stop} after {len(history)} SCA iterations"
    else:
        message = "N = 2: the trajectory is fixed by its endpoints"
    if status == "solved" and cur.shortfall > rtol:
        status = "infeasible"
        message = (f"C5 shortfall {cur.shortfall:.3g} bit/s/Hz remains at the provider's "
                   f"values ({message})")
    v = flight.segment_velocities_mps(scenario, traj)
    vel = np.vstack([v, v[-1:]])
    return TrajectoryResult(
        trajectory_m=traj, velocity_mps=vel,
        fly_power_w=float(flight.average_power(scenario, traj)),
        rates_bps_hz=_rates_table(scenario, terms, cur), avg_rates_bps_hz=cur.avg.copy(),
        rate_shortfall_bps_hz=float(cur.shortfall), status=status, message=message,
        history=history, wall_time_s=time.perf_counter() - t_start, init_fly_power_w=init_fly,
        power_w=terms.power_matrix(cur.pv, scenario.N, scenario.K) if joint else p.copy(),
        comm_power_w=float(cur.comm_w), bigm=_bigm_summary(bigm_returned, bigm_last))
