"""Families of paths: the cell-graph bound split by a branch and bound (issue 20).

The cell-graph bound (``motion_bound``) prices the rate targets: by weak duality it is
the value of the best *mixture* of cell paths, and where a single trajectory must travel
between users that are far apart, a mixture of paths that each stay near a few of them
meets targets that no single path meets (measured on bench_edge's seed-7 case 28 with
the acceleration limit lifted: nearly every cut of the bound's cutting-plane LP a path
serving one or two users, the OMA bound 1.067 x R_min while the capacity search from
all 120 visiting orders reaches 0.938; docs/performance.md, session 8). Splitting the
paths into families (the UAV's anchor position at some time in one box of cells or
another) and bounding each family alone removes the mixtures across families: a proof
where the bound of all paths lies a little above the targets.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from irs_casadi.system import Scenario

from . import motion_bound

#: the grid of the branch and bound (cells per side, block cells): each node is one
#: cutting-plane run on it (0.3-2 s at N = 100)
BRANCH_GRID = (200, 6.0)
#: a family whose anchor boxes are all at most this wide (m) is not split further
BRANCH_MIN_BOX_M = 30.0
#: the root is split only when the cutting-plane LP puts the bound of every path within
#: this of the target (relative): further off, splitting did not close the gap measured
#: (bench_edge --seed 7, case 28 without C13: 7.7 % above, 953 families in 300 s, open)
BRANCH_WITHIN = 0.02


@dataclass
class BranchResult:
    """Outcome of :func:`branch_and_bound`.

    Attributes
    ----------
    proved : every family's bound is below the target: no trajectory reaches it.
    scale : the root's cell-graph bound (valid by itself).
    nodes, closed : families bounded, and those proved below the target.
    splits : anchor times (s) at which some family was split.
    seconds : wall time (s). stop_reason : "proved", "time budget", "root too far",
        "leaf open" (a family at the smallest boxes stays above the target).
    cell_m, block_slots : the grid.
    """

    proved: bool
    scale: float
    nodes: int
    closed: int
    splits: list[float]
    seconds: float
    stop_reason: str
    cell_m: float
    block_slots: int


def _branch_order(blocks: int) -> list[int]:
    """Anchors 1 .. blocks - 1 in bisection order (the middle first, then the quarters,
    ...): the positions that split the mission into the longest pieces first."""
    depth: dict[int, int] = {}

    def visit(a: int, b: int, d: int) -> None:
        if b - a < 2:
            return
        m = (a + b) // 2
        depth[m] = d
        visit(a, m, d + 1)
        visit(m, b, d + 1)

    visit(0, blocks, 0)
    return sorted(depth, key=lambda m: (depth[m], m))


def split_box(box: tuple[int, int, int, int]) -> list[tuple[int, int, int, int]]:
    """The two halves of a box of cells [i0, i1) x [j0, j1), split along its longer side:
    disjoint, their union the box (so the two families partition the parent's)."""
    i0, i1, j0, j1 = box
    if i1 - i0 >= j1 - j0:
        m = (i0 + i1) // 2
        return [(i0, m, j0, j1), (m, i1, j0, j1)]
    m = (j0 + j1) // 2
    return [(i0, i1, j0, m), (i0, i1, m, j1)]


def _masks(boxes: dict[int, tuple[int, int, int, int]],
           shape: tuple[int, int]) -> dict[int, np.ndarray]:
    """The family's boxes as bool masks of the grid, per anchor."""
    out = {}
    for a, (i0, i1, j0, j1) in boxes.items():
        out[a] = np.zeros(shape, dtype=bool)
        out[a][i0:i1, j0:j1] = True
    return out


def branch_and_bound(scenario: Scenario, allow_noma: bool = True, target: float = 1.0,
                     time_budget_s: float = 30.0, grid: tuple[int, float] = BRANCH_GRID,
                     min_box_m: float = BRANCH_MIN_BOX_M,
                     within: float = BRANCH_WITHIN) -> BranchResult:
    """Prove ``target`` x R_min unreachable by splitting the paths into families.

    The cell-graph bound is a Lagrangian (weak-duality) bound: it is the value of the
    best *mixture* of cell paths, and a mixture of paths that each stay near a few
    users can meet targets that no single path meets. A family is the set of paths
    whose positions at some anchors lie in given boxes of cells; the bound of a family
    (``motion_bound.motion_bound`` with ``masks``) is at most that of its parent, and the
    two halves of a box (split along its longer side) partition the family's cell paths:
    every trajectory rounds to a cell path (each anchor to a cell containing it), which
    lies in exactly one family of every split. So when every leaf family's bound is
    below ``target``, no trajectory reaches ``target`` x R_min (each bound claimed is
    the DP value at that family's prices, widened by ``motion_bound.SAFETY_RTOL``).

    Families are bounded depth first; the split anchor is the one with the widest box
    (the middle of the mission first, ``_branch_order``). The search gives up when the
    root's cutting-plane LP puts every bound above (1 + ``within``) x target, when a
    family whose boxes are all at most ``min_box_m`` wide stays above the target, or at
    the time budget; it never claims anything then.

    Parameters
    ----------
    target : the scale of the targets to refute (> 0).
    time_budget_s : wall-time budget (s).
    grid : (cells per side, block cells) of every family's bound.
    """
    t0 = time.perf_counter()
    settings = motion_bound.MotionSettings(cells_per_side=int(grid[0]),
                                           block_cells=float(grid[1]), refine=())
    cache: dict[int, tuple] = {}
    root = motion_bound.motion_bound(scenario, allow_noma, settings, stop_below=target,
                                     stop_above=target * (1.0 + within), gain_cache=cache)
    (nx, ny), lengths, cell_m = motion_bound.anchor_layout(scenario, settings)
    order = _branch_order(len(lengths))
    slots = np.concatenate([[0], np.cumsum(lengths)])
    least = max(1, math.ceil(min_box_m / cell_m))
    nodes, closed, split_at = 1, 0, set()

    def done(reason: str) -> BranchResult:
        return BranchResult(reason == "proved", root.scale, nodes, closed,
                            sorted(float(slots[a] * scenario.tau_s) for a in split_at),
                            time.perf_counter() - t0, reason, cell_m, root.block_slots)

    if root.scale < target:
        closed = 1
        return done("proved")
    if root.lower > target * (1.0 + within) or not order:
        return done("root too far")
    Box = tuple[int, int, int, int]
    stack: list[tuple[dict[int, Box], motion_bound.MotionBound]] = [({}, root)]
    while stack:
        boxes, parent = stack.pop()
        pick, width = None, least
        for a in order:
            i0, i1, j0, j1 = boxes.get(a, (0, nx, 0, ny))
            if max(i1 - i0, j1 - j0) > width:
                pick, width = a, max(i1 - i0, j1 - j0)
        if pick is None:
            return done("leaf open")
        split_at.add(pick)
        halves = split_box(boxes.get(pick, (0, nx, 0, ny)))
        guide = (parent.prices, parent.value, np.zeros((0, root.cuts.shape[1])))
        for half in halves:
            if time.perf_counter() - t0 >= time_budget_s:
                return done("time budget")
            kid = {**boxes, pick: half}
            res = motion_bound.motion_bound(scenario, allow_noma, settings,
                                            stop_below=target, stop_above=target,
                                            guide=guide, gain_cache=cache,
                                            masks=_masks(kid, (nx, ny)))
            nodes += 1
            if res.scale < target:
                closed += 1
            else:
                stack.append((kid, res))
    return done("proved")


def branch_proof(scenario: Scenario, allow_noma: bool = True,
                 time_budget_s: float = 30.0) -> tuple[str, str] | None:
    """(name, message) of the branch-and-bound proof (:func:`branch_and_bound` at scale
    1) when it shows the targets unreachable by every trajectory within the budget,
    else None."""
    if not np.any(scenario.rmin > 0):
        return None
    res = branch_and_bound(scenario, allow_noma, 1.0, time_budget_s)
    if not res.proved:
        return None
    times = ", ".join(f"{t:.4g}" for t in res.splits) or "none"
    return (motion_bound.PROOF_NAME,
            f"{motion_bound.targets_text(scenario)} cannot be met: the flyable paths split"
            f" into {res.closed} families by the UAV's position at t = {times} s, and for"
            f" each family the weighted rate summed over the {scenario.N} slots (its own"
            f" weights; {motion_bound.relaxation_text(res.cell_m, res.block_slots)}) is"
            f" below the targets' ({res.nodes} families bounded); no trajectory is feasible")
