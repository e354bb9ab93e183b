"""The per-slot options of the time-sharing relaxation at peak power.

An option of a slot (OMA user k, or the NOMA pair [k SIC, k' non-SIC]) at a power of
at most P_peak reaches a convex rate region (the ``Options`` table holds the normalized
peak gains a and b); :func:`boundary_rates` gives its boundary points,
:func:`weighted_best_split` the closed-form best point for rate prices (the pricing
oracle of the column generation), :func:`user_matrix` the average-rate contribution of
columns and :func:`margin_bound` the bound of the margin variable of the LP and MILP.

Units: gains W/W, rates bit/s/Hz; inside, powers in units of P_peak.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import sparse

from irs_casadi.system import Scenario

from ..problem import UNIT_RATES, check_gains, normalized_gains, option_gains, option_users

#: floor of the normalized gains P_peak f / s2
GAIN_FLOOR = 1e-300


@dataclass(frozen=True)
class Options:
    """The per-slot options and their normalized peak gains.

    Attributes
    ----------
    u1, u2 : int arrays (n_opt,), SIC-or-OMA user and non-SIC user (-1 for OMA).
    a, b : arrays (N, n_opt), P_peak f / s2 of the first user and the stage-I-limited
        gain P_peak min(f_k'^nsic, f_k^sic) / s2 of the second (b = 0 for OMA).
    rmin : array (K,), targets (bit/s/Hz); users with R_min = 0 have no option.
    """

    u1: np.ndarray
    u2: np.ndarray
    a: np.ndarray
    b: np.ndarray
    rmin: np.ndarray

    @property
    def N(self) -> int:
        return int(self.a.shape[0])

    @property
    def K(self) -> int:
        return int(self.rmin.size)

    @property
    def active(self) -> np.ndarray:
        return np.flatnonzero(self.rmin > 0)


def build_options(scenario: Scenario, gains: dict[str, ArrayLike],
                  allow_noma: bool = True) -> Options:
    """Options table of a trajectory's gains.

    Parameters
    ----------
    gains : {"oma"[, "sic", "nsic"]} -> arrays (N, K) of outage-guaranteed gains (W/W);
        "sic" and "nsic" only with ``allow_noma``.
    """
    checked = check_gains(scenario, gains, allow_noma)
    g = normalized_gains(checked, scenario.noise_w, GAIN_FLOOR, power_w=scenario.p_peak_w)
    rmin = np.asarray(scenario.rmin, dtype=float)
    u1a, u2a = option_users(rmin, allow_noma)
    a, b = option_gains(g, u1a, u2a, oma_b_is_a=False, stage_one_floor=0.0)
    return Options(u1a, u2a, a, b, rmin)


def boundary_rates(x: ArrayLike, a: ArrayLike, b: ArrayLike,
                   noma: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Rates of the boundary point with SIC-user power share x of a peak-power slot.

    Parameters
    ----------
    x : array, share of P_peak given to the first user (in [0, 1]; 1 for OMA).
    a, b : arrays, normalized peak gains (``Options``).
    noma : bool array, True for NOMA options.

    Returns
    -------
    (r1, r2) arrays (bit/s/Hz); r2 = 0 for OMA.
    """
    x = np.where(noma, x, 1.0)
    r1 = UNIT_RATES.direct_bps_hz(x, a)
    r2 = np.where(noma, UNIT_RATES.interfered_bps_hz(1.0 - x, x, np.where(noma, b, 1.0)), 0.0)
    return r1, r2


def weighted_best_split(w1: ArrayLike, w2: ArrayLike, a: ArrayLike, b: ArrayLike,
                        noma: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray]:
    """max of w1 r1 + w2 r2 over an option's peak-power rate region (closed form).

    The derivative in x of w1 log2(1 + a x) + w2 log2((1 + b)/(1 + b x)) has the sign
    of (w1 a - w2 b) + a b (w1 - w2) x (linear in x, b <= a): x = 1 when w1 >= w2,
    else the root clipped to [0, 1]. Arrays broadcast; returns (value, x, r1, r2).
    """
    w1, w2, a, b, noma = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                               (w1, w2, a, b, noma)))
    noma = noma.astype(bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = (w1 * a - w2 * b) / (a * b * (w2 - w1))
    x = np.where(noma & (w2 > w1), np.clip(np.nan_to_num(root, nan=0.0, posinf=1.0,
                                                         neginf=0.0), 0.0, 1.0), 1.0)
    r1, r2 = boundary_rates(x, a, b, noma)
    return w1 * r1 + w2 * r2, x, r1, r2


def user_matrix(opt: Options, col_opt: np.ndarray, r1: np.ndarray,
                r2: np.ndarray) -> sparse.csr_matrix:
    """(K, C) average-rate contribution of each column (1/N per unit share)."""
    c = np.arange(col_opt.size)
    u1 = opt.u1[col_opt]
    u2 = opt.u2[col_opt]
    m = u2 >= 0
    rows = np.concatenate([u1, u2[m]])
    cols = np.concatenate([c, c[m]])
    vals = np.concatenate([r1, r2[m]]) / opt.N
    return sparse.csr_matrix((vals, (rows, cols)), shape=(opt.K, col_opt.size))


def margin_bound(opt: Options) -> float:
    """Bound of |margin| (bit/s/Hz): the largest target plus the largest peak capacity."""
    return float(np.max(opt.rmin)) + float(UNIT_RATES.peak_capacity_bps_hz(np.max(opt.a), 1.0))
