"""Proofs of infeasibility that hold for every trajectory, checked before any solve.

A proof here needs only the scenario: when one applies, no choice of trajectory,
schedule, powers or phases satisfies the problem's constraints, so a run can stop with
exit status 3 ("infeasible") before building a model, and the message names the proof.

Flight geometry (C9-C14). The UAV moves ``tau v[n]`` in each of the N - 1 segments with
``|v[n]| <= vmax`` (C9, C14), so every trajectory from ``t0`` (C10) to ``tF`` (C11)
satisfies ``|tF - t0| <= (N - 1) tau vmax``. When the start-to-end distance is larger,
the problem is infeasible for every trajectory. The converse also holds: otherwise the
straight line at constant speed lies in the (convex) box C12 and has zero acceleration
(C13), so the flight constraints alone are satisfiable exactly when this proof does not
apply (``flight_geometry_proof`` returns None).

Rate targets (``rate_bound_proof``, issue 9). At slot n the UAV lies in the box and
within n tau vmax of t0 and (N - 1 - n) tau vmax of tF; over that set every
outage-guaranteed gain is bounded above (``gain_upper_bounds``), and rates grow with the
gains, so the time-sharing relaxation at those bounds (``timesharing``) bounds every
trajectory's rates. Its certified dual bound below the targets is a proof for every
trajectory. It costs seconds at N = 500 (ncx2 quantiles, an LP), so the optimizer calls
it only when it has no design (``proofs`` keeps to the cheap geometry check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from irs_casadi.common import InfeasibleError
from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario

#: relative slack before a proof is claimed (a trajectory at exactly the limit is feasible)
PROOF_RTOL = 1e-9


@dataclass(frozen=True)
class Proof:
    """A proof of infeasibility for every trajectory.

    Attributes
    ----------
    name : short name of the argument, e.g. "start-to-end distance".
    message : one line with the numbers that prove it.
    """

    name: str
    message: str

    def __str__(self) -> str:
        return f"{self.name}: {self.message}"


def reach_m(scenario: Scenario) -> float:
    """The farthest the UAV can get from ``t0`` in the flight time: (N - 1) tau vmax (m)."""
    return (scenario.N - 1) * scenario.tau_s * scenario.vmax_mps


def start_to_end_m(scenario: Scenario) -> float:
    """Distance |tF - t0| (m)."""
    return float(np.linalg.norm(np.asarray(scenario.tF_m) - np.asarray(scenario.t0_m)))


def flight_geometry_proof(scenario: Scenario) -> Proof | None:
    """The start-to-end distance against vmax and the flight time, or None.

    Returns a ``Proof`` when |tF - t0| > (N - 1) tau vmax (no trajectory reaches tF in
    time); None when the straight line t0 -> tF is flyable (then C9-C14 are feasible).
    """
    dist, reach = start_to_end_m(scenario), reach_m(scenario)
    if dist <= reach * (1.0 + PROOF_RTOL):
        return None
    flight_s = (scenario.N - 1) * scenario.tau_s
    need_mps = dist / flight_s
    need_s = dist / scenario.vmax_mps
    return Proof(
        "start-to-end distance",
        f"|tF - t0| = {dist:.6g} m but the UAV flies at most vmax (N - 1) tau = "
        f"{scenario.vmax_mps:.6g} m/s x {flight_s:.6g} s = {reach:.6g} m (needs "
        f"vmax_mps >= {need_mps:.6g} or T_s >= {_t_needed_s(scenario, need_s):.6g}); "
        f"no trajectory is feasible")


def _t_needed_s(scenario: Scenario, need_flight_s: float) -> float:
    # (N - 1) T / N >= need  <=>  T >= need N / (N - 1); round up in the last digit shown
    t = need_flight_s * scenario.N / (scenario.N - 1)
    return math.ceil(t * 1e4) / 1e4 if t < 1e6 else t


# ---------------------------------------------------------------------- rate targets
#: points of the geometric variance grid of :func:`gain_upper_bounds`
_VAR_GRID = 32
#: ratio of the geometric grid the bounds are widened onto before evaluation
_ROUND_RATIO = 1.01


def distance_bounds_m(scenario: Scenario, point_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on the distance from the UAV at slot n to a fixed point, over every trajectory.

    The position of slot n (0-based; t[0] = t0, t[N-1] = tF) lies in the box C12 and
    within n tau vmax of t0 and (N - 1 - n) tau vmax of tF (C9, C14). The distance to
    an intersection of sets is at least the distance to each of them, and at most the
    distance to either ball's centre plus its radius, and to the farthest box corner.

    Parameters
    ----------
    point_m : array (3,), metres.

    Returns
    -------
    (lo, hi): arrays (N,), metres.
    """
    p = np.asarray(point_m, dtype=float)
    n = np.arange(scenario.N)
    step = scenario.tau_s * scenario.vmax_mps
    r0, r1 = n * step, (scenario.N - 1 - n) * step
    d0 = float(np.linalg.norm(p - np.asarray(scenario.t0_m)))
    d1 = float(np.linalg.norm(p - np.asarray(scenario.tF_m)))
    box = float(np.linalg.norm(np.maximum(np.maximum(scenario.tmin - p, p - scenario.tmax), 0)))
    far = float(np.linalg.norm(np.maximum(np.abs(scenario.tmin - p), np.abs(scenario.tmax - p))))
    lo = np.maximum.reduce([np.maximum(d0 - r0, 0.0), np.maximum(d1 - r1, 0.0),
                            np.full(scenario.N, box)])
    hi = np.minimum.reduce([d0 + r0, d1 + r1, np.full(scenario.N, far)])
    return lo, np.maximum(hi, lo)


