"""Shared by the benchmarks: a checkout of a commit in a temporary git worktree, one timed
``python -m irs_casadi.solve`` process (or several at once, each on its own CPU), and the
checks of their command lines (the parser
whose usage errors are one line and exit 2, counts that must be positive, a commit that
exists, a list of numbers, result files that exist), all before any heavy work."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from irs_casadi.common import ArgumentParser, check_replaceable, validation

REPO = Path(__file__).resolve().parents[1]


def parser(description: str | None = None) -> argparse.ArgumentParser:
    """The benchmarks' command-line parser: ``irs_casadi.common.ArgumentParser`` (a usage
    error is one line, "<prog>: error: <message>", exit status 2)."""
    return ArgumentParser(description=description)


#: argparse ``type``s: a count (>= 1), a seed or a number of extra rounds (>= 0)
positive_int = validation.int_arg(1)
nonnegative_int = validation.int_arg(0)


def check_commit(ap: argparse.ArgumentParser, flag: str, rev: str | None) -> None:
    """``ap.error`` (exit 2) unless ``rev`` (when given) names a commit of this repository,
    checked before anything is checked out or run."""
    if rev is None:
        return
    proc = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "--quiet",
                           f"{rev}^{{commit}}"], capture_output=True, text=True)
    if proc.returncode != 0 or rev.startswith("-"):
        ap.error(f"{flag}: no commit {rev!r} in {REPO}")


@contextlib.contextmanager
def checkout(rev: str | None) -> Iterator[Path]:
    """The repository itself (``rev`` None), or a temporary git worktree of ``rev``."""
    if rev is None:
        yield REPO
        return
    with tempfile.TemporaryDirectory(prefix="bench-checkout-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q", str(tree),
                        rev], check=True)
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)],
                           check=False)


def run_solve(tree: Path, args: list[str]) -> tuple[subprocess.CompletedProcess, float, dict]:
    """One whole ``python -m irs_casadi.solve --no-plot --quiet`` process with the code of
    ``tree``: (the finished process, its wall time in s, its result.json or {})."""
    with tempfile.TemporaryDirectory(prefix="bench-out-") as out:
        cmd, env = _solve_command(tree, Path(out), args)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        doc = _result(Path(out))
    return proc, wall, doc


def _solve_command(tree: Path, out: Path, args: list[str]) -> tuple[list[str], dict]:
    """(command, environment) of one solve process with the code of ``tree`` writing to
    ``out / "run"``."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(tree)}
    return ([sys.executable, "-m", "irs_casadi.solve", "--no-plot", "--quiet", "--out",
             str(out / "run"), *args], env)


def _result(out: Path) -> dict:
    """The result.json a solve wrote under ``out / "run"``, or {}."""
    path = out / "run" / "result.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def run_solves_at_once(jobs: list[tuple[Path, list[str]]], cpus: list[int]
                       ) -> list[tuple[int, float, float, dict]]:
    """The ``python -m irs_casadi.solve --no-plot --quiet`` processes of ``jobs`` (tree,
    arguments) started together, job i pinned to CPU ``cpus[i]``: each one's (exit
    status, wall time in s, user + system CPU time in s, result.json or {}). Run at the
    same time, the jobs share the machine's load of that moment, so their ratio is
    steadier than that of runs one after another."""
    with contextlib.ExitStack() as stack:
        started = []
        for (tree, args), cpu in zip(jobs, cpus, strict=True):
            out = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="bench-out-")))
            log = stack.enter_context(open(out / "log.txt", "w"))
            cmd, env = _solve_command(tree, out, args)
            proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=log,
                                    stderr=subprocess.STDOUT,
                                    preexec_fn=lambda c=cpu: os.sched_setaffinity(0, {c}))
            started.append((proc, time.perf_counter(), out))
        done = []
        for proc, t0, out in started:
            _, status, usage = os.wait4(proc.pid, 0)
            wall = time.perf_counter() - t0
            proc.returncode = os.waitstatus_to_exitcode(status)
            done.append((proc.returncode, wall, usage.ru_utime + usage.ru_stime,
                         _result(out)))
    return done


