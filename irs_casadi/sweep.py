"""``python -m irs_casadi.sweep SPEC.toml``: run a sweep file's runs, cached and resumable.

The library is ``irs_casadi.workflows`` (``sweeps``: the cache and the executor of the
runs; ``sweep_spec``: ``RunSpec`` and the sweep files). The whole spec is validated
before any run starts; a bad one is one line naming the key (exit 2).

CLI: ``python -m irs_casadi.sweep SPEC.toml [--preset NAME] [--cache DIR] [--workers N]
[--dask ADDR|local] [--serial] [--continuation]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from irs_casadi.common import (
    ArgumentParser,
    ExitStatus,
    check_output_folder,
    closed_stdout,
    validation,
    vocabulary,
)


def _parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="python -m irs_casadi.sweep",
        description="Run a sweep file's runs (cached, resumable); the whole spec is "
                    "validated before any run starts.",
        epilog="exit status: 0 every run solved or proved infeasible; 1 some run failed "
               "(errors and solver failures are not cached: a rerun retries them); 2 bad "
               "spec or an unreachable --dask scheduler (one line naming the key); 130 "
               "interrupted by Ctrl-C or SIGTERM (workers stopped; finished runs stay "
               "cached)")
    p.add_argument("spec", type=Path, help="sweep TOML file")
    p.add_argument("--cache", type=Path, default=Path("out/sweep-cache"))
    p.add_argument("--workers", type=validation.int_arg(1), default=None,
                   help="local process-pool size (default 2)")
    p.add_argument("--dask", default=None, metavar="ADDRESS|local")
    p.add_argument("--serial", action="store_true")
    p.add_argument("--preset", default=None, metavar="NAME",
                   help="base scenario preset (e.g. paper_calibrated); [base] overrides it")
    p.add_argument("--continuation", action="store_true", default=None,
                   help="start each point from the previous solved point's result along "
                        "the first grid axis (as [options] continuation = true)")
    return p


@closed_stdout.tolerates_closed_stdout
def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (``ExitStatus``)."""
    from irs_casadi.common import interrupt
    from irs_casadi.workflows import sweep_spec, sweeps

    args = _parser().parse_args(argv)
    try:
        specs = sweep_spec.specs_from_toml(args.spec, preset=args.preset,
                                           continuation=args.continuation)
        check_output_folder(args.cache, "--cache", "a folder per run")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    executor = (vocabulary.EXECUTOR_DASK if args.dask else
                vocabulary.EXECUTOR_SERIAL if args.serial else vocabulary.EXECUTOR_PROCESS)
    try:
        with interrupt.catching_sigint():   # SIGTERM as Ctrl-C: workers stopped, exit 130
            records = sweeps.run_sweep(specs, args.cache, executor=executor,
                                       workers=args.workers, dask_address=args.dask)
    except KeyboardInterrupt:
        print("\ninterrupted: finished runs are cached; rerun to resume", file=sys.stderr)
        return ExitStatus.INTERRUPTED
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    for r in records:
        obj = r.objective["total_w"] if r.objective else float("nan")
        print(f"{r.key}  {r.status:<15} total {obj:12.6f} W  certified {r.certified}  "
              f"{json.dumps(r.tags)}")
        if r.status not in sweeps.CACHED_STATUSES:   # why it failed, not only in the cache
            print(f"  {r.status}: {' '.join(r.message.split()) or '(no message)'}",
                  file=sys.stderr)
    ok = all(r.status in sweeps.CACHED_STATUSES for r in records)
    return ExitStatus.OK if ok else ExitStatus.RUN_FAILED


if __name__ == "__main__":
    sys.exit(main())
