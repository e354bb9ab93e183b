"""Upper bounds of the outage-guaranteed gains over the columns of a horizontal cell grid.

The motion-aware proof (``motion_bound``) rounds UAV positions to *cells*: squares of
side h of a horizontal grid over the flight box C12, each with the whole altitude range
[z_min, z_max] (a *column*). Over a column every distance to a fixed point and every
elevation angle lie in ranges computed exactly (corners of the (horizontal distance,
altitude) rectangle), so every gain of a UAV in the column is bounded above from those
ranges, the same way as ``feasibility.gain_upper_bounds`` bounds a slot:

- direct link: path gain at the smallest distance; the Rician factor
  kappa = A1 exp(A2 theta) over the column's elevation range [theta_lo, theta_hi]
  (theta increases with the altitude and, above the user, decreases with the
  horizontal distance: its extremes are at the rectangle's corners), so the LoS
  amplitude is at most sqrt(PL_max kappa_hi / (1 + kappa_hi)) and the scatter variance
  lies in [PL_min / (1 + kappa_hi), PL_max / (1 + kappa_lo)];
- reflected link: the UAV-IRS distance range of the column (pure LoS);
- f = s2 g(|mu|^2 / s2) with g(rho) = ncx2.ppf(eps, 2, 2 rho) / 2 increasing; on each
  cell [v_i, v_i+1] of a geometric grid over the variance range,
  f <= v_i+1 g(m^2 / v_i). Here g is read from a table on a fine geometric grid of
  rho, rounded *up* to the next grid point and widened by ``G_RTOL`` (the quantile's
  own accuracy), so the table never lies below g.

Each column is split into ``Z_LAYERS`` altitude layers, thin at the bottom (``layer_edges_m``),
and its bound is the largest of its layers' bounds.

Soundness is tested against the exact gains at sampled points of cells
(tests/test_motion_bound.py).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import stats

from irs_casadi.system import Scenario

#: metres by which the box, the start and the end are widened (certified designs may
#: violate them by 1e-6 m: ``flight_constraints.is_flyable``)
POS_TOL_M = 1e-5
#: relative widening of the tabulated g (ncx2 quantile accuracy)
G_RTOL = 1e-6
_RHO_LO, _RHO_HI, _RHO_RATIO = 1e-9, 1e5, 1.002
#: points of the geometric variance grid
VAR_GRID = 24
#: altitude layers: a column's bound is the largest of its layers' bounds
Z_LAYERS = 24
#: thickness ratio of consecutive layers from the lowest altitude up (geometric layers:
#: a layer's interval bound is loose by about its thickness over the distance to the
#: ground, so the thin layers go where the gains peak, over the users at the lowest
#: altitude; measured on the 8-user Table II scenario at 1.7 m cells, the bound over the
#: cells next to a user exceeds the largest sampled gain of the column by 1.7-3.5 % with
#: 24 equal layers and by 0.4-0.8 % with these)
Z_LAYER_RATIO = 1.15


@dataclass(frozen=True)
class CellGrid:
    """A horizontal grid of square cells over the (widened) flight box.

    Cell (i, j) is [x0 + i h, x0 + (i + 1) h] x [y0 + j h, y0 + (j + 1) h] x [zlo, zhi];
    the cells cover the box widened by ``POS_TOL_M``.
    """

    x0: float
    y0: float
    h: float
    nx: int
    ny: int
    zlo: float
    zhi: float

    @classmethod
    def over_box(cls, scenario: Scenario, cell_m: float) -> CellGrid:
        lo = scenario.tmin - POS_TOL_M
        hi = scenario.tmax + POS_TOL_M
        nx = max(1, math.ceil((hi[0] - lo[0]) / cell_m))
        ny = max(1, math.ceil((hi[1] - lo[1]) / cell_m))
        return cls(float(lo[0]), float(lo[1]), float(cell_m), nx, ny, float(lo[2]),
                   float(hi[2]))

    @property
    def shape(self) -> tuple[int, int]:
        return self.nx, self.ny

    def horizontal_ranges(self, point_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(smallest, largest) horizontal distance from a point to each cell, (nx, ny)."""
        p = np.asarray(point_m, dtype=float)
        xl = self.x0 + self.h * np.arange(self.nx)
        yl = self.y0 + self.h * np.arange(self.ny)
        dx_lo = np.maximum.reduce([xl - p[0], p[0] - (xl + self.h), np.zeros(self.nx)])
        dy_lo = np.maximum.reduce([yl - p[1], p[1] - (yl + self.h), np.zeros(self.ny)])
        dx_hi = np.maximum(np.abs(xl - p[0]), np.abs(xl + self.h - p[0]))
        dy_hi = np.maximum(np.abs(yl - p[1]), np.abs(yl + self.h - p[1]))
        return (np.hypot(dx_lo[:, None], dy_lo[None, :]),
                np.hypot(dx_hi[:, None], dy_hi[None, :]))

    def near(self, point_m: np.ndarray, tol_m: float = POS_TOL_M) -> np.ndarray:
        """Bool (nx, ny): cells within ``tol_m`` (horizontally) of a point."""
        return self.horizontal_ranges(point_m)[0] <= tol_m


