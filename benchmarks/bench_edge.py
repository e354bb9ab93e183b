"""Benchmark of the edge of feasibility: random user scenarios, how many are decided.

    OMP_NUM_THREADS=1 python benchmarks/bench_edge.py [--cases 48] [--seed 0[,1,...]]
        [--workers 2] [--rev REV] [--json OUT.json]

Each case is a seeded random scenario as a new user would bring one: K = 2..6 users placed
uniformly in the 500 m x 500 m service area, T = 40-100 s, noise bandwidth 100-3000 Hz
(log-uniform), R_min 1.5-4 bit/s/Hz, N = 100 slots, everything else Table II; it is solved
by the default command line (``python -m irs_casadi.solve --no-plot --quiet ...``) as a
whole process. The table lists every case's exit status (0 certified, 3 proved infeasible,
5 undecided: no design and no proof), its wall time and, where the result carries one, its
feasibility bracket; the tally follows (issue 20 target: undecided <= 2.5 % of the cases).

``--seed`` takes several seeds (e.g. ``0,1,2,7``): ``--cases`` cases of each, the tally
per seed and over all (seed 0 is what sessions 4-7 measured; on other seeds the share
undecided differed, docs/performance.md "Session 8").

``--rev REV`` runs the same cases with the code of commit REV (a temporary git worktree),
so a change is measured on the same cases as the code before it.

``--soundness`` (issue 20 item 5) checks the proof against every certified case: the
largest common scale its design reaches (min over users of the average rate over
R_min, from result.json) must not exceed the cell-graph bound of the working tree on
its finest grids (``frontier``'s, the tightest the toolkit computes); violations are
counted and listed.

``--only SEED:CASE[,SEED:CASE...]`` runs only those cases (of ``--cases`` per seed), e.g.
the undecided ones of an earlier run, before and after a change (with ``--rev``).

``--from-json ROWS.json`` reprints the table of an earlier run (and
checks its soundness) without solving; rows written before ``reached_scale`` existed
count a certified design as reaching scale 1 (it meets R_min).
"""

from __future__ import annotations

import json
import statistics
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from _cli import (
    case_options,
    check_commit,
    checkout,
    finish,
    parser,
    print_tally,
    read_rows,
    rows_file,
    run_solve,
    seed_list,
)

SIDE_M = 500.0
OUTCOMES = {0: "certified", 3: "proved infeasible", 5: "undecided"}


def make_cases(n_cases: int, seed: int) -> list[dict]:
    """The seeded random scenarios, as override dictionaries (SI units)."""
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n_cases):
        K = int(rng.integers(2, 7))
        users = np.column_stack([rng.uniform(0.0, SIDE_M, (K, 2)), np.zeros(K)])
        cases.append({
            "case": i,
            "users_m": [[round(float(x), 1) for x in u] for u in users],
            "T_s": round(float(rng.uniform(40.0, 100.0)), 1),
            "bandwidth_hz": round(float(10 ** rng.uniform(2.0, np.log10(3000.0))), 1),
            "rmin_bps_hz": round(float(rng.uniform(1.5, 4.0)), 2),
            "N": 100,
        })
    return cases


#: the scenario fields of a case (its row adds the outcome)
CASE_KEYS = ("users_m", "T_s", "bandwidth_hz", "rmin_bps_hz", "N")


def overrides(case: dict) -> list[str]:
    """The case as ``KEY=VALUE`` overrides of the command line."""
    return [f"{k}={json.dumps(case[k])}" for k in CASE_KEYS]


def solve(tree: Path, case: dict) -> dict:
    """One whole CLI run: exit status, wall time, objective, bracket (if any), and the
    largest common scale of the targets its design reaches (certified runs)."""
    proc, wall, doc = run_solve(tree, overrides(case))
    bracket = doc.get("feasibility_bracket") or {}
    last = (proc.stderr.strip().splitlines() or [""])[-1]
    reached = None
    if proc.returncode == 0 and doc.get("rate_bps_hz"):
        rate = np.asarray(doc["rate_bps_hz"], dtype=float).mean(axis=0)     # (K,)
        rmin = np.broadcast_to(np.asarray(doc["scenario"]["rmin_bps_hz"], dtype=float),
                               rate.shape)
        reached = float(np.min(rate[rmin > 0] / rmin[rmin > 0]))
    return {**case, "exit": proc.returncode, "wall_s": wall,
            "total_w": doc.get("objective", {}).get("total_w"),
            "bracket": bracket, "message": last[:200], "reached_scale": reached}


