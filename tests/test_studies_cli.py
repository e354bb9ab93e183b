"""The study command lines (``python -m studies.<name>``, ``studies.rerun``): bad input is
one line and exit 2 before any run starts, and SIGTERM stops a study and every process it
started (exit 130), as for the sweep CLI (``test_reliability_runs``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.proc_tree import alive, descendants

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}


def _bad(tmp_path: Path) -> list[tuple[list[str], str]]:
    """(command line, the flag its error names); every one names output folders in
    ``tmp_path``, so that even a regression that computes writes nothing elsewhere."""
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    out = ["--out", str(tmp_path / "o")]
    cache = ["--cache", str(tmp_path / "c")]
    results = ["--results", str(tmp_path / "r")]
    return [
        (["studies.number_of_users", "--quick", "--workers", "0", *out, *cache], "--workers"),
        (["studies.number_of_users", "--quick", "--out", str(a_file), *cache], "--out"),
        (["studies.number_of_users", "--quick", *out, "--cache", str(a_file)], "--cache"),
        (["studies.frontier", "--quick", "--slots", "0", *out, *cache], "--slots"),
        (["studies.frontier", "--quick", "--budget", "0", *out, *cache], "--budget"),
        (["studies.rerun", "--quick", "--workers", "-1", *results, *cache], "--workers"),
        (["studies.rerun", "--quick", "--results", str(a_file), *cache], "--results"),
        (["irs_casadi.sweep", str(a_file), "--workers", "0", *cache], "--workers"),
    ]


def test_bad_study_command_lines_are_one_line_and_exit_2_before_any_run(tmp_path):
    for argv, needle in _bad(tmp_path):
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", *argv], cwd=tmp_path, env=ENV,
                              capture_output=True, text=True, timeout=120)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 2, (argv, proc.stderr)
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in lines[0], \
            (argv, proc.stderr)
        assert time.monotonic() - t0 < 60, argv          # refused, not computed
        assert not (tmp_path / "c").exists() or not any((tmp_path / "c").iterdir()), argv


def _sigterm_once_running(argv: list[str], cache: Path, cwd: Path) -> tuple[int, str, set]:
    """Start ``argv``, wait until a run is in the cache, SIGTERM the process alone (not
    its group); its exit status, stderr and every process it had started."""
    proc = subprocess.Popen([sys.executable, "-m", *argv], cwd=cwd, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not (cache.is_dir() and any(cache.iterdir())):   # a run has started
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.2)
    time.sleep(0.5)
    started = descendants(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=180)
    return proc.returncode, err, started


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_sigterm_stops_a_study_and_its_workers(tmp_path):
    cache = tmp_path / "c"
    rc, err, started = _sigterm_once_running(
        ["studies.number_of_users", "--quick", "--workers", "2", "--cache", str(cache),
         "--out", str(tmp_path / "o")], cache, tmp_path)
    assert started, "no pool workers"
    assert rc == 130 and "interrupted" in err and "Traceback" not in err, err
    assert "KeyboardInterruptException" not in err, err   # CasADi's warning, filtered
    end = time.monotonic() + 30
    while any(alive(p) for p in started) and time.monotonic() < end:
        time.sleep(0.2)
    assert not any(alive(p) for p in started), "a worker kept running"
    assert not (tmp_path / "o" / "data.json").exists()


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_sigterm_stops_a_rerun_its_study_and_the_studys_workers(tmp_path):
    cache = tmp_path / "c"
    rc, err, started = _sigterm_once_running(
        ["studies.rerun", "--quick", "--preset", "paper", "--only", "number_of_users",
         "--workers", "2", "--allow-dirty", "--cache", str(cache), "--results",
         str(tmp_path / "r")], cache, ROOT)
    assert len(started) >= 3, "no study with pool workers"     # the study and 2 workers
    assert rc == 130 and "interrupted" in err and "Traceback" not in err, err
    end = time.monotonic() + 90
    while any(alive(p) for p in started) and time.monotonic() < end:
        time.sleep(0.2)
    assert not any(alive(p) for p in started), "the study or a worker kept running"


def test_report_replaces_only_its_own_file(tmp_path, capsys):
    """``studies.report --out`` writes a new file (making its folder) or replaces an
    earlier report; another file or a folder is refused (exit 2, untouched)."""
    from studies import report

    other = tmp_path / "notes.md"
    other.write_text("my notes\n")
    assert report.main(["--out", str(other)]) == 2
    assert other.read_text() == "my notes\n"
    assert report.main(["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(e.startswith("error: --out: ") for e in err), err
    new = tmp_path / "a" / "b" / "tables.md"
    assert report.main(["--out", str(new)]) == 0
    assert new.read_text().startswith(report.TITLE.splitlines()[0])
    assert report.main(["--out", str(new)]) == 0       # an earlier report: replaced
