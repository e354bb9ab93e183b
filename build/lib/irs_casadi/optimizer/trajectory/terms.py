"""Which gains and rates enter subproblem 2, and their true values at a trajectory.

A fixed schedule (``schedule.Schedule``) needs one gain evaluation per (slot, user,
role) and one rate term per served user: a direct term (SIC or OMA user,
log2(1 + p f / s2)) or an interfered term (non-SIC user of a NOMA slot, its gain
min(f^nsic, f^sic) by SIC stage I). Powers are a vector over the served (slot, user)
pairs; the rate terms refer to evaluations and pairs by index. ``evaluate`` computes
the true rates (``noma.RateModel``), the C5 shortfall and the exact flight power.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario, Schedule, flight, noma

if TYPE_CHECKING:
    from ..gains import GainProvider


@dataclass
class Terms:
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

    @property
    def n_ev(self) -> int:
        """Number of gain evaluations E."""
        return len(self.ev_slot)

    def power_vector(self, power_w: np.ndarray) -> np.ndarray:
        """Powers (P,) of the served pairs from an (N, K) array (W)."""
        return np.asarray(power_w, dtype=float)[self.pair_slot, self.pair_user]

    def power_matrix(self, pv: np.ndarray, n: int, k: int) -> np.ndarray:
        """(N, K) power array (W) from the pair powers (P,); zero elsewhere."""
        out = np.zeros((n, k))
        out[self.pair_slot, self.pair_user] = pv
        return out

    def role_groups(self) -> dict[str, np.ndarray]:
        """Evaluation indices per role (only roles that occur)."""
        out = {}
        for role in (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA):
            idx = np.flatnonzero(self.ev_role == role)
            if idx.size:
                out[role] = idx
        return out

    def inv_gains(self, provider: GainProvider, groups: dict[str, np.ndarray],
                  trajectory_m: np.ndarray) -> np.ndarray:
        """The provider's u = 1/f (E,) of every evaluation at a trajectory (N, 3)."""
        u = np.empty(self.n_ev)
        for role, idx in groups.items():
            u[idx] = provider.inv_gain(trajectory_m[self.ev_slot[idx]], self.ev_user[idx], role)
        return u


