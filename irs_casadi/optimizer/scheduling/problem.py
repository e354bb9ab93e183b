"""Problem data of subproblem 1: gains normalized by the noise and the options table.

An *option* of a slot is OMA user k or the NOMA pair [k SIC, k' non-SIC]; users with
R_min = 0 get no option (never worth serving). For every slot and option the
primary gain ``gam_a`` (f / s2 of the SIC-or-OMA user) and the secondary,
stage-I-limited gain ``gam_b`` (g / s2 with g = min(f_k'^nsic, f_k^sic),
``noma.RateModel.effective_nsic_gain``; = gam_a for OMA) are tabulated once; every
later stage reads them from here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import RateModel, Scenario, Schedule

GAIN_FLOOR = 1e-30          # W/W; far below any physical gain of the scenarios
#: Relative floor of the stage-I gain: g >= 1e-9 f_sic keeps 1/b finite.
STAGE_ONE_FLOOR = 1e-9
#: The rate model in the normalized units of this package: gains P_u f / s2, powers
#: in units of P_u, noise 1.
UNIT_RATES = RateModel(1.0)


@dataclass
class Problem:
    """Gains normalized by the noise, options table, targets (internal)."""

    N: int
    K: int
    noise_w: float
    p_peak_w: float
    rmin: np.ndarray          # (K,)
    gam_sic: np.ndarray       # (N, K) f_sic / s2 (1/W)
    gam_nsic: np.ndarray      # (N, K)
    gam_oma: np.ndarray       # (N, K)
    opt_u1: np.ndarray        # (n_opt,) SIC-or-OMA user
    opt_u2: np.ndarray        # (n_opt,) non-SIC user, -1 for OMA
    gam_a: np.ndarray         # (N, n_opt) primary gain / s2 (1/W)
    gam_b: np.ndarray         # (N, n_opt) secondary (stage-I-limited) gain / s2; = gam_a for OMA
    #: (N, n_opt) the secondary gain without the design's rounding (``stage_one_gain``
    #: with ``p_peak_w`` None): what the proofs bound with; None: ``gam_b``
    gam_b_bound: np.ndarray | None = None

    @property
    def n_opt(self) -> int:
        return int(self.opt_u1.size)

    def for_bounds(self) -> Problem:
        """This problem with the secondary gains the proofs bound with (the plain
        stage-I min, not the design's rounded-down one): an upper bound on the rates."""
        if self.gam_b_bound is None:
            return self
        return dataclasses.replace(self, gam_b=self.gam_b_bound, gam_b_bound=None)

    def rates(self) -> RateModel:
        """The rate model in watts (noise ``noise_w``)."""
        return RateModel(self.noise_w)

    def schedule(self, choice: np.ndarray) -> Schedule:
        """The schedule of per-slot option indices ``choice`` (N,), -1 idle."""
        return Schedule.from_options(choice, self.opt_u1, self.opt_u2, self.K)

    def choice(self, schedule: Schedule) -> np.ndarray:
        """Option index per slot of a schedule (-1 idle)."""
        return schedule.option_index(self.opt_u1, self.opt_u2)

    def slot_gains(self, schedule: Schedule) -> tuple[np.ndarray, np.ndarray]:
        """Per-slot (gamma_a, gamma_b) (1/W) of a schedule; idle slots get 1."""
        ch = self.choice(schedule)
        on = ch >= 0
        n = np.arange(self.N)
        c = np.maximum(ch, 0)
        if self.n_opt == 0:
            return np.ones(self.N), np.ones(self.N)
        return (np.where(on, self.gam_a[n, c], 1.0), np.where(on, self.gam_b[n, c], 1.0))


def stage_one_gain(g_nsic: np.ndarray, g_sic: np.ndarray,
                   floor: float = STAGE_ONE_FLOOR, p_peak_w: float | None = None) -> np.ndarray:
    """Secondary gain of a NOMA option: the SIC stage-I min, floored at ``floor`` g_sic.

    With ``p_peak_w`` (W; the gains normalized by the noise, 1/W) it is the gain a
    design's rates use (``RateModel.design_nsic_gain``: rounded down for the conditioning
    of the decoding threshold); None: the plain min (the time-sharing bounds).
    """
    g = RateModel.effective_nsic_gain(g_nsic, g_sic) if p_peak_w is None \
        else UNIT_RATES.design_nsic_gain(g_nsic, g_sic, p_peak_w)
    return np.maximum(g, floor * g_sic)


def normalized_gains(gains: dict[str, np.ndarray], noise_w: float, floor: float,
                     power_w: float = 1.0) -> dict[str, np.ndarray]:
    """Gains P f / s2 of every role, at least ``floor`` (P = ``power_w``, W).

    Parameters
    ----------
    gains : {role: (N, K)} outage-guaranteed gains f (W/W).
    noise_w : s2 (W).
    floor : smallest normalized gain (keeps 1/a finite).
    power_w : the reference power P (1: gains per watt, 1/W).
    """
    return {role: np.maximum(g * power_w / noise_w, floor) for role, g in gains.items()}


def option_gains(g: dict[str, np.ndarray], opt_u1: np.ndarray, opt_u2: np.ndarray, *,
                 oma_b_is_a: bool, stage_one_floor: float,
                 p_peak_w: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Primary and secondary gains (N, n_opt) of every slot and option.

    Parameters
    ----------
    g : {"oma"[, "sic", "nsic"]} -> (N, K) normalized gains (``normalized_gains``);
        "sic" and "nsic" only when the table has NOMA options.
    opt_u1, opt_u2 : the options table (``option_users``: OMA options first).
    oma_b_is_a : the secondary gain of an OMA option is its primary gain (subproblem 1:
        1/b stays finite) instead of 0 (time sharing: no second user).
    stage_one_floor : relative floor of the NOMA secondary gain (``stage_one_gain``).
    p_peak_w : None (bounds: the plain stage-I min), or the peak power (W) of a design's
        secondary gain (``stage_one_gain``; ``g`` then normalized by the noise at 1 W).

    Returns
    -------
    (a, b): a the gain of the SIC-or-OMA user, b the stage-I-limited gain
    min(f_k'^nsic, f_k^sic) of the non-SIC user (PAPER-NOTES 5).
    """
    n_oma = int(np.count_nonzero(opt_u2 < 0))
    N = g[vocab.ROLE_OMA].shape[0]
    a = np.empty((N, opt_u1.size))
    b = np.empty((N, opt_u1.size)) if oma_b_is_a else np.zeros((N, opt_u1.size))
    a[:, :n_oma] = g[vocab.ROLE_OMA][:, opt_u1[:n_oma]]
    if oma_b_is_a:
        b[:, :n_oma] = a[:, :n_oma]
    if opt_u1.size > n_oma:
        k1, k2 = opt_u1[n_oma:], opt_u2[n_oma:]
        a[:, n_oma:] = g[vocab.ROLE_SIC][:, k1]
        # stage I (PAPER-NOTES 5): the SIC user decodes k2's message with its own gain
        b[:, n_oma:] = stage_one_gain(g[vocab.ROLE_NSIC][:, k2], g[vocab.ROLE_SIC][:, k1],
                                      stage_one_floor, p_peak_w)
    return a, b


def check_gains(scenario: Scenario, gains: dict[str, ArrayLike],
                allow_noma: bool) -> dict[str, np.ndarray]:
    """Validated gain tables {role: (N, K)} (``ValueError("gains: ...")`` otherwise)."""
    if not isinstance(gains, dict):
        raise ValueError(f"gains: expected a dict of (N, K) arrays, got {type(gains).__name__}")
    need = (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA) if allow_noma else (vocab.ROLE_OMA,)
    out = {}
    for role in need:
        if role not in gains:
            raise ValueError(f"gains: missing role {role!r}")
        g = np.asarray(gains[role], dtype=float)
        if g.shape != (scenario.N, scenario.K):
            raise ValueError(f"gains: {role!r} has shape {g.shape}, expected "
                             f"(N, K) = ({scenario.N}, {scenario.K})")
        if not np.all(np.isfinite(g)) or np.any(g < 0):
            raise ValueError(f"gains: {role!r} must be finite and >= 0")
        out[role] = g
    return out


def option_users(rmin: np.ndarray, allow_noma: bool) -> tuple[np.ndarray, np.ndarray]:
    """The options table: (opt_u1, opt_u2) int arrays (n_opt,).

    First OMA user k for every k with R_min > 0 (opt_u2 = -1), then, with NOMA, every
    ordered pair [k SIC, k' non-SIC] of such users. Users with R_min = 0 are never
    worth serving: no options for them.
    """
    active = np.flatnonzero(np.asarray(rmin) > 0)
    u1 = [int(k) for k in active]
    u2 = [-1] * len(u1)
    if allow_noma:
        for k in active:
            for kp in active:
                if k != kp:
                    u1.append(int(k))
                    u2.append(int(kp))
    return np.asarray(u1, dtype=int), np.asarray(u2, dtype=int)


def build_problem(scenario: Scenario, gains: dict[str, np.ndarray],
                  allow_noma: bool) -> Problem:
    """The normalized gains and the options table of a scenario (``check_gains`` first)."""
    N, K = scenario.N, scenario.K
    s2 = scenario.noise_w
    rmin = scenario.rmin
    # floors keep 1/a and 1/b finite; a gain at the floor gives a rate ~0 (the returned
    # rates are recomputed from the raw gains and C5 re-checked, see solve_scheduling)
    floor = GAIN_FLOOR / s2
    roles = (vocab.ROLE_OMA, vocab.ROLE_SIC, vocab.ROLE_NSIC) if allow_noma else (vocab.ROLE_OMA,)
    g = normalized_gains({role: gains[role] for role in roles}, s2, floor)
    if not allow_noma:
        g[vocab.ROLE_SIC], g[vocab.ROLE_NSIC] = np.full((N, K), floor), np.full((N, K), floor)
    opt_u1, opt_u2 = option_users(rmin, allow_noma)
    gam_a, gam_b = option_gains(g, opt_u1, opt_u2, oma_b_is_a=True,
                                stage_one_floor=STAGE_ONE_FLOOR, p_peak_w=scenario.p_peak_w)
    _, gam_b_bound = option_gains(g, opt_u1, opt_u2, oma_b_is_a=True,
                                  stage_one_floor=STAGE_ONE_FLOOR)
    return Problem(N, K, s2, scenario.p_peak_w, rmin, g[vocab.ROLE_SIC], g[vocab.ROLE_NSIC],
                   g[vocab.ROLE_OMA], opt_u1, opt_u2, gam_a, gam_b, gam_b_bound)
