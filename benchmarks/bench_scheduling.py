"""Benchmark of subproblem 1 (``irs_casadi.scheduling.solve_scheduling``).

For each case: exact outage-guaranteed gains on the paper's initial-like trajectory
(straight line t0 -> tF at constant speed and altitude), then

- ``cold``: first call (empty model cache, no warm start);
- ``warm``: a second call on a trajectory moved by up to 5 m (as in the next outer
  iteration of Algorithm 3), with ``warm=`` the first result.

Prints one table row per call: wall and CPU time, SCA iterations, IPOPT iterations,
communication power, certified gap to the dual lower bound, which candidate won.
Run with ``OMP_NUM_THREADS=1``; the machine is shared, so CPU time is the steadier
number.

    OMP_NUM_THREADS=1 python benchmarks/bench_scheduling.py
    OMP_NUM_THREADS=1 python benchmarks/bench_scheduling.py --sizes 250 500 --no-k10 \\
        --methods sca dual
    OMP_NUM_THREADS=1 python benchmarks/bench_scheduling.py --sca-gap-tol 0   # the SCA always

``--sca-gap-tol`` is ``SchedulingSettings.sca_gap_tol`` (default its default, 1e-4: the
SCA is skipped where the heuristic is certified within it; 0 runs it always).
"""

from __future__ import annotations

import time

import numpy as np
from _cli import parser, positive_int

from irs_casadi.optimizer import scheduling as sp1
from irs_casadi.system import outage
from irs_casadi.system.scenario import Scenario, preset

ROLES = ("sic", "nsic", "oma")


def straight_line_m(sc: Scenario, z_m: float, wiggle_m: float = 0.0) -> np.ndarray:
    """(N, 3) straight line t0 -> tF at altitude z, optionally moved sideways (m)."""
    t = np.linspace(sc.t0_m, sc.tF_m, sc.N)
    t[:, 2] = z_m
    s = np.linspace(0.0, np.pi, sc.N)
    t[:, 0] += wiggle_m * np.sin(s)
    t[:, 1] -= wiggle_m * np.sin(s)
    return t


def gain_table(sc: Scenario, traj_m: np.ndarray) -> dict[str, np.ndarray]:
    return {r: np.stack([outage.guaranteed_gain(sc, traj_m, k, r) for k in range(sc.K)], 1)
            for r in ROLES}


def run_case(label: str, sc: Scenario, method: str, z_m: float,
             sca_gap_tol: float | None = None) -> list[dict]:
    settings = sp1.SchedulingSettings(method=method) if sca_gap_tol is None else \
        sp1.SchedulingSettings(method=method, sca_gap_tol=sca_gap_tol)
    sp1.MODEL_CACHE.clear()
    rows = []
    warm = None
    for call, wiggle in (("cold", 0.0), ("warm", 5.0)):
        g = gain_table(sc, straight_line_m(sc, z_m, wiggle))
        t0, c0 = time.perf_counter(), time.process_time()
        res = sp1.solve_scheduling(sc, g, settings, warm=warm)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        gap = ((res.comm_power_w - res.lower_bound_w) / res.comm_power_w
               if res.status == "solved" else float("nan"))
        rows.append({
            "case": label, "N": sc.N, "K": sc.K, "method": method, "call": call,
            "wall_s": wall, "cpu_s": cpu, "sca_it": len(res.history),
            "ipopt_it": sum(h["ipopt_iter"] for h in res.history),
            "comm_w": res.comm_power_w, "gap": gap, "source": res.source,
            "status": res.status,
        })
        if res.status != "solved":
            print(f"  [{label} {call}] {res.status}: {res.message}")
        warm = res
    return rows


def main() -> None:
    ap = parser(__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=positive_int, nargs="+", default=[250, 500, 1000, 2000])
    ap.add_argument("--methods", nargs="+", default=["sca"], choices=list(sp1.METHODS))
    ap.add_argument("--altitude-m", type=float, default=150.0)
    ap.add_argument("--sca-gap-tol", type=float, default=None,
                    help="SchedulingSettings.sca_gap_tol (0: the SCA always)")
    ap.add_argument("--no-k10", action="store_true", help="skip the K = 10 line")
    ap.add_argument("--no-mhz", action="store_true", help="skip the 1 MHz bandwidth line")
    args = ap.parse_args()
    cases = [("paper 1 Hz R=3", preset("paper").replace(N=n)) for n in args.sizes]
    if not args.no_mhz:
        cases.append(("paper 1 MHz R=0.03", preset("paper").replace(
            N=500, bandwidth_hz=1e6, rmin_bps_hz=0.03)))
    if not args.no_k10:
        cases.append(("k10 1 Hz R=1", preset("k10", K=10).replace(N=500, rmin_bps_hz=1.0)))
    rows = []
    for label, sc in cases:
        for method in args.methods:
            rows.extend(run_case(label, sc, method, args.altitude_m, args.sca_gap_tol))
    head = (f"{'case':<20} {'N':>5} {'K':>3} {'method':<6} {'call':<5} {'wall_s':>7} "
            f"{'cpu_s':>7} {'sca_it':>6} {'ipopt_it':>8} {'comm_w':>11} {'gap':>9}  source")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['case']:<20} {r['N']:>5} {r['K']:>3} {r['method']:<6} {r['call']:<5} "
              f"{r['wall_s']:>7.2f} {r['cpu_s']:>7.2f} {r['sca_it']:>6} {r['ipopt_it']:>8} "
              f"{r['comm_w']:>11.5g} {r['gap']:>9.2e}  {r['source']} "
              f"{'' if r['status'] == 'solved' else r['status']}")


if __name__ == "__main__":
    main()
