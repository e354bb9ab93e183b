"""Benchmark of robustness: seeded random command lines, every scheme, tallied by outcome.

    OMP_NUM_THREADS=1 python benchmarks/bench_fuzz.py [--cases 60] [--seed 0[,1,...]]
        [--workers 2] [--rev REV] [--soundness] [--json OUT.json]

Where ``bench_edge.py`` varies what a user changes first (users, T, bandwidth, R_min) on
the default scheme, this draws whole command lines of ``python -m irs_casadi.solve``:
- a scheme (ps twice as often, oma, ni, cfa, pcsi, st) and a preset (paper,
  paper_calibrated);
- K = 1-8 users anywhere in the 500 m square, T = 30-120 s, bandwidth 1-3000 Hz
  (log-uniform), R_min 0.5-4.5 bit/s/Hz, N in {40, 100, 250, 600};
- vmax 15-40 m/s, amax 2-8 m/s^2, start and end points anywhere in the box;
- for half the cases also the outage levels (0.005, 0.01, 0.05), the IRS size (4 x 4
  to 20 x 20) and the altitude box, solved with ``--gain exact`` (no shipped surrogate
  serves those scenarios);
- for a third, one of ``--starts 2``, ``--sp2-power fixed``, ``--init straight``,
  ``--init nearest``, ``--formulation bigm``.

The table lists every case's exit status and wall time. A case is *bad* when its exit
status is none of 0 (certified), 2 (refused as bad input), 3 (proved infeasible) or 5
(undecided), when its standard error holds a traceback, or when exit 2 comes without a
one-line ``error: ...`` message. The tally follows; the command exits 1 if any case is
bad.

``--soundness`` checks the proofs against every certified design, more strictly than
the design's own scale (1 at R_min). It takes the time-sharing capacity of the
design's own trajectory on its exact gains (``timesharing.smallest_refuted_scale``,
NOMA where the scheme allows it): the largest common scale of the targets that
trajectory supports, time-shared at peak power. That must not exceed the bound a
bracket uses (``frontier.upper_end``, valid for every trajectory; for st, whose line is
fixed, the same relaxation on that line, so st rows are left out of the smallest margin
printed); violations are counted, listed and make the exit status 1.
"""

from __future__ import annotations

import json
import sys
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
    rows_file,
    run_solve,
    seed_list,
)

SIDE_M = 500.0
OUTCOMES = {0: "certified", 2: "bad input", 3: "proved infeasible", 5: "undecided"}
SCHEMES = ("ps", "ps", "oma", "ni", "cfa", "pcsi", "st")
FLAGS = ([], ["--starts", "2"], ["--sp2-power", "fixed"], ["--init", "straight"],
         ["--init", "nearest"], ["--formulation", "bigm"])
#: the largest scale the soundness check's time-sharing LP bisects over
TOP_SCALE = 64.0


def _point(rng: np.random.Generator, zlo: float, zhi: float) -> list[float]:
    return [round(float(v), 1) for v in rng.uniform(0.0, SIDE_M, 2)] + [
        round(float(rng.uniform(zlo, zhi)), 1)]


def make_case(seed: int, index: int) -> dict:
    """One seeded random command line: {"seed", "case", "args", "exact", "scheme"}."""
    rng = np.random.default_rng([seed, index])
    K = int(rng.integers(1, 9))
    exact = bool(rng.random() < 0.5)
    zlo, zhi = (float(rng.choice([50.0, 100.0])), float(rng.choice([200.0, 300.0]))) \
        if exact else (100.0, 300.0)
    ov: dict = {
        "users_m": [[round(float(v), 1) for v in rng.uniform(0.0, SIDE_M, 2)] + [0.0]
                    for _ in range(K)],
        "T_s": round(float(rng.uniform(30.0, 120.0)), 1),
        "bandwidth_hz": round(float(10 ** rng.uniform(0.0, np.log10(3000.0))), 1),
        "rmin_bps_hz": round(float(rng.uniform(0.5, 4.5)), 2),
        "N": int(rng.choice([40, 100, 250, 600])),
        "vmax_mps": round(float(rng.uniform(15.0, 40.0)), 1),
        "amax_mps2": round(float(rng.uniform(2.0, 8.0)), 1),
        "t0_m": _point(rng, zlo, zhi), "tF_m": _point(rng, zlo, zhi),
    }
    if exact:
        ov.update({f"eps_{r}": float(rng.choice([0.005, 0.01, 0.05]))
                   for r in ("sic", "nsic", "oma")})
        ov["irs_elements"] = [int(rng.integers(4, 21))] * 2
        ov["tmin_m"], ov["tmax_m"] = [0.0, 0.0, zlo], [SIDE_M, SIDE_M, zhi]
    scheme = str(SCHEMES[int(rng.integers(len(SCHEMES)))])
    preset = str(rng.choice(["paper", "paper_calibrated"]))
    flags = FLAGS[int(rng.integers(len(FLAGS)))] if rng.random() < 1 / 3 else []
    if exact and "--formulation" in flags:
        flags = []              # bigm embeds the surrogate: not with the exact gains
    args = ["--scheme", scheme, "--preset", preset, *(["--gain", "exact"] if exact else []),
            *flags, *(f"{k}={json.dumps(v)}" for k, v in ov.items())]
    return {"seed": seed, "case": index, "scheme": scheme, "exact": exact, "K": K,
            "N": ov["N"], "flags": " ".join(flags), "args": args}


