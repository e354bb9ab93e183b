"""Benchmark of the whole optimizer (Algorithm 3): wall time and outer iterations.

    OMP_NUM_THREADS=1 python benchmarks/bench_solve.py [--quick] [--skip-bigm]
    OMP_NUM_THREADS=1 python benchmarks/bench_solve.py --against REV [--repeats 3]
        [--cases default,N=2000] [--paired]

``--against REV`` times whole ``python -m irs_casadi.solve`` processes (imports, solve,
certificate, writing result.json) of the working tree and of commit REV (checked out in a
temporary git worktree, so internal renames do not matter), alternately on the same
machine, and prints the medians of the wall times and of the processes' CPU times (user +
system) and their ratios (working tree / REV) per case, with the objective and the outer
iterations of each side. Every speed claim is such a ratio. ``--paired`` runs the two
sides of each repeat at the same time instead, each pinned to its own CPU (swapped every
repeat): on a shared machine whose speed drifts by tens of percent from one minute to
the next, both sides then see the same drift (each still has a core to itself; they
share the memory bus, so the absolute times are those of a loaded machine).

Rows:
- the default run (K = 3, T = 50 s, N = 500, surrogate, affine, joint SP2 power);
- N = 1000, T = 100 s;
- growth with N: N = 250/500/1000/2000 at T = 50 s;
- the surrogate's cost: the default scenario with --gain exact (objective, certified
  Monte-Carlo outage);
- formulations on a small scenario where big-M fits (N = 10, 20; K = 3; SP2 powers fixed
  for both, as the paper's SP2): affine vs bigm objectives.
Targets (issue 4): default <= 60 s, N = 1000 <= 120 s, close to linear growth,
<= 10 outer iterations.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from _cli import (
    REPO,
    check_commit,
    checkout,
    parser,
    positive_int,
    run_solve,
    run_solves_at_once,
    two_cpus,
)

from irs_casadi.certificate import evaluation
from irs_casadi.optimizer import alternating
from irs_casadi.system import Scenario
from irs_casadi.workflows import schemes


def run(scenario: Scenario, scheme: str = "ps", gain: str = "surrogate",
        formulation: str = "affine", sp2_power: str = "joint", certify: bool = False,
        n_real: int = 1000) -> dict:
    """Solve once; return time, iterations, objective (and certificate figures)."""
    opts = schemes.RunOptions(formulation=formulation, gain=gain, sp2_power=sp2_power,
                              alternating=alternating.AlternatingSettings())
    t0 = time.perf_counter()
    res = schemes.run_scheme(scenario, scheme, opts)
    wall = time.perf_counter() - t0
    out = {"wall_s": wall, "status": res.solver["status"],
           "outer": sum(1 for h in res.history if h.get("accepted")) - 1,
           "total_w": res.objective["total_w"], "comm_w": res.objective["comm_w"],
           "fly_w": res.objective["fly_w"], "bound_w": res.solver["lower_bound_fly_w"]}
    if certify:
        cert = evaluation.certify(res, n_real=n_real, seed=0)
        mc = cert.check("C6-C8 outage, MC pooled")
        out.update({"cert_ok": cert.ok, "mc_pooled_max": mc.value if mc else float("nan")})
    return out


def fmt(label: str, r: dict) -> str:
    """One table row."""
    extra = ""
    if "cert_ok" in r:
        extra = f" | {r['cert_ok']} | {r['mc_pooled_max']:.5f}"
    return (f"| {label} | {r['wall_s']:.1f} | {r['outer']} | {r['total_w']:.4f} | "
            f"{r['comm_w']:.3g} | {r['fly_w']:.4f} | {r['bound_w']:.4f} | {r['status']}{extra} |")


def cli_run(tree: Path, overrides: list[str]) -> dict:
    """One whole ``python -m irs_casadi.solve`` process from ``tree``: wall time, status,
    objective and outer iterations (read from its result.json); ``cpu_s`` is the
    process's user + system CPU time (less sensitive than the wall time to other jobs
    on the machine)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc, wall, doc = run_solve(tree, overrides)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return _row(proc.returncode, wall, cpu, doc)


def _row(code: int, wall_s: float, cpu_s: float, doc: dict) -> dict:
    """One process's row: times, exit status, total and outer iterations (from its
    result.json ``doc``)."""
    hist = doc.get("history", [])
    return {"wall_s": wall_s, "cpu_s": cpu_s, "exit": code,
            "total_w": doc.get("objective", {}).get("total_w", float("nan")),
            "outer": sum(1 for h in hist if h.get("accepted")) - 1 if hist else -1}


def paired_runs(trees: tuple[Path, Path], overrides: list[str], cpus: list[int],
                swap: bool) -> tuple[dict, dict]:
    """One process of each tree at the same time, each pinned to one of ``cpus`` (the
    other way round with ``swap``); the two rows as :func:`cli_run` gives them."""
    order = cpus[::-1] if swap else cpus
    here, old = (_row(*done) for done in
                 run_solves_at_once([(t, overrides) for t in trees], order))
    return here, old


