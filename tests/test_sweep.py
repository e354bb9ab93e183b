"""Sweep engine: cache keys, resume after interruption, process pool vs Dask."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from irs_casadi import sweep

BASE = {"N": 16, "users_m": [[300.0, 150.0, 0.0], [50.0, 400.0, 0.0]]}
OPTS = {"gain": "exact", "max_iter": 2, "realizations": 200}
SLOW = {**BASE, "N": 150}   # each run takes ~1 s: slow enough to interrupt a sweep midway


def four_specs() -> list[sweep.RunSpec]:
    return sweep.grid_specs(BASE, {"rmin_bps_hz": [1.0, 2.0]}, ["st", "oma"], OPTS)


def test_keys_depend_on_inputs_not_tags():
    a = sweep.RunSpec(scenario={"N": 16}, scheme="st", options=OPTS, tags={"x": 1})
    b = sweep.RunSpec(scenario={"N": 16}, scheme="st", options=OPTS, tags={"x": 2})
    c = sweep.RunSpec(scenario={"N": 17}, scheme="st", options=OPTS)
    d = sweep.RunSpec(scenario={"N": 16}, scheme="oma", options=OPTS)
    assert a.key() == b.key()
    assert len({a.key(), c.key(), d.key()}) == 3
    with pytest.raises(ValueError, match="options"):
        sweep.RunSpec(options={"nope": 1})


def test_failed_run_is_recorded_and_does_not_stop(tmp_path):
    specs = [sweep.RunSpec(scenario={**BASE, "rmin_bps_hz": 40.0}, scheme="st", options=OPTS),
             sweep.RunSpec(scenario=BASE, scheme="st", options=OPTS)]
    recs = sweep.run_sweep(specs, tmp_path, executor="serial", progress=False)
    assert recs[0].status == "infeasible"
    assert recs[1].status == "solved" and recs[1].certified is True
    # cached: a second call recomputes nothing (records identical, files untouched)
    mtimes = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("record.json")}
    again = sweep.run_sweep(specs, tmp_path, executor="serial", progress=False)
    assert [r.key for r in again] == [r.key for r in recs]
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("record.json")} == mtimes


def test_process_pool_and_dask_agree(tmp_path):
    pytest.importorskip("dask.distributed")
    specs = four_specs()
    pool = sweep.run_sweep(specs, tmp_path / "pool", executor="process", workers=2,
                           progress=False)
    dask = sweep.run_sweep(specs, tmp_path / "dask", executor="dask", workers=2,
                           dask_address="local", progress=False)
    assert [r.status for r in pool] == ["solved"] * 4
    for a, b in zip(pool, dask, strict=True):
        assert a.key == b.key and a.status == b.status
        assert a.objective["total_w"] == pytest.approx(b.objective["total_w"], rel=1e-9)
        assert a.certified == b.certified


def test_interrupted_sweep_resumes_without_recomputing(tmp_path):
    cache = tmp_path / "cache"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        from irs_casadi import sweep
        specs = sweep.grid_specs({SLOW!r}, {{"rmin_bps_hz": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]}},
                                 ["ps"], {OPTS!r})
        sweep.run_sweep(specs, {str(cache)!r}, executor="serial", progress=False)
    """))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, str(script)], env=env)
    deadline = time.time() + 200
    while time.time() < deadline and len(list(cache.rglob("record.json"))) < 1:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    done = {p.parent.name: p.stat().st_mtime_ns for p in cache.rglob("record.json")}
    assert 1 <= len(done) < 6, "interrupt came too late to test resuming"
    specs = sweep.grid_specs(SLOW, {"rmin_bps_hz": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]}, ["ps"],
                             OPTS)
    recs = sweep.run_sweep(specs, cache, executor="serial", progress=False)
    assert all(r.status == "solved" for r in recs)
    after = {p.parent.name: p.stat().st_mtime_ns for p in cache.rglob("record.json")}
    for key, mtime in done.items():
        assert after[key] == mtime, "a finished run was recomputed"
    assert len(after) == 6
    rec = json.loads((cache / recs[0].key / "record.json").read_text())
    assert rec["status"] == "solved"