def _distance_ranges(grid: CellGrid, point_m: np.ndarray, zlo: float,
                     zhi: float) -> tuple[np.ndarray, ...]:
    """(d_lo, d_hi, theta_lo, theta_hi) over each column's altitudes [zlo, zhi], (nx, ny)."""
    h_lo, h_hi = grid.horizontal_ranges(point_m)
    z = float(point_m[2])
    z_lo, z_hi = max(zlo - z, z - zhi, 0.0), max(abs(zlo - z), abs(zhi - z))
    d_lo, d_hi = np.hypot(h_lo, z_lo), np.hypot(h_hi, z_hi)
    corners = [np.arctan2(zr - z, hr) for zr in (zlo, zhi) for hr in (h_lo, h_hi)]
    return d_lo, d_hi, np.minimum.reduce(corners), np.maximum.reduce(corners)


@lru_cache(maxsize=1)
def _rho_grid() -> np.ndarray:
    """The geometric grid of rho of the tables."""
    n = math.ceil(math.log(_RHO_HI / _RHO_LO) / math.log(_RHO_RATIO)) + 1
    return _RHO_LO * _RHO_RATIO ** np.arange(n)


@lru_cache(maxsize=8)
def _g_table(eps: float) -> tuple[np.ndarray, np.ndarray]:
    """(rho grid, g at the grid widened by G_RTOL); g(rho) = ncx2.ppf(eps, 2, 2 rho) / 2."""
    rho = _rho_grid()
    g = 0.5 * stats.ncx2.ppf(eps, 2.0, 2.0 * rho)
    g = np.maximum.accumulate(g) * (1.0 + G_RTOL)      # monotone, widened
    return rho, g


def g_upper(rho: np.ndarray, eps: float) -> np.ndarray:
    """An upper bound of g(rho) = ncx2.ppf(eps, 2, 2 rho) / 2 (rho >= 0), same shape."""
    grid, g = _g_table(float(eps))
    r = np.asarray(rho, dtype=float)
    # index of the geometric grid point at or above r: from the logarithm, then corrected
    # so that grid[idx] >= r holds exactly (a rounded logarithm may be one short)
    e = np.log(np.maximum(r, _RHO_LO) / _RHO_LO) / math.log(_RHO_RATIO)
    idx = np.clip(np.ceil(e).astype(np.int64), 0, grid.size)
    short = (idx < grid.size) & (grid[np.minimum(idx, grid.size - 1)] < r)
    idx = np.where(short, idx + 1, idx)
    out = g[np.minimum(idx, grid.size - 1)]
    big = idx >= grid.size
    if np.any(big):                                       # beyond the table: exact, widened
        out = out.copy()
        out[big] = 0.5 * stats.ncx2.ppf(eps, 2.0, 2.0 * r[big]) * (1.0 + G_RTOL)
    return out


@lru_cache(maxsize=8)
def _psi_table(eps: float) -> list[np.ndarray]:
    """Sparse table (range maxima over 2^level cells) of the per-cell bounds of
    psi(rho) = g(rho) / rho: on the table cell [rho_j, rho_j+1], psi <= g(rho_j+1) / rho_j
    (g increasing, 1 / rho decreasing), with g at its widened table values."""
    grid, g = _g_table(float(eps))
    levels = [g[1:] / grid[:-1]]
    while 2 ** len(levels) <= levels[0].size:
        prev, half = levels[-1], 2 ** (len(levels) - 1)
        levels.append(np.maximum(prev[:-half], prev[half:]))
    return levels


