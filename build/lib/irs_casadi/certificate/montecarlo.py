"""The outage of a design from its saved arrays: decoding thresholds, Monte-Carlo and
analytic outage.

- ``outage_monte_carlo``: per-slot and pooled per-user outage frequencies from the
  FULL M-element vector channel (``channel.sample_effective_channel``) with the IRS
  phases the schedule implies (Theorem 1, aligned to the SIC/OMA user; the non-SIC
  user sees its partner's phases), chunked over slots to bound memory.
- ``outage_analytic``: the same events with the closed-form distribution of h
  (mean with the phases actually set, total variance), no sampling; perfect-CSI
  scenarios are deterministic.

Outage events (PAPER-NOTES 5, 6), slot [k, k'] with k the SIC user:
SIC user k fails if |h_k|^2 < max(thr_I, thr_II), thr_II = sigma^2 (2^r_k - 1)/p_k
(own message) and thr_I = sigma^2 (2^r_k' - 1)/(p_k' - p_k (2^r_k' - 1)) (stage I:
the partner's message under its own interference); the non-SIC user k' fails if
|h_k'|^2 < thr_I(h_k'); an OMA user fails if |h|^2 < sigma^2 (2^r - 1)/p.

Reads the system model only (never the optimizer or the surrogate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.system import (
    ROLE_NAMES,
    Scenario,
    Schedule,
    ServedEntries,
    channel,
    noma,
    outage,
    phase,
)
from irs_casadi.system import ROLE_OMA as _OMA
from irs_casadi.system import ROLE_SIC as _SIC

#: Relative margin of a deterministic (perfect-CSI) decision |h|^2 < thr: an
#: allocation exactly at capacity is not an outage because of rounding.
DETERMINISTIC_RTOL = 1e-9
#: Upper estimate of the bytes per (realization x IRS element) alive while one chunk is
#: drawn (normals, complex copies, conjugate); sizes the chunks of slots.
_BYTES_PER_SAMPLE = 96


# ---------------------------------------------------------------------- served entries
def served_entries(schedule: ArrayLike, K: int) -> ServedEntries:
    """Served (slot, user, partner, role) entries of a valid schedule (decoded by
    ``Schedule``, the one decoder).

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


def check_arrays(scenario: Scenario, trajectory_m: ArrayLike, schedule: ArrayLike,
                 power_w: ArrayLike, rate_bps_hz: ArrayLike, finite: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The design's arrays as floats: trajectory (N, 3) m, schedule (N, 2), powers (N, K)
    W and rates (N, K) bit/s/Hz.

    Raises
    ------
    ValueError
        ``<name>: expected shape ...`` for a wrong shape; ``<name>: contains non-finite
        values`` when ``finite`` and an entry is NaN or infinite.
    """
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
    role : array (N, K) of str, the role's name (``ROLE_NAMES``: "oma", "sic", "nsic"),
        "" where not served.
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
    t, sched, p, r = check_arrays(scenario, trajectory_m, schedule, power_w, rate_bps_hz)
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
    t, sched, p, r = check_arrays(scenario, trajectory_m, schedule, power_w, rate_bps_hz)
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