def gain_upper_bounds(scenario: Scenario) -> dict[str, np.ndarray]:
    """Upper bounds of the outage-guaranteed gain f of each role at every reachable point.

    For h ~ CN(mu, s2), f = s2 g(|mu|^2 / s2) with g(rho) = ncx2.ppf(eps, 2, 2 rho) / 2
    increasing (``outage.gain_from_stats``); f increases with |mu| at fixed s2 (the
    Rician law is stochastically increasing in |mu|). With |mu| <= m and s2 in
    [v_lo, v_hi] (from the distance bounds of :func:`distance_bounds_m` and the
    Rician factor range [kappa_min, kappa_max]), on each cell [v_i, v_i+1] of a
    geometric grid f <= v_i+1 g(m^2 / v_i); the largest cell value bounds f. Perfect
    CSI: the pure-LoS gain, decreasing in every distance.

    Returns
    -------
    {"sic", "nsic", "oma"} -> arrays (N, K) (W/W), >= the gain of every trajectory.
    """
    N, K = scenario.N, scenario.K
    beta0 = scenario.beta0
    ar_lo, ar_hi = distance_bounds_m(scenario, scenario.irs)
    out = {r: np.zeros((N, K)) for r in (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA)}
    kmin, kmax = scenario.kappa_min, scenario.kappa_max
    for k in range(K):
        u = scenario.users[k]
        ag_lo, ag_hi = distance_bounds_m(scenario, u)
        ag_lo = np.maximum(ag_lo, 1e-9)
        d_rg = float(np.linalg.norm(u - scenario.irs))
        pl_lo = beta0 / ag_lo**scenario.alpha_ag          # largest direct path gain
        pl_hi_d = beta0 / ag_hi**scenario.alpha_ag
        if scenario.use_irs:
            cas_lo = np.maximum(ar_lo, 1e-9) ** scenario.alpha_ar * d_rg**scenario.alpha_rg
            cas_hi = ar_hi**scenario.alpha_ar * d_rg**scenario.alpha_rg
        if scenario.perfect_csi:
            a_d = np.sqrt(pl_lo)
            a_r = np.sqrt(beta0**2 / cas_lo) if scenario.use_irs else 0.0 * a_d
            M = scenario.M if scenario.use_irs else 0
            out[vocab.ROLE_SIC][:, k] = out[vocab.ROLE_OMA][:, k] = (a_d + M * a_r) ** 2
            nsic_amp = a_d if scenario.nsic_mean == "worst" else a_d + a_r
            out[vocab.ROLE_NSIC][:, k] = nsic_amp**2 if scenario.use_irs else (a_d + M * a_r) ** 2
            continue
        a_dl = np.sqrt(pl_lo * kmax / (1.0 + kmax))      # kappa / (1 + kappa) increasing
        v_hi = pl_lo / (1.0 + kmin)
        v_lo = pl_hi_d / (1.0 + kmax)
        if scenario.use_irs:
            a_rl = np.sqrt(beta0**2 * scenario.kappa_rg / ((1.0 + scenario.kappa_rg) * cas_lo))
            mf = scenario.M if scenario.irs_variance == "m" else scenario.M**2
            v_hi = v_hi + mf * beta0**2 / ((1.0 + scenario.kappa_rg) * cas_lo)
            v_lo = v_lo + mf * beta0**2 / ((1.0 + scenario.kappa_rg) * cas_hi)
            means = {vocab.ROLE_SIC: a_dl + scenario.M * a_rl,
                     vocab.ROLE_OMA: a_dl + scenario.M * a_rl,
                     vocab.ROLE_NSIC: a_dl if scenario.nsic_mean == "worst" else a_dl + a_rl}
        else:
            means = {r: a_dl for r in out}
        for role, m in means.items():
            out[role][:, k] = _gain_bound(m, v_lo, v_hi, scenario.eps(role))
    return out


