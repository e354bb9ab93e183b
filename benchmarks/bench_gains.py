"""Benchmark: exact outage-guaranteed gains for 100,000 (UAV position, user) pairs per role.

Target (issue 2): under 5 s per role on the 2-core reference machine. Prints a table;
run with ``OMP_NUM_THREADS=1 python benchmarks/bench_gains.py [--pairs 100000] [--repeat 3]``.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
import scipy
from _cli import nonnegative_int, parser, positive_int

from irs_casadi.system import outage
from irs_casadi.system.scenario import Scenario


def _best_time_s(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=positive_int, default=100_000)
    ap.add_argument("--repeat", type=positive_int, default=3)
    ap.add_argument("--seed", type=nonnegative_int, default=0)
    args = ap.parse_args()

    s = Scenario()
    rng = np.random.default_rng(args.seed)
    t = rng.uniform(s.tmin, s.tmax, size=(args.pairs, 3))
    users = s.users[rng.integers(0, s.K, args.pairs)]
    ni = s.replace(use_irs=False)

    cases = [
        ("sic", s, "sic", False), ("nsic", s, "nsic", False), ("oma", s, "oma", False),
        ("pcsi", s, "pcsi", False), ("sic, no IRS", ni, "sic", False),
        ("sic + gradient", s, "sic", True),
    ]
    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__},"
          f" OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print(f"{args.pairs} (position, user) pairs, best of {args.repeat}")
    print(f"{'case':<26} {'time [s]':>9} {'us/pair':>9} {'target':>8}")
    for name, sc, role, grad in cases:
        if grad:
            def fn(sc=sc, role=role):
                return outage.guaranteed_gain_and_grad(sc, t, users, role)
        else:
            def fn(sc=sc, role=role):
                return outage.guaranteed_gain(sc, t, users, role)
        dt = _best_time_s(fn, args.repeat)
        target = "" if grad else ("ok" if dt < 5.0 else "SLOW")
        print(f"{name:<26} {dt:9.3f} {1e6 * dt / args.pairs:9.2f} {target:>8}")


if __name__ == "__main__":
    main()