def _cell_index(r: np.ndarray, up: bool) -> np.ndarray:
    """Index j of the table cell [rho_j, rho_j+1] holding r (r inside the table), exact:
    up=False: the largest j with rho_j <= r; up=True: the smallest j with rho_j+1 >= r."""
    grid = _rho_grid()
    n = grid.size
    e = np.log(r / _RHO_LO) / math.log(_RHO_RATIO)
    if up:
        j = np.clip(np.ceil(e).astype(np.int64) - 1, 0, n - 2)
        j = np.where(grid[j + 1] < r, j + 1, j)
        j = np.where((j > 0) & (grid[np.maximum(j, 1)] >= r), j - 1, j)
    else:
        j = np.clip(np.floor(e).astype(np.int64), 0, n - 2)
        j = np.where(grid[j] > r, j - 1, j)
        j = np.where((j < n - 2) & (grid[np.minimum(j + 1, n - 1)] <= r), j + 1, j)
    return np.clip(j, 0, n - 2)


def gain_bound_from_stats(m: np.ndarray, v_lo: np.ndarray, v_hi: np.ndarray,
                          eps: float) -> np.ndarray:
    """max of f(|mu|, s2) over |mu| <= m, s2 in [v_lo, v_hi] (an upper bound).

    f = s2 g(mu^2 / s2) increases with |mu|, and f(m, s2) = m^2 psi(rho) with
    rho = m^2 / s2 in [m^2 / v_hi, m^2 / v_lo]: the bound is m^2 times the largest
    per-cell bound of psi over the table cells that cover that interval (a range
    maximum of a sparse table). Where the interval leaves the table, the geometric
    variance grid bound of :func:`_grid_bound` is used instead.
    """
    m, v_lo, v_hi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (m, v_lo, v_hi)))
    lo = np.maximum(v_lo, 1e-300)
    hi = np.maximum(v_hi, lo)
    m2 = m * m
    ra, rb = m2 / hi, m2 / lo
    grid = _rho_grid()
    inside = (ra >= grid[0]) & (rb <= grid[-1]) & (m2 > 0)
    out = np.empty(m.shape)
    if np.any(inside):
        ja = _cell_index(ra[inside], up=False)
        jb = _cell_index(rb[inside], up=True)
        levels = _psi_table(float(eps))
        span = jb - ja + 1
        lev = np.floor(np.log2(span)).astype(np.int64)
        lev = np.where(2 ** (lev + 1) <= span, lev + 1, lev)      # 2^lev <= span < 2^(lev+1)
        lev = np.where(2 ** lev > span, lev - 1, lev)
        best = np.zeros(ja.size)
        for L in np.unique(lev):
            sel = lev == L
            tab = levels[int(L)]
            best[sel] = np.maximum(tab[ja[sel]], tab[jb[sel] - 2 ** int(L) + 1])
        out[inside] = m2[inside] * best
    if np.any(~inside):
        out[~inside] = _grid_bound(m[~inside], lo[~inside], hi[~inside], eps)
    return out


def _grid_bound(m: np.ndarray, lo: np.ndarray, hi: np.ndarray, eps: float) -> np.ndarray:
    """On each cell [v_i, v_i+1] of a geometric grid over [lo, hi]: f <= v_i+1 g(m^2 / v_i)."""
    ratio = np.linspace(0.0, 1.0, VAR_GRID + 1)
    grid = lo[..., None] * (hi / lo)[..., None] ** ratio             # (..., G + 1)
    grid[..., -1] = hi                                               # exact top end
    rho = (m * m)[..., None] / grid[..., :-1]
    return (grid[..., 1:] * g_upper(rho, eps)).max(axis=-1)


def layer_edges_m(zlo_m: float, zhi_m: float, layers: int = Z_LAYERS,
                  ratio: float = Z_LAYER_RATIO) -> np.ndarray:
    """Edges (layers + 1,) of the altitude layers of [zlo_m, zhi_m] (m): thicknesses in
    the geometric progression ``ratio`` from the bottom; the first and last edges are
    exactly zlo_m and zhi_m (the layers cover the range)."""
    n = max(1, int(layers))
    t = ratio ** np.arange(n)
    edges = zlo_m + (zhi_m - zlo_m) * np.concatenate([[0.0], np.cumsum(t)]) / t.sum()
    edges[0], edges[-1] = zlo_m, zhi_m
    return edges


def column_gain_bounds(scenario: Scenario, grid: CellGrid,
                       layers: int = Z_LAYERS) -> dict[str, np.ndarray]:
    """Gain upper bounds of every role over every column (the largest over its layers).

    Returns
    -------
    {"sic", "nsic", "oma"} -> arrays (nx, ny, K) (W/W), >= the gain of the role at every
    point of the column.
    """
    edges = layer_edges_m(grid.zlo, grid.zhi, layers)
    out = None
    for zlo, zhi in itertools.pairwise(edges):
        lay = _layer_bounds(scenario, grid, float(zlo), float(zhi))
        out = lay if out is None else {r: np.maximum(out[r], lay[r]) for r in out}
    return out


