"""Time ``evaluation.certify`` on NOMA designs with K = 3 users and M = 100 IRS elements.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_certificate.py [--sizes 500 1000]
        [--realizations 1000] [--repeat 1]
    OMP_NUM_THREADS=1 python benchmarks/bench_certificate.py --outage-test
        [--designs 243] [--realizations 1000] [--simulated 20000]
    OMP_NUM_THREADS=1 python benchmarks/bench_certificate.py --result out/ps/result.json
        [--repeat 5]

Every mode takes ``--sampler aggregate|elements|both`` (default aggregate), the
Monte-Carlo's channel sampler (``channel.sample_effective_channel``); ``both`` prints
each mode's rows once per sampler.

``--outage-test`` measures the certificate's Monte-Carlo outage test
(``certificate.binomial_test``) instead of its speed: the false-failure rate on designs
whose every served entry has outage exactly eps, and the power on the same designs
with outage exactly 1.5 eps (see ``outage_designs``), through ``evaluation.certify``
(vector channel, the given sampler); then the same two rates from ``--simulated`` replications that
draw the failure counts directly from Binomial(n_real, true outage) per entry (the
test alone, for a precise estimate of a rate near 0.1 %).

Every slot is a NOMA pair (two served users per slot, the Monte-Carlo's worst case),
with powers from the exact outage-guaranteed gains on the straight line. Prints one
table row per N: served entries, certify wall time, the share of the Monte-Carlo and
of the analytic outage, and the peak resident memory of the process.

``--result`` times ``certify`` (compute only: the result is loaded first) on a saved
result, e.g. the default run's: the best of ``--repeat`` calls per sampler.
"""

from __future__ import annotations

import os
import resource
import sys
import time

import numpy as np
from _cli import parser, positive_int

from irs_casadi.certificate import binomial_test as outage_test
from irs_casadi.certificate import evaluation, outage_analytic, outage_monte_carlo
from irs_casadi.results import load_result
from irs_casadi.results.result import Result
from irs_casadi.system import noma, outage
from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows.schemes import exact_outage_oma_design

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


def outage_designs(count: int) -> list[tuple[Scenario, int]]:
    """``count`` (scenario, seed) pairs: N in {12, 24, 48} x K in {2, 3, 4} (the paper's
    K = 1..10 user list) x R_min in {1, 2, 3} bit/s/Hz (27 scenarios; eps = 0.01, M = 100,
    T = 50 s), cycled with the extra certificate seed 0, 1, 2, ... (each design's draws
    also depend on its content)."""
    from irs_casadi.system.scenario import preset

    configs = [(n, k, r) for n in (12, 24, 48) for k in (2, 3, 4) for r in (1.0, 2.0, 3.0)]
    out = []
    for i in range(count):
        n, k, r = configs[i % len(configs)]
        out.append((preset("k10", K=k, N=n, rmin_bps_hz=r), i // len(configs)))
    return out


def _simulated_rates(designs: list[tuple[Result, np.ndarray]], n_real: int, reps: int,
                     seed: int = 12345) -> float:
    """Share of ``reps`` replications (cycling over the designs) that the outage test
    rejects, with failure counts drawn from Binomial(n_real, true outage) per entry."""
    from types import SimpleNamespace

    rng = np.random.default_rng(seed)
    rejected = 0
    for i in range(reps):
        res, prob = designs[i % len(designs)]
        sc = res.scenario_obj()
        served = ~np.isnan(prob)
        eps_tab = np.where(served, sc.eps_oma, np.nan)

        def sample(n_r: int, g: np.random.Generator, prob=prob, served=served,
                   eps_tab=eps_tab) -> SimpleNamespace:
            counts = g.binomial(n_r, np.where(served, prob, 0.0))
            return SimpleNamespace(per_slot=np.where(served, counts / n_r, np.nan),
                                   eps=eps_tab, n_real=n_r)

        seq = np.random.SeedSequence([i, int(rng.integers(2**32))])
        test, _ = outage_test.run(sample, n_real, seq)
        rejected += not test.ok
    return rejected / reps


def outage_test_benchmark(count: int, n_real: int, simulated: int,
                          sampler: str = "aggregate") -> None:
    """Print the false-failure rate and the power of the certificate's outage test."""
    print(f"designs: {count} per outage level, n_real = {n_real}, family-wise alpha = "
          f"{outage_test.DEFAULT_ALPHA:g}, sampler = {sampler}")
    print(f"{'true outage':>12} {'designs':>8} {'rejected':>9} {'rate':>8} {'95% CI':>17} "
          f"{'extended':>9} {'max |analytic - target|':>24} {'certify_s':>10}")
    rows = {}
    for factor in (1.0, 1.5):
        fails = extended = 0
        worst_dev = 0.0
        t0 = time.perf_counter()
        sims = []
        for sc, seed in outage_designs(count):
            res = exact_outage_oma_design(sc, factor * sc.eps_oma)
            cert = evaluation.certify(res, n_real=n_real, seed=seed, sampler=sampler)
            test = cert.outage_test
            fails += not test.ok
            extended += test.stages == 2
            dev = np.nanmax(np.abs(cert.analytic_outage - factor * sc.eps_oma))
            worst_dev = max(worst_dev, float(dev))
            if seed == 0:
                sims.append((res, cert.analytic_outage))
        wall = time.perf_counter() - t0
        lo, hi = _wilson(fails, count)
        print(f"{factor:>7.1f} eps {count:>8} {fails:>9} {fails / count:>8.4f} "
              f"[{lo:.4f}, {hi:.4f}] {extended:>9} {worst_dev:>24.2e} {wall / count:>10.2f}",
              flush=True)
        rows[factor] = sims
    if simulated:
        print(f"simulated replications (counts ~ Binomial(n_real, true outage) per entry, "
              f"the {len(rows[1.0])} scenarios above):")
        for factor in (1.0, 1.5):
            rate = _simulated_rates(rows[factor], n_real, simulated)
            k = round(rate * simulated)
            lo, hi = _wilson(k, simulated)
            print(f"{factor:>7.1f} eps {simulated:>8} {k:>9} {rate:>8.4f} [{lo:.4f}, {hi:.4f}]",
                  flush=True)


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, c - h), min(1.0, c + h)


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=positive_int, nargs="+", default=[500, 1000])
    ap.add_argument("--realizations", type=positive_int, default=1000)
    ap.add_argument("--repeat", type=positive_int, default=1)
    ap.add_argument("--outage-test", action="store_true",
                    help="measure the outage test's false-failure rate and power")
    ap.add_argument("--designs", type=positive_int, default=243,
                    help="designs per outage level with --outage-test (default 243)")
    ap.add_argument("--simulated", type=positive_int, default=20000,
                    help="simulated replications with --outage-test (0: none)")
    ap.add_argument("--sampler", choices=("aggregate", "elements", "both"), default="aggregate",
                    help="the Monte-Carlo's channel sampler (both: one run each)")
    ap.add_argument("--result", default=None, metavar="RESULT.json",
                    help="time certify on this saved result instead of the NOMA designs")
    args = ap.parse_args(argv)
    samplers = ("aggregate", "elements") if args.sampler == "both" else (args.sampler,)
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: set OMP_NUM_THREADS=1 for comparable timings", file=sys.stderr)
    for sampler in samplers:
        if args.outage_test:
            outage_test_benchmark(args.designs, args.realizations, args.simulated, sampler)
        elif args.result:
            saved_result_benchmark(args.result, args.realizations, args.repeat, sampler)
        else:
            speed_benchmark(args.sizes, args.realizations, args.repeat, sampler)
    return 0


