"""Independent evaluation of a design from its saved arrays: outage and certificate.

- ``outage_monte_carlo``: per-slot and pooled per-user outage frequencies from the
  FULL M-element vector channel (``channel.sample_effective_channel``) with the IRS
  phases the schedule implies (Theorem 1, aligned to the SIC/OMA user; the non-SIC
  user sees its partner's phases), chunked over slots to bound memory.
- ``outage_analytic``: the same events with the closed-form distribution of h
  (mean with the phases actually set, total variance), no sampling; perfect-CSI
  scenarios are deterministic.
- ``certify``: every constraint C1-C15 of problem ``proposed_formulation_origion``,
  the objective recomputed from positions and powers, and the physical flight bound.

Outage events (PAPER-NOTES 5, 6), slot [k, k'] with k the SIC user:
SIC user k fails if |h_k|^2 < max(thr_I, thr_II), thr_II = sigma^2 (2^r_k - 1)/p_k
(own message) and thr_I = sigma^2 (2^r_k' - 1)/(p_k' - p_k (2^r_k' - 1)) (stage I:
the partner's message under its own interference); the non-SIC user k' fails if
|h_k'|^2 < thr_I(h_k'); an OMA user fails if |h|^2 < sigma^2 (2^r - 1)/p.

Never imports the optimizer (scheduling, trajectory, alternating, gains, surrogate,
network).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.results import Result
from irs_casadi.system import (
    ROLE_NAMES,
    Scenario,
    Schedule,
    ServedEntries,
    channel,
    flight,
    noma,
    outage,
    phase,
)
from irs_casadi.system import ROLE_NSIC as _NSIC
from irs_casadi.system import ROLE_OMA as _OMA
from irs_casadi.system import ROLE_SIC as _SIC

from . import binomial_test as outage_test
from .report import CERTIFICATE_SCHEMA, Certificate, Check, _Checker

# the certificate's data (Check, Certificate) and its checker live in ``certificate``;
# their names stay importable from here
__all__ = ["CERTIFICATE_SCHEMA", "DETERMINISTIC_RTOL", "Certificate", "Check", "OutageReport",
           "certify", "entry_eps", "entry_thresholds", "objective_w", "outage_analytic",
           "outage_monte_carlo", "schedule_violations", "served_entries", "served_mask"]

#: Relative margin of a deterministic (perfect-CSI) decision |h|^2 < thr: an
#: allocation exactly at capacity is not an outage because of rounding.
DETERMINISTIC_RTOL = 1e-9
#: Upper estimate of the bytes per (realization x IRS element) alive while one chunk is
#: drawn (normals, complex copies, conjugate); sizes the chunks of slots.
_BYTES_PER_SAMPLE = 96


# ---------------------------------------------------------------------- served entries
# The schedule is decoded in one place, ``schedule.Schedule`` (plain data); the names
# below keep the old import paths of this module working.
def served_entries(schedule: ArrayLike, K: int) -> ServedEntries:
    """Served (slot, user, partner, role) entries of a valid schedule.

    Parameters
    ----------
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user], [-1, -1] idle.
    K : number of users.

    Raises
    ------
    ValueError
        ``schedule: ...`` when an entry is not an integer in -1..K-1 or a slot mixes
        -1 with a user.
    """
    return Schedule.from_array(schedule, K).served_entries()


def schedule_violations(schedule: ArrayLike, K: int) -> int:
    """Number of invalid schedule entries (C1/C2): non-integers, out of -1..K-1, or a
    slot with exactly one -1 (``Schedule.violations``)."""
    return Schedule.violations(schedule, K)


def served_mask(schedule: ArrayLike, K: int) -> np.ndarray:
    """Boolean (N, K): user k is scheduled in slot n (valid schedule)."""
    return Schedule.from_array(schedule, K).served_mask()


def entry_thresholds(scenario: Scenario, entries: ServedEntries, power_w: ArrayLike,
                     rate_bps_hz: ArrayLike) -> np.ndarray:
    """Outage threshold x of every served entry: outage iff |h|^2 < x.

    Parameters
    ----------
    power_w, rate_bps_hz : arrays (N, K), W and bit/s/Hz.

    Returns
    -------
    array (B,) (W/W); ``inf`` where the rate cannot be decoded at any gain.
    """
    p_all = np.asarray(power_w, dtype=float)
    r_all = np.asarray(rate_bps_hz, dtype=float)
    s2 = scenario.noise_w
    p = p_all[entries.slot, entries.user]
    r = r_all[entries.slot, entries.user]
    pp = p_all[entries.slot, entries.partner]
    rp = r_all[entries.slot, entries.partner]
    rm = noma.RateModel(s2)
    direct = rm.threshold_direct(r, p)
    # stage I at the SIC user: the partner's message under the SIC user's power
    stage1 = rm.threshold_interfered(rp, pp, p)
    own_nsic = rm.threshold_interfered(r, p, pp)
    return np.select([entries.role == _OMA, entries.role == _SIC],
                     [direct, np.maximum(stage1, direct)], own_nsic)


def entry_eps(scenario: Scenario, entries: ServedEntries) -> np.ndarray:
    """Tolerated outage of every served entry (eps_oma, eps_sic, eps_nsic), shape (B,)."""
    eps = np.array([scenario.eps_oma, scenario.eps_sic, scenario.eps_nsic])
    return eps[entries.role]


def _phases(scenario: Scenario, trajectory_m: np.ndarray, schedule: np.ndarray,
            phases_rad: ArrayLike | None) -> np.ndarray | None:
    if not scenario.use_irs:
        return None
    if phases_rad is not None:
        ph = np.asarray(phases_rad, dtype=float)
        if ph.shape != (trajectory_m.shape[0], scenario.M):
            raise ValueError(f"phases_rad: expected shape {(trajectory_m.shape[0], scenario.M)}"
                             f", got {ph.shape}")
        return ph
    return phase.schedule_phases_rad(scenario, trajectory_m, schedule)


def _to_table(n: int, K: int, entries: ServedEntries, values: np.ndarray) -> np.ndarray:
    out = np.full((n, K), np.nan)
    out[entries.slot, entries.user] = values
    return out


def _check_arrays(scenario: Scenario, trajectory_m: ArrayLike, schedule: ArrayLike,
                  power_w: ArrayLike, rate_bps_hz: ArrayLike, finite: bool = True
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n, k = scenario.N, scenario.K
    out = []
    for name, value, shape in (("trajectory_m", trajectory_m, (n, 3)),
                               ("schedule", schedule, (n, 2)), ("power_w", power_w, (n, k)),
                               ("rate_bps_hz", rate_bps_hz, (n, k))):
        arr = np.asarray(value, dtype=float)
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
        if finite and not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains non-finite values")
        out.append(arr)
    return out[0], out[1], out[2], out[3]


# ---------------------------------------------------------------------- outage
@dataclass(frozen=True)
class OutageReport:
    """Monte-Carlo outage of a design.

    Attributes
    ----------
    per_slot : array (N, K), outage frequency per slot and user; NaN where not served.
    pooled : array (K,), outage frequency over all of a user's served slots; NaN if never
        served.
    n_real : realizations per served (slot, user).
    trials : int array (K,), number of trials behind ``pooled`` (served slots x n_real).
    eps : array (N, K), the tolerated outage of each served entry (by role); NaN elsewhere.
    threshold_slot : array (N, K), eps + 3 sqrt(eps (1 - eps) / n_real).
    threshold_pooled : array (K,), e + 3 sqrt(e (1 - e) / trials) with e the mean eps of
        the user's entries (an upper bound of the binomial spread of a feasible design).
    role : array (N, K) of str, "oma", "sic", "nsic" or "" (not served).
    """

    per_slot: np.ndarray
    pooled: np.ndarray
    n_real: int
    trials: np.ndarray
    eps: np.ndarray
    threshold_slot: np.ndarray
    threshold_pooled: np.ndarray
    role: np.ndarray

    def pooled_excess(self) -> np.ndarray:
        """pooled - threshold_pooled per user, shape (K,) (> 0: outage constraint fails)."""
        return self.pooled - self.threshold_pooled


def outage_monte_carlo(scenario: Scenario, trajectory_m: ArrayLike, schedule: ArrayLike,
                       power_w: ArrayLike, rate_bps_hz: ArrayLike, n_real: int = 1000,
                       rng: np.random.Generator | None = None, *,
                       phases_rad: ArrayLike | None = None,
                       max_chunk_bytes: int = 256 * 2**20) -> OutageReport:
    """Monte-Carlo outage of a design with the full M-element vector channel.

    Parameters
    ----------
    scenario : the scenario the design is for.
    trajectory_m : array (N, 3), UAV positions (m).
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user], [-1, -1] idle.
    power_w : array (N, K), transmit powers (W).
    rate_bps_hz : array (N, K), allocated rates (bit/s/Hz).
    n_real : realizations per served (slot, user).
    rng : numpy Generator, the only source of randomness (required; there is no default
        stream).
    phases_rad : array (N, M) of IRS phases (rad); None: the phases the schedule implies
        (``phase.schedule_phases_rad``).
    max_chunk_bytes : memory budget of one chunk of slots (bytes).

    Returns
    -------
    OutageReport
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng: expected a numpy.random.Generator")
    if int(n_real) < 1:
        raise ValueError(f"n_real: must be >= 1, got {n_real!r}")
    n_real = int(n_real)
    t, sched, p, r = _check_arrays(scenario, trajectory_m, schedule, power_w, rate_bps_hz)
    n, K = scenario.N, scenario.K
    entries = served_entries(sched, K)
    thr = entry_thresholds(scenario, entries, p, r)
    if scenario.perfect_csi:
        thr = thr * (1.0 - DETERMINISTIC_RTOL)
    ph = _phases(scenario, t, sched, phases_rad)
    per_entry = _BYTES_PER_SAMPLE * n_real * (scenario.M if scenario.use_irs else 1)
    chunk = max(1, int(max_chunk_bytes) // per_entry)
    users = scenario.users
    counts = np.zeros(entries.slot.size, dtype=np.int64)
    for start in range(0, entries.slot.size, chunk):
        sl = slice(start, start + chunk)
        slots = entries.slot[sl]
        h = channel.sample_effective_channel(scenario, t[slots], users[entries.user[sl]],
                                             None if ph is None else ph[slots], n_real, rng)
        gain = h.real * h.real + h.imag * h.imag
        counts[sl] = np.count_nonzero(gain < thr[sl, None], axis=1)
    freq = counts / n_real
    eps_e = entry_eps(scenario, entries)
    trials = np.bincount(entries.user, minlength=K) * n_real
    fails = np.bincount(entries.user, weights=counts, minlength=K)
    eps_sum = np.bincount(entries.user, weights=eps_e, minlength=K)
    n_e = np.bincount(entries.user, minlength=K)
    with np.errstate(invalid="ignore", divide="ignore"):
        pooled = np.where(trials > 0, fails / np.maximum(trials, 1), np.nan)
        ebar = np.where(n_e > 0, eps_sum / np.maximum(n_e, 1), np.nan)
        thr_pooled = ebar + 3.0 * np.sqrt(ebar * (1.0 - ebar) / np.maximum(trials, 1))
    eps_tab = _to_table(n, K, entries, eps_e)
    role = np.full((n, K), "", dtype=object)
    role[entries.slot, entries.user] = np.asarray(ROLE_NAMES, dtype=object)[entries.role]
    return OutageReport(
        per_slot=_to_table(n, K, entries, freq), pooled=pooled, n_real=n_real,
        trials=trials.astype(np.int64), eps=eps_tab,
        threshold_slot=eps_tab + 3.0 * np.sqrt(eps_tab * (1.0 - eps_tab) / n_real),
        threshold_pooled=thr_pooled, role=role)


def outage_analytic(scenario: Scenario, trajectory_m: ArrayLike, schedule: ArrayLike,
                    power_w: ArrayLike, rate_bps_hz: ArrayLike,
                    phases_rad: ArrayLike | None = None) -> np.ndarray:
    """Exact per-slot outage probability from the closed-form distribution of h.

    h ~ CN(mu, s2) with mu = ``channel.effective_mean`` at the phases actually set and
    s2 = ``channel.effective_variance``: P(|h|^2 < x) = ncx2.cdf(2x/s2, 2, 2|mu|^2/s2).
    Perfect-CSI scenarios are deterministic (``channel.perfect_csi_mean``): 1 or 0.

    Parameters
    ----------
    trajectory_m : array (N, 3) (m).  schedule : int array (N, 2).
    power_w, rate_bps_hz : arrays (N, K), W and bit/s/Hz.
    phases_rad : array (N, M) (rad) or None (the phases the schedule implies).

    Returns
    -------
    array (N, K) of outage probabilities; NaN where not served.
    """
    t, sched, p, r = _check_arrays(scenario, trajectory_m, schedule, power_w, rate_bps_hz)
    entries = served_entries(sched, scenario.K)
    thr = entry_thresholds(scenario, entries, p, r)
    ph = _phases(scenario, t, sched, phases_rad)
    tt = t[entries.slot]
    uu = scenario.users[entries.user]
    pe = None if ph is None else ph[entries.slot]
    if entries.slot.size == 0:
        return np.full((scenario.N, scenario.K), np.nan)
    if scenario.perfect_csi:
        h = channel.perfect_csi_mean(scenario, tt, uu, pe)
        prob = (np.abs(h) ** 2 < thr * (1.0 - DETERMINISTIC_RTOL)).astype(float)
    else:
        mu = channel.effective_mean(scenario, tt, uu, pe)
        s2 = channel.effective_variance(scenario, tt, uu)
        finite = np.isfinite(thr)
        cdf = outage.outage_probability(np.abs(mu), s2, np.where(finite, thr, 0.0))
        prob = np.where(finite, np.where(thr > 0, cdf, 0.0), 1.0)
    return _to_table(scenario.N, scenario.K, entries, prob)


# ---------------------------------------------------------------------- objective
def objective_w(scenario: Scenario, trajectory_m: ArrayLike, power_w: ArrayLike
                ) -> dict[str, float]:
    """Objective of ``proposed_formulation_origion`` recomputed from positions and powers.

    comm_w = mean over slots of sum_k p_k[n]; fly_w = ``flight.average_power`` (the N - 1
    segments between positions, PAPER-NOTES 8); total_w = comm_w + fly_w. All in W.
    """
    comm = float(np.mean(np.sum(np.asarray(power_w, dtype=float), axis=1)))
    fly = flight.average_power(scenario, trajectory_m)
    return {"total_w": comm + fly, "comm_w": comm, "fly_w": fly}


@dataclass(frozen=True)
class _Inputs:
    scenario: Scenario
    trajectory_m: np.ndarray
    velocity_mps: np.ndarray | None
    schedule: np.ndarray
    power_w: np.ndarray
    rate_bps_hz: np.ndarray
    phases_rad: np.ndarray | None
    objective: dict[str, float] | None


def _inputs(obj: Result | Mapping[str, Any]) -> _Inputs:
    if isinstance(obj, Result):
        return _Inputs(obj.scenario_obj(), obj.trajectory_m, obj.velocity_mps, obj.schedule,
                       obj.power_w, obj.rate_bps_hz, obj.phases_rad, dict(obj.objective))
    if not isinstance(obj, Mapping):
        raise ValueError("result_or_arrays: expected a Result or a dict of arrays")
    for key in ("scenario", "trajectory_m", "schedule", "power_w", "rate_bps_hz"):
        if key not in obj:
            raise ValueError(f"{key}: missing key")
    scen = obj["scenario"]
    if not isinstance(scen, Scenario):
        scen = Scenario.from_dict(scen)
    t, sched, p, r = _check_arrays(scen, obj["trajectory_m"], obj["schedule"], obj["power_w"],
                                   obj["rate_bps_hz"], finite=False)
    vel = obj.get("velocity_mps")
    if vel is not None:
        vel = np.asarray(vel, dtype=float)
        if vel.shape != (scen.N, 3):
            raise ValueError(f"velocity_mps: expected shape {(scen.N, 3)}, got {vel.shape}")
    ph = obj.get("phases_rad")
    if ph is not None:
        ph = np.asarray(ph, dtype=float)
        if ph.shape != (scen.N, scen.M):
            raise ValueError(f"phases_rad: expected shape {(scen.N, scen.M)}, got {ph.shape}")
    objective = obj.get("objective")
    return _Inputs(scen, t, vel, sched, p, r, ph,
                   None if objective is None else {k: float(v) for k, v in objective.items()})


def certify(result_or_arrays: Result | Mapping[str, Any], n_real: int = 1000, seed: int = 0,
            rel_tol: float = 1e-6, *, max_chunk_bytes: int = 256 * 2**20) -> Certificate:
    """Check a design against problem ``proposed_formulation_origion`` from its arrays.

    Parameters
    ----------
    result_or_arrays : a ``Result``, or a dict with ``scenario`` (Scenario or dict),
        ``trajectory_m`` (N, 3) m, ``schedule`` (N, 2), ``power_w`` (N, K) W,
        ``rate_bps_hz`` (N, K) and optionally ``velocity_mps`` (N, 3) m/s,
        ``phases_rad`` (N, M) rad, ``objective`` {total_w, comm_w, fly_w} W.
    n_real : Monte-Carlo realizations per served (slot, user).
    seed : seed of the Monte-Carlo generator.
    rel_tol : relative tolerance of every deterministic check.
    max_chunk_bytes : memory budget of one Monte-Carlo chunk (bytes).

    Returns
    -------
    Certificate; ``ok`` is True only if every check holds. The IRS phases are the saved
    ones when present, else the ones the schedule implies (Theorem 1).
    """
    t_start = time.perf_counter()
    x = _inputs(result_or_arrays)
    c = _Checker(float(rel_tol))

    def finish(recomputed: dict[str, float], report: OutageReport | None,
               analytic: np.ndarray | None, mc_test: Any = None) -> Certificate:
        return Certificate(checks=tuple(c.checks), objective_recomputed=recomputed,
                           outage=report, analytic_outage=analytic, n_real=int(n_real),
                           seed=int(seed), rel_tol=float(rel_tol),
                           wall_time_s=time.perf_counter() - t_start, outage_test=mc_test)

    if not _check_finite(c, x):   # a failed run: nothing else can be evaluated
        return finish({}, None, None)
    sched = _check_schedule(c, x)             # C1, C2
    _check_powers(c, x)                       # C3, C4
    _check_rates(c, x, sched)                 # C5
    report, analytic, mc_test = _check_outage(c, x, sched is not None, n_real, seed,
                                              max_chunk_bytes)     # C6-C8
    _check_trajectory(c, x)                   # C9-C14
    _check_phases(c, x)                       # C15
    recomputed = _check_objective(c, x)       # objective, physical flight bound
    return finish(recomputed, report, analytic, mc_test)


def _check_finite(c: _Checker, x: _Inputs) -> bool:
    """All arrays finite (else the design is a failed run)."""
    nonfinite = [name for name in ("trajectory_m", "velocity_mps", "schedule", "power_w",
                                   "rate_bps_hz", "phases_rad")
                 if getattr(x, name) is not None and not np.all(np.isfinite(getattr(x, name)))]
    if nonfinite:
        c.upper("arrays finite", len(nonfinite), 0, 1.0, "arrays",
                "non-finite values in " + ", ".join(nonfinite))
        return False
    c.upper("arrays finite", 0, 0, 1.0, "arrays")
    return True


def _check_schedule(c: _Checker, x: _Inputs) -> Schedule | None:
    """C1/C2: valid schedule, nothing given to users that are not scheduled.

    Returns the decoded schedule, None when it is invalid (later checks are skipped).
    """
    K, p_peak = x.scenario.K, x.scenario.p_peak_w
    bad = Schedule.violations(x.schedule, K)
    c.upper("C1 schedule entries valid", bad, 0, 1.0, "entries",
            f"{bad} entries not integers in -1..{K - 1} or half-idle slots" if bad else "")
    if bad:
        c.skip("C2 power to unscheduled users", "skipped: invalid schedule")
        c.skip("C2 rate to unscheduled users", "skipped: invalid schedule")
        return None
    sched = Schedule.from_array(x.schedule, K)
    mask = sched.served_mask()
    p_un = float(np.max(np.abs(x.power_w[~mask]), initial=0.0))
    r_un = float(np.max(np.abs(x.rate_bps_hz[~mask]), initial=0.0))
    c.upper("C2 power to unscheduled users", p_un, 0.0, p_peak, "W")
    c.upper("C2 rate to unscheduled users", r_un, 0.0, 1.0, "bit/s/Hz")
    return sched


def _check_powers(c: _Checker, x: _Inputs) -> None:
    """C3 (powers >= 0) and C4 (peak power per slot)."""
    p_peak = x.scenario.p_peak_w
    i_min = np.unravel_index(np.argmin(x.power_w), x.power_w.shape)
    c.lower("C3 power >= 0", float(x.power_w[i_min]), 0.0, p_peak, "W",
            f"slot {i_min[0]}, user {i_min[1]}")
    p_sum = np.sum(x.power_w, axis=1)
    n_max = int(np.argmax(p_sum))
    c.upper("C4 peak power", float(p_sum[n_max]), p_peak, p_peak, "W", f"slot {n_max}")


def _check_rates(c: _Checker, x: _Inputs, sched: Schedule | None) -> None:
    """C5: average rate of every user, counting scheduled slots only."""
    if sched is None:
        c.skip("C5 average rate", "skipped: invalid schedule")
        return
    avg = np.mean(np.where(sched.served_mask(), x.rate_bps_hz, 0.0), axis=0)
    rmin = x.scenario.rmin
    short = (rmin - avg) / np.where(rmin > 0, rmin, 1.0)
    k_w = int(np.argmax(short))
    c.lower("C5 average rate", float(avg[k_w]), float(rmin[k_w]),
            float(rmin[k_w]) if rmin[k_w] > 0 else 1.0, "bit/s/Hz", f"user {k_w}")


def _check_outage(c: _Checker, x: _Inputs, valid: bool, n_real: int, seed: int,
                  max_chunk_bytes: int) -> tuple[OutageReport | None, np.ndarray | None, Any]:
    """C6-C8: analytic outage per role and the Monte-Carlo outage test.

    Returns (Monte-Carlo report, analytic outage (N, K), outage test result); Nones
    when the schedule is invalid.
    """
    sc, t, K = x.scenario, x.trajectory_m, x.scenario.K
    report = analytic = mc_test = None
    names = {_SIC: "C6 SIC outage, analytic max", _NSIC: "C7 non-SIC outage, analytic max",
             _OMA: "C8 OMA outage, analytic max"}
    if valid:
        analytic = outage_analytic(sc, t, x.schedule, x.power_w, x.rate_bps_hz, x.phases_rad)
        entries = served_entries(x.schedule, K)
        probs = analytic[entries.slot, entries.user]
        for code in (_SIC, _NSIC, _OMA):
            sel = entries.role == code
            eps = sc.eps(ROLE_NAMES[code])
            if not np.any(sel):
                c.info(names[code], None, eps, "prob", "no slot in this role")
                continue
            j = int(np.argmax(np.where(sel, probs, -np.inf)))
            c.upper(names[code], float(probs[j]), eps, eps, "prob",
                    f"slot {entries.slot[j]}, user {entries.user[j]}")
        def _sample(n_r: int, rng: np.random.Generator) -> OutageReport:
            return outage_monte_carlo(sc, t, x.schedule, x.power_w, x.rate_bps_hz, n_r,
                                      rng=rng, phases_rad=x.phases_rad,
                                      max_chunk_bytes=max_chunk_bytes)

        # exact binomial test per user at a family-wise level, draws seeded by the content
        seed_seq = outage_test.content_seed(
            (t, x.schedule, x.power_w, x.rate_bps_hz, x.phases_rad), sc.to_dict(), seed)
        mc_test, report = outage_test.run(_sample, n_real, seed_seq)
        excess = report.pooled_excess()
        if not mc_test.users:
            c.info("C6-C8 outage, MC binomial test per user", None, None, "p-value",
                   "no user served")
            c.info("C6-C8 outage, MC pooled per user", None, None, "prob", "no user served")
            c.info("C6-C8 outage, MC per-slot max", None, None, "prob", "no user served")
        else:
            w = mc_test.worst()
            c.lower("C6-C8 outage, MC binomial test per user", w.p_value, w.level, w.level,
                    "p-value", f"user {w.user}: {w.failures} failures in {w.trials} trials "
                    f"(eps {w.eps_mean:.4g}), stage {w.stage}; family-wise alpha "
                    f"{mc_test.alpha:g} over {len(mc_test.users)} users")
            kk = int(np.nanargmax(excess))
            c.info("C6-C8 outage, MC pooled per user", float(report.pooled[kk]),
                   float(report.threshold_pooled[kk]), "prob",
                   f"user {kk}, {int(report.trials[kk])} trials, eps + 3 std (not a pass/fail "
                   f"check: the binomial test decides)")
            ex_slot = report.per_slot - report.threshold_slot
            jn, jk = np.unravel_index(np.nanargmax(ex_slot), ex_slot.shape)
            c.info("C6-C8 outage, MC per-slot max", float(report.per_slot[jn, jk]),
                   float(report.threshold_slot[jn, jk]), "prob",
                   f"slot {jn}, user {jk}, {report.n_real} trials (not a pass/fail check)")
    else:
        for code in (_SIC, _NSIC, _OMA):
            c.skip(names[code], "skipped: invalid schedule")
        c.skip("C6-C8 outage, MC binomial test per user", "skipped: invalid schedule")
        c.skip("C6-C8 outage, MC pooled per user", "skipped: invalid schedule")
        c.skip("C6-C8 outage, MC per-slot max", "skipped: invalid schedule")
    return report, analytic, mc_test


def _check_trajectory(c: _Checker, x: _Inputs) -> None:
    """C9-C14: velocities, end points, flight box, acceleration, speed."""
    sc, t = x.scenario, x.trajectory_m
    tau = sc.tau_s
    box_scale = float(np.linalg.norm(sc.tmax - sc.tmin))
    v_seg = flight.segment_velocities_mps(sc, t)
    if x.velocity_mps is not None:
        dv = np.linalg.norm(x.velocity_mps[:-1] - v_seg, axis=1)
        j = int(np.argmax(dv))
        c.upper("C9 velocity = position difference", float(dv[j]), 0.0, sc.vmax_mps, "m/s",
                f"segment {j}")
    else:
        c.info("C9 velocity = position difference", None, 0.0, "m/s", "no velocities given")
    c.upper("C10 start point", float(np.linalg.norm(t[0] - sc.t0_m)), 0.0, box_scale, "m")
    c.upper("C11 end point", float(np.linalg.norm(t[-1] - sc.tF_m)), 0.0, box_scale, "m")
    out_box = np.maximum(np.maximum(sc.tmin - t, t - sc.tmax), 0.0)
    jn, ja = np.unravel_index(np.argmax(out_box), out_box.shape)
    c.upper("C12 flight box", float(out_box[jn, ja]), 0.0, box_scale, "m",
            f"slot {jn}, axis {'xyz'[ja]}")
    if v_seg.shape[0] >= 2:
        acc = np.linalg.norm(np.diff(v_seg, axis=0), axis=1)
        j = int(np.argmax(acc))
        c.upper("C13 acceleration |v[n+1]-v[n]|", float(acc[j]), sc.amax_mps2 * tau,
                sc.amax_mps2 * tau, "m/s", f"segments {j}, {j + 1}")
    else:
        c.info("C13 acceleration |v[n+1]-v[n]|", None, sc.amax_mps2 * tau, "m/s",
               "a single segment")
    speed = np.linalg.norm(v_seg, axis=1)
    j = int(np.argmax(speed))
    c.upper("C14 speed", float(speed[j]), sc.vmax_mps, sc.vmax_mps, "m/s", f"segment {j}")


def _check_phases(c: _Checker, x: _Inputs) -> None:
    """C15: saved IRS phases in [0, 2 pi)."""
    two_pi = 2.0 * np.pi
    if x.phases_rad is not None:
        lo, hi = float(np.min(x.phases_rad)), float(np.max(x.phases_rad))
        c.upper("C15 IRS phases in [0, 2 pi)", max(-lo, hi - two_pi, 0.0), 0.0, two_pi, "rad",
                f"range [{lo:.6g}, {hi:.6g}]")
    else:
        c.info("C15 IRS phases in [0, 2 pi)", None, None, "rad",
               "phases not saved (Theorem 1 phases are in range by construction)")


def _check_objective(c: _Checker, x: _Inputs) -> dict[str, float]:
    """The objective recomputed from positions and powers, and the physical flight bound."""
    sc = x.scenario
    recomputed = objective_w(sc, x.trajectory_m, x.power_w)
    if x.objective is not None:
        for key in ("comm_w", "fly_w", "total_w"):
            if key not in x.objective:
                c.info(f"objective {key} reported = recomputed", None, recomputed[key], "W",
                       "not reported")
                continue
            ref = recomputed[key]
            c.equal(f"objective {key} reported = recomputed", x.objective[key], ref,
                    max(abs(ref), 1e-12), "W")
    else:
        c.info("objective reported = recomputed", None, recomputed["total_w"], "W",
               "no objective reported")
    lb = flight.lower_bound_w(sc)
    c.lower("flight power >= physical bound", recomputed["fly_w"], lb, abs(lb), "W")
    return recomputed
