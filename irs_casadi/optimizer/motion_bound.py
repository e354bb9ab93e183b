"""A proof of infeasibility for every trajectory that accounts for the UAV's motion (issue 20).

Relaxation (the *cell graph*). Positions are rounded to the columns of a horizontal
cell grid over the flight box (``cell_gains.CellGrid``; altitude free in the box,
acceleration C13 dropped). Slots are grouped into blocks of S consecutive slots; the
block anchors are the positions at slots 0, S, 2S, ... and N - 1 (t0 and tF). Two
anchors L slots apart are at most L tau vmax apart (C9, C14), so their cells are at
set distance <= L tau vmax; slot a + i of a block lies within i tau vmax of its first
anchor and (L - i) tau vmax of its last one, hence in a cell within that set distance
of the nearer anchor's cell (an anchor's own slot lies in its cell). For rate prices
lambda >= 0 the value of one slot at a position is at most

    phi(cell) = max over options (OMA user k, NOMA pair [k SIC, k' non-SIC]) of the
                largest lambda-weighted rate point of the option's peak-power region at
                the column's gain upper bounds (``timesharing.weighted_best_split``),

and the best sum over the N slots of a cell path is a dynamic program over the blocks
(max-filters over disk footprints). Weak duality: every trajectory, schedule and power
allocation meeting R_min gives sum_n lambda . r[n] >= N lambda . R_min, while the sum
is at most the DP value P(lambda); so P(lambda) < N lambda . R_min proves that no
trajectory is feasible, and P(lambda) / (N lambda . R_min) bounds the largest common
scale of the targets (:func:`max_common_scale_upper_bound`). P is convex and
positively homogeneous in lambda; the prices come from Kelley's cutting planes (an LP
over the rate vectors of the DP's best paths). The LP only *proposes* prices: every
claimed number is the DP value recomputed at those prices, widened by ``SAFETY_RTOL``.

With ``masks`` (anchor index -> cells) the DP keeps only the paths whose anchors lie in
those cells: the families of ``path_families`` (a bound of each alone tightens this one).

Tolerances, all on the side of "not proved": vmax widened by ``VMAX_RTOL`` (certified
designs may exceed it by 1e-6), the box, start and end by ``cell_gains.POS_TOL_M``,
set distances compared with a relative slack, gains rounded up (``cell_gains``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, optimize

from irs_casadi.common import validation
from irs_casadi.system import Scenario

from . import cell_gains
from .scheduling import option_users, timesharing

VMAX_RTOL = 1e-5
SAFETY_RTOL = 1e-6
#: the name of the proofs along every flyable path (this module's and ``path_families``')
PROOF_NAME = "rate targets along every flyable path"
_NEG = -np.inf


@dataclass(frozen=True)
class MotionSettings:
    """Discretization and effort of the cell-graph bound.

    Attributes
    ----------
    cells_per_side : cells along the longer side of the box (cell size = side / this).
    block_cells : blocks of S slots with S tau vmax about this many cells.
    max_iters : at most this many DP evaluations (price vectors).
    rel_gap : stop when the certified scale bound is within this of the LP's lower one.
    refine : further grids ``(cells_per_side, block_cells)`` tried in turn by
        :func:`refined_bound` after the first, each steered by the prices and cuts of the
        grid before it (cells never coarser than the one before). Each grid gives a valid
        bound; which is lowest depends on the case. Finer cells shrink the looseness of
        rounding positions to cells (about h sqrt(2) per anchor move): 100 -> 200 cells
        lowered the bound by 0.2-1.1 % on the edge cases, at about 4x the cost. Longer
        blocks have fewer anchor moves to round (tighter when N is large) but relax the
        slots inside a block (looser when a block is a few slots): at 200 cells,
        blocks of 12 cells instead of 6 lowered the bound of two study runs (N = 500,
        1000) by 0.9 % and 0.04 % and raised that of an N = 100 case by 0.1 %.
    refine_within : when deciding a target (``motion_proof``), a further grid is tried
        only while the LP's lower bound is at most (1 + refine_within) x the target (the
        largest drop measured from 5 m to 1.7 m cells: 2.4 %, at N = 20, K = 2; 0.2-1.1 %
        at N = 100-1000).
    """

    cells_per_side: int = 100
    block_cells: float = 6.0
    max_iters: int = 40
    rel_gap: float = 2e-3
    refine: tuple[tuple[int, float], ...] = ((200, 6.0), (200, 12.0))
    refine_within: float = 0.03

    def __post_init__(self) -> None:
        validation.integer("cells_per_side", self.cells_per_side)
        validation.positive("block_cells", self.block_cells)
        validation.integer("max_iters", self.max_iters)
        validation.positive("rel_gap", self.rel_gap)
        prev = self.cells_per_side
        for grid in self.refine:
            if not (isinstance(grid, tuple) and len(grid) == 2):
                raise ValueError(f"refine: (cells_per_side, block_cells) pairs, got {grid!r}")
            validation.integer("refine", grid[0])
            validation.positive("refine", grid[1])
            if grid[0] < prev:
                raise ValueError(f"refine: cells per side must not decrease from "
                                 f"{prev}, got {self.refine!r}")
            prev = grid[0]
        if not (validation.is_number(self.refine_within) and self.refine_within >= 0):
            raise ValueError(f"refine_within: must be >= 0, got {self.refine_within!r}")

    def grids(self) -> list[MotionSettings]:
        """The single-grid settings of every grid, first to last."""
        first = (self.cells_per_side, self.block_cells)
        return [dataclasses.replace(self, cells_per_side=c, block_cells=b, refine=())
                for c, b in (first, *self.refine)]


@dataclass
class MotionBound:
    """Result of :func:`motion_bound`.

    Attributes
    ----------
    scale : certified upper bound of the largest common scale s such that s R_min is
        reachable by some trajectory (inf: no active user; 0: no flyable path).
    lower : the cutting-plane LP's lower bound of what this relaxation can prove (an
        estimate on a grid steered by a coarser one); it only stops the iteration.
    prices : array (K,), the prices of ``scale`` (normalized: N lambda . R_min = 1).
    value : P(prices) (bit/s/Hz, summed over slots and weighted).
    iters, seconds, cell_m, block_slots : effort and discretization (of the finest grid
        evaluated; iters and seconds summed over the grids).
    cuts : array (C, active users), the rate vectors of the DP's best paths (the cuts).
    """

    scale: float
    lower: float
    prices: np.ndarray
    value: float
    iters: int
    seconds: float
    cell_m: float
    block_slots: int
    cuts: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))


class _Graph:
    """The cell graph of a scenario: grid, per-column option gains, blocks, footprints."""

    def __init__(self, scenario: Scenario, settings: MotionSettings, allow_noma: bool,
                 gain_cache: dict[int, tuple] | None = None,
                 masks: dict[int, np.ndarray] | None = None):
        self.h = _cell_m(scenario, settings)
        #: {anchor index (1 .. blocks - 1): bool (nx, ny)}: the cells that anchor may be
        #: rounded to (a family of paths, ``path_families``); absent: every cell
        self.masks = dict(masks or {})
        cache = {} if gain_cache is None else gain_cache
        if settings.cells_per_side not in cache:   # the same cells for every block length
            grid = cell_gains.CellGrid.over_box(scenario, self.h)
            cache[settings.cells_per_side] = (grid, cell_gains.column_gain_bounds(scenario, grid))
        self.grid, gains = cache[settings.cells_per_side]
        self.step = _step_m(scenario)
        N = scenario.N
        self.S = self.block_slots(scenario, settings)
        self.lengths = _block_lengths(N, self.S)
        self.start = self.grid.near(scenario.t0_m)
        self.end = self.grid.near(scenario.tF_m)
        self.rmin = scenario.rmin
        self.K = scenario.K
        self.N = N
        self._options(scenario, gains, allow_noma)
        self._feet: dict[float, np.ndarray] = {}

    @staticmethod
    def block_slots(scenario: Scenario, settings: MotionSettings) -> int:
        """S: slots per block, S tau vmax about ``block_cells`` cells."""
        h = _cell_m(scenario, settings)
        N = scenario.N
        return max(1, min(N - 1, round(settings.block_cells * h / _step_m(scenario)))) \
            if N > 1 else 1

    def _options(self, scenario: Scenario, gains: dict, allow_noma: bool) -> None:
        u1, u2 = option_users(self.rmin, allow_noma)
        scale = scenario.p_peak_w / scenario.noise_w
        g = {r: np.maximum(v.reshape(-1, self.K) * scale, 1e-300) for r, v in gains.items()}
        noma = u2 >= 0
        self.u1, self.u2, self.noma = u1, u2, noma
        self.a = np.where(noma[None, :], g["sic"][:, u1], g["oma"][:, u1])
        self.b = np.where(noma[None, :],
                          np.minimum(g["nsic"][:, np.maximum(u2, 0)], g["sic"][:, u1]), 0.0)

    def footprint(self, radius_m: float) -> np.ndarray:
        """Bool footprint of the cells at set distance <= radius from a cell."""
        key = round(radius_m, 12)
        if key not in self._feet:
            R = math.ceil(radius_m / self.h) + 1
            d = np.maximum(np.abs(np.arange(-R, R + 1)) - 1, 0) * self.h
            sd = np.hypot(d[:, None], d[None, :])
            self._feet[key] = sd <= radius_m * (1.0 + 1e-12)
        return self._feet[key]

    def slot_values(self, lam: np.ndarray) -> tuple[np.ndarray, ...]:
        """phi (nx, ny) and, per column, the best option and its two rates."""
        w1 = lam[self.u1][None, :]
        w2 = np.where(self.noma, lam[np.maximum(self.u2, 0)], 0.0)[None, :]
        val, _, r1, r2 = timesharing.weighted_best_split(w1, w2, self.a, self.b,
                                                         self.noma[None, :])
        o = val.argmax(axis=1)
        p = np.arange(val.shape[0])
        phi = np.maximum(val[p, o], 0.0)
        return phi.reshape(self.grid.shape), o, r1[p, o], r2[p, o]

    def maxf(self, arr: np.ndarray, radius_m: float) -> np.ndarray:
        """max of arr over the footprint of each cell (outside the grid: -inf).

        The footprint is symmetric and row-convex: a union of centred runs, one per row
        offset, so the filter is a max of shifted 1-D running maxima (exact)."""
        foot = self.footprint(radius_m)
        R = foot.shape[0] // 2
        nx, ny = arr.shape
        pad = np.full((nx + 2 * R, ny + 2 * R), _NEG)
        pad[R:R + nx, R:R + ny] = arr
        out = np.full(arr.shape, _NEG)
        runs: dict[int, np.ndarray] = {}
        for di in range(2 * R + 1):
            w = int(foot[di].sum()) // 2
            if foot[di].sum() == 0:
                continue
            if w not in runs:
                runs[w] = ndimage.maximum_filter1d(pad, 2 * w + 1, axis=1, mode="constant",
                                                   cval=_NEG)
            np.maximum(out, runs[w][di:di + nx, R:R + ny], out=out)
        return out


def anchor_layout(scenario: Scenario, settings: MotionSettings
                  ) -> tuple[tuple[int, int], list[int], float]:
    """(grid shape (nx, ny), slots per block (blocks,), cell side (m)) of the cell graph
    on the first grid of ``settings``: the anchors are slots 0, cumsum(blocks)."""
    settings = settings.grids()[0]
    h = _cell_m(scenario, settings)
    grid = cell_gains.CellGrid.over_box(scenario, h)
    return grid.shape, _block_lengths(scenario.N, _Graph.block_slots(scenario, settings)), h


def _cell_m(scenario: Scenario, settings: MotionSettings) -> float:
    """Cell side (m): the longer side of the box over ``cells_per_side``."""
    side = float(max(scenario.tmax[0] - scenario.tmin[0], scenario.tmax[1] - scenario.tmin[1],
                     1.0))
    return side / settings.cells_per_side


def _step_m(scenario: Scenario) -> float:
    """Largest move per slot (m): vmax tau, widened by ``VMAX_RTOL``."""
    return scenario.tau_s * scenario.vmax_mps * (1.0 + VMAX_RTOL)


def _block_lengths(N: int, S: int) -> list[int]:
    """Slots per block: anchors at 0, S, 2S, ... and N - 1 (the last slot is tF's)."""
    if N <= 1:
        return []
    B = math.ceil((N - 1) / S)
    return [S] * (B - 1) + [(N - 1) - (B - 1) * S]


def _halves(L: int) -> tuple[list[int], list[int]]:
    """Radii (in steps) of the slots 1..L-1 of a block bound at its first / last anchor."""
    out = [i for i in range(1, L) if i <= L - i]
    inn = [L - i for i in range(1, L) if i > L - i]
    return out, inn


def _dp(gr: _Graph, phi: np.ndarray) -> tuple[float, list[np.ndarray]]:
    """Best cell-path value and the values before each block (for the backtrack)."""
    cache: dict[int, np.ndarray] = {}

    def mr(i: int) -> np.ndarray:
        if i not in cache:
            cache[i] = gr.maxf(phi, i * gr.step)
        return cache[i]

    V = np.where(gr.start, 0.0, _NEG)
    hist = []
    for L in gr.lengths:
        out, inn = _halves(L)
        W = V + phi + sum((mr(i) for i in out), np.zeros_like(phi))
        hist.append(W)
        V = gr.maxf(W, L * gr.step) + sum((mr(i) for i in inn), np.zeros_like(phi))
        if len(hist) in gr.masks:            # anchor len(hist): only its family's cells
            V = np.where(gr.masks[len(hist)], V, _NEG)
    final = np.where(gr.end, V + phi, _NEG)
    hist.append(final)
    return float(final.max()), hist


def _best_near(arr: np.ndarray, cell: tuple[int, int], foot: np.ndarray) -> tuple[int, int]:
    """The cell of largest arr within the footprint around ``cell``."""
    R = foot.shape[0] // 2
    i, j = int(cell[0]), int(cell[1])
    a0, a1 = max(i - R, 0), min(i + R + 1, arr.shape[0])
    b0, b1 = max(j - R, 0), min(j + R + 1, arr.shape[1])
    win = np.where(foot[a0 - i + R:a1 - i + R, b0 - j + R:b1 - j + R], arr[a0:a1, b0:b1], _NEG)
    k = int(np.argmax(win))
    return a0 + k // win.shape[1], b0 + k % win.shape[1]


def _path_rates(gr: _Graph, phi: np.ndarray, hist: list[np.ndarray], o: np.ndarray,
                r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Summed rate vector (K,) of the DP's best path (a subgradient of P at lambda)."""
    rate = np.zeros(gr.K)
    ny = gr.grid.ny

    def add(cell: tuple[int, int]) -> None:
        p = cell[0] * ny + cell[1]
        rate[gr.u1[o[p]]] += r1[p]
        if gr.noma[o[p]]:
            rate[gr.u2[o[p]]] += r2[p]

    cell = np.unravel_index(int(np.argmax(hist[-1])), phi.shape)
    add(cell)
    for b in range(len(gr.lengths) - 1, -1, -1):
        L = gr.lengths[b]
        out, inn = _halves(L)
        for i in inn:
            add(_best_near(phi, cell, gr.footprint(i * gr.step)))
        cell = _best_near(hist[b], cell, gr.footprint(L * gr.step))
        add(cell)
        for i in out:
            add(_best_near(phi, cell, gr.footprint(i * gr.step)))
    return rate


def _evaluate(gr: _Graph, lam: np.ndarray) -> tuple[float, np.ndarray]:
    phi, o, r1, r2 = gr.slot_values(lam)
    value, hist = _dp(gr, phi)
    if not np.isfinite(value):
        return value, np.zeros(gr.K)
    return value, _path_rates(gr, phi, hist, o, r1, r2)


def motion_bound(scenario: Scenario, allow_noma: bool = True,
                 settings: MotionSettings | None = None,
                 stop_below: float = -np.inf, stop_above: float = np.inf,
                 guide: tuple[np.ndarray, float, np.ndarray] | None = None,
                 gain_cache: dict[int, tuple] | None = None,
                 masks: dict[int, np.ndarray] | None = None) -> MotionBound:
    """The cell-graph bound on the largest common scale of the targets, at one grid.

    Parameters
    ----------
    allow_noma : False bounds OMA-only schemes (tighter); True is valid for every scheme.
    stop_below, stop_above : stop early once the certified scale is below
        ``stop_below`` or the LP's lower bound is above ``stop_above`` (the answer to
        "is scale 1 proved?" is then known).
    gain_cache : {cells_per_side: (grid, column gain bounds)} shared between calls.
    masks : {anchor index: bool (nx, ny)}: bound only the paths whose anchor positions
        lie in those cells (a family of ``path_families.branch_and_bound``); None:
        every path.
    guide : (prices (K,), value, cuts (C, active users)) of a coarser grid: its best
        prices (evaluated first), P there, and its cuts. A finer grid's P is lower by
        about a common factor, so the coarser cuts enter the LP scaled by the ratio of
        this grid's P to the coarser one's at those prices; the LP's value is then an
        estimate, not a bound, of this grid's minimum: it only steers and stops the
        iteration. Only the DP values at the proposed prices are claimed.
    """
    settings = (settings or MotionSettings()).grids()[0]
    t_start = time.perf_counter()
    act = np.flatnonzero(scenario.rmin > 0)
    gr = _Graph(scenario, settings, allow_noma, gain_cache, masks)
    empty = MotionBound(np.inf, np.inf, np.zeros(scenario.K), np.inf, 0, 0.0, gr.h, gr.S)
    if act.size == 0:
        return empty
    need = scenario.N * scenario.rmin[act]          # lambda . need = 1 on the slice
    lam_a = 1.0 / (need * act.size)
    if guide is not None:
        lam_a = guide[0][act] / float(guide[0][act] @ need)
    cuts: list[np.ndarray] = []
    best, best_lam, best_val, lower, it = np.inf, lam_a, np.inf, 0.0, 0
    for it in range(1, settings.max_iters + 1):
        lam = np.zeros(scenario.K)
        lam[act] = np.maximum(lam_a, 0.0)
        value, rate = _evaluate(gr, lam)
        if not np.isfinite(value):            # no flyable cell path at all
            return MotionBound(0.0, 0.0, lam, value, it, time.perf_counter() - t_start,
                               gr.h, gr.S)
        scale = value * (1.0 + SAFETY_RTOL) / float(lam[act] @ need)
        if scale < best:
            best, best_lam, best_val = scale, lam, value
        if guide is not None and it == 1:      # the coarser cuts, scaled to this grid
            cuts.extend(guide[2] * (value / guide[1]))
        cuts.append(rate[act])
        lam_a, lower = _master(np.asarray(cuts), need, lower)
        if best < stop_below or lower > stop_above or best - lower <= settings.rel_gap * best:
            break
    return MotionBound(best, lower, best_lam, best_val, it, time.perf_counter() - t_start,
                       gr.h, gr.S, np.asarray(cuts))


def refined_bound(scenario: Scenario, allow_noma: bool = True,
                  settings: MotionSettings | None = None,
                  target: float | None = None) -> MotionBound:
    """:func:`motion_bound` on the first grid of ``settings``, then on each grid of
    ``settings.refine``, each steered by the grid before it; the lowest certified scale
    found (every grid's bound is valid by itself). A grid with the same cells and block
    length as one already evaluated is skipped.

    ``target`` None: every grid is evaluated (the tightest bound, e.g. for the
    feasibility bracket). A number: stop once the scale is proved below it, or when the
    LP's lower bound exceeds (1 + ``refine_within``) x target (no further grid is likely
    to prove it).
    """
    grids = (settings or MotionSettings()).grids()
    best: MotionBound | None = None
    guide, iters, seconds, seen = None, 0, 0.0, set()
    cache: dict[int, tuple] = {}
    for i, grid in enumerate(grids):
        last = i == len(grids) - 1
        stop_above = np.inf if target is None else \
            target * (1.0 if last else 1.0 + grid.refine_within)
        key = (grid.cells_per_side, _Graph.block_slots(scenario, grid))
        if key in seen:
            continue
        seen.add(key)
        res = motion_bound(scenario, allow_noma, grid,
                           stop_below=-np.inf if target is None else target,
                           stop_above=stop_above, guide=guide, gain_cache=cache)
        iters, seconds = iters + res.iters, seconds + res.seconds
        if best is None or res.scale < best.scale:
            best = res
        if not np.isfinite(res.value) or res.cuts.size == 0:
            break                              # no user, or no flyable path
        if target is not None and (best.scale < target or res.lower > stop_above):
            break
        guide = (res.prices, res.value, res.cuts)
    return dataclasses.replace(best, iters=iters, seconds=seconds)


#: the finest grids the toolkit computes (1.7 m cells): the feasibility bracket's upper
#: end and the proof of a run without a design (:func:`finest_settings`)
FINEST_GRIDS = ((200, 6.0), (200, 12.0), (300, 6.0), (300, 12.0))


def finest_settings() -> MotionSettings:
    """The default first grid, then ``FINEST_GRIDS``."""
    return MotionSettings(refine=FINEST_GRIDS)


def _master(cuts: np.ndarray, need: np.ndarray, lower: float) -> tuple[np.ndarray, float]:
    """Kelley's LP: min z s.t. z >= cut . lambda, need . lambda = 1, lambda >= 0."""
    C, A = cuts.shape
    c = np.zeros(A + 1)
    c[-1] = 1.0
    a_ub = np.column_stack([cuts, -np.ones(C)])
    a_eq = np.concatenate([need, [0.0]])[None, :]
    res = optimize.linprog(c, A_ub=a_ub, b_ub=np.zeros(C), A_eq=a_eq, b_eq=[1.0],
                           bounds=[(0, None)] * A + [(None, None)], method="highs")
    if res.status != 0:
        return np.full(A, 1.0 / (need.sum())), lower
    # the LP value is a lower bound of min P on the slice only up to its tolerance:
    # it steers the iteration, it is never part of a proof
    return res.x[:A], max(lower, float(res.x[-1]))


def max_common_scale_upper_bound(scenario: Scenario, allow_noma: bool = True,
                                 settings: MotionSettings | None = None) -> float:
    """Smallest scale s of the targets that the cell-graph bound proves unreachable:
    no trajectory meets s R_min (any s' >= s too); inf when no user has a target.
    Every grid of ``settings`` is evaluated (:func:`refined_bound`)."""
    return refined_bound(scenario, allow_noma, settings).scale


def motion_proof(scenario: Scenario, allow_noma: bool = True,
                 settings: MotionSettings | None = None) -> tuple[str, str] | None:
    """(name, message) of the cell-graph proof when it shows the targets unreachable by
    every trajectory, else None (``feasibility.rate_bound_proof`` wraps it in a Proof)."""
    act = np.flatnonzero(scenario.rmin > 0)
    if act.size == 0:
        return None
    res = refined_bound(scenario, allow_noma, settings, target=1.0)
    if not res.scale < 1.0:
        return None
    lam = res.prices / res.prices[act].max()
    need = float(scenario.N * lam[act] @ scenario.rmin[act])
    got = res.value / float(res.prices[act].max())
    names = ", ".join(f"{k}: {lam[k]:.3g}" for k in act if lam[k] > 1e-4)
    return (PROOF_NAME,
            f"{targets_text(scenario)} cannot be met: with weights {{{names}}} the weighted"
            f" rate summed over the {scenario.N} slots is at most {got:.6g} < {need:.6g}"
            f" required along every path of {relaxation_text(res.cell_m, res.block_slots)};"
            f" even {res.scale:.4g} x R_min is out of reach; no trajectory is feasible")


def targets_text(scenario: Scenario) -> str:
    """"users [...]: R_min = [...] bit/s/Hz" of the users with a target (proof messages)."""
    act = np.flatnonzero(scenario.rmin > 0)
    return f"users {act.tolist()}: R_min = {np.round(scenario.rmin[act], 4).tolist()} bit/s/Hz"


def relaxation_text(cell_m: float, block_slots: int) -> str:
    """What the cell graph relaxes, for proof messages."""
    return (f"{cell_m:.3g} m cells (blocks of {block_slots} slots, moves <= vmax tau per"
            f" slot, altitude free, gains at their bounds over each cell)")
