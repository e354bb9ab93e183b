"""Rerun every figure study on one frozen tree, in both regimes (issue 11 item 3).

``python -m studies.rerun [--preset paper|paper_calibrated|both] [--quick] [--dask ADDRESS|local]``
runs ``STUDIES`` in sequence, each as ``python -m studies.<name>`` in its own process,
into ``studies/results/<name>/`` (Table II, preset ``paper``) and
``studies/results/<name>-calibrated/`` (preset ``paper_calibrated``); ``--quick`` adds
``-quick`` to every folder. The calibration study runs once, in the ``paper`` regime:
it bisects the bandwidth that defines ``paper_calibrated``, so it has no calibrated twin.

It refuses to start on a dirty tree (uncommitted changes to tracked files of the code,
``provenance.CODE_PATHS``) or outside a git checkout, exit 2 with one line, unless
``--allow-dirty``; and it stops (exit 1) if the commit or the dirty state changes between
two studies. By default the runs go to a run cache of their own per commit,
``out/sweep-cache/commit-<sha12>``, so every run of every study is computed at that
commit (a cache shared with earlier trees would hand back runs computed by older code of
the same fingerprint); ``--cache`` overrides it.

At the end it prints one row per study: exit code, runs in its data.json (solved /
infeasible / other), whether every data.json and run records the starting commit, and
the wall time; and writes the same as ``rerun[-quick].json`` in the results folder
(``rerun-<preset>[-quick].json`` with one ``--preset``, so the two regimes can run as two
processes side by side).
Exit 0 when every study exited 0, else 1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from irs_casadi.common import ArgumentParser, interrupt, validation
from irs_casadi.common.storage import atomic_write_json, check_output_folder
from irs_casadi.results import provenance

RESULTS_DIR = Path(__file__).resolve().parent / "results"
REPO_ROOT = Path(__file__).resolve().parents[1]
#: how long a study may take to stop its workers after the rerun's SIGTERM (s)
STUDY_STOP_GRACE_S = 60.0
#: the regimes: preset name -> suffix of the output folder
REGIMES: dict[str, str] = {"paper": "", "paper_calibrated": "-calibrated"}


@dataclass(frozen=True)
class Study:
    """One study run: ``python -m studies.<module> <args>`` into ``<label><suffix>``.

    ``regimes``: the presets it runs under (the calibration: ``paper`` only).
    """

    label: str
    module: str
    args: tuple[str, ...] = ()
    regimes: tuple[str, ...] = tuple(REGIMES)


SENSITIVITY_PARAMS = ("irs_size", "eps", "duration", "bandwidth", "alpha_rg")
#: every figure study; trajectories first (its runs are the cache of comm_power_rate and
#: outage)
STUDIES: tuple[Study, ...] = (
    Study("trajectories", "trajectories"),
    Study("comm_power_rate", "comm_power_rate"),
    Study("outage", "outage"),
    Study("convergence", "convergence"),
    Study("rmin", "rmin"),
    Study("number_of_users", "number_of_users"),
    Study("surrogate_comparison", "surrogate_comparison"),
    *(Study(f"sensitivity-{p}", "sensitivity", ("--param", p)) for p in SENSITIVITY_PARAMS),
    Study("calibration", "calibration", regimes=("paper",)),
)


def parser() -> argparse.ArgumentParser:
    """The CLI."""
    p = ArgumentParser(prog="python -m studies.rerun",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", choices=(*REGIMES, "both"), default="both",
                   help="regime(s) to run (default both)")
    p.add_argument("--quick", action="store_true", help="every study's --quick form")
    p.add_argument("--dask", default=None, metavar="ADDRESS|local",
                   help="run each study's sweeps on a Dask cluster")
    p.add_argument("--workers", type=validation.int_arg(1), default=None,
                   help="local process-pool size")
    p.add_argument("--serial", action="store_true", help="run each study's runs in-process")
    p.add_argument("--cache", type=Path, default=None,
                   help="run cache folder (default out/sweep-cache/commit-<sha12>)")
    p.add_argument("--results", type=Path, default=RESULTS_DIR,
                   help="folder of the study folders (default studies/results)")
    p.add_argument("--only", action="append", metavar="LABEL",
                   help="only these studies (labels as in the table, e.g. rmin, "
                        "sensitivity-eps); repeatable")
    p.add_argument("--allow-dirty", action="store_true",
                   help="run on a dirty tree or outside a git checkout (provenance then "
                        "records it as such)")
    return p


def run_summaries(data: Any) -> list[dict[str, Any]]:
    """The run summaries inside a study's data (dicts with "key" and "status")."""
    if isinstance(data, dict):
        if "key" in data and "status" in data:
            return [data]
        return [r for v in data.values() for r in run_summaries(v)]
    if isinstance(data, list):
        return [r for v in data for r in run_summaries(v)]
    return []


