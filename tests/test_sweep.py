"""Sweep engine: cache keys, resume after interruption (deterministic hooks, no sleeps),
process pool vs Dask, spec validation, errors retried, narrow code fingerprint."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from irs_casadi import sweep
from irs_casadi.common import interrupt
from irs_casadi.workflows import fingerprint, schemes, sweep_spec, sweeps

BASE = {"N": 16, "users_m": [[300.0, 150.0, 0.0], [50.0, 400.0, 0.0]]}
OPTS = {"gain": "exact", "max_iter": 2, "realizations": 200}
RATES = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
REPO = Path(__file__).resolve().parents[1]


def four_specs() -> list[sweep_spec.RunSpec]:
    return sweep_spec.grid_specs(BASE, {"rmin_bps_hz": [1.0, 2.0]}, ["st", "oma"], OPTS)


def six_specs() -> list[sweep_spec.RunSpec]:
    return sweep_spec.grid_specs(BASE, {"rmin_bps_hz": RATES}, ["st"], OPTS)


def test_keys_depend_on_inputs_not_tags():
    a = sweep_spec.RunSpec(scenario={"N": 16}, scheme="st", options=OPTS, tags={"x": 1})
    b = sweep_spec.RunSpec(scenario={"N": 16}, scheme="st", options=OPTS, tags={"x": 2})
    c = sweep_spec.RunSpec(scenario={"N": 17}, scheme="st", options=OPTS)
    d = sweep_spec.RunSpec(scenario={"N": 16}, scheme="oma", options=OPTS)
    assert a.key() == b.key()
    assert len({a.key(), c.key(), d.key()}) == 3
    with pytest.raises(ValueError, match="options"):
        sweep_spec.RunSpec(options={"nope": 1})


def test_failed_run_is_recorded_and_does_not_stop(tmp_path, executions):
    specs = [sweep_spec.RunSpec(scenario={**BASE, "rmin_bps_hz": 40.0}, scheme="st", options=OPTS),
                  sweep_spec.RunSpec(scenario=BASE, scheme="st", options=OPTS)]
    recs = sweeps.run_sweep(specs, tmp_path, executor="serial", progress=False)
    assert recs[0].status == "infeasible"
    assert recs[1].status == "solved" and recs[1].certified is True
    assert executions == [r.key for r in recs]
    # cached: a second call executes nothing and returns the same records
    again = sweeps.run_sweep(specs, tmp_path, executor="serial", progress=False)
    assert executions == [r.key for r in recs]
    assert [(r.key, r.status, r.objective) for r in again] == \
        [(r.key, r.status, r.objective) for r in recs]


def test_process_pool_and_dask_agree(tmp_path):
    pytest.importorskip("dask.distributed")
    specs = four_specs()
    pool = sweeps.run_sweep(specs, tmp_path / "pool", executor="process", workers=2,
                            progress=False)
    dask = sweeps.run_sweep(specs, tmp_path / "dask", executor="dask", workers=2,
                            dask_address="local", progress=False)
    assert [r.status for r in pool] == ["solved"] * 4
    for a, b in zip(pool, dask, strict=True):
        assert a.key == b.key and a.status == b.status
        assert a.objective["total_w"] == pytest.approx(b.objective["total_w"], rel=1e-9)
        assert a.certified == b.certified


def test_interrupted_sweep_resumes_without_recomputing(tmp_path, executions):
    # interrupt from inside the sweep right after its 2nd finished run (no timing)
    def stop_after_two(rec: sweeps.RunRecord) -> None:
        if len(executions) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweeps.run_sweep(six_specs(), tmp_path, executor="serial", progress=False,
                         on_record=stop_after_two)
    done = list(executions)
    assert len(done) == 2
    assert sorted(p.parent.name for p in tmp_path.rglob(sweeps.RECORD)) == sorted(done)
    recs = sweeps.run_sweep(six_specs(), tmp_path, executor="serial", progress=False)
    assert all(r.status == "solved" for r in recs)
    assert executions[:2] == done and len(executions) == 6     # 4 new runs, none twice
    assert len(set(executions)) == 6
    assert {r.key for r in recs} == set(executions)


def test_a_run_interrupted_inside_is_never_recorded(tmp_path, monkeypatch):
    # the solver swallows the signal (as IPOPT does): the flag alone must stop the sweep
    real = schemes.run_scheme
    calls = []

    def swallowing(*args, **kwargs):
        calls.append(1)
        res = real(*args, **kwargs)
        if len(calls) == 2:
            interrupt.request()
        return res

    monkeypatch.setattr(schemes, "run_scheme", swallowing)
    specs = six_specs()
    with pytest.raises(KeyboardInterrupt):
        sweeps.run_sweep(specs, tmp_path, executor="serial", progress=False)
    recorded = {p.parent.name for p in tmp_path.rglob(sweeps.RECORD)}
    assert recorded == {specs[0].key()}
    assert not interrupt.interrupted()    # the flag is cleared on leaving the sweep


def test_errors_are_retried_not_cached(tmp_path, executions, monkeypatch):
    # (a missing surrogate is refused by the spec check now: plant the error instead)
    broken = [True]
    real = schemes.run_scheme

    def flaky(*args, **kwargs):
        if broken[0]:
            raise ValueError("gain: the surrogate could not be read")
        return real(*args, **kwargs)

    monkeypatch.setattr(schemes, "run_scheme", flaky)
    spec = sweep_spec.RunSpec(scenario=BASE, scheme="ps",
                              options={"max_iter": 1, "realizations": 100})
    (rec,) = sweeps.run_sweep([spec], tmp_path / "cache", executor="serial", progress=False)
    assert rec.status == "error" and "surrogate" in rec.message
    run_dir = tmp_path / "cache" / rec.key
    assert not (run_dir / sweeps.RECORD).exists()
    assert (run_dir / sweeps.FAILURE_RECORD).is_file()
    # fix the cause and rerun: the run is executed again and solves
    broken[0] = False
    (rec2,) = sweeps.run_sweep([spec], tmp_path / "cache", executor="serial", progress=False)
    assert executions == [rec.key, rec.key]
    assert rec2.status == "solved"
    assert (run_dir / sweeps.RECORD).is_file() and not (run_dir / sweeps.FAILURE_RECORD).exists()


def test_impossible_geometry_is_infeasible_without_a_solve(tmp_path, monkeypatch):
    def no_solve(*args, **kwargs):
        raise AssertionError("solved although a proof applies")

    monkeypatch.setattr(schemes, "run_scheme", no_solve)
    spec = sweep_spec.RunSpec(scenario={**BASE, "T_s": 5.0}, scheme="st", options=OPTS)
    (rec,) = sweeps.run_sweep([spec], tmp_path, executor="serial", progress=False)
    assert rec.status == "infeasible" and "start-to-end distance" in rec.message
    assert sweeps.load_record(tmp_path, rec.key) is not None    # a proof is cached


BAD_SPECS = [
    ("[grid]\nrmin_bps_hz = 2\n", "grid.rmin_bps_hz"),
    ("base = 5\n", "base"),
    ("grid = 5\n", "grid"),
    ("[grid]\nrmin_bps_hz = []\n", "grid.rmin_bps_hz"),
    ("[grid]\nschemes = [\"ps\", \"nope\"]\n", "scheme"),
    ("[grid]\nschemes = []\n", "grid.schemes"),
    ("[options]\nmax_iter = 0\n", "options.max_iter"),
    ("[options]\nrealizations = 2.5\n", "options.realizations"),
    ("[options]\nseed = -1\n", "options.seed"),
    ("[options]\nformulation = \"cvx\"\n", "formulation"),
    ("[options]\nbogus = 1\n", "options.bogus"),
    ("[options]\nmodels_dir = \"/nonexistent/models\"\n", "options.models_dir"),
    ("[options]\ncertify = 1\n", "options.certify"),
    ("[base]\nN = 1e20\n", "N"),
    ("[base]\np_peak_dbm = 400\n", "p_peak_dbm"),
    ("[base]\nN = 100\n[options]\nformulation = \"bigm\"\n", "options.formulation"),
    ("[extra]\nx = 1\n", "extra"),
    ("[options]\ncontinuation = 1\n", "options.continuation"),
]


@pytest.mark.parametrize(("text", "needle"), BAD_SPECS, ids=[n for _, n in BAD_SPECS])
def test_bad_spec_is_refused_before_anything_runs(tmp_path, capsys, text, needle):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    with pytest.raises(ValueError) as err:
        sweep_spec.specs_from_toml(p)
    assert str(err.value).startswith(f"{p}: ") and needle in str(err.value), str(err.value)
    assert sweep.main([str(p), "--cache", str(tmp_path / "cache"), "--serial"]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0]
    assert not (tmp_path / "cache").exists()


def test_random_bytes_spec_names_the_file(tmp_path):
    p = tmp_path / "spec.toml"
    p.write_bytes(bytes(range(256)))
    with pytest.raises(ValueError, match=r"spec\.toml: not a text file"):
        sweep_spec.specs_from_toml(p)


def test_a_single_scheme_string_is_one_scheme(tmp_path):
    p = tmp_path / "spec.toml"
    p.write_text('[grid]\nschemes = "ps"\nrmin_bps_hz = [1.0, 2.0]\n')
    specs = sweep_spec.specs_from_toml(p)
    assert [s.scheme for s in specs] == ["ps", "ps"]


def test_fingerprint_covers_result_code_only():
    import irs_casadi
    pkg = Path(irs_casadi.__file__).resolve().parent
    files = fingerprint.fingerprint_files()
    rel = {f.relative_to(pkg).as_posix() for f in files if f.is_relative_to(pkg)}
    assert not {"figures/plotting.py", "sweep.py", "solve.py", "verify.py"} & rel
    assert {"certificate/evaluation.py", "system/scenario.py", "system/channel.py",
            "optimizer/gains.py", "optimizer/scheduling/solve.py"} <= rel
    assert any(f.suffix == ".json" and "models" in f.parts for f in files)
    # subpackages count (a package split must not drop code from the fingerprint)
    for sub in pkg.iterdir():
        if (sub / "__init__.py").is_file() and sub.name not in fingerprint.FINGERPRINT_EXCLUDES:
            assert sub / "__init__.py" in files


def test_progress_is_quiet_when_stderr_is_not_a_terminal(tmp_path, capsys):
    spec = sweep_spec.RunSpec(scenario={**BASE, "T_s": 5.0}, scheme="st", options=OPTS)
    sweeps.run_sweep([spec], tmp_path, executor="serial", progress=True)
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------------- continuation
CONT_SPEC = ('[base]\nN = 16\nusers_m = [[300.0, 150.0, 0.0], [50.0, 400.0, 0.0]]\n'
             '[grid]\nrmin_bps_hz = [1.0, 1.5, 2.0]\nschemes = ["oma"]\n'
             '[options]\ngain = "exact"\nmax_iter = 2\nrealizations = 200\n')


def test_continuation_leaves_other_keys_alone_and_keys_the_start():
    plain = sweep_spec.grid_specs(BASE, {"rmin_bps_hz": [1.0, 2.0], "N": [16, 20]}, ["oma", "st"],
                                  OPTS)
    cont = sweep_spec.grid_specs(BASE, {"rmin_bps_hz": [1.0, 2.0], "N": [16, 20]}, ["oma", "st"],
                                 OPTS, continuation=True)
    assert all(s.chain is None for s in plain)
    assert [s.key() for s in plain] == [s.key() for s in cont]     # the chain is no input
    # one chain per scheme and value of the other axes, ordered along the first axis;
    # ST flies a fixed trajectory: nothing to continue from
    chains: dict[str, list[float]] = {}
    for s in cont:
        if s.scheme == "st":
            assert s.chain is None
        else:
            chains.setdefault(s.chain, []).append(s.tags["rmin_bps_hz"])
    assert len(chains) == 2 and all(v == [1.0, 2.0] for v in chains.values())
    started = replace(cont[0], init_key="0123456789abcdef0123")
    assert started.key() != cont[0].key()
    assert started.to_dict()["init_key"] == "0123456789abcdef0123"
    assert "init_key" not in plain[0].to_dict() and "chain" not in plain[0].to_dict()


def test_continuation_starts_each_point_from_the_previous_solution(tmp_path, monkeypatch,
                                                                   executions):
    real = schemes.run_scheme
    inits: list[str | None] = []

    def recording(scenario, scheme, options, *args, **kwargs):
        inits.append(options.init)
        return real(scenario, scheme, options, *args, **kwargs)

    monkeypatch.setattr(schemes, "run_scheme", recording)
    p = tmp_path / "spec.toml"
    p.write_text(CONT_SPEC)
    cache = tmp_path / "cache"
    plain_keys = [s.key() for s in sweep_spec.specs_from_toml(p)]
    assert sweep.main([str(p), "--cache", str(cache), "--serial", "--continuation"]) == 0
    recs = sweeps.run_sweep(sweep_spec.specs_from_toml(p, continuation=True), cache,
                                 executor="serial", progress=False)      # all cached now
    assert len(executions) == 3 and [r.key for r in recs] == executions
    assert [r.status for r in recs] == ["solved"] * 3
    # point i started from point i-1's saved result, and its key says so
    assert inits == [None, str(cache / recs[0].key), str(cache / recs[1].key)]
    assert [r.spec.get("init_key") for r in recs] == [None, recs[0].key, recs[1].key]
    assert recs[0].key == plain_keys[0]                   # the first point: default start
    assert recs[1].key != plain_keys[1] and recs[2].key != plain_keys[2]
    # the same file without continuation: runs from the default start, its own keys
    again = sweeps.run_sweep(sweep_spec.specs_from_toml(p), cache, executor="serial",
                                  progress=False)
    assert [r.key for r in again] == plain_keys
    assert executions[3:] == plain_keys[1:] and inits[3:] == [None, None]


def test_init_and_starts_are_run_options_of_options_and_grid(tmp_path):
    p = tmp_path / "spec.toml"
    p.write_text('[base]\nN = 16\n[grid]\ninit = ["paper", "straight"]\nschemes = ["oma"]\n'
                 '[options]\nstarts = 2\ngain = "exact"\n')
    specs = sweep_spec.specs_from_toml(p)
    assert [s.options["init"] for s in specs] == ["paper", "straight"]
    assert all(s.options["starts"] == 2 and "init" not in s.scenario for s in specs)
    assert [s.tags["init"] for s in specs] == ["paper", "straight"]
    assert len({s.key() for s in specs}) == 2          # the start is part of the key
    one = sweep_spec.RunSpec(scenario={"N": 16}, scheme="oma", options={"starts": 1})
    assert one.key() != replace(one, options={"starts": 2}).key()
    for text, needle in (('[options]\ninit = "nowhere"\n', "options.init"),
                         ('[options]\nstarts = 11\n', "options.starts")):
        p.write_text(text)
        with pytest.raises(ValueError, match=needle):
            sweep_spec.specs_from_toml(p)


@pytest.mark.parametrize("rescued", [False, True])
def test_undecided_run_gets_its_bracket_and_continuation(tmp_path, monkeypatch, rescued):
    """A run ending with no design (status forced on a real solved run) goes through the
    bracket and the continuation (as the solve CLI's exit 5 does) with the sweep's budget;
    a rescued design is recorded with the certificate the continuation attached (not
    certified twice), else the bracket's sentence joins the run's message."""
    from irs_casadi.certificate import evaluation
    from irs_casadi.workflows import continuation

    real = schemes.run_scheme

    def undecided(*args, **kwargs):
        res = real(*args, **kwargs)
        res.solver["status"], res.solver["message"] = "no_feasible_design", "no design"
        return res

    calls = []

    def bracket(result, scenario, scheme, budget, **kw):
        calls.append((scheme, budget, sorted(kw)))
        result.solver["feasibility_bracket"] = {"message": "R_min = 2 lies between ..."}
        if not rescued:
            return result
        result.solver["status"] = "solved"
        result.certificate = {"ok": True}
        return result

    def no_certify(*a, **k):
        raise AssertionError("certified twice")

    monkeypatch.setattr(schemes, "run_scheme", undecided)
    monkeypatch.setattr(continuation, "bracket_and_continue", bracket)
    if rescued:
        monkeypatch.setattr(evaluation, "certify", no_certify)
    spec = sweep_spec.RunSpec(scenario=BASE, scheme="st",
                              options={**OPTS, "bracket_budget_s": 7.0})
    (rec,) = sweeps.run_sweep([spec], tmp_path, executor="serial", progress=False)
    assert calls == [("st", 7.0, ["allow_model_mismatch", "formulation", "gain", "max_iter",
                                  "models_dir", "realizations", "seed", "sp2_power",
                                  "starts"])]
    if rescued:
        assert rec.status == "solved" and rec.certified is True
    else:
        assert rec.status == "no_feasible_design"
        assert rec.message == "no design; feasibility bracket: R_min = 2 lies between ..."
    off = replace(spec, options={**OPTS, "bracket_budget_s": 0}, tags={"off": 1})
    (rec,) = sweeps.run_sweep([off], tmp_path / "off", executor="serial", progress=False)
    assert len(calls) == 1 and rec.status == "no_feasible_design"
