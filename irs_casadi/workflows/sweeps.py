"""Sweeps: a list of (scenario, scheme, options) runs, cached on disk, resumable.

Each run is keyed by a hash of its inputs (``RunSpec.key``: scenario parameters,
scheme, options, the result schema, the package version and the code fingerprint of
``fingerprint.code_fingerprint``). A solved or infeasible run leaves
``<cache>/<key>/record.json`` (written last, atomically) next to its ``result.json``;
an interrupted sweep restarted with the same cache recomputes only runs without a
record. A run that ends in an error or a solver failure is reported (and its record
kept as ``last-failure.json``) but not cached: the next sweep retries it. No failed run
stops the sweep. A run that ends with no design and no proof gets its feasibility
bracket and the continuation in R_min (option ``bracket_budget_s``, as ``python -m
irs_casadi.solve`` on exit 5); it is not cached either.

Runs execute on a local process pool by default, or on a Dask cluster
(``executor="dask"`` with ``dask_address="local"`` for a ``LocalCluster`` or a scheduler
address; ``executor.run_calls``); Dask is the optional extra ``irs-casadi[dask]``.

Continuation (opt-in: ``[options] continuation = true`` or ``--continuation``): the
points along the first grid axis run in order, each started from the result of the
last solved point before it (``RunOptions.init``); its key includes that point's key,
so it is cached apart from a run from the default start. Specs without it keep their
keys.
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from irs_casadi.common import atomic_write_json, interrupt, vocabulary
from irs_casadi.results import provenance

from . import options as run_opts
from .executor import check_executor, run_calls
from .fingerprint import code_fingerprint
from .sweep_spec import RunSpec, validate_specs

RECORD = "record.json"
FAILURE_RECORD = "last-failure.json"
#: statuses whose records are cached (anything else is retried by the next sweep)
CACHED_STATUSES = (vocabulary.SOLVED, vocabulary.INFEASIBLE)


@dataclass
class RunRecord:
    """What a finished run left: status, objective, certificate verdict, where the result is."""

    key: str
    spec: dict[str, Any]
    #: ``vocabulary.RUN_STATUSES`` or ``vocabulary.ERROR``
    status: str
    message: str = ""
    objective: dict[str, float] | None = None
    certified: bool | None = None
    iterations: int | None = None
    wall_time_s: float = 0.0
    result_path: str | None = None
    #: ``provenance.git_commit()`` when the run was computed ({"sha", "dirty"}; None
    #: outside a git checkout, and in records written before it was recorded)
    commit: dict[str, Any] | None = None

    @property
    def tags(self) -> dict[str, Any]:
        """The spec's tags."""
        return dict(self.spec.get("tags", {}))


def load_record(cache_dir: str | Path, key: str) -> RunRecord | None:
    """The cached record of a run, or None if it has not finished (or did not end
    solved or infeasible: such runs are retried; or its entry is incomplete: a record
    naming a result whose ``result.json`` is gone is recomputed)."""
    path = Path(cache_dir) / key / RECORD
    if not path.is_file():
        return None
    try:
        rec = RunRecord(**json.loads(path.read_text()))
    except (ValueError, TypeError):
        return None
    # an error or failure record (written by an older version) is retried, not reused
    if rec.status not in CACHED_STATUSES:
        return None
    if rec.result_path is not None and not (path.parent / "result.json").is_file():
        return None   # incomplete: its result.json was deleted; recomputed
    return rec


def run_spec(spec: RunSpec, cache_dir: str | Path, key: str | None = None) -> RunRecord:
    """Execute one run (or return its cached record). Never raises for a failed run.

    ``key``: the run's cache key as computed by the caller (a worker process must file
    the run where the sweep looks for it, even if its own fingerprint differed).
    """
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    key = spec.key() if key is None else key
    cached = load_record(cache_dir, key)
    if cached is not None:
        return cached
    run_dir = Path(cache_dir) / key
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    opts = spec.resolved_options()
    record = RunRecord(key=key, spec=spec.to_dict(), status=vocabulary.ERROR,
                       commit=provenance.git_commit())
    with interrupt.catching_sigint():
        _execute(spec, opts, run_dir, record)
        interrupt.check()   # an interrupted run is never recorded
    record.wall_time_s = time.perf_counter() - t0
    if record.status in CACHED_STATUSES:
        (run_dir / FAILURE_RECORD).unlink(missing_ok=True)
        atomic_write_json(run_dir / RECORD, asdict(record), lenient=True)
    else:   # kept for inspection, never read back as a cached outcome
        atomic_write_json(run_dir / FAILURE_RECORD, asdict(record), lenient=True)
    return record


