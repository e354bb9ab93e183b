"""Sweeps: a list of (scenario, scheme, options) runs, cached on disk, resumable.

Each run is keyed by a hash of its inputs (scenario parameters, scheme, options, the
result schema, the package version and a fingerprint of the package source and
shipped models, so a code change never reuses a stale run). A finished run leaves
``<cache>/<key>/record.json`` (written last, atomically) next to its ``result.json``;
an interrupted sweep restarted with the same cache recomputes only runs without a
record. A failed or infeasible run is recorded as such and does not stop the sweep.

Runs execute on a local process pool by default, or on a Dask cluster
(``executor="dask"`` with ``dask_address="local"`` for a ``LocalCluster`` or a scheduler
address); Dask is the optional extra ``irs-casadi[dask]``.

CLI: ``python -m irs_casadi.sweep SPEC.toml [--cache DIR] [--workers N] [--dask ADDR|local]``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import functools
import hashlib
import itertools
import json
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from irs_casadi import __version__, interrupt

RECORD = "record.json"
RESULT_SCHEMA = "irs-casadi/result/v1"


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
    """

    scenario: Mapping[str, Any] = field(default_factory=dict)
    scheme: str = "ps"
    options: Mapping[str, Any] = field(default_factory=dict)
    tags: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = set(self.options) - set(OPTION_DEFAULTS)
        if unknown:
            raise ValueError(f"options: unknown option {sorted(unknown)[0]!r}")

    def resolved_options(self) -> dict[str, Any]:
        """Options with defaults filled in."""
        return {**OPTION_DEFAULTS, **dict(self.options)}

    def key(self) -> str:
        """Hash of everything that decides the run's outcome (tags excluded)."""
        from irs_casadi.scenario import Scenario

        scen = Scenario().replace(**dict(self.scenario)).to_dict()
        blob = json.dumps({"scenario": scen, "scheme": self.scheme,
                           "options": self.resolved_options(), "schema": RESULT_SCHEMA,
                           "version": __version__, "code": code_fingerprint()},
                          sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"scenario": dict(self.scenario), "scheme": self.scheme,
                "options": dict(self.options), "tags": dict(self.tags)}


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the package's source and shipped model sidecars: a changed optimizer or
    model never reuses a cached run."""
    h = hashlib.sha256()
    pkg = Path(__file__).resolve().parent
    files = sorted(pkg.glob("*.py"))
    models = pkg.parent / "models"
    if models.is_dir():
        files += sorted(models.glob("*/*.json"))
    for f in files:
        h.update(f.name.encode())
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

    @property
    def tags(self) -> dict[str, Any]:
        """The spec's tags."""
        return dict(self.spec.get("tags", {}))


def _atomic_write_json(path: Path, data: Any) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1, default=str)
    os.replace(tmp, path)


def load_record(cache_dir: str | Path, key: str) -> RunRecord | None:
    """The cached record of a run, or None if it has not finished."""
    path = Path(cache_dir) / key / RECORD
    if not path.is_file():
        return None
    try:
        return RunRecord(**json.loads(path.read_text()))
    except (ValueError, TypeError):
        return None