def check_inputs(scenario: Scenario, schedule: ArrayLike, power_w: ArrayLike,
                 init_trajectory_m: ArrayLike) -> tuple[Schedule, np.ndarray, np.ndarray]:
    """Validate the inputs of subproblem 2; returns (schedule, powers (N, K), trajectory
    (N, 3)). ValueError naming the argument otherwise."""
    n, k = scenario.N, scenario.K
    shape = np.shape(schedule.pairs if isinstance(schedule, Schedule) else schedule)
    if shape != (n, 2):
        raise ValueError(f"schedule: expected shape ({n}, 2), got {shape}")
    sch = Schedule.from_array(schedule, k)
    p = np.asarray(power_w, dtype=float)
    if p.shape != (n, k):
        raise ValueError(f"power_w: expected shape ({n}, {k}), got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("power_w: powers must be finite and >= 0")
    t = np.asarray(init_trajectory_m, dtype=float)
    if t.shape != (n, 3) or not np.all(np.isfinite(t)):
        raise ValueError(f"init_trajectory_m: expected finite shape ({n}, 3), got {t.shape}")
    return sch, p, t


def build_terms(schedule: Schedule, power_w: np.ndarray, include_zero: bool) -> Terms:
    """Gain evaluations and rate terms of a schedule; terms whose power is zero are left
    out unless ``include_zero`` (powers optimized)."""
    n_idx = np.arange(schedule.N)
    s0, s1 = schedule.first, schedule.second
    oma, nomas = schedule.oma_mask, schedule.noma_mask
    ev: dict[tuple[int, int, str], int] = {}
    pairs: dict[tuple[int, int], int] = {}

    def ev_index(slot: int, user: int, role: str) -> int:
        key = (int(slot), int(user), role)
        if key not in ev:
            ev[key] = len(ev)
        return ev[key]

    for slot in n_idx[~schedule.idle_mask]:
        for user in {int(s0[slot]), int(s1[slot])}:
            pairs[(int(slot), user)] = len(pairs)
    d_ev, d_user, d_pair = [], [], []
    for role, mask in ((vocab.ROLE_OMA, oma), (vocab.ROLE_SIC, nomas)):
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
            i_n.append(ev_index(slot, k_ns, vocab.ROLE_NSIC))
            i_s.append(ev_index(slot, k_sic, vocab.ROLE_SIC))
            i_user.append(k_ns)
            i_pair.append(pairs[(int(slot), int(k_ns))])
            i_spair.append(pairs[(int(slot), int(k_sic))])
    keys = list(ev)
    pkeys = list(pairs)

    def as_int(x: list) -> np.ndarray:
        return np.asarray(x, dtype=int)

    return Terms(
        ev_slot=as_int([kk[0] for kk in keys]), ev_user=as_int([kk[1] for kk in keys]),
        ev_role=np.asarray([kk[2] for kk in keys], dtype=object),
        pair_slot=as_int([kk[0] for kk in pkeys]), pair_user=as_int([kk[1] for kk in pkeys]),
        d_ev=as_int(d_ev), d_user=as_int(d_user), d_pair=as_int(d_pair),
        i_ev_nsic=as_int(i_n), i_ev_sic=as_int(i_s), i_user=as_int(i_user),
        i_pair=as_int(i_pair), i_spair=as_int(i_spair))


def selection(users: np.ndarray, k: int) -> ca.DM:
    """Sparse (K, len(users)) 0/1 matrix summing terms per user."""
    m = len(users)
    if m == 0:
        return ca.DM(k, 0)
    return ca.DM(ca.Sparsity.triplet(k, m, users.tolist(), list(range(m))), 1.0)


# ---------------------------------------------------------------------- true evaluation
@dataclass
class Eval:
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


def evaluate(scenario: Scenario, terms: Terms, groups: dict[str, np.ndarray],
             provider: GainProvider, traj: np.ndarray, pv: np.ndarray) -> Eval:
    """True rates (``noma.RateModel`` at the provider's gains), C5 shortfall, flight and
    communication power at a trajectory (N, 3) and pair powers (P,) (W)."""
    u = terms.inv_gains(provider, groups, traj)
    valid = bool(np.all(np.isfinite(u)) and np.all(u > 0))
    rates = noma.RateModel(scenario.noise_w)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = 1.0 / np.where(u > 0, u, np.nan)
        d_rate = rates.direct_bps_hz(pv[terms.d_pair], f[terms.d_ev])
        g = rates.effective_nsic_gain(f[terms.i_ev_nsic], f[terms.i_ev_sic])
        i_rate = rates.interfered_bps_hz(pv[terms.i_pair], pv[terms.i_spair], g)
    k, n = scenario.K, scenario.N
    tot = np.bincount(terms.d_user, weights=d_rate, minlength=k) \
        + np.bincount(terms.i_user, weights=i_rate, minlength=k)
    avg = tot / n
    shortfall = float(np.sum(np.maximum(scenario.rmin - avg, 0.0))) if valid else math.inf
    fly = flight.average_power(scenario, traj)
    comm = float(np.sum(pv)) / n
    return Eval(fly, comm, pv.copy(), u, valid, d_rate, i_rate, avg, shortfall)


def rates_table(scenario: Scenario, terms: Terms, ev: Eval) -> np.ndarray:
    """(N, K) per-slot rates (bit/s/Hz) of an evaluation; zero where not served."""
    out = np.zeros((scenario.N, scenario.K))
    d_slot = terms.ev_slot[terms.d_ev]
    out[d_slot, terms.d_user] = ev.d_rate
    i_slot = terms.ev_slot[terms.i_ev_nsic]
    out[i_slot, terms.i_user] = ev.i_rate
    return out