def _execute(spec: RunSpec, opts: dict[str, Any], run_dir: Path, record: RunRecord) -> None:
    from irs_casadi.common import InfeasibleError

    try:
        from irs_casadi.certificate import evaluation
        from irs_casadi.optimizer import feasibility
        from irs_casadi.system import Scenario

        from . import schemes

        scenario = Scenario().replace(**dict(spec.scenario))
        proof = feasibility.flight_geometry_proof(
            schemes.get_scheme(spec.scheme).scenario(scenario))
        if proof is not None:   # no solve: a proof for every trajectory
            record.status, record.message = vocabulary.INFEASIBLE, str(proof)
            return
        flat = {k: opts[k] for k in run_opts.RUN_OPTIONS if k in opts}
        if spec.init_key is not None:   # continuation: from the previous solved point
            flat["init"] = str(run_dir.parent / spec.init_key)
        result = schemes.run_scheme(scenario, spec.scheme, run_opts.run_options(**flat))
        result = _bracket_if_undecided(result, scenario, spec.scheme, opts, flat)
        record.status = str(result.solver.get("status"))
        record.message = str(result.solver.get("message", ""))
        record.iterations = sum(1 for h in result.history if h.get("accepted")) - 1
        if record.status == vocabulary.SOLVED:
            record.objective = dict(result.objective)
            if result.certificate is not None:      # the continuation certified it
                record.certified = bool(result.certificate.get("ok"))
            elif opts["certify"]:
                cert = evaluation.certify(result, n_real=opts["realizations"], seed=opts["seed"])
                result.certificate = cert.to_dict()
                record.certified = bool(cert.ok)
        result.save(run_dir)
        record.result_path = str(run_dir)
    except InfeasibleError as exc:   # a proof for every trajectory
        record.status, record.message = vocabulary.INFEASIBLE, str(exc)
    except Exception as exc:  # recorded, never stops the sweep
        record.status = vocabulary.ERROR
        record.message = f"{type(exc).__name__}: {exc}"
        (run_dir / "error.txt").write_text(traceback.format_exc())


def _bracket_if_undecided(result: Any, scenario: Any, scheme: str, opts: dict[str, Any],
                          flat: dict[str, Any]) -> Any:
    """A run that ended with no design (and no proof): its feasibility bracket and the
    continuation in R_min (``bracket_budget_s`` seconds each, as ``python -m
    irs_casadi.solve`` does on exit 5). Returns the certified Result at the full targets
    the continuation reached, else ``result`` with the bracket (and the continuation's
    steps) in ``result.solver``."""
    budget = opts.get("bracket_budget_s") or 0
    if not budget or result.solver.get("status") != vocabulary.NO_FEASIBLE_DESIGN:
        return result
    from . import continuation, frontier

    final = continuation.bracket_and_continue(
        result, scenario, scheme, budget, realizations=opts["realizations"],
        seed=opts["seed"], **{k: v for k, v in flat.items() if k in frontier.INHERITED})
    bracket = final.solver.get("feasibility_bracket")
    if final is result and bracket:
        result.solver["message"] = (f"{result.solver.get('message', '')}; feasibility "
                                    f"bracket: {bracket['message']}")
    return final


class _Progress:
    """tqdm progress bar on stderr; quiet when disabled or stderr is not a terminal."""

    def __init__(self, total: int, enabled: bool) -> None:
        from tqdm import tqdm

        quiet = not enabled or not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty())
        self.bar = tqdm(total=total, unit="run", file=sys.stderr, disable=quiet,
                        dynamic_ncols=True)

    def step(self, rec: RunRecord) -> None:
        self.bar.update(1)
        self.bar.set_postfix_str(f"last: {rec.status}", refresh=False)

    def close(self) -> None:
        self.bar.close()