def against(rev: str, cases: list[str], repeats: int, cpus: list[int] | None = None) -> None:
    """Alternate runs of the working tree and ``rev`` (with ``cpus``: both at once, one
    per CPU, swapping the CPUs each repeat); print medians and ratios."""
    if cpus is not None:
        print(f"(paired: both sides at the same time, on CPUs {cpus[0]} and {cpus[1]}, "
              f"swapped each repeat)")
    print(f"| case | median here [s] | median {rev} [s] | ratio | CPU here / {rev} [s] | "
          f"CPU ratio | total here [W] | total {rev} [W] | outer here / {rev} | exits |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with checkout(rev) as old:
        for case in cases:
            overrides = [] if case == "default" else case.split()
            runs: dict[str, list[dict]] = {"here": [], "old": []}
            for i in range(repeats):
                if cpus is not None:
                    here, there = paired_runs((REPO, old), overrides, cpus, bool(i % 2))
                    runs["here"].append(here)
                    runs["old"].append(there)
                    continue
                runs["here"].append(cli_run(REPO, overrides))
                runs["old"].append(cli_run(old, overrides))
            med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
            cpu = {k: statistics.median(r["cpu_s"] for r in v) for k, v in runs.items()}
            h, o = runs["here"][-1], runs["old"][-1]
            exits = sorted({r["exit"] for v in runs.values() for r in v})
            print(f"| {case} | {med['here']:.2f} | {med['old']:.2f} | "
                  f"{med['here'] / med['old']:.3f} | {cpu['here']:.2f} / {cpu['old']:.2f} | "
                  f"{cpu['here'] / cpu['old']:.3f} | {h['total_w']:.4f} | {o['total_w']:.4f} | "
                  f"{h['outer']} / {o['outer']} | {exits} |", flush=True)


def parse_cases(ap: argparse.ArgumentParser, text: str) -> list[str]:
    """The cases of ``--cases``: 'default' or scenario overrides separated by spaces, each
    checked as ``python -m irs_casadi.solve`` checks them (``ap.error``, exit 2, naming the
    first bad case) before anything runs."""
    from irs_casadi.solve import check_overrides

    cases = [c.strip() for c in text.split(",") if c.strip()]
    if not cases:
        ap.error(f"--cases: 'default' or overrides separated by spaces, got {text!r}")
    for case in cases:
        if case == "default":
            continue
        try:
            check_overrides(case.split())
            Scenario().with_overrides(case.split())
        except ValueError as exc:
            ap.error(f"--cases: {case!r}: {exc}")
    return cases


def main() -> None:
    """Print the benchmark tables."""
    p = parser()
    p.add_argument("--quick", action="store_true", help="skip N = 2000 and N = 1000, T = 100")
    p.add_argument("--skip-bigm", action="store_true")
    p.add_argument("--against", metavar="REV", help="compare whole CLI runs with commit REV")
    p.add_argument("--repeats", type=positive_int, default=3,
                   help="runs per side and case (--against)")
    p.add_argument("--cases", default="default,N=2000",
                   help="comma-separated cases for --against: 'default' or overrides "
                        "separated by spaces, e.g. 'N=1000,N=4000'")
    p.add_argument("--paired", action="store_true",
                   help="with --against: run both sides at the same time, one per CPU "
                        "(the machine's load of the moment cancels in the ratio)")
    args = p.parse_args()
    if args.paired and not args.against:
        p.error("--paired: compares two sides; give --against REV")
    if args.against:
        check_commit(p, "--against", args.against)
        cpus = two_cpus(p, "--paired") if args.paired else None
        against(args.against, parse_cases(p, args.cases), args.repeats, cpus)
        return
    head = ("| case | wall [s] | outer iters | total [W] | comm [W] | fly [W] | fly bound [W] "
            "| status |")
    print(head)
    print("|---|---|---|---|---|---|---|---|")
    print(fmt("default (N=500, T=50 s)", run(Scenario())), flush=True)
    if not args.quick:
        print(fmt("N=1000, T=100 s", run(Scenario(N=1000, T_s=100.0))), flush=True)
    for n in ([250, 500, 1000] if args.quick else [250, 500, 1000, 2000]):
        print(fmt(f"N={n}, T=50 s", run(Scenario(N=n))), flush=True)

    print("\n| gain (default scenario) | wall [s] | outer iters | total [W] | comm [W] | fly [W] "
          "| fly bound [W] | status | certified | MC pooled outage (max user) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for gain in ("surrogate", "exact"):
        print(fmt(gain, run(Scenario(), gain=gain, certify=True)), flush=True)

    if not args.skip_bigm:
        print("\n| formulation (K=3, SP2 powers fixed) | wall [s] | outer iters | total [W] | "
              "comm [W] | fly [W] | fly bound [W] | status |")
        print("|---|---|---|---|---|---|---|---|")
        for n in (10, 20):
            for form in ("affine", "bigm"):
                r = run(Scenario(N=n), formulation=form, sp2_power="fixed")
                print(fmt(f"N={n}, {form}", r), flush=True)


if __name__ == "__main__":
    main()
