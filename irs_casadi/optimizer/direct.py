"""Direct NLP over all slots at once: trajectory, time-sharing shares, rates, exact gains.

Where communication binds, alternating a trajectory step (fixed schedule) with a
schedule step (fixed trajectory) stalls: moving the UAV changes which option each slot
should use. This module writes the whole problem as one smooth NLP (CasADi ``Opti``,
IPOPT), with per slot n and option o (OMA user k, or NOMA pair [k SIC, k' non-SIC]):

- a time-sharing share s[o, n] in [0, 1] with sum_o s[o, n] <= 1 (C1, C2 relaxed),
- per-slot rates r1[o, n], r2[o, n] >= 0 while the option is on (bit/s/Hz),
- the option's minimal power for those rates (``noma.RateModel.slot_total_power``),
  P = (2^(r1 + r2) - 1) s2 u1 + (2^r2 - 1) s2 (w - u1) with u = 1/f and
  w >= max(u_k'^nsic, u_k^sic) (SIC stage I, an epigraph variable), P <= P_peak (C4),
- average rates (1/N) sum_n s r >= R_min (C5) and the objective
  flight power + (1/N) sum_n sum_o s P (time-shared energy),
- exact outage-guaranteed gains of the UAV position, f = (s2/2) q(x)^2 with
  x = sqrt(2) |mu| / sigma and q the square root of the ncx2 eps-quantile in the
  noncentrality x^2, tabulated once per eps as a CasADi B-spline
  (:func:`quantile_spline`), |mu| and sigma^2 from the closed-form link statistics
  (``channel.link_stats_at``, ``channel.role_stats``: the NumPy formulas, on CasADi
  expressions; :func:`gain_expr`, tested equal to ``outage.guaranteed_gain``),
- the flight constraints C9-C14 (``flight_constraints.add_flight_constraints``) and
  the flight power P_h(|v_h|) + G v_z of the N - 1 segments (``flight``).

The solution is a relaxed (time-shared) design; its trajectory is handed to subproblem
1, which rounds it to a binary schedule with exact powers (``scheduling.timesharing`` when the
heuristic misses). Started from a feasible design, so IPOPT starts at a feasible point.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy import special

from irs_casadi.common import interrupt, validation
from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import RateModel, Scenario, Schedule, channel, flight, geometry, outage

from . import ipopt
from .flight_constraints import add_flight_constraints
from .scheduling import option_users

#: range and resolution of the quantile table in x = sqrt(2) |mu| / sigma
_X_MAX = 400.0
_X_POINTS = 600
_SPEED_SMOOTHING_MPS = 1e-2


@dataclass(frozen=True)
class DirectSettings(ipopt.IpoptSettings):
    """Settings of the direct NLP (validated).

    Attributes
    ----------
    ipopt_max_iter, ipopt_tol, linear_solver, hsllib : IPOPT settings
        (``ipopt.IpoptSettings``; defaults 500 and 1e-6).
    coarse_slots : :func:`coarse_trajectory` solves the NLP at min(N, coarse_slots)
        slots (same T; about 5 x faster at N = 500 than the full grid) and resamples.
    noma_options : also give the NLP the NOMA pairs (K^2 options per slot instead of K);
        off by default: the direct NLP is a start generator, and subproblem 1 (NOMA
        allowed) decides the pairs on its trajectory (measured at 1 kHz: as good, 3 x
        faster).
    trust_radius_m : |t - t_start|_inf bound of the positions (m), None: the flight box.
    ipopt_extra : further IPOPT options as (name, value) pairs.
    sign_corrected_hessian : give IPOPT the Hessian with sign-corrected multipliers
        (``ipopt.sign_corrected_hessian``; the exact Hessian at every KKT point). On by
        default (docs/performance.md: IPOPT iterations of the direct NLP on the binding
        cases).
    """

    coarse_slots: int = 100
    noma_options: bool = False
    trust_radius_m: float | None = None
    ipopt_extra: tuple[tuple[str, Any], ...] = ()
    sign_corrected_hessian: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        validation.integer("coarse_slots", self.coarse_slots, 3)
        validation.flag("noma_options", self.noma_options)
        validation.flag("sign_corrected_hessian", self.sign_corrected_hessian)
        r = self.trust_radius_m
        if r is not None and (isinstance(r, bool) or not isinstance(r, (int, float))
                              or not r > 0):
            raise ValueError(f"trust_radius_m: must be None or a number > 0, got {r!r}")


@functools.lru_cache(maxsize=8)
def quantile_spline(eps: float) -> ca.Function:
    """B-spline x -> sqrt(ncx2.ppf(eps, 2, x^2)) on [0, ``_X_MAX``] (tabulated once).

    With x = sqrt(2) |mu| / sigma the outage-guaranteed gain is f = (sigma^2 / 2) q(x)^2
    (PAPER-NOTES 1); q is smooth and nearly linear for large x.
    """
    x = np.concatenate([np.linspace(0.0, 10.0, 201)[:-1],
                        np.linspace(10.0, _X_MAX, _X_POINTS - 200)])
    q = np.sqrt(special.chndtrix(eps, 2.0, np.maximum(x * x, 1e-300)))   # = ncx2.ppf
    q[0] = np.sqrt(-2.0 * np.log1p(-eps))           # central chi-square (Rayleigh)
    return ca.interpolant("ncx2_quantile", "bspline", [x], q)


def _dist(T: Any, p: np.ndarray) -> Any:
    d = T - ca.DM(np.asarray(p, dtype=float).reshape(3, 1))
    return ca.sqrt(ca.sum1(d * d))


def gain_expr(scenario: Scenario, T: Any, user: int, role: str) -> Any:
    """Exact outage-guaranteed gain f (1, B) of a user and role at positions T (3, B).

    The link statistics and the role's (|mu|, sigma^2) are ``channel.link_stats_at``
    and ``channel.role_stats`` (the formulas ``outage.guaranteed_gain`` uses, here on
    CasADi distances), then the quantile B-spline; with ``scenario.perfect_csi``
    (baseline PCSI) the pure-LoS gain ``outage.perfect_csi_gain_at``, as
    ``outage.guaranteed_gain`` gives there.
    """
    u = scenario.users[user]
    d_ag = _dist(T, u)
    if scenario.perfect_csi:          # baseline PCSI: the pure-LoS gain, no outage
        return outage.perfect_csi_gain_at(scenario, d_ag, _dist(T, scenario.irs),
                                          float(geometry.distance_m(u, scenario.irs)), role)
    theta = ca.asin((T[2, :] - u[2]) / d_ag)
    stats = channel.link_stats_at(scenario, d_ag, theta, _dist(T, scenario.irs),
                                  float(geometry.distance_m(u, scenario.irs)))
    mean, var = channel.role_stats(scenario, stats, role)
    x = ca.fmin(np.sqrt(2.0) * mean / ca.sqrt(var), _X_MAX)
    q = quantile_spline(float(scenario.eps(role)))
    qx = q.map(int(T.shape[1]))(x)
    return 0.5 * var * qx * qx


@dataclass
class DirectResult:
    """Outcome of the direct NLP.

    Attributes
    ----------
    status : "solved" or "solver_failure".
    trajectory_m : (N, 3) positions (m) (the start when IPOPT failed).
    objective_w : the NLP's objective (flight + time-shared comm power, W).
    comm_power_w : its time-shared comm power (W).
    share : (n_opt, N) time-sharing shares; ``opt_u1``, ``opt_u2`` the options.
    iterations, wall_time_s, message : IPOPT iterations, wall time (s), status text.
    """

    status: str
    trajectory_m: np.ndarray
    objective_w: float
    comm_power_w: float
    share: np.ndarray
    opt_u1: np.ndarray
    opt_u2: np.ndarray
    iterations: int
    wall_time_s: float
    message: str


def _start_values(scenario: Scenario, schedule: np.ndarray, rate_bps_hz: np.ndarray,
                  u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, ...]:
    """Shares and rates (n_opt, N) of a binary design.

    The options (u1, u2) are ``option_users`` of the active users; with an OMA-only
    table the NOMA slots of the design start off.
    """
    N = scenario.N
    s0 = np.zeros((u1.size, N))
    r1 = np.zeros((u1.size, N))
    r2 = np.zeros((u1.size, N))
    sch = Schedule.from_array(schedule, scenario.K)
    if not np.any(u2 >= 0):
        sch = Schedule.from_array(np.where(sch.noma_mask[:, None], -1, sch.pairs), scenario.K)
    choice = sch.option_index(u1, u2)
    n = np.flatnonzero(choice >= 0)
    o = choice[n]
    s0[o, n] = 1.0
    r1[o, n] = rate_bps_hz[n, u1[o]]
    nm = u2[o] >= 0
    r2[o[nm], n[nm]] = rate_bps_hz[n[nm], u2[o[nm]]]
    return s0, r1, r2


def solve_direct(scenario: Scenario, init_trajectory_m: np.ndarray, schedule: np.ndarray,
                 rate_bps_hz: np.ndarray, allow_noma: bool = True,
                 fixed_altitude_m: float | None = None, rate_margin_bps_hz: float = 0.0,
                 settings: DirectSettings | None = None) -> DirectResult:
    """Solve the direct NLP from a feasible binary design.

    Parameters
    ----------
    init_trajectory_m : (N, 3) flyable trajectory (m) of the start design.
    schedule, rate_bps_hz : its binary schedule (N, 2) and rates (N, K) (bit/s/Hz),
        meeting R_min at the exact gains (e.g. a subproblem-1 result).
    allow_noma : False for OMA-only schemes.
    fixed_altitude_m : None, or the altitude of every slot (baseline CFA).
    rate_margin_bps_hz : C5 asks for R_min + margin (bit/s/Hz), e.g. the rounding cover
        ``restoration.rounding_cover_bps_hz``, so the binary rounding keeps the targets.
    """
    settings = settings or DirectSettings()
    t0 = time.perf_counter()
    N = scenario.N
    u1, u2 = option_users(scenario.rmin, allow_noma)
    traj0 = np.asarray(init_trajectory_m, dtype=float)
    opti = ca.Opti()
    fv = add_flight_constraints(opti, scenario, fixed_altitude_m=fixed_altitude_m)
    cm = _comm_model(opti, scenario, fv.positions, u1, u2, rate_margin_bps_hz)
    fly = flight_power_w(scenario, fv)
    comm = cm.energy / N
    opti.minimize(fly + comm)
    lo = np.asarray(scenario.tmin)[: fv.rows, None] * np.ones((1, N - 2))
    hi = np.asarray(scenario.tmax)[: fv.rows, None] * np.ones((1, N - 2))
    if settings.trust_radius_m is not None:
        lo, hi = fv.trust_bounds(scenario, traj0, settings.trust_radius_m)
    fv.set_bounds(opti, lo, hi)
    fv.set_initial(opti, scenario, traj0)
    s0 = _set_start(opti, scenario, cm, traj0, schedule, rate_bps_hz)
    ipopt.use_ipopt(opti, settings.options(extra=dict(settings.ipopt_extra)),
                    hess_lag=ipopt.sign_corrected_hessian(opti)
                    if settings.sign_corrected_hessian else None)
    out = ipopt.solve_opti(opti, limited=True)
    interrupt.check()
    wall = time.perf_counter() - t0
    sol = out.sol if out.ok else out.last     # an iteration limit still gives a point
    if sol is None:
        return DirectResult(vocab.SOLVER_FAILURE, traj0, float("nan"), float("nan"), s0, u1, u2,
                            out.iterations, wall, f"IPOPT: {out.status}")
    traj = fv.trajectory(scenario, sol.value(fv.x))
    return DirectResult(vocab.SOLVED if out.ok else vocab.SOLVER_FAILURE, traj,
                        float(sol.value(fly + comm)), float(sol.value(comm)),
                        np.asarray(sol.value(cm.S)).reshape(u1.size, N), u1, u2,
                        out.iterations, wall, f"IPOPT: {out.status}")


@dataclass
class _CommModel:
    """The direct NLP's communication part: options, variables and energy (internal).

    ``S``, ``R1`` (n_opt, N): shares and first-user rates; ``R2``, ``W`` (n_noma, N) or
    None: second-user rates and the SIC stage-I epigraph of 1/f; ``energy``: the
    time-shared energy sum_n sum_o s P(r) (W x slots).
    """

    u1: np.ndarray
    u2: np.ndarray
    S: Any
    R1: Any
    R2: Any
    W: Any
    energy: Any


def _comm_model(opti: ca.Opti, scenario: Scenario, T: Any, u1: np.ndarray, u2: np.ndarray,
                rate_margin_bps_hz: float) -> _CommModel:
    """Variables, C4 (peak power), C5 (R_min + margin) and the energy at positions T (3, N)."""
    N = scenario.N
    s2, p_peak = scenario.noise_w, scenario.p_peak_w
    n_opt = u1.size
    noma = u2 >= 0
    # exact gains (inverse, scaled by the noise: s2 / f, so powers are s2 u (2^r - 1))
    inv: dict[tuple[int, str], Any] = {}

    def inv_gain(k: int, role: str) -> Any:
        same = role == vocab.ROLE_OMA and scenario.eps_oma == scenario.eps_sic
        key = (k, vocab.ROLE_SIC if same else role)
        if key not in inv:
            inv[key] = s2 / gain_expr(scenario, T, k, key[1])
        return inv[key]

    # per-slot rates r while an option is on; its rate share s r and energy s P(r)
    S = opti.variable(n_opt, N)
    R1 = opti.variable(n_opt, N)
    R2 = opti.variable(int(noma.sum()), N) if noma.any() else None
    W = opti.variable(int(noma.sum()), N) if noma.any() else None
    opti.subject_to(opti.bounded(0.0, S, 1.0))
    opti.subject_to(ca.sum1(S) <= 1.0)
    r_hi = 40.0
    opti.subject_to(opti.bounded(0.0, R1, r_hi))
    energy = 0
    rate_rows: list[Any] = [0] * scenario.K
    j = 0
    for o in range(n_opt):
        k = int(u1[o])
        if not noma[o]:
            a_inv = inv_gain(k, vocab.ROLE_OMA)
            p = RateModel.slot_total_power(R1[o, :], 0.0, a_inv, 0.0)
        else:
            kp = int(u2[o])
            a_inv = inv_gain(k, vocab.ROLE_SIC)
            opti.subject_to(W[j, :] >= inv_gain(kp, vocab.ROLE_NSIC))
            opti.subject_to(W[j, :] >= a_inv)
            opti.subject_to(opti.bounded(0.0, R2[j, :], r_hi))
            p = RateModel.slot_total_power(R1[o, :], R2[j, :], a_inv, W[j, :] - a_inv)
            rate_rows[kp] = rate_rows[kp] + ca.sum2(S[o, :] * R2[j, :])
            j += 1
        opti.subject_to(p / p_peak <= 1.0)                               # C4
        energy = energy + ca.sum2(S[o, :] * p)
        rate_rows[k] = rate_rows[k] + ca.sum2(S[o, :] * R1[o, :])
    for k in np.flatnonzero(scenario.rmin > 0):
        target = scenario.rmin[k] + rate_margin_bps_hz
        opti.subject_to(rate_rows[int(k)] / (N * target) >= 1.0)              # C5
    return _CommModel(u1, u2, S, R1, R2, W, energy)


def flight_power_w(scenario: Scenario, fv: Any) -> Any:
    """Average flight power P_h(|v_h|) + G v_z of the N - 1 segments (smoothed |v_h|)."""
    V = fv.velocities
    speed = ca.sqrt(V[0, :] ** 2 + V[1, :] ** 2 + _SPEED_SMOOTHING_MPS**2)
    power = flight.power_from_speeds_w(scenario.uav, speed, V[2, :], scenario.flight_model)
    return ca.sum2(power) / (scenario.N - 1)


def _set_start(opti: ca.Opti, scenario: Scenario, cm: _CommModel, traj0: np.ndarray,
               schedule: np.ndarray, rate_bps_hz: np.ndarray) -> np.ndarray:
    """Initial shares, rates and epigraph values of the binary start; returns the shares."""
    u1, u2 = cm.u1, cm.u2
    noma = u2 >= 0
    p_peak = scenario.p_peak_w
    rates = RateModel(scenario.noise_w)
    s0, r10, r20 = _start_values(scenario, schedule, rate_bps_hz, u1, u2)
    # an option that is off starts at half its peak-power rate: at s = 0 and r = 0 the
    # gradient of s r vanishes in both, and the option could never switch on
    for o in range(u1.size):
        off = s0[o] <= 0
        cap1 = rates.peak_capacity_bps_hz(scenario.noise_w / _inv_value(
            scenario, traj0, int(u1[o]), vocab.ROLE_OMA if not noma[o] else vocab.ROLE_SIC), p_peak)
        r10[o, off] = 0.5 * cap1[off]
        if noma[o]:
            cap2 = rates.peak_capacity_bps_hz(
                scenario.noise_w / _inv_value(scenario, traj0, int(u2[o]), vocab.ROLE_NSIC), p_peak)
            r10[o, off] = 0.25 * cap1[off]
            r20[o, off] = 0.25 * cap2[off]
    opti.set_initial(cm.S, s0)
    opti.set_initial(cm.R1, r10)
    if cm.R2 is not None:
        opti.set_initial(cm.R2, r20[noma])
        g0 = {}
        for jj, o in enumerate(np.flatnonzero(noma)):
            k, kp = int(u1[o]), int(u2[o])
            g0[jj] = np.maximum(_inv_value(scenario, traj0, kp, vocab.ROLE_NSIC),
                                _inv_value(scenario, traj0, k, vocab.ROLE_SIC))
        opti.set_initial(cm.W, np.vstack([g0[jj] for jj in range(len(g0))]))
    return s0


def _inv_value(scenario: Scenario, traj: np.ndarray, k: int, role: str) -> np.ndarray:
    """s2 / f at a NumPy trajectory, from the same CasADi expression (no drift)."""
    T = ca.DM(np.asarray(traj, dtype=float).T)
    return scenario.noise_w / np.asarray(ca.evalf(gain_expr(scenario, T, k, role))).ravel()


def resample_trajectory(trajectory_m: np.ndarray, n: int) -> np.ndarray:
    """A trajectory (M, 3) resampled to n positions by a cubic spline in the slot index.

    The result keeps the endpoints; it is not projected onto the flight constraints
    (``initial_trajectories.project_flight_constraints`` does that).
    """
    from scipy.interpolate import CubicSpline

    traj = np.asarray(trajectory_m, dtype=float)
    u = np.linspace(0.0, 1.0, traj.shape[0])
    out = CubicSpline(u, traj, axis=0)(np.linspace(0.0, 1.0, n))
    out[0], out[-1] = traj[0], traj[-1]
    return out


def coarse_trajectory(scenario: Scenario, init_trajectory_m: np.ndarray,
                      sp1: Any, allow_noma: bool = True,
                      fixed_altitude_m: float | None = None, rate_margin_bps_hz: float = 0.0,
                      settings: DirectSettings | None = None,
                      project: Any = None) -> tuple[DirectResult, np.ndarray]:
    """The direct NLP on a coarse slot grid, resampled to the scenario's N.

    Parameters
    ----------
    init_trajectory_m : (N, 3) start (m); need not meet R_min.
    sp1 : callable (scenario, trajectory) -> SchedulingResult on the coarse grid (its
        design starts the NLP when solved; else every option starts off).
    project : callable (scenario, trajectory) -> flyable trajectory (C9-C14), applied
        on the coarse grid before and on the fine grid after the solve.

    Returns
    -------
    (DirectResult on the coarse grid, (N, 3) fine trajectory).
    """
    settings = settings or DirectSettings()
    nc = min(scenario.N, settings.coarse_slots)
    coarse = scenario.replace(N=nc) if nc != scenario.N else scenario
    start = resample_trajectory(init_trajectory_m, nc)
    if project is not None and nc != scenario.N:
        start = project(coarse, start)
    res = sp1(coarse, start)
    if res.status == vocab.SOLVED:
        schedule, rates = res.schedule, res.rate_bps_hz
    else:
        schedule, rates = np.full((nc, 2), -1), np.zeros((nc, scenario.K))
    out = solve_direct(coarse, start, schedule, rates, allow_noma, fixed_altitude_m,
                       rate_margin_bps_hz, settings)
    fine = resample_trajectory(out.trajectory_m, scenario.N)
    if project is not None:
        fine = project(scenario, fine)
    return out, fine
