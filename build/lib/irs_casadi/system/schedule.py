"""The schedule of a design as a value type: validation, masks, served entries.

A schedule is an int array (N, 2) = [SIC-or-OMA user, non-SIC user] per slot
(docs/architecture.md): an OMA slot has both entries equal, an idle slot is
[-1, -1]. :class:`Schedule` is the one place that decodes it; the optimizer
(scheduling, trajectory) and the certificate (evaluation) use it alike. Plain data:
no optimizer import.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import vocabulary

#: Role names of a served entry, indexed by :attr:`ServedEntries.role`.
ROLE_NAMES = vocabulary.SCHEDULE_ROLES
#: Role codes of :attr:`ServedEntries.role` (0 = OMA, 1 = SIC, 2 = non-SIC).
ROLE_OMA, ROLE_SIC, ROLE_NSIC = (ROLE_NAMES.index(r) for r in (
    vocabulary.ROLE_OMA, vocabulary.ROLE_SIC, vocabulary.ROLE_NSIC))


@dataclass(frozen=True)
class ServedEntries:
    """The (slot, user) pairs a schedule serves, one entry per served user and slot.

    Order: the OMA slots, then the SIC users of the NOMA slots, then their non-SIC
    users (each group by increasing slot).

    Attributes
    ----------
    slot, user, partner : int arrays (B,); partner is the other user of a NOMA slot
        (the user itself in OMA).
    role : int array (B,), 0 = OMA, 1 = SIC, 2 = non-SIC (``ROLE_NAMES``).
    """

    slot: np.ndarray
    user: np.ndarray
    partner: np.ndarray
    role: np.ndarray


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Schedule:
    """A valid schedule of N slots over K users (immutable).

    Build it with :meth:`from_array` (validates) or :meth:`from_options`.

    Attributes
    ----------
    pairs : int64 array (N, 2), read-only: [SIC-or-OMA user, non-SIC user], [-1, -1] idle.
    K : number of users.
    """

    pairs: np.ndarray
    K: int

    # ------------------------------------------------------------------ construction
    @staticmethod
    def violations(schedule: ArrayLike, K: int) -> int:
        """Number of invalid entries of a raw (N, 2) schedule (C1/C2), never raising.

        Counts non-integers, entries out of -1..K-1, and two per slot that mixes -1
        with a user. 0 exactly when :meth:`from_array` accepts the array (shape
        (N, 2) is assumed; a wrong shape is counted as every entry invalid).
        Callable as ``Schedule.violations(array, K)``.
        """
        s = np.asarray(schedule, dtype=float)
        if s.ndim != 2 or s.shape[1] != 2:
            return int(max(s.size, 1))
        integer = np.isfinite(s) & (s == np.round(s))
        in_range = integer & (s >= -1) & (s <= K - 1)
        mixed = in_range.all(axis=1) & ((s[:, 0] < 0) != (s[:, 1] < 0))
        return int((~in_range).sum() + 2 * mixed.sum())

    @classmethod
    def from_array(cls, schedule: ArrayLike, K: int) -> Schedule:
        """Validate and wrap an (N, 2) schedule.

        Raises
        ------
        ValueError
            ``schedule: ...`` for a wrong shape, non-integer entries, entries outside
            -1..K-1 or a slot mixing -1 with a user; ``K: ...`` for K < 1.
        """
        if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
            raise ValueError(f"K: must be an integer >= 1, got {K!r}")
        if isinstance(schedule, Schedule):
            if schedule.K != K:
                raise ValueError(f"schedule: built for K = {schedule.K}, expected K = {K}")
            return schedule
        s = np.asarray(schedule)
        if s.ndim != 2 or s.shape[1] != 2:
            raise ValueError(f"schedule: expected shape (N, 2), got {s.shape}")
        if s.dtype.kind not in "iuf" and s.size:
            raise ValueError(f"schedule: expected integer user indices, got dtype {s.dtype}")
        bad = cls.violations(s, int(K))
        if bad:
            raise ValueError(f"schedule: {bad} invalid entries (integers in -1..{K - 1}, "
                             "[-1, -1] for an idle slot)")
        return cls(_readonly(s.astype(np.int64)), int(K))

    @classmethod
    def idle(cls, N: int, K: int) -> Schedule:
        """All N slots idle."""
        return cls(_readonly(np.full((int(N), 2), -1, dtype=np.int64)), int(K))

    @classmethod
    def from_options(cls, choice: ArrayLike, opt_u1: ArrayLike, opt_u2: ArrayLike,
                     K: int) -> Schedule:
        """Schedule from per-slot option indices.

        Parameters
        ----------
        choice : int array (N,), option index per slot, -1 idle.
        opt_u1 : int array (n_opt,), SIC-or-OMA user of each option.
        opt_u2 : int array (n_opt,), non-SIC user of each option, -1 for OMA.
        K : number of users.
        """
        c = np.asarray(choice, dtype=np.int64)
        u1 = np.asarray(opt_u1, dtype=np.int64)
        u2 = np.asarray(opt_u2, dtype=np.int64)
        sch = np.full((c.size, 2), -1, dtype=np.int64)
        on = c >= 0
        o = c[on]
        sch[on, 0] = u1[o]
        sch[on, 1] = np.where(u2[o] >= 0, u2[o], u1[o])
        return cls.from_array(sch, K)

    # ------------------------------------------------------------------ views
    @property
    def N(self) -> int:
        """Number of slots."""
        return int(self.pairs.shape[0])

    @property
    def first(self) -> np.ndarray:
        """(N,) SIC-or-OMA user per slot, -1 idle."""
        return self.pairs[:, 0]

    @property
    def second(self) -> np.ndarray:
        """(N,) non-SIC user per slot (= ``first`` in OMA), -1 idle."""
        return self.pairs[:, 1]

    @property
    def idle_mask(self) -> np.ndarray:
        """(N,) bool: idle slots."""
        return self.pairs[:, 0] < 0

    @property
    def oma_mask(self) -> np.ndarray:
        """(N,) bool: OMA slots (one user)."""
        return (self.pairs[:, 0] >= 0) & (self.pairs[:, 0] == self.pairs[:, 1])

    @property
    def noma_mask(self) -> np.ndarray:
        """(N,) bool: NOMA slots (two different users)."""
        return (self.pairs[:, 0] >= 0) & (self.pairs[:, 0] != self.pairs[:, 1])

    @property
    def has_noma(self) -> bool:
        """True when some slot is NOMA."""
        return bool(np.any(self.noma_mask))

    def served_mask(self) -> np.ndarray:
        """(N, K) bool: user k is scheduled in slot n."""
        e = self.served_entries()
        mask = np.zeros((self.N, self.K), dtype=bool)
        mask[e.slot, e.user] = True
        return mask

    def served_entries(self) -> ServedEntries:
        """Served (slot, user, partner, role) entries (order: see ``ServedEntries``)."""
        s0, s1 = self.first, self.second
        oma = np.flatnonzero(self.oma_mask)
        nm = np.flatnonzero(self.noma_mask)
        slot = np.concatenate([oma, nm, nm])
        user = np.concatenate([s0[oma], s0[nm], s1[nm]])
        partner = np.concatenate([s0[oma], s1[nm], s0[nm]])
        role = np.concatenate([np.full(oma.size, ROLE_OMA), np.full(nm.size, ROLE_SIC),
                               np.full(nm.size, ROLE_NSIC)]).astype(np.int64)
        return ServedEntries(slot=slot, user=user, partner=partner, role=role)

    def slots_per_user(self) -> np.ndarray:
        """(K,) int: number of slots serving each user (any role)."""
        return np.bincount(self.served_entries().user, minlength=self.K)

    def option_index(self, opt_u1: ArrayLike, opt_u2: ArrayLike) -> np.ndarray:
        """(N,) index of each slot's option in the table (opt_u1, opt_u2); -1 idle.

        ``opt_u2`` is -1 for OMA options. A served slot whose pair is not in the table
        raises ``ValueError``.
        """
        u1 = np.asarray(opt_u1, dtype=np.int64)
        u2 = np.asarray(opt_u2, dtype=np.int64)
        u2 = np.where(u2 >= 0, u2, u1)
        k1, k2 = self.first, self.second
        match = (u1[None, :] == k1[:, None]) & (u2[None, :] == k2[:, None])
        served = k1 >= 0
        missing = served & ~match.any(axis=1)
        if np.any(missing):
            n = int(np.flatnonzero(missing)[0])
            raise ValueError(f"schedule: slot {n} serves {self.pairs[n].tolist()}, which is "
                             "not an option of the table")
        if u1.size == 0:
            return np.full(self.N, -1, dtype=np.int64)
        return np.where(served, match.argmax(axis=1), -1)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Schedule):
            return NotImplemented
        return self.K == other.K and np.array_equal(self.pairs, other.pairs)

    def __hash__(self) -> int:
        return hash((self.K, self.pairs.tobytes()))
