"""Time ``evaluation.certify`` on NOMA designs with K = 3 users and M = 100 IRS elements.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_certificate.py [--sizes 500 1000]
        [--realizations 1000] [--repeat 1]

Every slot is a NOMA pair (two served users per slot, the Monte-Carlo's worst case),
with powers from the exact outage-guaranteed gains on the straight line. Prints one
table row per N: served entries, certify wall time, the share of the Monte-Carlo and
of the analytic outage, and the peak resident memory of the process.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

import numpy as np

from irs_casadi import evaluation, noma, outage
from irs_casadi.result import Result
from irs_casadi.scenario import Scenario

PAIRS = np.array([[0, 1], [1, 2], [2, 0]])


def noma_result(sc: Scenario) -> Result:
    """Straight line, slots cycling through the pairs [0,1], [1,2], [2,0]."""
    n = sc.N
    s = np.linspace(0.0, 1.0, n)[:, None]
    t = np.asarray(sc.t0_m) + s * (np.asarray(sc.tF_m) - np.asarray(sc.t0_m))
    sched = PAIRS[np.arange(n) % 3]
    k, kp = sched[:, 0], sched[:, 1]
    f_sic = outage.guaranteed_gain(sc, t, sc.users[k], "sic")
    g = np.minimum(outage.guaranteed_gain(sc, t, sc.users[kp], "nsic"), f_sic)
    # every user's average rate exactly R_min: r_k = R_min N / (slots serving k)
    appear = np.bincount(k, minlength=sc.K) + np.bincount(kp, minlength=sc.K)
    r_user = sc.rmin * n / appear
    s2 = sc.noise_w
    x_k = np.expm1(r_user[k] * np.log(2.0))
    x_kp = np.expm1(r_user[kp] * np.log(2.0))
    p_k = s2 * x_k / f_sic
    p_kp = x_kp * (p_k * g + s2) / g
    power = np.zeros((n, sc.K))
    rate = np.zeros((n, sc.K))
    rows = np.arange(n)
    power[rows, k], power[rows, kp] = p_k, p_kp
    rate[rows, k] = noma.rate_direct_bps_hz(p_k, f_sic, s2)
    rate[rows, kp] = noma.rate_interfered_bps_hz(p_kp, p_k, g, s2)
    return Result.from_arrays("bench", sc, t, sched, power, rate,
                              evaluation.objective_w(sc, t, power))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 1000])
    ap.add_argument("--realizations", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: set OMP_NUM_THREADS=1 for comparable timings", file=sys.stderr)
    print(f"{'N':>6} {'K':>3} {'M':>5} {'R':>6} {'entries':>8} {'certify_s':>10} "
          f"{'mc_s':>8} {'analytic_s':>11} {'peak_rss_mb':>12} {'ok':>5}")
    for n in args.sizes:
        sc = Scenario(N=n, T_s=n / 10.0)          # tau = 0.1 s as in the paper
        res = noma_result(sc)
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            cert = evaluation.certify(res, n_real=args.realizations, seed=0)
            best = min(best, time.perf_counter() - t0)
        arrays = (sc, res.trajectory_m, res.schedule, res.power_w, res.rate_bps_hz)
        t0 = time.perf_counter()
        evaluation.outage_monte_carlo(*arrays, n_real=args.realizations,
                                      rng=np.random.default_rng(0))
        t_mc = time.perf_counter() - t0
        t0 = time.perf_counter()
        evaluation.outage_analytic(*arrays)
        t_an = time.perf_counter() - t0
        rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        entries = int(np.sum(~np.isnan(cert.analytic_outage)))
        print(f"{n:>6} {sc.K:>3} {sc.M:>5} {args.realizations:>6} {entries:>8} "
              f"{best:>10.2f} {t_mc:>8.2f} {t_an:>11.3f} {rss_mb:>12.0f} {cert.ok!s:>5}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