def _rounded(x: np.ndarray, up: bool) -> np.ndarray:
    """x rounded up (or down) onto the geometric grid of ratio ``_ROUND_RATIO``."""
    e = np.log(np.maximum(x, 1e-300)) / np.log(_ROUND_RATIO)
    return _ROUND_RATIO ** (np.ceil(e) if up else np.floor(e))


def _gain_bound(m: np.ndarray, v_lo: np.ndarray, v_hi: np.ndarray, eps: float) -> np.ndarray:
    """max of f(|mu|, s2) over |mu| <= m, s2 in [v_lo, v_hi] (upper bound), arrays (N,).

    The inputs are first widened onto a coarse geometric grid (m and v_hi up, v_lo down:
    still valid bounds) so that slots with nearly equal bounds share one evaluation.
    """
    from irs_casadi.system import outage

    key = np.column_stack([_rounded(m, True), _rounded(v_lo, False), _rounded(v_hi, True)])
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    mu, lo, hi = uniq[:, 0], uniq[:, 1], np.maximum(uniq[:, 2], uniq[:, 1])
    ratio = np.linspace(0.0, 1.0, _VAR_GRID + 1)
    grid = lo[:, None] * (hi / lo)[:, None] ** ratio[None, :]          # (U, G + 1)
    cell = grid[:, 1:] * outage.gain_from_stats(
        np.broadcast_to(mu[:, None], grid[:, :-1].shape) / np.sqrt(grid[:, :-1]),
        np.ones_like(grid[:, :-1]), eps)
    return cell.max(axis=1)[np.ravel(inv)]


def rate_bound_proof(scenario: Scenario, allow_noma: bool = True) -> Proof | None:
    """The time-sharing bound over the reachable set, else the motion-aware bound: a
    proof for every trajectory, or None.

    Rates grow with the gains, so the targets of every trajectory, schedule and power
    allocation are at most those of the time-sharing relaxation
    (``timesharing.relax``) at the gain upper bounds of :func:`gain_upper_bounds`; when
    its certified dual bound on the common margin is negative, no trajectory meets
    the rate targets (for NOMA schemes and OMA alike: OMA is a subset of the options).
    When it does not apply, the cell-graph bound along every flyable path
    (``motion_bound``, issue 20) is tried. ``allow_noma=False`` (OMA-only schemes)
    makes the second bound tighter; the default is valid for every scheme.
    """
    from . import motion_bound
    from .scheduling import timesharing

    if not np.any(scenario.rmin > 0):
        return None
    ts = timesharing.relax(scenario, gain_upper_bounds(scenario), allow_noma=True)
    if ts.infeasible:
        return Proof("rate targets over the reachable set",
                     f"{ts.proof_message()} with gains bounded above at every position the "
                     f"UAV can reach in each slot; no trajectory is feasible")
    if flight_geometry_proof(scenario) is not None:
        return None
    found = motion_bound.motion_proof(scenario, allow_noma)
    return None if found is None else Proof(*found)


def no_design_proof(scenario: Scenario, allow_noma: bool = True,
                    time_budget_s: float = 30.0) -> Proof | None:
    """For a run that found no design and whose :func:`rate_bound_proof` did not apply:
    the cell-graph bound on the finest grids (``motion_bound.finest_settings``, down to
    1.7 m cells), then the bound split into families of paths
    (``path_families.branch_proof``, within ``time_budget_s`` seconds): a proof for every
    trajectory, or None."""
    if not np.any(scenario.rmin > 0) or flight_geometry_proof(scenario) is not None:
        return None
    from . import motion_bound, path_families

    found = motion_bound.motion_proof(scenario, allow_noma, motion_bound.finest_settings())
    if found is None:
        found = path_families.branch_proof(scenario, allow_noma, time_budget_s)
    return None if found is None else Proof(*found)


def proofs(scenario: Scenario) -> list[Proof]:
    """Every proof of infeasibility for every trajectory that applies (empty: none)."""
    out = []
    p = flight_geometry_proof(scenario)
    if p is not None:
        out.append(p)
    return out


def check(scenario: Scenario) -> None:
    """Raise ``InfeasibleError`` naming the first proof that applies."""
    found = proofs(scenario)
    if found:
        raise InfeasibleError(str(found[0]), proof=found[0])
