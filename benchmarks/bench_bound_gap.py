"""Where the feasibility bracket's width comes from, on certified designs (issue 20).

    OMP_NUM_THREADS=1 python benchmarks/bench_bound_gap.py RESULT.json [...] [--cells 100,300]

For a certified design (a ``result.json`` of ``python -m irs_casadi.solve``) the table
gives common scales s of the design's own targets (s R_min), each the smallest that the
time-sharing relaxation (``timesharing.smallest_refuted_scale``, 12 bisection steps
below a top doubled from 1.5 until refuted)
or the cell-graph bound proves unreachable:

- ``reached``: the smallest rate / R_min of the design itself (its schedule and powers);
- ``path exact``: its trajectory, any schedule time-shared at peak power, exact gains
  (what a better schedule and power allocation alone could reach on that trajectory);
- ``path cells h``: the same trajectory with the cell-graph bound's column gain bounds
  of cells of side h (``cell_gains.path_gain_bounds``): the looseness of the gain bounds
  on this trajectory;
- ``capacity search``: the largest scale the capacity search (``optimizer.capacity``:
  trajectory and OMA time-sharing shares at peak power, exact gains) reaches from the
  design's trajectory, the paper's tour and the other visiting orders
  (``initial_trajectories.TOURS``): what a better trajectory reaches, as far as a local
  search finds one (OMA only: for a NOMA scheme a lower estimate);
- ``bound``: the cell-graph bound over every trajectory on the bracket's grids
  (``frontier.bracket_grids``): the rest is the relaxation of the motion (rounding,
  blocks, acceleration C13 dropped) or a better trajectory than the design's.

The chain reached <= path exact <= path cells <= bound (and capacity search <= bound)
holds for sound bounds (up to the
bisection step, top / 4096); ``tests/test_motion_bound.py::test_gap_chain_on_flyable_routes``
asserts its last three links on random flyable routes.
"""

from __future__ import annotations

import time

import numpy as np
from _cli import existing_files, number_list, parser

from irs_casadi.optimizer import capacity, cell_gains, initial_trajectories, motion_bound
from irs_casadi.optimizer.gains import ExactGains
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.results import load_result
from irs_casadi.workflows import frontier, schemes


def refuted(scen, gains: dict, allow_noma: bool) -> float:
    """``smallest_refuted_scale`` with the top doubled from 1.5 until it is refuted
    (inf past 24)."""
    top = 1.5
    while top <= 24.0:
        s = timesharing.smallest_refuted_scale(scen, gains, allow_noma, top=top)
        if np.isfinite(s):
            return s
        top *= 2.0
    return float("inf")


def fixed_altitude(res) -> float | None:
    """The fixed altitude of a scheme that fixes it (CFA), else None."""
    return schemes.get_scheme(res.scheme).fixed_altitude_m


def best_capacity(scen, traj: np.ndarray, alt: float | None) -> tuple[float, float]:
    """(largest scale of the capacity search from the design's trajectory and the tours
    (``CapacitySettings.tours``) and from the paper's tour, wall time (s))."""
    t = time.perf_counter()
    paper = initial_trajectories.initial_trajectory(scen, fixed_altitude_m=alt)
    best = max(capacity.max_common_scale(scen, traj, alt).scale,
               capacity.max_common_scale(scen, paper, alt,
                                         capacity.CapacitySettings(tours=False)).scale)
    return float(best), time.perf_counter() - t


def gap_row(path: str, cells: list[int]) -> dict:
    """The scales of one certified result (see the module docstring)."""
    res = load_result(path)
    scen = res.scenario_obj()
    allow_noma = schemes.get_scheme(res.scheme).allow_noma
    traj = np.asarray(res.trajectory_m, dtype=float)
    rate = np.asarray(res.rate_bps_hz, dtype=float).mean(axis=0)
    act = scen.rmin > 0
    row = {"result": path, "scheme": res.scheme, "K": scen.K, "N": scen.N,
           "reached": float(np.min(rate[act] / scen.rmin[act]))}
    roles = ("oma", "sic", "nsic") if allow_noma else ("oma",)
    exact = ExactGains(scen).gain_table(traj)
    row["path exact"] = refuted(scen, {r: exact[r] for r in roles}, allow_noma)
    for c in cells:
        grid = cell_gains.CellGrid.over_box(
            scen, motion_bound._cell_m(scen, motion_bound.MotionSettings(cells_per_side=c,
                                                                          refine=())))
        g = cell_gains.path_gain_bounds(scen, grid, traj)
        row[f"path cells {grid.h:.3g} m"] = refuted(scen, {r: g[r] for r in roles},
                                                    allow_noma)
    row["capacity search"], row["capacity_s"] = best_capacity(scen, traj, fixed_altitude(res))
    t = time.perf_counter()
    row["bound"] = motion_bound.refined_bound(scen, allow_noma, frontier.bracket_grids()).scale
    row["bound_s"] = time.perf_counter() - t
    return row


def main() -> None:
    ap = parser(__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="result.json files of certified designs")
    ap.add_argument("--cells", default="100,300",
                    help="cells per side of the path's column gain bounds (comma-separated)")
    args = ap.parse_args()
    cells = number_list(ap, "--cells", args.cells, int)
    if not cells or min(cells) < 1:
        ap.error(f"--cells: integers >= 1 separated by commas, got {args.cells!r}")
    existing_files(ap, args.results)
    rows = [gap_row(p, cells) for p in args.results]
    keys = [k for k in rows[0] if k not in ("result",)]
    print("| result | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for r in rows:
        vals = [f"{r[k]:.4f}" if isinstance(r[k], float) else str(r[k]) for k in keys]
        print(f"| {r['result']} | " + " | ".join(vals) + " |")


if __name__ == "__main__":
    main()