def summarize(out: Path, commit: dict[str, Any] | None) -> dict[str, Any]:
    """Runs of a study's data.json by status, and whether it and each run record
    ``commit``."""
    try:
        data = json.loads((out / "data.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {"runs": None, "solved": None, "infeasible": None, "other": None,
                "same_commit": None}
    runs = run_summaries(data)
    n = {s: sum(r["status"] == s for r in runs) for s in ("solved", "infeasible")}
    same = data.get("commit") == commit and all(r.get("commit") == commit for r in runs)
    return {"runs": len(runs), **n, "other": len(runs) - sum(n.values()),
            "same_commit": bool(same and commit is not None)}


def study_argv(study: Study, preset: str, args: argparse.Namespace, out: Path,
               cache: Path) -> list[str]:
    """The command line of one study run."""
    argv = [sys.executable, "-m", f"studies.{study.module}", *study.args, "--out", str(out),
            "--cache", str(cache)]
    if preset != "paper":
        argv += ["--preset", preset]
    if args.quick:
        argv.append("--quick")
    if args.dask:
        argv += ["--dask", args.dask]
    if args.workers is not None:
        argv += ["--workers", str(args.workers)]
    if args.serial:
        argv.append("--serial")
    return argv


def _table(rows: Sequence[dict[str, Any]]) -> str:
    def cell(v: Any) -> str:
        return "-" if v is None else ("yes" if v is True else "NO" if v is False else str(v))

    head = (f"{'study':40s} {'exit':>4s} {'runs':>5s} {'solved':>6s} {'infeas':>6s} "
            f"{'other':>5s} {'commit':>6s} {'wall':>9s}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['folder']:40s} {cell(r['exit']):>4s} {cell(r['runs']):>5s} "
                     f"{cell(r['solved']):>6s} {cell(r['infeasible']):>6s} "
                     f"{cell(r['other']):>5s} {cell(r['same_commit']):>6s} "
                     f"{r['wall_time_s']:8.0f}s")
    failed = sum(r["exit"] != 0 for r in rows)
    lines.append(f"{len(rows)} study runs, {failed} failed, "
                 f"{sum(r['wall_time_s'] for r in rows):.0f} s wall in all")
    return "\n".join(lines)


def _short(commit: dict[str, Any] | None) -> str:
    if commit is None:
        return "not a git checkout"
    return commit["sha"][:12] + (" (dirty)" if commit["dirty"] else "")


def summary_path(results: Path, presets: Sequence[str], quick: bool) -> Path:
    """Where the rerun's table goes: ``rerun[-quick].json`` for both regimes,
    ``rerun-<preset>[-quick].json`` for one (so the two regimes can run as two
    processes side by side without overwriting each other's table)."""
    tag = "" if len(presets) != 1 else f"-{presets[0]}"
    return results / f"rerun{tag}{'-quick' if quick else ''}.json"


def run_study(argv: list[str], env: dict[str, str]) -> int:
    """One study's process; its exit status. The study runs in its own process group, so
    a Ctrl-C or SIGTERM reaches it once, from here (``interrupt.catching_sigint``): it then
    stops its own workers and ends with 130 (``studies._common.main_for``), and the
    KeyboardInterrupt goes on to the caller."""
    group: dict[str, Any] = ({"process_group": 0} if sys.version_info >= (3, 11)
                             else {"preexec_fn": os.setpgrp})   # Python 3.10
    proc = subprocess.Popen(argv, cwd=REPO_ROOT, env=env, **group)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(STUDY_STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise


def _run_plan(plan: Sequence[tuple[Study, str]], args: argparse.Namespace,
              commit: dict[str, Any] | None, cache: Path, suffix: str, env: dict[str, str],
              rows: list[dict[str, Any]]) -> int:
    """Run the studies of ``plan`` one after the other, a row each into ``rows``; 1 when
    the tree changed under the rerun (stopped there), else 0."""
    for study, preset in plan:
        now = provenance.git_commit()
        if now != commit and not args.allow_dirty:
            print(f"error: tree: changed during the rerun ({_short(commit)} -> "
                  f"{_short(now)}); stopped", file=sys.stderr)
            return 1
        out = args.results / f"{study.label}{REGIMES[preset]}{suffix}"
        print(f"== {out.name}", flush=True)
        t0 = time.perf_counter()
        rc = run_study(study_argv(study, preset, args, out, cache), env)
        rows.append({"folder": out.name, "study": study.label, "preset": preset,
                     "exit": rc, **summarize(out, commit),
                     "wall_time_s": time.perf_counter() - t0})
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: check the tree, run the studies, print the table."""
    args = parser().parse_args(argv)
    presets = tuple(REGIMES) if args.preset == "both" else (args.preset,)
    known = {s.label for s in STUDIES}
    unknown = sorted(set(args.only or ()) - known)
    if unknown:
        print(f"error: --only: unknown study {unknown[0]!r} (known: {', '.join(sorted(known))})",
              file=sys.stderr)
        return 2
    try:
        check_output_folder(args.results, "--results", "a folder per study")
        if args.cache is not None:
            check_output_folder(args.cache, "--cache", "a folder per run")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    commit = provenance.git_commit()
    if not args.allow_dirty and (commit is None or commit["dirty"]):
        why = "not a git checkout" if commit is None else (
            f"uncommitted changes to tracked files under "
            f"{', '.join(p for p in provenance.CODE_PATHS if not p.startswith(':'))}")
        print(f"error: tree: {why}; commit first (or --allow-dirty)", file=sys.stderr)
        return 2
    cache = args.cache or Path("out") / "sweep-cache" / (
        f"commit-{commit['sha'][:12]}" if commit else "no-commit")
    plan = [(s, p) for p in presets for s in STUDIES
            if p in s.regimes and (not args.only or s.label in args.only)]
    suffix = "-quick" if args.quick else ""
    print(f"rerun at {_short(commit)}: {len(plan)} study runs, cache {cache}", flush=True)
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    rows: list[dict[str, Any]] = []
    code = 0
    try:
        with interrupt.catching_sigint():   # SIGTERM as Ctrl-C: the running study stopped
            code = _run_plan(plan, args, commit, cache, suffix, env, rows)
    except KeyboardInterrupt:
        print("\ninterrupted: finished runs are cached; rerun to resume", file=sys.stderr)
        code = 130
    print(_table(rows))
    args.results.mkdir(parents=True, exist_ok=True)
    atomic_write_json(summary_path(args.results, presets, bool(args.quick)),
                      {"commit": commit, "presets": list(presets), "quick": bool(args.quick),
                       "cache": str(cache), "studies": rows})
    if code:
        return code
    return 1 if any(r["exit"] != 0 for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