def is_bad(exit_code: int, stderr: str) -> bool:
    """The outcome no user should see (see the module docstring)."""
    if exit_code not in OUTCOMES or "Traceback" in stderr:
        return True
    lines = stderr.strip().splitlines()
    return exit_code == 2 and not (len(lines) == 1 and lines[0].startswith("error: "))


def trajectory_capacity(doc: dict) -> tuple[float, float]:
    """(time-sharing capacity of a certified result's trajectory, the bracket's bound),
    both as scales of its targets."""
    from irs_casadi.optimizer.gains import ExactGains
    from irs_casadi.optimizer.scheduling import timesharing
    from irs_casadi.system import Scenario
    from irs_casadi.workflows import frontier, schemes

    sc = Scenario.from_dict(doc["scenario"])
    sch = schemes.get_scheme(doc["scheme"])
    scen = sch.scenario(sc)
    g = ExactGains(scen).gain_table(np.asarray(doc["trajectory_m"], dtype=float))
    bound = frontier.upper_end(sc, doc["scheme"])[0]
    top = min(TOP_SCALE, 1.01 * bound) if np.isfinite(bound) else TOP_SCALE
    refuted = timesharing.smallest_refuted_scale(
        scen, g if sch.allow_noma else {"oma": g["oma"]}, allow_noma=sch.allow_noma,
        top=top, steps=16)
    # not refuted up to ``top``: the trajectory supports at least top (above the bound)
    supported = top if not np.isfinite(refuted) else refuted - top * 2.0**-16
    return float(supported), float(bound)


def solve(tree: Path, case: dict, check: bool) -> dict:
    """One whole CLI run; with ``check`` and a certified design, its soundness figures."""
    proc, wall, doc = run_solve(tree, case["args"])
    row = {k: v for k, v in case.items() if k != "args"} | {
        "exit": proc.returncode, "wall_s": wall,
        "bad": is_bad(proc.returncode, proc.stderr),
        "message": ((proc.stderr.strip().splitlines() or [""])[-1])[:200],
        "command": case["args"]}
    if check and proc.returncode == 0 and doc.get("trajectory_m") is not None:
        row["supported_scale"], row["bound_scale"] = trajectory_capacity(doc)
    return row


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    case_options(p, 60, "random command lines per seed")
    p.add_argument("--soundness", action="store_true",
                   help="check the bound against every certified design's trajectory")
    args = p.parse_args()
    check_commit(p, "--rev", args.rev)
    rows_file(p, "--json", args.json)
    seeds = seed_list(p, args.seed)
    cases = [make_case(s, i) for s in seeds for i in range(args.cases)]
    with checkout(args.rev) as tree, ThreadPoolExecutor(args.workers) as pool:
        rows = list(pool.map(lambda c: solve(tree, c, args.soundness), cases))
    print("| seed | case | scheme | exact | K | N | flags | exit | outcome | wall [s] | bad |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['seed']} | {r['case']} | {r['scheme']} | {'yes' if r['exact'] else ''} | "
              f"{r['K']} | {r['N']} | {r['flags']} | {r['exit']} | "
              f"{OUTCOMES.get(r['exit'], 'error')} | {r['wall_s']:.1f} | "
              f"{'BAD' if r['bad'] else ''} |")
    print()
    print_tally(rows, OUTCOMES)
    n = len(rows)
    bad = [r for r in rows if r["bad"]]
    print(f"bad: {len(bad)} of {n}" + "".join(f"\n  seed {r['seed']} case {r['case']}: exit "
                                               f"{r['exit']}: {r['message']}" for r in bad))
    unsound = []
    if args.soundness:
        checked = [r for r in rows if "bound_scale" in r]
        unsound = [r for r in checked if r["supported_scale"] > r["bound_scale"]]
        # st's bound is the same relaxation on its own line (``frontier.upper_end``): its
        # margin is the bisection's resolution, so the smallest margin is over the others
        margin = min((r["bound_scale"] / r["supported_scale"] - 1.0 for r in checked
                      if r["scheme"] != "st"), default=float("nan"))
        print(f"soundness: {len(checked)} certified designs checked, {len(unsound)} whose "
              f"trajectory supports more than the bound "
              f"({[(r['seed'], r['case']) for r in unsound]}); smallest bound / supported - 1: "
              f"{margin:.2%}")
    finish(rows, str(args.rev or 'working tree'), args.json)
    return 1 if bad or unsound else 0


if __name__ == "__main__":
    sys.exit(main())