def run_spec(spec: RunSpec, cache_dir: str | Path) -> RunRecord:
    """Execute one run (or return its cached record). Never raises for a failed run."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    key = spec.key()
    cached = load_record(cache_dir, key)
    if cached is not None:
        return cached
    run_dir = Path(cache_dir) / key
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    opts = spec.resolved_options()
    record = RunRecord(key=key, spec=spec.to_dict(), status="error")
    with interrupt.catching_sigint():
        _execute(spec, opts, run_dir, record)
        interrupt.check()   # an interrupted run is never recorded
    record.wall_time_s = time.perf_counter() - t0
    _atomic_write_json(run_dir / RECORD, asdict(record))
    return record


def _execute(spec: RunSpec, opts: dict[str, Any], run_dir: Path, record: RunRecord) -> None:
    try:
        from irs_casadi import alternating, evaluation, schemes
        from irs_casadi.scenario import Scenario

        scenario = Scenario().replace(**dict(spec.scenario))
        stopping: alternating.StoppingRule = (alternating.RelativeChange(opts["rel_tol"])
                                              | alternating.MaxIterations(opts["max_iter"]))
        if opts["time_budget_s"]:
            stopping = stopping | alternating.TimeBudget(opts["time_budget_s"])
        options = schemes.RunOptions(
            formulation=opts["formulation"], gain=opts["gain"], models_dir=opts["models_dir"],
            allow_model_mismatch=opts["allow_model_mismatch"],
            alternating=alternating.AlternatingSettings(stopping=stopping),
            sp2_power=opts["sp2_power"])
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
    except Exception as exc:  # recorded, never stops the sweep
        record.status = "error"
        record.message = f"{type(exc).__name__}: {exc}"
        (run_dir / "error.txt").write_text(traceback.format_exc())


class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, 0, enabled
        self.t0 = time.perf_counter()

    def step(self, rec: RunRecord) -> None:
        self.done += 1
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        print(f"\r[{bar}] {self.done}/{self.total} runs  {time.perf_counter() - self.t0:6.1f} s "
              f"last: {rec.status:<15}", end="" if self.done < self.total else "\n",
              file=sys.stderr, flush=True)


def run_sweep(specs: Sequence[RunSpec], cache_dir: str | Path, *, executor: str = "process",
              workers: int | None = None, dask_address: str | None = None,
              progress: bool = True,
              on_record: Callable[[RunRecord], None] | None = None) -> list[RunRecord]:
    """Run every spec (cached ones are not recomputed) and return records in spec order.

    Parameters
    ----------
    specs : the runs.
    cache_dir : folder of the run cache (created).
    executor : "process" (local process pool), "serial" (this process) or "dask".
    workers : pool size (default: 2, the machine's cores).
    dask_address : with executor="dask": "local" for a LocalCluster, or a scheduler address.
    """
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    keys = [s.key() for s in specs]
    out: dict[str, RunRecord] = {}
    todo: list[RunSpec] = []
    for s, k in zip(specs, keys, strict=True):
        rec = load_record(cache, k)
        if rec is not None:
            out[k] = rec
        elif k not in {t.key() for t in todo}:
            todo.append(s)
    bar = _Progress(len(specs), progress)
    for rec in out.values():
        bar.step(rec)

    def finish(rec: RunRecord) -> None:
        out[rec.key] = rec
        bar.step(rec)
        if on_record:
            on_record(rec)

    if todo:
        if executor == "serial":
            for s in todo:
                finish(run_spec(s, cache))
        elif executor == "process":
            n = workers or min(2, os.cpu_count() or 1)
            with cf.ProcessPoolExecutor(max_workers=n) as pool:
                futures = [pool.submit(run_spec, s, str(cache)) for s in todo]
                try:
                    for fut in cf.as_completed(futures):
                        finish(fut.result())
                except KeyboardInterrupt:
                    for fut in futures:
                        fut.cancel()
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
        elif executor == "dask":
            _run_dask(todo, cache, workers, dask_address or "local", finish)
        else:
            raise ValueError(f"executor: must be 'process', 'serial' or 'dask', got {executor!r}")
    # each record carries the tags of the spec that asked for it (a cached run may have
    # been computed for another study, or for an identical spec with other labels)
    return [replace(out[k], spec={**out[k].spec, "tags": dict(s.tags)})
            for s, k in zip(specs, keys, strict=True)]


def _run_dask(todo: list[RunSpec], cache: Path, workers: int | None, address: str,
              finish: Callable[[RunRecord], None]) -> None:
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
        futures = client.map(run_spec, todo, cache_dir=str(cache), pure=False)
        for fut in as_completed(futures):
            finish(fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------- spec files
def grid_specs(base: Mapping[str, Any], grid: Mapping[str, Iterable[Any]],
               schemes: Sequence[str], options: Mapping[str, Any] | None = None) -> list[RunSpec]:
    """The Cartesian product of a parameter grid and schemes, as RunSpecs tagged with
    the grid values."""
    names = list(grid)
    specs = []
    for values in itertools.product(*(list(grid[n]) for n in names)):
        tags = dict(zip(names, values, strict=True))
        for sch in schemes:
            specs.append(RunSpec(scenario={**dict(base), **tags}, scheme=sch,
                                 options=dict(options or {}), tags={**tags, "scheme": sch}))
    return specs


def specs_from_toml(path: str | Path) -> list[RunSpec]:
    """Read a sweep file: ``[base]`` scenario overrides, ``[grid]`` lists (``schemes`` key
    lists the schemes), ``[options]`` run options."""
    from irs_casadi.scenario import tomllib

    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise ValueError(f"{p}: cannot read sweep file ({exc.strerror})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p}: invalid TOML ({exc})") from exc
    unknown = set(data) - {"base", "grid", "options"}
    if unknown:
        raise ValueError(f"{sorted(unknown)[0]}: unknown section of a sweep file")
    grid = dict(data.get("grid", {}))
    schemes = grid.pop("schemes", ["ps"])
    specs = grid_specs(data.get("base", {}), grid, schemes, data.get("options", {}))
    # validate every scenario up front: bad input is an error before anything runs
    from irs_casadi.scenario import Scenario

    for s in specs:
        Scenario().replace(**dict(s.scenario))
    return specs


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    p = argparse.ArgumentParser(prog="python -m irs_casadi.sweep")
    p.add_argument("spec", type=Path, help="sweep TOML file")
    p.add_argument("--cache", type=Path, default=Path("out/sweep-cache"))
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--dask", default=None, metavar="ADDRESS|local")
    p.add_argument("--serial", action="store_true")
    args = p.parse_args(argv)
    try:
        specs = specs_from_toml(args.spec)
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