def run_chain(specs: Sequence[RunSpec], cache_dir: str | Path, init_key: str | None = None,
              fingerprint: str | None = None) -> list[RunRecord]:
    """Run specs one after the other (or return their cached records), in order.

    Continuation: a spec with a ``chain`` label starts from the result of the last
    solved run before it (``init_key``, first the given one; None: its default start),
    and its key says so. A spec without a chain runs as ``run_spec``.
    """
    out: list[RunRecord] = []
    for spec in specs:
        spec = replace(spec, init_key=init_key if spec.chain is not None else None)
        rec = run_spec(spec, cache_dir, spec.key(fingerprint))
        out.append(rec)
        if spec.chain is not None and rec.status == vocabulary.SOLVED:
            init_key = rec.key
    return out


def _units(specs: Sequence[RunSpec]) -> list[list[int]]:
    """Indices of the specs that run together: each chain in spec order, else one each."""
    chains: dict[str, list[int]] = {}
    units: list[list[int]] = []
    for i, s in enumerate(specs):
        if s.chain is None:
            units.append([i])
            continue
        if s.chain not in chains:
            chains[s.chain] = []
            units.append(chains[s.chain])
        chains[s.chain].append(i)
    return units


def _plan(specs: Sequence[RunSpec], cache: Path, fp: str
          ) -> tuple[list[RunRecord | None], list[tuple[list[int], str | None]], dict[int, int]]:
    """What is cached and what is left: (records of the cached specs, else None; the
    units to run with their start key; duplicate lone run -> the queued one)."""
    records: list[RunRecord | None] = [None] * len(specs)
    todo: list[tuple[list[int], str | None]] = []   # (spec indices to run, start key)
    queued: dict[str, int] = {}                     # key of a queued lone run -> its index
    same: dict[int, int] = {}                       # a duplicate lone run -> the queued one
    for unit in _units(specs):
        init, left = None, list(unit)
        while left:      # the cached prefix of a chain (a lone run: it, if cached)
            spec = replace(specs[left[0]], init_key=init)
            rec = load_record(cache, spec.key(fp))
            if rec is None:
                break
            records[left.pop(0)] = rec
            if spec.chain is not None and rec.status == vocabulary.SOLVED:
                init = rec.key
        if not left:
            continue
        if specs[left[0]].chain is None:
            k = specs[left[0]].key(fp)
            if k in queued:
                same[left[0]] = queued[k]
                continue
            queued[k] = left[0]
        todo.append((left, init))
    return records, todo, same


def run_sweep(specs: Sequence[RunSpec], cache_dir: str | Path, *,
              executor: str = vocabulary.EXECUTOR_PROCESS, workers: int | None = None,
              dask_address: str | None = None, progress: bool = True,
              on_record: Callable[[RunRecord], None] | None = None) -> list[RunRecord]:
    """Run every spec (cached ones are not recomputed) and return records in spec order.

    Specs with a ``chain`` label (continuation) run in spec order within their chain,
    each from the last solved one before it; different chains run in parallel.

    Parameters
    ----------
    specs : the runs.
    cache_dir : folder of the run cache (created).
    executor : "process" (local process pool), "serial" (this process) or "dask".
    workers : pool size (default: 2, the machine's cores).
    dask_address : with executor="dask": "local" for a LocalCluster, or a scheduler address.
    """
    check_executor(executor)
    validate_specs(specs)
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    fp = code_fingerprint()
    records, todo, same = _plan(specs, cache, fp)
    bar = _Progress(len(specs), progress)
    for rec in records:   # cached runs count as done (once per spec)
        if rec is not None:
            bar.step(rec)

    def finish(j: int, recs: list[RunRecord]) -> None:
        for i, rec in zip(todo[j][0], recs, strict=True):
            records[i] = rec
            bar.step(rec)
            if on_record:
                on_record(rec)

    try:
        if todo:
            run_calls(run_chain, [([specs[i] for i in unit], str(cache), init, fp)
                                  for unit, init in todo],
                      executor, workers=workers or min(2, os.cpu_count() or 1),
                      dask_workers=workers or 2, dask_address=dask_address, ordered=False,
                      on_result=finish)
    finally:
        bar.close()
    for i, j in same.items():
        records[i] = records[j]
    # each record carries the tags of the spec that asked for it (a cached run may have
    # been computed for another study, or for an identical spec with other labels)
    return [replace(r, spec={**r.spec, "tags": dict(s.tags)})
            for s, r in zip(specs, records, strict=True) if r is not None]