def two_cpus(ap: argparse.ArgumentParser, flag: str) -> list[int]:
    """Two CPUs this process may run on, for ``flag``; else ``ap.error`` (exit 2)."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if len(cpus) < 2:
        ap.error(f"{flag}: needs two CPUs to pin the two sides to, this process has "
                 f"{len(cpus) or 'no way to choose'}")
    return cpus[:2]


def number_list(ap: argparse.ArgumentParser, flag: str, text: str,
                kind: Callable[[str], float] = float) -> list:
    """The comma-separated numbers of ``flag`` (``ap.error``, exit 2, if one is not)."""
    try:
        return [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        what = "integers" if kind is int else "numbers"
        ap.error(f"{flag}: {what} separated by commas, got {text!r}")


def seed_list(ap: argparse.ArgumentParser, text: str) -> list[int]:
    """The comma-separated seeds of ``--seed``: at least one, each an integer >= 0
    (``ap.error``, exit 2, otherwise)."""
    seeds = number_list(ap, "--seed", text, int)
    if not seeds or min(seeds) < 0:
        ap.error(f"--seed: integers >= 0 separated by commas, got {text!r}")
    return seeds


def existing_files(ap: argparse.ArgumentParser, paths: list[str]) -> None:
    """``ap.error`` (exit 2) naming the first path that is not a file."""
    missing = [p for p in paths if not Path(p).is_file()]
    if missing:
        ap.error(f"no such result file: {missing[0]}")


def read_rows(path: Path) -> list[dict]:
    """The rows of a benchmark's ``--json`` file; ValueError (first line: why) when the
    file is not such a list of rows (dicts with "exit")."""
    try:
        rows = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(str(exc)) from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) and "exit" in r
                                             for r in rows):
        raise ValueError("not the list of rows a benchmark's --json writes")
    return rows


def rows_file(ap: argparse.ArgumentParser, flag: str, path: Path | None) -> None:
    """``ap.error`` (exit 2) unless ``path`` can take the rows: a new file in an existing
    folder, or an earlier rows file (:func:`read_rows`), which is replaced; never another
    file, nor a folder."""
    if path is None:
        return
    try:
        check_replaceable(path, flag, read_rows, "a rows file of a benchmark")
    except ValueError as exc:
        ap.error(str(exc))
    if not path.exists() and not path.parent.is_dir():
        ap.error(f"{flag}: folder {path.parent} not found")


def case_options(ap: argparse.ArgumentParser, cases: int, cases_help: str) -> None:
    """The options of the seeded random-case benchmarks: --cases, --seed, --workers,
    --rev, --json."""
    ap.add_argument("--cases", type=positive_int, default=cases, help=cases_help)
    ap.add_argument("--seed", default="0", help="seed(s) of the cases, comma-separated")
    ap.add_argument("--workers", type=positive_int, default=2, help="CLI processes at once")
    ap.add_argument("--rev", default=None, help="run the code of this commit instead")
    ap.add_argument("--json", type=Path, default=None, help="write every row here")


def print_tally(rows: list[dict], outcomes: dict[int, str]) -> None:
    """One line per outcome (exit status -> name), and "error" for every other status."""
    n = len(rows)
    for code, name in (*outcomes.items(), (None, "error")):
        k = sum(1 for r in rows if (r["exit"] == code if code is not None
                                    else r["exit"] not in outcomes))
        print(f"{name}: {k} of {n} ({k / n:.1%})")


def finish(rows: list[dict], code: str, json_path: Path | None) -> None:
    """The wall-time line (median, max per case; which code ran) and the rows saved."""
    times = [r["wall_s"] for r in rows]
    print(f"wall time per case: median {statistics.median(times):.1f} s, max {max(times):.1f} s; "
          f"code: {code}")
    if json_path:
        json_path.write_text(json.dumps(rows, indent=1))