def saved_result_benchmark(path: str, n_real: int, repeat: int, sampler: str) -> None:
    """Print the best-of-``repeat`` wall time of ``certify`` on a saved result."""
    res = load_result(path)
    sc = res.scenario_obj()
    times = []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        cert = evaluation.certify(res, n_real=n_real, seed=0, sampler=sampler)
        times.append(time.perf_counter() - t0)
    print(f"| {path} | N={sc.N} K={sc.K} M={sc.M} | {sampler} | R={n_real} | best "
          f"{min(times):.3f} s | median {np.median(times):.3f} s | ok {cert.ok} | stages "
          f"{cert.outage_test.stages} |", flush=True)


def speed_benchmark(sizes: list[int], n_real: int, repeat: int, sampler: str) -> None:
    """Print one row per N of the NOMA designs: certify, Monte-Carlo and analytic times."""
    print(f"sampler = {sampler}")
    print(f"{'N':>6} {'K':>3} {'M':>5} {'R':>6} {'entries':>8} {'certify_s':>10} "
          f"{'mc_s':>8} {'analytic_s':>11} {'peak_rss_mb':>12} {'ok':>5}")
    for n in sizes:
        sc = Scenario(N=n, T_s=n / 10.0)          # tau = 0.1 s as in the paper
        res = noma_result(sc)
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            cert = evaluation.certify(res, n_real=n_real, seed=0, sampler=sampler)
            best = min(best, time.perf_counter() - t0)
        arrays = (sc, res.trajectory_m, res.schedule, res.power_w, res.rate_bps_hz)
        t0 = time.perf_counter()
        outage_monte_carlo(*arrays, n_real=n_real, rng=np.random.default_rng(0), sampler=sampler)
        t_mc = time.perf_counter() - t0
        t0 = time.perf_counter()
        outage_analytic(*arrays)
        t_an = time.perf_counter() - t0
        rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        entries = int(np.sum(~np.isnan(cert.analytic_outage)))
        print(f"{n:>6} {sc.K:>3} {sc.M:>5} {n_real:>6} {entries:>8} "
              f"{best:>10.2f} {t_mc:>8.2f} {t_an:>11.3f} {rss_mb:>12.0f} {cert.ok!s:>5}",
              flush=True)


if __name__ == "__main__":
    sys.exit(main())
