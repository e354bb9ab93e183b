"""Issue 18 (reliability) on sweeps and the executor: SIGTERM stops a sweep and its
workers (exit 130), a failed call or a signal stops a local pool without worker
tracebacks, an unreachable Dask scheduler is bad input (exit 2, naming it), a
point without a surrogate is refused up front, a failed run prints its reason, and an
incomplete cache entry is recomputed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from irs_casadi import solve, sweep
from irs_casadi.common import interrupt
from irs_casadi.workflows import executor, schemes, sweep_spec, sweeps
from tests.proc_tree import alive, children

BASE = {"N": 16, "users_m": [[300.0, 150.0, 0.0], [50.0, 400.0, 0.0]]}
OPTS = {"gain": "exact", "max_iter": 2, "realizations": 200}
REPO = Path(__file__).resolve().parents[1]
BAD_SCHEDULER = "tcp://127.0.0.1:9"   # the discard port: nothing listens there


def test_unreachable_dask_scheduler_is_bad_input_naming_it(tmp_path, capsys, monkeypatch):
    pytest.importorskip("dask.distributed")
    monkeypatch.setattr(executor, "DASK_CONNECT_TIMEOUT_S", 1.0)

    def no_solve(*a, **k):
        raise AssertionError("a start ran although no scheduler answers")

    monkeypatch.setattr(schemes.alternating, "alternate", no_solve)
    t0 = time.perf_counter()
    rc = solve.main(["--starts", "2", "--dask", BAD_SCHEDULER, "--gain", "exact", "N=20",
                     "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and BAD_SCHEDULER in lines[0], err
    assert lines[0].startswith("error: --dask:") and "Traceback" not in err
    assert time.perf_counter() - t0 < 30   # the connect timeout, not a hang
    assert not (tmp_path / "o").exists()

    spec = tmp_path / "s.toml"
    spec.write_text('[base]\nN = 16\n[grid]\nschemes = ["st"]\n[options]\ngain = "exact"\n')
    rc = sweep.main([str(spec), "--cache", str(tmp_path / "c"), "--dask", BAD_SCHEDULER])
    err = capsys.readouterr().err
    assert rc == 2 and BAD_SCHEDULER in err and "Traceback" not in err, err


def test_a_point_without_surrogate_is_refused_up_front(tmp_path, capsys, executions):
    spec = tmp_path / "s.toml"
    spec.write_text("[base]\nN = 40\n[grid]\neps_sic = [0.01, 1e-6]\n")
    rc = sweep.main([str(spec), "--cache", str(tmp_path / "c"), "--serial"])
    err = capsys.readouterr().err
    assert rc == 2 and executions == [], err
    assert "eps_sic = 1e-06" in err and 'gain = "exact"' in err, err
    # with the exact gains the same grid is a valid spec
    data = {"base": {"N": 40}, "grid": {"eps_sic": [0.01, 1e-6]}, "options": {"gain": "exact"}}
    assert len(sweep_spec.specs_from_dict(data)) == 2


def test_a_failed_run_prints_its_reason(tmp_path, capsys, monkeypatch):
    def fails(*a, **k):
        raise RuntimeError("projection of the start failed at slot 7")

    monkeypatch.setattr(schemes, "run_scheme", fails)
    spec = tmp_path / "s.toml"
    spec.write_text("[base]\nN = 16\n[options]\ngain = \"exact\"\n")
    rc = sweep.main([str(spec), "--cache", str(tmp_path / "c"), "--serial"])
    err = capsys.readouterr().err
    assert rc == 1 and "projection of the start failed at slot 7" in err, err


def test_an_incomplete_cache_entry_is_recomputed(tmp_path, executions):
    specs = sweep_spec.grid_specs(BASE, {"rmin_bps_hz": [1.0, 2.0]}, ["st"], OPTS)
    first = sweeps.run_sweep(specs, tmp_path, executor="serial", progress=False)
    assert [r.status for r in first] == ["solved", "solved"]
    (tmp_path / first[1].key / "result.json").unlink()   # record.json survives
    executions.clear()
    again = sweeps.run_sweep(specs, tmp_path, executor="serial", progress=False)
    assert executions == [first[1].key]
    assert again[1].status == "solved" and (tmp_path / first[1].key / "result.json").is_file()


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_sigterm_stops_a_sweep_and_its_workers(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text("[base]\nN = 40\n[grid]\nrmin_bps_hz = [1.0, 1.5, 2.0, 2.5, 3.0, 3.5]\n"
                    "[options]\ngain = \"exact\"\n")
    cache = tmp_path / "c"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "irs_casadi.sweep", str(spec),
                             "--cache", str(cache), "--workers", "2"], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not (cache.is_dir() and any(cache.iterdir())):   # a run has started
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.2)
    workers = children(proc.pid)
    assert workers, "no pool workers"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in err, err
    assert "Traceback" not in err, err
    assert "KeyboardInterruptException" not in err, err   # CasADi's warning, filtered
    end = time.monotonic() + 30
    while any(alive(p) for p in workers) and time.monotonic() < end:
        time.sleep(0.2)
    assert not any(alive(p) for p in workers), "a worker kept running"
    for rec in cache.glob("*/record.json"):   # only complete runs are recorded
        assert (rec.parent / "result.json").is_file()



def test_a_signal_inside_a_finalizer_is_left_to_check():
    """SIGTERM arriving while the garbage collector runs some ``__del__`` (seen in CI: a
    Popen's): raised there, Python would print "Exception ignored ... Traceback" and drop
    it. The handler only sets the flag; ``interrupt.check`` raises it afterwards, as for
    a signal a solver swallowed."""
    from irs_casadi.common import interrupt

    seen = []

    class Collected:
        def __del__(self):
            try:       # the handler as Python would call it, with the interrupted frame
                interrupt._handler(signal.SIGTERM, sys._getframe())
                seen.append("deferred")
            except KeyboardInterrupt:
                seen.append("raised inside __del__")

    with interrupt.catching_sigint():
        obj = Collected()
        del obj
        assert seen == ["deferred"] and interrupt.interrupted()
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
        with pytest.raises(KeyboardInterrupt):       # outside a finalizer: raised at once
            interrupt._FLAG.clear()
            interrupt._handler(signal.SIGTERM, sys._getframe())
    assert not interrupt.interrupted()   # the block's exit reset the flag


def _fails_or_sleeps(i: int) -> int:
    if i == 0:
        time.sleep(0.3)
        raise RuntimeError("start 0 failed")
    time.sleep(20.0)
    return i


def test_a_failing_call_stops_the_pool_without_worker_tracebacks(capfd):
    """One call raises while another runs and a third worker idles: the error
    propagates at once, and no worker prints the KeyboardInterrupt of being stopped."""
    t0 = time.perf_counter()
    with interrupt.catching_sigint(), pytest.raises(RuntimeError, match="start 0 failed"):
        executor.run_calls(_fails_or_sleeps, [(0,), (1,)], "process", workers=3,
                           dask_workers=1, ordered=False)
    assert time.perf_counter() - t0 < 10.0
    err = capfd.readouterr().err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


_POOL_SCRIPT = """
import sys, time
from irs_casadi.common import interrupt
from irs_casadi.workflows import executor

def call(i):
    if i < 2:
        time.sleep(60.0)
    return i

def body():
    print("started", flush=True)
    executor.run_calls(call, [(0,), (1,), (2,)], "process", workers=3, dask_workers=1,
                       ordered=False)
    return 0

if __name__ == "__main__":
    sys.exit(interrupt.run_interruptible(body))
"""


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("to_group", [False, True], ids=["parent", "group"])
def test_a_signal_stops_busy_and_idle_workers_quietly(tmp_path, sig, to_group):
    """Ctrl-C or SIGTERM, to the process or its whole group (a terminal, a batch
    scheduler), while two workers run and one idles: exit 130 with the one-line message,
    no traceback, no worker left."""
    script = tmp_path / "pool.py"
    script.write_text(_POOL_SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    assert proc.stdout.readline() == "started\n"
    deadline = time.monotonic() + 30
    while len(children(proc.pid)) < 3:     # the pool's workers have started
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.5)                          # the third call is done: that worker idles
    workers = children(proc.pid)
    if to_group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and err == "interrupted: nothing written\n", err
    end = time.monotonic() + 10
    while any(alive(p) for p in workers) and time.monotonic() < end:
        time.sleep(0.05)
    assert not any(alive(p) for p in workers), "a worker kept running"
