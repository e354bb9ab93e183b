"""The runs of a sweep: ``RunSpec``, parameter grids and sweep files.

A sweep file has ``[base]`` scenario overrides (optionally ``preset = "NAME"``),
``[grid]`` lists (``schemes`` lists the schemes; ``init`` and ``starts`` are run
options, every other key a scenario field) and ``[options]`` run options
(``options.DEFAULTS`` less ``save_phases`` and ``dask``; ``continuation``). It is
validated as a whole before anything runs (``validate_specs``): every section, grid
list, scheme, option and scenario, the memory a run needs; a bad one is a
``ValueError`` naming the key (the CLI exits 2).
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from irs_casadi import __version__
from irs_casadi.common import vocabulary

from . import options as run_opts
from .fingerprint import code_fingerprint

#: the options of a sweep run, with their defaults (part of its key)
OPTION_DEFAULTS: dict[str, Any] = {
    k: v for k, v in run_opts.DEFAULTS.items() if k not in ("save_phases", "dask")}
#: the run options a ``[grid]`` may list (its other keys are scenario fields)
GRID_OPTIONS = ("init", "starts")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.

    Attributes
    ----------
    scenario : overrides of the paper's default scenario (``Scenario.replace`` keywords).
    scheme : "ps", "oma", "ni", "cfa", "pcsi" or "st".
    options : formulation, gain, sp2_power, max_iter, rel_tol, time_budget_s,
        realizations, seed, models_dir, allow_model_mismatch, certify (bool), init,
        starts (``OPTION_DEFAULTS``).
    tags : free labels carried into the record (e.g. the swept value).
    chain : continuation (``[options] continuation = true``): the runs with the same
        chain label run in spec order, each from the last solved one before it; None
        (the default) runs on its own. Not part of the key.
    init_key : the key of the solved run whose result starts this one (set by the
        continuation); part of the key, so a continued run is cached apart from the
        same run started from the default trajectory.
    """

    scenario: Mapping[str, Any] = field(default_factory=dict)
    scheme: str = vocabulary.SCHEME_PS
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
                  "options": self.resolved_options(), "schema": vocabulary.RESULT_SCHEMA,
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


def grid_specs(base: Mapping[str, Any], grid: Mapping[str, Iterable[Any]],
               schemes: Sequence[str], options: Mapping[str, Any] | None = None,
               continuation: bool = False) -> list[RunSpec]:
    """The Cartesian product of a parameter grid and schemes, as RunSpecs tagged with
    the grid values (a grid key of ``GRID_OPTIONS`` sets that run option, every other
    key a scenario field).

    ``continuation``: the points along the first grid axis (in its order) form a chain
    per scheme and per value of the other axes; each starts from the result of the
    last solved point before it (``RunSpec.chain``, ``sweeps.run_chain``). Schemes with
    a fixed trajectory (ST) have no start to continue from: their runs stay on their own.
    """
    from . import schemes as known

    names = list(grid)
    specs = []
    for values in itertools.product(*(list(grid[n]) for n in names)):
        tags = dict(zip(names, values, strict=True))
        scen = {n: v for n, v in tags.items() if n not in GRID_OPTIONS}
        opts = {**dict(options or {}), **{n: v for n, v in tags.items() if n in GRID_OPTIONS}}
        for sch in schemes:
            chain = None
            if continuation and sch in known.SCHEMES \
                    and known.get_scheme(sch).optimize_trajectory:
                rest = {n: v for n, v in tags.items() if n != names[0]} if names else {}
                chain = json.dumps({"scheme": sch, **rest}, sort_keys=True, default=str)
            specs.append(RunSpec(scenario={**dict(base), **scen}, scheme=sch, options=opts,
                                 tags={**tags, "scheme": sch}, chain=chain))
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


def _grid_schemes(grid: dict[str, Any]) -> list[str]:
    """Pop and check the ``[grid] schemes`` list (default ``["ps"]``) and check the
    other grid lists."""
    schemes: Any = grid.pop("schemes", [vocabulary.SCHEME_PS])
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
    return schemes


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
    schemes = _grid_schemes(grid)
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


def validate_specs(specs: Sequence[RunSpec]) -> None:
    """Check every run before any starts: scheme, option values, scenario, memory, a
    surrogate for every run it drives.

    Raises ValueError naming the key (``options.<name>``, ``scheme``, a scenario field).
    An impossible flight geometry is not an error: the run is recorded as infeasible.
    """
    from irs_casadi.system import Scenario

    from . import resources, schemes

    checked: dict[str, Any] = {}
    surrogates: set[tuple[Any, ...]] = set()
    for spec in specs:
        schemes.get_scheme(spec.scheme)
        try:
            opts = run_opts.resolve(spec.resolved_options())
        except ValueError as exc:
            raise ValueError(f"options.{exc}") from None
        blob = json.dumps([dict(spec.scenario), spec.scheme], sort_keys=True, default=str)
        if blob not in checked:
            scen = Scenario().replace(**dict(spec.scenario))
            resources.check_size(schemes.get_scheme(spec.scheme).scenario(scen))
            checked[blob] = scen
        scen = checked[blob]
        if opts["formulation"] == vocabulary.FORMULATION_BIGM and scen.N > schemes.BIGM_MAX_N:
            raise ValueError(f"options.formulation: bigm is limited to N <= "
                             f"{schemes.BIGM_MAX_N} (a run has N = {scen.N})")
        _check_surrogate(spec, scen, opts, surrogates)


def _check_surrogate(spec: RunSpec, scen: Any, opts: Mapping[str, Any],
                     seen: set[tuple[Any, ...]]) -> None:
    """ValueError naming the grid point when a run driven by the surrogate has none (its
    scenario's hash has no trained network): refused before anything runs."""
    from . import schemes

    scheme = schemes.get_scheme(spec.scheme)
    if opts["gain"] != vocabulary.GAIN_SURROGATE or not scheme.optimize_trajectory \
            or scheme.perfect_csi:
        return
    variant = scheme.scenario(scen)
    key = (variant.label_hash(), str(opts["models_dir"]), opts["allow_model_mismatch"])
    if key in seen:
        return
    try:
        schemes.sp2_provider(scheme, variant, schemes.RunOptions(
            models_dir=None if opts["models_dir"] is None else str(opts["models_dir"]),
            allow_model_mismatch=opts["allow_model_mismatch"]))
    except ValueError as exc:
        point = ", ".join(f"{k} = {v!r}" for k, v in spec.tags.items()) or "the base"
        raise ValueError(f"options.gain: the run at {point} has no surrogate for its "
                         f"scenario ({' '.join(str(exc).split())}); set gain = \"exact\" "
                         f"in [options] (or train one)") from None
    seen.add(key)
