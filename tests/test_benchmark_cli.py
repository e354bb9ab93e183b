"""The benchmarks' command lines: bad input is one line naming what is wrong, exit 2,
before anything is checked out or run (the brief's rule for every command line)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# (script, arguments, text the one-line error must contain)
BAD = [
    ("bench_solve.py", ["--against", "HEAD", "--cases", "foo"], "--cases: 'foo'"),
    ("bench_solve.py", ["--against", "HEAD", "--cases", "N=abc"], "--cases: 'N=abc'"),
    ("bench_solve.py", ["--against", "HEAD", "--cases", "N=10 N=20"], "given twice"),
    ("bench_solve.py", ["--against", "no-such-commit-xyz"], "--against: no commit"),
    ("bench_solve.py", ["--against", "HEAD", "--repeats", "0"], "--repeats"),
    ("bench_solve.py", ["--paired"], "--paired: compares two sides"),
    ("bench_edge.py", ["--cases", "-3"], "--cases"),
    ("bench_edge.py", ["--seed", "-1"], "--seed"),
    ("bench_edge.py", ["--rev", "no-such-commit-xyz"], "--rev: no commit"),
    ("bench_edge.py", ["--from-json", "no/such/rows.json"], "--from-json"),
    ("bench_fuzz.py", ["--workers", "0"], "--workers"),
    ("bench_bound_gap.py", ["--cells", "0", "x.json"], "--cells"),
    ("bench_gains.py", ["--pairs", "0"], "--pairs"),
]


@pytest.mark.parametrize(("script", "args", "needle"), BAD,
                         ids=[f"{s}:{' '.join(a)}" for s, a, _ in BAD])
def test_bad_benchmark_command_lines_are_one_line_and_exit_2(script: str, args: list[str],
                                                             needle: str,
                                                             tmp_path: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{script}: error: ") and needle in lines[0], lines[0]
    assert proc.stdout == ""   # nothing ran, no table started


@pytest.mark.parametrize("script", ["bench_edge.py", "bench_fuzz.py"])
def test_json_never_replaces_another_file(script: str, tmp_path: Path) -> None:
    """``--json`` replaces an earlier rows file only; any other file is left alone."""
    other = tmp_path / "notes.json"
    other.write_text('{"mine": 1}')
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), "--json",
                           str(other)], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "--json:" in proc.stderr, proc.stderr
    assert other.read_text() == '{"mine": 1}'


@pytest.mark.skipif(len(getattr(os, "sched_getaffinity", lambda _: [])(0)) < 2,
                    reason="needs two CPUs")
def test_paired_runs_each_side_on_its_own_cpu() -> None:
    """``run_solves_at_once`` starts the jobs together, each pinned to its CPU, and reads
    back each one's exit status, CPU time and result."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import _cli
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    args = ["N=10", "users_m=[[300,150,0],[50,400,0]]", "--gain", "exact"]
    rows = _cli.run_solves_at_once([(ROOT, args), (ROOT, ["N=1"])], [1, 0])
    (code, wall, cpu, doc), (bad_code, _, _, bad_doc) = rows
    assert code == 0 and doc["scenario"]["N"] == 10 and 0 < cpu and 0 < wall
    assert bad_code == 2 and bad_doc == {}     # N = 1 is refused: its own status