def _layer_bounds(scenario: Scenario, grid: CellGrid, zlo: float,
                  zhi: float) -> dict[str, np.ndarray]:
    """:func:`column_gain_bounds` over the altitudes [zlo, zhi] of each column."""
    beta0, M = scenario.beta0, scenario.M
    out = {r: np.zeros((*grid.shape, scenario.K)) for r in ("sic", "nsic", "oma")}
    ar_lo, ar_hi, _, _ = _distance_ranges(grid, scenario.irs, zlo, zhi)
    ar_lo = np.maximum(ar_lo, 1e-9)
    for k in range(scenario.K):
        u = scenario.users[k]
        ag_lo, ag_hi, th_lo, th_hi = _distance_ranges(grid, u, zlo, zhi)
        ag_lo = np.maximum(ag_lo, 1e-9)
        d_rg = float(np.linalg.norm(u - scenario.irs))
        pl_max = beta0 / ag_lo**scenario.alpha_ag
        pl_min = beta0 / ag_hi**scenario.alpha_ag
        cas_lo = ar_lo**scenario.alpha_ar * d_rg**scenario.alpha_rg
        cas_hi = ar_hi**scenario.alpha_ar * d_rg**scenario.alpha_rg
        if scenario.perfect_csi:
            a_d = np.sqrt(pl_max)
            a_r = np.sqrt(beta0**2 / cas_lo) if scenario.use_irs else 0.0 * a_d
            mm = M if scenario.use_irs else 0
            out["sic"][..., k] = out["oma"][..., k] = (a_d + mm * a_r) ** 2
            nsic = a_d if scenario.nsic_mean == "worst" else a_d + a_r
            out["nsic"][..., k] = nsic**2 if scenario.use_irs else a_d**2
            continue
        k_lo = scenario.a1 * np.exp(scenario.a2 * th_lo)
        k_hi = scenario.a1 * np.exp(scenario.a2 * th_hi)
        a_dl = np.sqrt(pl_max * k_hi / (1.0 + k_hi))
        v_hi = pl_max / (1.0 + k_lo)
        v_lo = pl_min / (1.0 + k_hi)
        if scenario.use_irs:
            krg = scenario.kappa_rg
            a_rl = np.sqrt(beta0**2 * krg / ((1.0 + krg) * cas_lo))
            mf = M if scenario.irs_variance == "m" else M**2
            v_hi = v_hi + mf * beta0**2 / ((1.0 + krg) * cas_lo)
            v_lo = v_lo + mf * beta0**2 / ((1.0 + krg) * cas_hi)
            aligned = a_dl + M * a_rl
            means = {"sic": aligned, "oma": aligned,
                     "nsic": a_dl if scenario.nsic_mean == "worst" else a_dl + a_rl}
        else:
            means = {r: a_dl for r in out}
        done: dict[tuple[int, float], np.ndarray] = {}
        for role, m in means.items():      # sic and oma share their stats
            key = (id(m), scenario.eps(role))
            if key not in done:
                done[key] = gain_bound_from_stats(m, v_lo, v_hi, scenario.eps(role))
            out[role][..., k] = done[key]
    return out


def path_gain_bounds(scenario: Scenario, grid: CellGrid, trajectory_m: np.ndarray,
                     bounds: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Column gain bounds along a trajectory: at each slot the largest bound of the
    columns within ``POS_TOL_M`` of its position (>= the exact gain there).

    Parameters
    ----------
    trajectory_m : array (N, 3), positions (m) inside the grid.
    bounds : :func:`column_gain_bounds` of ``grid`` (computed when None).

    Returns
    -------
    {"sic", "nsic", "oma"} -> arrays (N, K) (W/W).
    """
    t = np.asarray(trajectory_m, dtype=float)
    bounds = column_gain_bounds(scenario, grid) if bounds is None else bounds
    ix = [np.clip(np.floor((t[:, 0] - grid.x0 + s * POS_TOL_M) / grid.h).astype(int), 0,
                  grid.nx - 1) for s in (-1.0, 1.0)]
    iy = [np.clip(np.floor((t[:, 1] - grid.y0 + s * POS_TOL_M) / grid.h).astype(int), 0,
                  grid.ny - 1) for s in (-1.0, 1.0)]
    return {role: np.max([b[i, j] for i in ix for j in iy], axis=0)
            for role, b in bounds.items()}
