"""The certificate's statistical outage test: exact binomial tests per user, family-wise
level controlled over users, a sequential extension for borderline users, and draws
seeded from the design's content.

Hypotheses. For user k, H0_k: every served entry (slot n, role r) has outage probability
at most its tolerance eps_r (C6-C8). The Monte-Carlo draws ``n_real`` independent channel
realizations per served entry, so the user's failure count X_k is a sum of independent
binomials, stochastically at most ``S_k = sum_r Binomial(T_kr, eps_r)`` under H0_k, with
T_kr the user's trials in role r. The p-value ``P(S_k >= X_k)`` is exact (one binomial
when every role has the same eps, the paper's setting; otherwise the convolution of the
per-role binomial distributions).

Family-wise level. A design passes when no H0_k is rejected. Over the K users the
family-wise error (a feasible design failing) is at most ``alpha``:

- stage 1: Holm's step-down procedure at level alpha / 2 over the users;
- stage 2 (sequential extension): users not rejected whose stage-1 p-value is below
  ``borderline_p`` get ``extension_factor x n_real`` fresh realizations per entry, and
  are tested on all their draws (stage 1 + 2) by Bonferroni at alpha / (2 K) each.

Stage 2 can only reject a user whose combined count exceeds its alpha / (2 K) critical
value, an event of probability at most alpha / (2 K) under H0_k whatever stage 1 saw,
so the union bound gives a family-wise level alpha for the two stages together.

Seed. ``content_seed`` hashes the design's arrays and scenario (with the user's seed as
extra entropy), so two different designs never share draws while re-certifying the
same design reproduces the same verdict.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import signal, stats

#: family-wise level of the test (probability that a feasible design fails)
DEFAULT_ALPHA = 1e-3


@dataclass(frozen=True)
class OutageTestSettings:
    """Settings of the outage test.

    Attributes
    ----------
    alpha : family-wise level over users and stages (a feasible design fails with
        probability at most alpha).
    borderline_p : stage-1 p-value below which a not-rejected user is extended.
    extension_factor : realizations of the extension, as a multiple of n_real.
    """

    alpha: float = DEFAULT_ALPHA
    borderline_p: float = 0.05
    extension_factor: int = 4

    def __post_init__(self) -> None:
        if not 0.0 < float(self.alpha) < 1.0:
            raise ValueError(f"alpha: must lie in (0, 1), got {self.alpha}")
        if not float(self.alpha) / 2 <= float(self.borderline_p) < 1.0:
            raise ValueError(f"borderline_p: must lie in [alpha / 2, 1), got {self.borderline_p}")
        if isinstance(self.extension_factor, bool) or int(self.extension_factor) != \
                self.extension_factor or self.extension_factor < 0:
            raise ValueError(f"extension_factor: must be an integer >= 0, got "
                             f"{self.extension_factor}")


@dataclass(frozen=True)
class UserTest:
    """The test of one user.

    Attributes
    ----------
    user : GU index.  failures, trials : counts behind the final p-value.
    eps_mean : trial-weighted mean tolerance of the user's entries.
    p_value : P(S >= failures) under H0 (final stage).  level : the level it was held to.
    rejected : True when H0 (outage <= eps) is rejected.  stage : 1 or 2.
    """

    user: int
    failures: int
    trials: int
    eps_mean: float
    p_value: float
    level: float
    rejected: bool
    stage: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"user": self.user, "failures": self.failures, "trials": self.trials,
                "eps_mean": self.eps_mean, "p_value": self.p_value, "level": self.level,
                "rejected": self.rejected, "stage": self.stage}


@dataclass(frozen=True)
class OutageTestResult:
    """Verdict of the outage test over every served user."""

    users: tuple[UserTest, ...]
    alpha: float
    stages: int
    extended_users: tuple[int, ...]
    n_real: int
    n_real_extension: int
    seed_entropy: str
    settings: OutageTestSettings = field(default_factory=OutageTestSettings)

    @property
    def ok(self) -> bool:
        """True when no user's outage constraint is rejected."""
        return not any(u.rejected for u in self.users)

    def worst(self) -> UserTest | None:
        """A rejected user if any, else the one closest to rejection (smallest p-value,
        the first one Holm's procedure tests); None if no user is served."""
        if not self.users:
            return None
        return min(self.users, key=lambda u: (not u.rejected, u.p_value))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (for the certificate)."""
        return {"method": "exact binomial per user; Holm (stage 1) and Bonferroni "
                          "(stage 2) at family-wise alpha",
                "alpha": self.alpha, "ok": self.ok, "stages": self.stages,
                "extended_users": list(self.extended_users), "n_real": self.n_real,
                "n_real_extension": self.n_real_extension, "seed_entropy": self.seed_entropy,
                "borderline_p": self.settings.borderline_p,
                "users": [u.to_dict() for u in self.users]}


# ---------------------------------------------------------------------- seeds
def content_seed(arrays: Sequence[Any], scenario: Mapping[str, Any] | None = None,
                 seed: int = 0) -> np.random.SeedSequence:
    """A SeedSequence from a hash of the design's content and a user seed.

    Parameters
    ----------
    arrays : the design's arrays (trajectory, schedule, powers, rates, phases or None).
    scenario : the scenario dict (``Scenario.to_dict()``).
    seed : extra user entropy (>= 0).
    """
    if int(seed) < 0:
        raise ValueError(f"seed: must be >= 0, got {seed}")
    h = hashlib.sha256()
    for a in arrays:
        if a is None:
            h.update(b"none")
            continue
        arr = np.ascontiguousarray(np.asarray(a, dtype=float))
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    if scenario is not None:
        h.update(json.dumps(scenario, sort_keys=True, default=str).encode())
    digest = h.digest()
    words = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]
    return np.random.SeedSequence([int(seed), *words])


# ---------------------------------------------------------------------- statistics
def tail_p_value(failures: int, trials_by_eps: Mapping[float, int]) -> float:
    """P(S >= failures) for S = sum over eps of Binomial(trials, eps) (independent).

    Parameters
    ----------
    failures : observed failure count.
    trials_by_eps : {eps: number of trials with that tolerance}.
    """
    groups = [(float(e), int(t)) for e, t in trials_by_eps.items() if int(t) > 0]
    if failures <= 0 or not groups:
        return 1.0
    if len(groups) == 1:
        e, t = groups[0]
        return float(stats.binom.sf(failures - 1, t, e))
    pmf = np.ones(1)
    for e, t in groups:
        pmf = signal.fftconvolve(pmf, stats.binom.pmf(np.arange(t + 1), t, e))
    pmf = np.clip(pmf, 0.0, None)
    return float(min(1.0, np.sum(pmf[failures:])))


def holm(p_values: Sequence[float], alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Holm's step-down test: (rejected, level each p-value was compared with)."""
    p = np.asarray(p_values, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    rejected = np.zeros(m, dtype=bool)
    levels = np.zeros(m)
    going = True
    for i, j in enumerate(order):
        levels[j] = alpha / (m - i)
        if going and p[j] <= levels[j]:
            rejected[j] = True
        else:
            going = False
    return rejected, levels


def user_counts(report: Any) -> tuple[np.ndarray, list[dict[float, int]]]:
    """Per-user failure counts and trials by tolerance from an ``OutageReport``.

    Returns
    -------
    failures : int array (K,).  trials : K dicts {eps: trials}.
    """
    served = ~np.isnan(report.per_slot)
    counts = np.where(served, np.rint(np.nan_to_num(report.per_slot) * report.n_real), 0)
    failures = counts.sum(axis=0).astype(np.int64)
    trials: list[dict[float, int]] = []
    for k in range(report.per_slot.shape[1]):
        eps_k = report.eps[served[:, k], k]
        vals, n = np.unique(eps_k, return_counts=True)
        trials.append({float(v): int(c) * int(report.n_real) for v, c in zip(vals, n,
                                                                            strict=True)})
    return failures, trials


def _eps_mean(trials: Mapping[float, int]) -> float:
    tot = sum(trials.values())
    return float(sum(e * t for e, t in trials.items()) / tot) if tot else float("nan")


# ---------------------------------------------------------------------- the test
def run(sample: Callable[[int, np.random.Generator], Any], n_real: int,
        seed_seq: np.random.SeedSequence, settings: OutageTestSettings | None = None,
        first: Any | None = None) -> tuple[OutageTestResult, Any]:
    """Run the two-stage test.

    Parameters
    ----------
    sample : ``sample(n_real, rng) -> OutageReport`` (the Monte-Carlo of the design).
    n_real : realizations per served entry in stage 1.
    seed_seq : the design's SeedSequence (``content_seed``); stage s uses child s.
    settings : OutageTestSettings.
    first : an already drawn stage-1 report (drawn from child 0), or None.

    Returns
    -------
    (OutageTestResult, the stage-1 OutageReport)
    """
    st = settings or OutageTestSettings()
    # children by explicit spawn keys: the same design always gets the same draws
    children = [np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, s))
                for s in range(2)]
    report = first if first is not None else sample(n_real, np.random.default_rng(children[0]))
    fails, trials = user_counts(report)
    K = fails.size
    served = [k for k in range(K) if sum(trials[k].values()) > 0]
    p1 = [tail_p_value(int(fails[k]), trials[k]) for k in served]
    rej1, lev1 = holm(p1, st.alpha / 2) if served else (np.zeros(0, bool), np.zeros(0))
    tests: dict[int, UserTest] = {}
    for i, k in enumerate(served):
        tests[k] = UserTest(k, int(fails[k]), int(sum(trials[k].values())),
                            _eps_mean(trials[k]), p1[i], float(lev1[i]), bool(rej1[i]), 1)
    extend = [k for i, k in enumerate(served)
              if not rej1[i] and p1[i] < st.borderline_p and st.extension_factor > 0]
    n_ext = int(st.extension_factor) * int(n_real)
    if extend:
        rep2 = sample(n_ext, np.random.default_rng(children[1]))
        fails2, trials2 = user_counts(rep2)
        level2 = st.alpha / (2 * K)
        for k in extend:
            tr = {e: trials[k].get(e, 0) + trials2[k].get(e, 0)
                  for e in set(trials[k]) | set(trials2[k])}
            f = int(fails[k] + fails2[k])
            p = tail_p_value(f, tr)
            tests[k] = UserTest(k, f, int(sum(tr.values())), _eps_mean(tr), p, level2,
                                bool(p <= level2), 2)
    result = OutageTestResult(
        users=tuple(tests[k] for k in served), alpha=float(st.alpha),
        stages=2 if extend else 1, extended_users=tuple(extend), n_real=int(n_real),
        n_real_extension=n_ext if extend else 0,
        seed_entropy=str(seed_seq.entropy), settings=st)
    return result, report
