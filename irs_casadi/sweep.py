"""Sweeps: a list of (scenario, scheme, options) runs, cached on disk, resumable.

Each run is keyed by a hash of its inputs (scenario parameters, scheme, options, the
result schema, the package version and a fingerprint of the code that decides results:
the package's modules except the front ends, plotting and I/O helpers listed in
``FINGERPRINT_EXCLUDES``, plus the shipped model sidecars; so a change to the optimizer
never reuses a stale run, while an edit to plotting keeps the cache). A solved or
infeasible run leaves ``<cache>/<key>/record.json`` (written last, atomically) next to
its ``result.json``; an interrupted sweep restarted with the same cache recomputes only
runs without a record. A run that ends in an error or a solver failure is reported (and
its record kept as ``last-failure.json``) but not cached: the next sweep retries it.
No failed run stops the sweep.

A spec file is validated as a whole before anything runs (``validate_specs``): every
section, grid list, scheme, option and scenario, the memory a run needs; a bad one is a
``ValueError`` naming the key (the CLI exits 2).

Runs execute on a local process pool by default, or on a Dask cluster
(``executor="dask"`` with ``dask_address="local"`` for a ``LocalCluster`` or a scheduler
address); Dask is the optional extra ``irs-casadi[dask]``.

Continuation (opt-in: ``[options] continuation = true`` or ``--continuation``): the
points along the first grid axis run in order, each started from the result of the
last solved point before it (``RunOptions.init``); its key includes that point's key,
so it is cached apart from a run from the default start. Specs without it keep their
keys.

CLI: ``python -m irs_casadi.sweep SPEC.toml [--preset NAME] [--cache DIR] [--workers N]
[--dask ADDR|local] [--continuation]``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from irs_casadi import __version__
from irs_casadi.common import atomic_write_json, interrupt
from irs_casadi.results import provenance

RECORD = "record.json"
FAILURE_RECORD = "last-failure.json"
RESULT_SCHEMA = "irs-casadi/result/v1"
#: statuses whose records are cached (anything else is retried by the next sweep)
CACHED_STATUSES = ("solved", "infeasible")
#: files and folders (relative to the package) that cannot change a run's result: the
#: command lines, the figures layer, summaries, provenance and I/O helpers
FINGERPRINT_EXCLUDES = frozenset({
    "cli.py", "regression.py", "solve.py", "sweep.py", "train.py", "verify.py",
    "figures", "common/interrupt.py", "common/storage.py", "results/summary.py",
    "results/provenance.py", "workflows/api.py", "workflows/resources.py",
    "workflows/sweeps.py", "workflows/regression.py",
})


def _package_root() -> Path:
    import irs_casadi
    return Path(irs_casadi.__file__).resolve().parent


def _excluded(rel: Path) -> bool:
    return rel.as_posix() in FINGERPRINT_EXCLUDES or rel.parts[0] in FINGERPRINT_EXCLUDES


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.

    Attributes
    ----------
    scenario : overrides of the paper's default scenario (``Scenario.replace`` keywords).
    scheme : "ps", "oma", "ni", "cfa", "pcsi" or "st".
    options : formulation, gain, max_iter, rel_tol, time_budget_s, realizations, seed,
        models_dir, allow_model_mismatch, certify (bool).
    tags : free labels carried into the record (e.g. the swept value).
    chain : continuation (``[options] continuation = true``): the runs with the same
        chain label run in spec order, each from the last solved one before it; None
        (the default) runs on its own. Not part of the key.
    init_key : the key of the solved run whose result starts this one (set by the
        continuation); part of the key, so a continued run is cached apart from the
        same run started from the default trajectory.
    """

    scenario: Mapping[str, Any] = field(default_factory=dict)
    scheme: str = "ps"
    options: Mapping[str, Any] = field(default_factory=dict)
    tags: Mapping[str, Any] = field(default_factory=dict)
    chain: str | None = None
    init_key: str | None = None

    def __post_init__(self) -> None:
        unknown = set(self.options) - set(OPTION_DEFAULTS)
        if unknown:
            raise ValueError(f"options: unknown option {sorted(unknown)[0]!r}")

    def resolved_options(self) -> dict[str, Any]:
        """Options with defaults filled in."""
        return {**OPTION_DEFAULTS, **dict(self.options)}

    def key(self, fingerprint: str | None = None) -> str:
        """Hash of everything that decides the run's outcome (tags and chain excluded;
        the start ``init_key`` included when set). ``fingerprint``: the code fingerprint
        to use (default ``code_fingerprint()``; a worker gets the sweep's)."""
        from irs_casadi.system import Scenario

        scen = Scenario().replace(**dict(self.scenario)).to_dict()
        inputs = {"scenario": scen, "scheme": self.scheme,
                  "options": self.resolved_options(), "schema": RESULT_SCHEMA,
                  "version": __version__, "code": fingerprint or code_fingerprint()}
        if self.init_key is not None:     # only then: the keys of other runs do not change
            inputs["init"] = self.init_key
        blob = json.dumps(inputs, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``chain`` and ``init_key`` only when set)."""
        out = {"scenario": dict(self.scenario), "scheme": self.scheme,
               "options": dict(self.options), "tags": dict(self.tags)}
        if self.chain is not None:
            out["chain"] = self.chain
        if self.init_key is not None:
            out["init_key"] = self.init_key
        return out


def fingerprint_files() -> list[Path]:
    """The files ``code_fingerprint`` hashes: every module of the package (subpackages
    too) except ``FINGERPRINT_EXCLUDES``, and the model sidecars."""
    pkg = _package_root()
    files = sorted(f for f in pkg.rglob("*.py")
                   if "__pycache__" not in f.parts
                   and not _excluded(f.relative_to(pkg)))
    for models in (pkg.parent / "models", pkg / "models"):
        if models.is_dir():
            files += sorted(models.glob("*/*.json"))
    return files


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the code that decides results and of the shipped model sidecars: a
    changed optimizer or model never reuses a cached run (``fingerprint_files``)."""
    h = hashlib.sha256()
    pkg = _package_root()
    for f in fingerprint_files():
        rel = f.relative_to(pkg) if f.is_relative_to(pkg) else f.relative_to(pkg.parent)
        h.update(str(rel).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


OPTION_DEFAULTS: dict[str, Any] = {
    "formulation": "affine", "gain": "surrogate", "max_iter": 10, "rel_tol": 1e-4,
    "time_budget_s": None, "realizations": 1000, "seed": 0, "models_dir": None,
    "allow_model_mismatch": False, "certify": True, "sp2_power": "joint",
}


@dataclass
class RunRecord:
    """What a finished run left: status, objective, certificate verdict, where the result is."""

    key: str
    spec: dict[str, Any]
    status: str                   # "solved" | "infeasible" | "solver_failure" | "error"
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
    solved or infeasible: such runs are retried)."""
    path = Path(cache_dir) / key / RECORD
    if not path.is_file():
        return None
    try:
        rec = RunRecord(**json.loads(path.read_text()))
    except (ValueError, TypeError):
        return None
    # an error or failure record (written by an older version) is retried, not reused
    return rec if rec.status in CACHED_STATUSES else None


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
    record = RunRecord(key=key, spec=spec.to_dict(), status="error",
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
    from irs_casadi.optimizer import feasibility

    try:
        from irs_casadi.certificate import evaluation
        from irs_casadi.optimizer import alternating
        from irs_casadi.system import Scenario
        from irs_casadi.workflows import schemes

        scenario = Scenario().replace(**dict(spec.scenario))
        proof = feasibility.flight_geometry_proof(
            schemes.get_scheme(spec.scheme).scenario(scenario))
        if proof is not None:   # no solve: a proof for every trajectory
            record.status, record.message = "infeasible", str(proof)
            return
        stopping: alternating.StoppingRule = (alternating.RelativeChange(opts["rel_tol"])
                                              | alternating.MaxIterations(opts["max_iter"]))
        if opts["time_budget_s"]:
            stopping = stopping | alternating.TimeBudget(opts["time_budget_s"])
        options = schemes.RunOptions(
            formulation=opts["formulation"], gain=opts["gain"], models_dir=opts["models_dir"],
            allow_model_mismatch=opts["allow_model_mismatch"],
            alternating=alternating.AlternatingSettings(stopping=stopping),
            sp2_power=opts["sp2_power"],
            init=None if spec.init_key is None else str(run_dir.parent / spec.init_key))
        result = schemes.run_scheme(scenario, spec.scheme, options)
        record.status = str(result.solver.get("status"))
        record.message = str(result.solver.get("message", ""))
        record.iterations = sum(1 for h in result.history if h.get("accepted")) - 1
        if record.status == "solved":
            record.objective = dict(result.objective)
            if opts["certify"]:
                cert = evaluation.certify(result, n_real=opts["realizations"], seed=opts["seed"])
                result.certificate = cert.to_dict()
                record.certified = bool(cert.ok)
        result.save(run_dir)
        record.result_path = str(run_dir)
    except feasibility.InfeasibleError as exc:   # a proof for every trajectory
        record.status, record.message = "infeasible", str(exc)
    except Exception as exc:  # recorded, never stops the sweep
        record.status = "error"
        record.message = f"{type(exc).__name__}: {exc}"
        (run_dir / "error.txt").write_text(traceback.format_exc())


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
        if spec.chain is not None and rec.status == "solved":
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


def run_sweep(specs: Sequence[RunSpec], cache_dir: str | Path, *, executor: str = "process",
              workers: int | None = None, dask_address: str | None = None,
              progress: bool = True,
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
    if executor not in ("process", "serial", "dask"):
        raise ValueError(f"executor: must be 'process', 'serial' or 'dask', got {executor!r}")
    validate_specs(specs)
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    fp = code_fingerprint()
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
            if spec.chain is not None and rec.status == "solved":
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
    bar = _Progress(len(specs), progress)
    for rec in records:   # cached runs count as done (once per spec)
        if rec is not None:
            bar.step(rec)

    def finish(unit: list[int], recs: list[RunRecord]) -> None:
        for i, rec in zip(unit, recs, strict=True):
            records[i] = rec
            bar.step(rec)
            if on_record:
                on_record(rec)

    try:
        _run_todo([([specs[i] for i in unit], init) for unit, init in todo],
                  [unit for unit, _ in todo], cache, fp, executor, workers, dask_address,
                  finish)
    finally:
        bar.close()
    for i, j in same.items():
        records[i] = records[j]
    # each record carries the tags of the spec that asked for it (a cached run may have
    # been computed for another study, or for an identical spec with other labels)
    return [replace(r, spec={**r.spec, "tags": dict(s.tags)})
            for s, r in zip(specs, records, strict=True) if r is not None]


def _run_todo(work: list[tuple[list[RunSpec], str | None]], units: list[list[int]],
              cache: Path, fp: str, executor: str, workers: int | None,
              dask_address: str | None,
              finish: Callable[[list[int], list[RunRecord]], None]) -> None:
    """Run each unit of work (``run_chain`` arguments) on the executor; ``finish`` gets
    the unit's spec indices and records as each completes."""
    if not work:
        return
    if executor == "serial":
        for unit, (chain, init) in zip(units, work, strict=True):
            finish(unit, run_chain(chain, cache, init, fp))
    elif executor == "process":
        n = workers or min(2, os.cpu_count() or 1)
        with cf.ProcessPoolExecutor(max_workers=n) as pool:
            futures = {pool.submit(run_chain, chain, str(cache), init, fp): unit
                       for unit, (chain, init) in zip(units, work, strict=True)}
            try:
                for fut in cf.as_completed(futures):
                    finish(futures[fut], fut.result())
            except KeyboardInterrupt:
                for fut in futures:
                    fut.cancel()
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    elif executor == "dask":
        _run_dask(work, units, cache, fp, workers, dask_address or "local", finish)
    else:
        raise ValueError(f"executor: must be 'process', 'serial' or 'dask', got {executor!r}")


