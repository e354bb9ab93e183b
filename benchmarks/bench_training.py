"""Wall time of training one surrogate to the accuracy target, as a table.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_training.py [--roles sic,nsic,ni] [--quick]
        [--samples N] [--epochs E]

For each role: label generation time, the epoch and time at which the held-out NMSE on
1/f first reaches 0.002, the total training time (default settings = the shipped
models' settings: early stopping, up to 250 epochs), and NMSE / max relative error on
fresh samples. Nothing is written (``models/`` is not touched). The load average is
printed because the machine is shared (2 cores).
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from _cli import parser, positive_int

from irs_casadi import surrogate as sur
from irs_casadi.surrogate import training
from irs_casadi.system.scenario import Scenario


def _one(role_key: str, settings: training.TrainSettings) -> dict[str, float | str]:
    scen = Scenario(use_irs=False) if role_key == "ni" else Scenario()
    role = "sic" if role_key == "ni" else role_key
    rng_train, rng_fresh = (np.random.default_rng(s)
                            for s in np.random.SeedSequence(settings.seed).spawn(2))
    t0 = time.perf_counter()
    q, u = sur.generate_dataset(scen, role, settings.samples, rng_train, settings.sampling)
    label_s = time.perf_counter() - t0
    lo, hi = sur.input_box(scen)
    load0 = os.getloadavg()[0]
    res = training.fit(q, u, lo, hi, settings, progress=False)
    load1 = os.getloadavg()[0]
    hit = next((h for h in res.history if h["val_nmse"] <= sur.NMSE_TARGET), None)
    fresh = sur.evaluate(scen, role, res.network(), settings.fresh_samples, rng_fresh,
                         settings.sampling)
    return {"role": role_key, "samples": settings.samples, "label_s": label_s,
            "target_epoch": hit["epoch"] + 1 if hit else float("nan"),
            "target_s": hit["time_s"] + label_s if hit else float("nan"),
            "epochs": len(res.history), "train_s": res.wall_s, "total_s": res.wall_s + label_s,
            "nmse": fresh["nmse"], "max_rel": fresh["max_rel_err"],
            "p99_rel": fresh["p99_rel_err"], "load": 0.5 * (load0 + load1)}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table."""
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--roles", default="sic", help="comma list of sic, nsic, ni (no IRS)")
    p.add_argument("--quick", action="store_true", help="40k samples, 30 epochs")
    p.add_argument("--samples", type=positive_int, default=None)
    p.add_argument("--epochs", type=positive_int, default=None)
    args = p.parse_args(argv)
    d = training.TrainSettings()
    samples = args.samples or (40_000 if args.quick else d.samples)
    epochs = args.epochs or (30 if args.quick else d.epochs)
    settings = training.TrainSettings(samples=samples, epochs=epochs,
                                   fresh_samples=min(d.fresh_samples, samples))
    rows = []
    for r in args.roles.split(","):
        if r not in ("sic", "nsic", "ni"):
            print(f"error: role {r!r}: expected sic, nsic or ni", file=sys.stderr)
            return 2
        rows.append(_one(r, settings))
    print(f"torch single thread, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
          f"{os.cpu_count()} cores, hidden {settings.hidden}, batch {settings.batch_size}, "
          f"dtype {settings.dtype}")
    hdr = (f"{'role':<6}{'samples':>9}{'labels s':>10}{'NMSE<=2e-3 @ep':>16}{'@ s':>8}"
           f"{'epochs':>8}{'total s':>9}{'fresh NMSE':>12}{'max rel':>9}{'p99 rel':>9}"
           f"{'load':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['role']:<6}{r['samples']:>9}{r['label_s']:>10.1f}{r['target_epoch']:>16}"
              f"{r['target_s']:>8.1f}{r['epochs']:>8}{r['total_s']:>9.1f}{r['nmse']:>12.2e}"
              f"{r['max_rel']:>9.3f}{r['p99_rel']:>9.3f}{r['load']:>6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