def soundness(rows: list[dict]) -> list[dict]:
    """The certified rows whose reached scale exceeds the working tree's bound (each row
    gets ``bound_scale``)."""
    from irs_casadi.optimizer import motion_bound
    from irs_casadi.system import Scenario
    from irs_casadi.workflows import frontier

    bad = []
    for r in rows:
        if r.get("reached_scale") is None:
            continue
        sc = Scenario().with_overrides(overrides(r))
        r["bound_scale"] = motion_bound.max_common_scale_upper_bound(
            sc, True, frontier.bracket_grids())
        if r["reached_scale"] > r["bound_scale"]:
            bad.append(r)
    return bad


def bracket_width(row: dict) -> float | None:
    """Width of the feasibility bracket as a fraction of R_min (None without one)."""
    b = row.get("bracket") or {}
    lo, hi = b.get("certified_scale"), b.get("unreachable_scale")
    if lo is None or hi is None:
        return None
    return float(hi) - float(lo)


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    case_options(p, 48, "number of random cases (>= 40)")
    p.add_argument("--soundness", action="store_true",
                   help="check the bound against every certified design")
    p.add_argument("--from-json", type=Path, default=None, metavar="ROWS",
                   help="the rows of an earlier run (--json): no solve")
    p.add_argument("--only", default=None, metavar="SEED:CASE[,...]",
                   help="run only these cases, e.g. 9:4,0:2")
    args = p.parse_args()
    check_commit(p, "--rev", args.rev)
    rows_file(p, "--json", args.json)
    if args.from_json is not None and not args.from_json.is_file():
        p.error(f"--from-json: no such file: {args.from_json}")
    only = None
    if args.only is not None:
        try:
            only = {tuple(int(v) for v in item.split(":")) for item in args.only.split(",")
                    if item.strip()}
        except ValueError:
            p.error(f"--only: SEED:CASE pairs separated by commas, got {args.only!r}")
        if not only or any(len(k) != 2 for k in only):
            p.error(f"--only: SEED:CASE pairs separated by commas, got {args.only!r}")
    if args.from_json is not None:
        try:
            rows = read_rows(args.from_json)
        except ValueError as exc:
            p.error(f"--from-json: {args.from_json}: {str(exc).splitlines()[0]}")
        for r in rows:
            if r["exit"] == 0 and r.get("reached_scale") is None:
                r["reached_scale"] = 1.0
    else:
        seeds = sorted({k[0] for k in only}) if only else seed_list(p, args.seed)
        cases = [{**c, "seed": seed} for seed in seeds for c in make_cases(args.cases, seed)
                 if only is None or (seed, c["case"]) in only]
        with checkout(args.rev) as tree, ThreadPoolExecutor(args.workers) as pool:
            rows = list(pool.map(lambda c: solve(tree, c), cases))
    print("| seed | case | K | T [s] | B [Hz] | R_min | exit | outcome | wall [s] | total [W] | "
          "bracket width / R_min |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        w = bracket_width(r)
        total = "" if r["total_w"] is None else f"{r['total_w']:.4f}"
        print(f"| {r.get('seed', 0)} | {r['case']} | {len(r['users_m'])} | {r['T_s']} | "
              f"{r['bandwidth_hz']} | {r['rmin_bps_hz']} | {r['exit']} | "
              f"{OUTCOMES.get(r['exit'], 'error')} | {r['wall_s']:.1f} | {total} | "
              f"{'' if w is None else f'{w:.3%}'} |")
    print()
    seeds = sorted({r.get("seed", 0) for r in rows})
    if len(seeds) > 1:
        for seed in seeds:
            mine = [r for r in rows if r.get("seed", 0) == seed]
            print(f"seed {seed}: " + " / ".join(
                f"{sum(1 for r in mine if r['exit'] == code)} {name}"
                for code, name in OUTCOMES.items()) + f" of {len(mine)}")
    print_tally(rows, OUTCOMES)
    undecided = [r for r in rows if r["exit"] == 5]
    widths = [w for r in undecided if (w := bracket_width(r)) is not None]
    if widths:
        print(f"undecided bracket width / R_min: median {statistics.median(widths):.2%}, "
              f"max {max(widths):.2%}")
    if args.soundness:
        bad = soundness(rows)
        checked = [r for r in rows if "bound_scale" in r]
        margin = min((r["bound_scale"] / r["reached_scale"] - 1.0 for r in checked),
                     default=float("nan"))
        print(f"soundness: {len(checked)} certified designs checked, {len(bad)} above the "
              f"bound (cases {[r['case'] for r in bad]}); smallest bound / reached - 1: "
              f"{margin:.2%}")
    finish(rows, str(args.from_json or args.rev or 'working tree'), args.json)


if __name__ == "__main__":
    main()