def _run_dask(work: list[tuple[list[RunSpec], str | None]], units: list[list[int]],
              cache: Path, fp: str, workers: int | None, address: str,
              finish: Callable[[list[int], list[RunRecord]], None]) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise ValueError("dask: not installed; pip install 'irs-casadi[dask]'") from exc
    cluster = None
    if address == "local":
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        futures = {client.submit(run_chain, chain, str(cache), init, fp, pure=False): i
                   for i, (chain, init) in enumerate(work)}
        for fut in as_completed(list(futures)):
            finish(units[futures[fut]], fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------- spec files
def grid_specs(base: Mapping[str, Any], grid: Mapping[str, Iterable[Any]],
               schemes: Sequence[str], options: Mapping[str, Any] | None = None,
               continuation: bool = False) -> list[RunSpec]:
    """The Cartesian product of a parameter grid and schemes, as RunSpecs tagged with
    the grid values.

    ``continuation``: the points along the first grid axis (in its order) form a chain
    per scheme and per value of the other axes; each starts from the result of the
    last solved point before it (``RunSpec.chain``, ``run_chain``). Schemes with a
    fixed trajectory (ST) have no start to continue from: their runs stay on their own.
    """
    from irs_casadi.workflows import schemes as known

    names = list(grid)
    specs = []
    for values in itertools.product(*(list(grid[n]) for n in names)):
        tags = dict(zip(names, values, strict=True))
        for sch in schemes:
            chain = None
            if continuation and sch in known.SCHEMES \
                    and known.get_scheme(sch).optimize_trajectory:
                rest = {n: v for n, v in tags.items() if n != names[0]} if names else {}
                chain = json.dumps({"scheme": sch, **rest}, sort_keys=True, default=str)
            specs.append(RunSpec(scenario={**dict(base), **tags}, scheme=sch,
                                 options=dict(options or {}), tags={**tags, "scheme": sch},
                                 chain=chain))
    return specs


def preset_overrides(name: str) -> dict[str, Any]:
    """A named preset (``scenario.preset``) as overrides of the default ``Scenario()``:
    the fields where it differs (a RunSpec's scenario is such a set of overrides)."""
    from irs_casadi.system import Scenario, preset

    default = Scenario()
    chosen = preset(name)
    return {f: getattr(chosen, f) for f in chosen.to_dict()
            if getattr(chosen, f) != getattr(default, f)}


def specs_from_toml(path: str | Path, preset: str | None = None,
                    continuation: bool | None = None) -> list[RunSpec]:
    """Read a sweep file: ``[base]`` scenario overrides, ``[grid]`` lists (``schemes`` key
    lists the schemes), ``[options]`` run options.

    ``[base]`` may start from a named preset (``preset = "paper_calibrated"``), as may the
    ``preset`` argument (the CLI's ``--preset``; the file's own key wins); the other
    ``[base]`` keys and the grid override it. ``[options] continuation = true`` (or the
    ``continuation`` argument, the CLI's ``--continuation``) starts each point from its
    neighbour's solution along the first grid axis (``grid_specs``).
    """
    from irs_casadi.system import read_toml

    p = Path(path)
    data = read_toml(p, "sweep file")
    try:
        return specs_from_dict(data, preset=preset, continuation=continuation)
    except ValueError as exc:
        raise ValueError(f"{p}: {exc}") from None


def _table(data: Mapping[str, Any], name: str) -> dict[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, Mapping):
        raise ValueError(f"{name}: expected a table ([{name}] section), got {value!r}")
    return dict(value)


def specs_from_dict(data: Mapping[str, Any], preset: str | None = None,
                    continuation: bool | None = None) -> list[RunSpec]:
    """The runs of a parsed sweep file (see ``specs_from_toml``), validated as a whole
    (``validate_specs``) before anything runs; ValueError naming the key otherwise.
    ``continuation``: None follows the file's ``[options] continuation``, True or False
    overrides it."""
    unknown = set(data) - {"base", "grid", "options"}
    if unknown:
        raise ValueError(f"{sorted(unknown)[0]}: unknown section of a sweep file")
    grid = _table(data, "grid")
    base = _table(data, "base")
    options = _table(data, "options")
    cont = options.pop("continuation", False)   # how the runs start, not a run option
    if not isinstance(cont, bool):
        raise ValueError(f"options.continuation: expected true or false, got {cont!r}")
    if continuation is not None:
        cont = bool(continuation)
    schemes: Any = grid.pop("schemes", ["ps"])
    if isinstance(schemes, str):        # one scheme, not a list of its letters
        schemes = [schemes]
    if not isinstance(schemes, list) or not schemes \
            or not all(isinstance(x, str) for x in schemes):
        raise ValueError(f"grid.schemes: expected a non-empty list of scheme names, "
                         f"got {schemes!r}")
    for key, values in grid.items():
        if not isinstance(values, list):
            raise ValueError(f"grid.{key}: expected a list of values, got {values!r} "
                             f"(a single value belongs in [base])")
        if not values:
            raise ValueError(f"grid.{key}: empty list")
    preset = base.pop("preset", preset)
    if preset is not None:
        base = {**preset_overrides(str(preset)), **base}
    unknown_opt = sorted(set(options) - set(OPTION_DEFAULTS))
    if unknown_opt:
        raise ValueError(f"options.{unknown_opt[0]}: unknown option "
                         f"(known: {', '.join(OPTION_DEFAULTS)}, continuation)")
    specs = grid_specs(base, grid, schemes, options, continuation=cont)
    validate_specs(specs)
    return specs


def _check_option(name: str, value: Any) -> None:
    def bad(want: str) -> ValueError:
        return ValueError(f"options.{name}: expected {want}, got {value!r}")

    is_int = isinstance(value, int) and not isinstance(value, bool)
    is_num = isinstance(value, (int, float)) and not isinstance(value, bool)
    if name == "max_iter" and not (is_int and value >= 1):
        raise bad("an integer >= 1")
    if name == "realizations" and not (is_int and value >= 1):
        raise bad("an integer >= 1")
    if name == "seed" and not (is_int and value >= 0):
        raise bad("an integer >= 0")
    if name == "rel_tol" and not (is_num and math.isfinite(value) and value > 0):
        raise bad("a finite number > 0")
    if name == "time_budget_s" and value is not None and not (
            is_num and math.isfinite(value) and value > 0):
        raise bad("a number of seconds > 0")
    if name in ("allow_model_mismatch", "certify") and not isinstance(value, bool):
        raise bad("true or false")
    if name == "models_dir" and value is not None:
        if not isinstance(value, (str, os.PathLike)):
            raise bad("a folder path")
        if not Path(value).is_dir():
            raise ValueError(f"options.models_dir: folder {str(value)!r} not found")


def validate_specs(specs: Sequence[RunSpec]) -> None:
    """Check every run before any starts: scheme, option values, scenario, memory.

    Raises ValueError naming the key (``options.<name>``, ``scheme``, a scenario field).
    An impossible flight geometry is not an error: the run is recorded as infeasible.
    """
    from irs_casadi.system import Scenario
    from irs_casadi.workflows import resources, schemes

    checked: dict[str, Any] = {}
    for spec in specs:
        schemes.get_scheme(spec.scheme)
        opts = spec.resolved_options()
        for name, value in opts.items():
            _check_option(name, value)
        try:
            schemes.RunOptions(formulation=opts["formulation"], gain=opts["gain"],
                               sp2_power=opts["sp2_power"])
        except ValueError as exc:
            raise ValueError(f"options.{exc}") from None
        blob = json.dumps([dict(spec.scenario), spec.scheme], sort_keys=True, default=str)
        if blob not in checked:
            scen = Scenario().replace(**dict(spec.scenario))
            resources.check_size(schemes.get_scheme(spec.scheme).scenario(scen))
            checked[blob] = scen
        scen = checked[blob]
        if opts["formulation"] == "bigm" and scen.N > schemes.BIGM_MAX_N:
            raise ValueError(f"options.formulation: bigm is limited to N <= "
                             f"{schemes.BIGM_MAX_N} (a run has N = {scen.N})")


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    p = argparse.ArgumentParser(
        prog="python -m irs_casadi.sweep",
        description="Run a sweep file's runs (cached, resumable); the whole spec is "
                    "validated before any run starts.",
        epilog="exit status: 0 every run solved or proved infeasible; 1 some run failed "
               "(errors and solver failures are not cached: a rerun retries them); 2 bad "
               "spec (one line naming the key); 130 interrupted (finished runs stay "
               "cached)")
    p.add_argument("spec", type=Path, help="sweep TOML file")
    p.add_argument("--cache", type=Path, default=Path("out/sweep-cache"))
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--dask", default=None, metavar="ADDRESS|local")
    p.add_argument("--serial", action="store_true")
    p.add_argument("--preset", default=None, metavar="NAME",
                   help="base scenario preset (e.g. paper_calibrated); [base] overrides it")
    p.add_argument("--continuation", action="store_true", default=None,
                   help="start each point from the previous solved point's result along "
                        "the first grid axis (as [options] continuation = true)")
    args = p.parse_args(argv)
    try:
        specs = specs_from_toml(args.spec, preset=args.preset, continuation=args.continuation)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    executor = "dask" if args.dask else ("serial" if args.serial else "process")
    try:
        records = run_sweep(specs, args.cache, executor=executor, workers=args.workers,
                            dask_address=args.dask)
    except KeyboardInterrupt:
        print("\ninterrupted: finished runs are cached; rerun to resume", file=sys.stderr)
        return 130
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for r in records:
        obj = r.objective["total_w"] if r.objective else float("nan")
        print(f"{r.key}  {r.status:<15} total {obj:12.6f} W  certified {r.certified}  "
              f"{json.dumps(r.tags)}")
    return 0 if all(r.status in ("solved", "infeasible") for r in records) else 1


if __name__ == "__main__":
    sys.exit(main())
