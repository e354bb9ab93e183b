"""Settings of subproblem 1 (validated; errors start with the field name)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from irs_casadi.common import validation
from irs_casadi.common import vocabulary as vocab

from ..ipopt import IpoptSettings

STATUSES = (vocab.SOLVED, vocab.INFEASIBLE, vocab.ROUNDING_FAILED, vocab.SOLVER_FAILURE)
ROUNDING_RULES = ("argmax",)
METHODS = ("sca", "dual")


@dataclass(frozen=True)
class SchedulingSettings(IpoptSettings):
    """Settings of subproblem 1 (validated; errors start with the field name).

    Attributes
    ----------
    zeta : penalty weight of s - s^2, *relative* to the reference power P_u (the
        heuristic's average communication power, so the objective is of order 1): the
        penalty term is zeta * P_u * (1/N) sum (s - s^2). Splitting one slot between two
        options saves at most about one slot's power, ~P_u/N of the average, while the
        penalty of a half-half slot is zeta P_u / (2N): zeta = 10 makes fractional
        slots cost far more than any time-sharing gain, so the SCA ends binary
        (measured: max min(s, 1 - s) below 1e-6). Started from a binary point, the
        linearized penalty charges 2 zeta P_u / N for moving a whole slot, so the SCA
        then re-optimizes the powers and keeps the schedule (step 4 above).
    eta : weight of the communication power (PAPER-NOTES 11), default 1.
    max_sca_iter : I_1,max of Algorithm 1.
    tol : epsilon_1, relative change of the penalized objective that stops the SCA.
    allow_noma : False for the OMA-only baseline (only s_kk options).
    method : "sca" (Algorithm 1) or "dual" (heuristic + exact power re-solve only).
    rounding : "argmax": each slot takes its largest s, idle if that is below
        ``idle_threshold``.
    idle_threshold : see ``rounding``.
    max_options_per_slot : at most this many options (OMA users, ordered NOMA pairs;
        K^2 of them, 100 at K = 10) per slot enter the SCA model, ranked by the
        heuristic's Lagrangian P - lambda . r; None: no cap.
    prune_margin : an option also enters only if its Lagrangian is within
        prune_margin * (mean slot power) of the slot's best (None: no margin test).
        Options far above the best are "obviously bad": at the heuristic's prices,
        moving any s onto them raises the Lagrangian (measured: 0.3 keeps about 3
        of 9 options per slot at K = 3 and 7 of 100 at K = 10).
    gap_tol : if the returned power exceeds the dual lower bound by more than this
        fraction, a local search over the schedule runs (small N per user, OMA-only).
    sca_gap_tol : the SCA (``method="sca"``) runs only when the heuristic's allocation
        exceeds the dual lower bound by more than this fraction of its power. At or
        below it the heuristic is certified optimal to that fraction: every schedule,
        the SCA's included, needs at least the lower bound, and the SCA returns the
        better of its rounding and the heuristic, so it could save at most this
        fraction. 0 runs the SCA always (the paper's Algorithm 1 as written). Default
        1e-4 (docs/deviations.md).
    local_search_evals : budget of exact fixed-schedule evaluations of that search.
    perspective_guard : delta in the perspective rates (s + delta) log2(1 + p~ a / (s + delta)),
        which keeps them smooth at s = 0 (relative rate error delta at s = 1).
    rate_margin_bps_hz : the exact power re-solve asks for R_min + margin, so C5 holds
        at the returned powers despite IPOPT's tolerances.
    ipopt_max_iter, ipopt_tol, linear_solver, hsllib : IPOPT settings
        (``ipopt.IpoptSettings``; defaults 500 and 1e-8).
    ipopt_print_level : IPOPT ``print_level``.
    warm_start : warm-start IPOPT (primal and lam_g) between SCA iterations.
    """

    zeta: float = 10.0
    eta: float = 1.0
    max_sca_iter: int = 10
    tol: float = 1e-4
    allow_noma: bool = True
    method: str = "sca"
    rounding: str = "argmax"
    idle_threshold: float = 0.5
    max_options_per_slot: int | None = 16
    prune_margin: float | None = 0.3
    gap_tol: float = 1e-3
    sca_gap_tol: float = 1e-4
    local_search_evals: int = 2000
    perspective_guard: float = 1e-7
    rate_margin_bps_hz: float = 1e-6
    ipopt_tol: float = 1e-8
    ipopt_print_level: int = 0
    warm_start: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("zeta", "eta", "tol", "perspective_guard", "gap_tol"):
            validation.positive(name, getattr(self, name))
        if not isinstance(self.rate_margin_bps_hz, (int, float)) \
                or not 0 <= self.rate_margin_bps_hz < 1e-2:
            raise ValueError(f"rate_margin_bps_hz: must lie in [0, 0.01), got "
                             f"{self.rate_margin_bps_hz!r}")
        pm = self.prune_margin
        if pm is not None and (not isinstance(pm, (int, float)) or isinstance(pm, bool)
                               or not pm >= 0):
            raise ValueError(f"prune_margin: must be None or a number >= 0, got "
                             f"{self.prune_margin!r}")
        if isinstance(self.sca_gap_tol, bool) or not isinstance(self.sca_gap_tol, (int, float)) \
                or not 0 <= self.sca_gap_tol < 1:
            raise ValueError(f"sca_gap_tol: must lie in [0, 1), got {self.sca_gap_tol!r}")
        validation.integer("local_search_evals", self.local_search_evals, least=0)
        validation.integer("max_sca_iter", self.max_sca_iter)
        if isinstance(self.ipopt_print_level, bool) or self.ipopt_print_level not in range(13):
            raise ValueError(f"ipopt_print_level: must be an integer in 0..12, got "
                             f"{self.ipopt_print_level!r}")
        for name in ("allow_noma", "warm_start"):
            validation.flag(name, getattr(self, name))
        if self.method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, got {self.method!r}")
        if self.rounding not in ROUNDING_RULES:
            raise ValueError(f"rounding: must be one of {ROUNDING_RULES}, got {self.rounding!r}")
        if not isinstance(self.idle_threshold, (int, float)) or not 0 <= self.idle_threshold < 1:
            raise ValueError(f"idle_threshold: must lie in [0, 1), got {self.idle_threshold!r}")
        m = self.max_options_per_slot
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, np.integer))
                              or m < 1):
            raise ValueError(f"max_options_per_slot: must be None or an integer >= 1, got {m!r}")

