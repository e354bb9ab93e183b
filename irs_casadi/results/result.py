"""The saved outcome of one run: ``Result`` and its JSON/npz format (schema v1).

A ``Result`` holds everything a user, a figure or the certificate needs, in SI units
with 0-based GU indices: the scenario (every parameter, as ``Scenario.to_dict()``),
the trajectory, velocities, schedule, powers, rates, optionally the IRS phases, the
iteration history, solver metadata, free settings and the certificate. It is saved
as ``result.json`` (plus ``result.npz`` for large arrays: the phases always, every
array on request) and loaded back by ``Result.load``. See ``docs/result-format.md``.

Saving is atomic (temporary file in the same directory, then ``os.replace``), so an
interrupted save never leaves a half-written file. Loading validates the schema and
every shape and raises ``ValueError`` with a one-line message naming the problem.
This module never imports the optimizer.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import platform
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import atomic_write, jsonable, vocabulary
from irs_casadi.system import Scenario, flight

#: Array fields, in the order they are written; (name, dtype, shape spec).
ARRAY_FIELDS = ("trajectory_m", "velocity_mps", "schedule", "power_w", "rate_bps_hz",
                "phases_rad")
OBJECTIVE_KEYS = ("total_w", "comm_w", "fly_w")
JSON_NAME = "result.json"
_NPZ_REF = "$npz"


def _one_line(msg: str) -> str:
    return " ".join(str(msg).split())


def versions() -> dict[str, str]:
    """Versions of irs_casadi, casadi, numpy, scipy and Python (for ``Result.solver``)."""
    import casadi as ca
    import scipy

    import irs_casadi

    return {"irs_casadi": irs_casadi.__version__, "casadi": ca.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__,
            "python": platform.python_version()}


def solver_info(options: Mapping[str, Any] | None = None,
                statuses: Sequence[str] = (), wall_time_s: float | None = None,
                **extra: Any) -> dict[str, Any]:
    """The ``solver`` block: versions, options, solver statuses, total wall time (s)."""
    out: dict[str, Any] = {"versions": versions(), "options": dict(options or {}),
                           "statuses": list(statuses), "wall_time_s": wall_time_s}
    out.update(extra)
    return out


def _array(name: str, value: Any, shape: tuple[int, int], *, integer: bool = False
           ) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)   # JSON null (a non-finite value) -> NaN
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a numeric array of shape {shape}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if integer:
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{name}: entries must be integers")
        return arr.astype(np.int64)
    return arr


def _free_dict(name: str, value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(f"{name}: expected a dict, got {type(value).__name__}")
    return jsonable(value, lenient=True)


@dataclass(eq=False)
class Result:
    """One run's outcome (schema ``vocabulary.RESULT_SCHEMA``); SI units, GU indices from 0.

    Attributes
    ----------
    scheme : str, one of ``vocabulary.SCHEMES`` ("ps", "oma", "ni", "cfa", "pcsi", "st")
        for the project's runs (free text: other names are accepted).
    scenario : dict, every scenario parameter as ``Scenario.to_dict()`` (a ``Scenario``
        is accepted and converted).
    objective : dict with ``total_w``, ``comm_w``, ``fly_w`` (W), as reported by the run.
    trajectory_m : array (N, 3), UAV positions t[n] (m).
    velocity_mps : array (N, 3), v[n] (m/s); rows 0..N-2 are the segment velocities,
        the last row repeats row N-2 by convention (never counted in power).
    schedule : int array (N, 2), [SIC-or-OMA user, non-SIC user]; equal entries: OMA;
        [-1, -1]: idle.
    power_w : array (N, K), transmit power per slot and user (W).
    rate_bps_hz : array (N, K), allocated transmission rate r_k[n] (bit/s/Hz).
    phases_rad : array (N, M) or None, IRS phases per slot (rad); saved to the npz.
    history : list of dicts, one per outer and inner iteration (see result-format.md).
    solver : dict, versions, options, statuses, total wall time (see ``solver_info``).
    settings : dict, free (formulation, gain source, ...).
    certificate : dict or None, ``Certificate.to_dict()`` of ``certificate.certify``.

    Fields are validated at construction and again by ``save`` (so a field assigned
    later, e.g. ``result.certificate = cert.to_dict()``, is checked before it is
    written). Non-finite numbers (a failed run's NaN objective) are allowed; JSON
    stores them as null and loading gives NaN back.
    """

    scheme: str
    scenario: dict[str, Any]
    objective: dict[str, float]
    trajectory_m: np.ndarray
    velocity_mps: np.ndarray
    schedule: np.ndarray
    power_w: np.ndarray
    rate_bps_hz: np.ndarray
    phases_rad: np.ndarray | None = None
    history: list[dict[str, Any]] = field(default_factory=list)
    solver: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    certificate: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.scheme, str) or not self.scheme:
            raise ValueError(f"scheme: expected a non-empty string, got {self.scheme!r}")
        scen = _scenario_from(self.scenario)
        set_(self, "scenario", scen.to_dict())
        n, k, m = scen.N, scen.K, scen.M
        if not isinstance(self.objective, Mapping):
            raise ValueError("objective: expected a dict with total_w, comm_w, fly_w")
        obj: dict[str, float] = {}
        for key in OBJECTIVE_KEYS:
            if key not in self.objective:
                raise ValueError(f"objective.{key}: missing key")
            v = self.objective[key]
            if v is None:   # JSON null: a non-finite value
                v = math.nan
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"objective.{key}: expected a number, got {v!r}")
            obj[key] = float(v)
        extra = sorted(set(self.objective) - set(OBJECTIVE_KEYS))
        if extra:
            raise ValueError(f"objective.{extra[0]}: unknown key")
        set_(self, "objective", obj)
        set_(self, "trajectory_m", _array("trajectory_m", self.trajectory_m, (n, 3)))
        set_(self, "velocity_mps", _array("velocity_mps", self.velocity_mps, (n, 3)))
        set_(self, "schedule", _array("schedule", self.schedule, (n, 2), integer=True))
        set_(self, "power_w", _array("power_w", self.power_w, (n, k)))
        set_(self, "rate_bps_hz", _array("rate_bps_hz", self.rate_bps_hz, (n, k)))
        if self.phases_rad is not None:
            set_(self, "phases_rad", _array("phases_rad", self.phases_rad, (n, m)))
        if not isinstance(self.history, (list, tuple)):
            raise ValueError("history: expected a list of dicts")
        hist = []
        for i, entry in enumerate(self.history):
            if not isinstance(entry, Mapping):
                raise ValueError(f"history[{i}]: expected a dict, got {type(entry).__name__}")
            hist.append(_free_dict(f"history[{i}]", entry))
        set_(self, "history", hist)
        set_(self, "solver", _free_dict("solver", self.solver))
        set_(self, "settings", _free_dict("settings", self.settings))
        if self.certificate is not None:
            set_(self, "certificate", _free_dict("certificate", self.certificate))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(cls, scheme: str, scenario: Scenario, trajectory_m: ArrayLike,
                    schedule: ArrayLike, power_w: ArrayLike, rate_bps_hz: ArrayLike,
                    objective: Mapping[str, float], velocity_mps: ArrayLike | None = None,
                    **kwargs: Any) -> Result:
        """Build a Result; ``velocity_mps=None`` takes the segment velocities of the
        positions (``flight.segment_velocities_mps``, last row repeated).

        Parameters
        ----------
        trajectory_m : array (N, 3), m.  schedule : int array (N, 2).
        power_w, rate_bps_hz : arrays (N, K), W and bit/s/Hz.
        objective : dict with total_w, comm_w, fly_w (W).
        kwargs : the other fields (phases_rad, history, solver, settings, certificate).
        """
        t = np.asarray(trajectory_m, dtype=float)
        if velocity_mps is None:
            if t.ndim != 2 or t.shape[0] < 2:
                raise ValueError(f"trajectory_m: expected shape (N, 3), got {t.shape}")
            # the shape checked first, with the message the constructor would give
            t = _array("trajectory_m", t, (scenario.N, 3))
            v = flight.segment_velocities_mps(scenario, t)
            velocity_mps = np.vstack([v, v[-1:]])
        return cls(scheme=scheme, scenario=scenario.to_dict(), objective=dict(objective),
                   trajectory_m=t, velocity_mps=velocity_mps, schedule=schedule,
                   power_w=power_w, rate_bps_hz=rate_bps_hz, **kwargs)

    def replace(self, **changes: Any) -> Result:
        """A validated copy with some fields replaced."""
        return dataclasses.replace(self, **changes)

    def with_certificate(self, certificate: Mapping[str, Any] | None) -> Result:
        """A copy carrying ``certificate`` (a ``Certificate.to_dict()``)."""
        return self.replace(certificate=None if certificate is None else dict(certificate))

    # ------------------------------------------------------------------ derived values
    def scenario_obj(self) -> Scenario:
        """The ``Scenario`` this result was computed for."""
        return Scenario.from_dict(self.scenario)

    @property
    def N(self) -> int:
        """Number of slots."""
        return int(self.trajectory_m.shape[0])

    @property
    def K(self) -> int:
        """Number of ground users."""
        return int(self.power_w.shape[1])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Result):
            return NotImplemented
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    # ------------------------------------------------------------------ display
    def __repr__(self) -> str:
        from .summary import short_repr

        return short_repr(self)

    def _repr_html_(self) -> str:
        """Notebook display: objective, flight bound, solver stop, certificate verdict."""
        from .summary import summary_html

        return summary_html(self)

    def summary(self) -> str:
        """Readable lines: scheme, scenario size, objective (W), flight lower bound (W),
        solver status and stop reason, certificate verdict (``results.summary``)."""
        from .summary import summary_text

        return summary_text(self)

    def plot(self, path: str | os.PathLike[str] | None = None) -> Any:
        """Bird's-eye view and altitude of the trajectory (``figures.plotting.trajectory_figure``).

        Returns the Matplotlib Figure. With ``path`` it is also saved: exactly at ``path``
        in the format its suffix names when that is a Matplotlib format (``a.svg``,
        ``b.pdf``, ``c.png``); otherwise (no suffix, or one that is not a format:
        ``traj_rmin3.5``) the name is kept whole and both ``<path>.png`` and
        ``<path>.pdf`` are written.
        """
        from irs_casadi.figures import plotting

        fig = plotting.trajectory_figure(self)
        if path is not None:
            p = Path(path)
            fmt = p.suffix[1:]
            if fmt and fmt.lower() in fig.canvas.get_supported_filetypes():
                plotting.save_figure(fig, p, formats=(fmt,))
            else:    # save_figure replaces the last suffix: give it one to replace
                plotting.save_figure(fig, p.with_name(p.name + ".png"))
        return fig

    def to_mat(self, path: str | os.PathLike[str]) -> Path:
        """Write the arrays and metadata to a MATLAB ``.mat`` file (``scipy.io.savemat``).

        Variables: ``scheme``, ``trajectory_m`` (N, 3), ``velocity_mps`` (N, 3),
        ``schedule`` (N, 2, 0-based users, -1 idle, as in result.json), ``power_w`` and
        ``rate_bps_hz`` (N, K), ``time_s`` (N,) slot start times, ``phases_rad`` (N, M)
        if saved, structs ``objective`` (W) and ``scenario`` (``Scenario.to_dict()``),
        ``certificate_ok`` (-1 not certified, 0 failed, 1 ok). Returns the path.
        """
        from scipy.io import savemat

        def mat(v: Any) -> Any:
            if isinstance(v, Mapping):
                return {str(k): mat(x) for k, x in v.items()}
            if v is None:
                return np.nan
            if isinstance(v, (list, tuple)):
                try:
                    return np.asarray(v, dtype=float)
                except (TypeError, ValueError):
                    return np.asarray([str(x) for x in v], dtype=object)
            return v

        tau = self.scenario_obj().tau_s
        data: dict[str, Any] = {
            "scheme": self.scheme, "trajectory_m": self.trajectory_m,
            "velocity_mps": self.velocity_mps, "schedule": self.schedule.astype(float),
            "power_w": self.power_w, "rate_bps_hz": self.rate_bps_hz,
            "time_s": np.arange(self.N) * tau, "objective": mat(self.objective),
            "scenario": mat(self.scenario),
            "certificate_ok": -1 if self.certificate is None
            else int(bool(self.certificate.get("ok")))}
        if self.phases_rad is not None:
            data["phases_rad"] = self.phases_rad
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        savemat(out, data, long_field_names=True, oned_as="column")
        return out

    # ------------------------------------------------------------------ I/O
    def to_json_dict(self, npz_arrays: Sequence[str] = (), npz_name: str = "result.npz"
                     ) -> dict[str, Any]:
        """The JSON document; arrays named in ``npz_arrays`` become npz references."""
        out: dict[str, Any] = {"schema": vocabulary.RESULT_SCHEMA, "scheme": self.scheme,
                               "scenario": self.scenario,
                               "objective": jsonable(dict(self.objective))}
        for name in ARRAY_FIELDS:
            arr = getattr(self, name)
            if arr is None:
                continue
            if name in npz_arrays:
                out[name] = {_NPZ_REF: npz_name, "key": name, "shape": list(arr.shape)}
            else:
                out[name] = jsonable(arr)
        out["history"] = self.history
        out["solver"] = self.solver
        out["settings"] = self.settings
        out["certificate"] = self.certificate
        if self.solver.get("feasibility_bracket"):   # a copy at the top (benchmarks read it)
            out["feasibility_bracket"] = self.solver["feasibility_bracket"]
        return out

    def save(self, path: str | os.PathLike[str], *, arrays_to_npz: bool = False) -> Path:
        """Write ``result.json`` (and ``result.npz`` when needed) atomically.

        Parameters
        ----------
        path : a directory (the file is ``<dir>/result.json``) or a ``.json`` file path;
            the npz sits next to it with the same stem.
        arrays_to_npz : store every array in the npz (the phases always go there).

        Returns
        -------
        Path of the JSON file.
        """
        res = self.replace()   # re-validates fields assigned after construction
        json_path = _json_path(Path(path), for_writing=True)
        json_path.parent.mkdir(parents=True, exist_ok=True)
        npz_path = json_path.with_suffix(".npz")
        npz_arrays = [name for name in ARRAY_FIELDS if getattr(res, name) is not None
                      and (arrays_to_npz or name == "phases_rad")]
        doc = res.to_json_dict(npz_arrays, npz_path.name)
        if npz_arrays:
            buf = io.BytesIO()
            np.savez_compressed(buf, **{name: getattr(res, name) for name in npz_arrays})
            atomic_write(npz_path, buf.getvalue())
        text = json.dumps(doc, indent=1, allow_nan=False)
        atomic_write(json_path, text)
        return json_path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Result:
        """Load and validate a result (a ``.json`` file or a directory holding result.json).

        Raises
        ------
        ValueError
            One line naming the problem: unreadable or corrupt file, unknown schema,
            missing key, wrong shape.
        """
        json_path = _json_path(Path(path), for_writing=False)
        try:
            text = json_path.read_text()
        except OSError as exc:
            raise ValueError(f"{json_path}: cannot read result ({exc.strerror})") from None
        try:
            doc = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(_one_line(f"{json_path}: corrupt JSON ({exc})")) from None
        try:
            return cls.from_json_dict(doc, base_dir=json_path.parent)
        except ValueError as exc:
            raise ValueError(_one_line(str(exc))) from None

    @classmethod
    def from_json_dict(cls, doc: Any, base_dir: str | os.PathLike[str] | None = None
                       ) -> Result:
        """Build from a parsed JSON document (npz references resolve under ``base_dir``)."""
        if not isinstance(doc, Mapping):
            raise ValueError("result: expected a JSON object at the top level")
        if "schema" not in doc:
            raise ValueError("schema: missing key")
        if doc["schema"] != vocabulary.RESULT_SCHEMA:
            raise ValueError(f"schema: unknown schema {doc['schema']!r} "
                             f"(expected {vocabulary.RESULT_SCHEMA!r})")
        required = ("scheme", "scenario", "objective", *ARRAY_FIELDS[:-1])
        for key in required:
            if key not in doc:
                raise ValueError(f"{key}: missing key")
        known = {"schema", *required, "phases_rad", "history", "solver", "settings",
                 "certificate", "feasibility_bracket"}
        unknown = sorted(set(doc) - known)
        if unknown:
            raise ValueError(f"{unknown[0]}: unknown key")
        npz_cache: dict[Path, Any] = {}
        arrays = {}
        try:
            for name in ARRAY_FIELDS:
                if name in doc and doc[name] is not None:
                    arrays[name] = _resolve_array(name, doc[name], base_dir, npz_cache)
        finally:
            for z in npz_cache.values():
                z.close()
        return cls(scheme=doc["scheme"], scenario=doc["scenario"], objective=doc["objective"],
                   history=doc.get("history") or [], solver=doc.get("solver") or {},
                   settings=doc.get("settings") or {}, certificate=doc.get("certificate"),
                   **arrays)


def load_result(path: str | os.PathLike[str]) -> Result:
    """``Result.load(path)``: a result.json file, or a folder holding one."""
    return Result.load(path)


def _scenario_from(value: Any) -> Scenario:
    if isinstance(value, Scenario):
        return value
    if not isinstance(value, Mapping):
        raise ValueError("scenario: expected a dict of scenario parameters")
    expected = Scenario().to_dict()
    for key in expected:
        if key not in value:
            raise ValueError(f"scenario.{key}: missing key")
    if isinstance(value.get("uav"), Mapping):
        for key in expected["uav"]:
            if key not in value["uav"]:
                raise ValueError(f"scenario.uav.{key}: missing key")
    try:
        return Scenario.from_dict(value)
    except ValueError as exc:
        raise ValueError(f"scenario.{exc}") from None


def _json_path(path: Path, *, for_writing: bool) -> Path:
    if path.is_dir() or (for_writing and path.suffix == "" and not path.exists()):
        return path / JSON_NAME
    return path


def _resolve_array(name: str, value: Any, base_dir: str | os.PathLike[str] | None,
                   cache: dict[Path, Any]) -> Any:
    if not isinstance(value, Mapping):
        return value
    if _NPZ_REF not in value or "key" not in value:
        raise ValueError(f"{name}: expected an array or an npz reference")
    base = Path(base_dir or ".").resolve()
    ref = str(value[_NPZ_REF])
    npz = (base / ref).resolve()
    if Path(ref).is_absolute() or not npz.is_relative_to(base):
        raise ValueError(f"{name}: npz reference {ref!r} points outside the result's folder "
                         f"{base}")
    if npz not in cache:
        try:
            cache[npz] = np.load(npz, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{name}: cannot read npz file {npz} ({exc})") from None
    z = cache[npz]
    if value["key"] not in z.files:
        raise ValueError(f"{name}: key {value['key']!r} missing from {npz.name}")
    try:
        return np.asarray(z[value["key"]])
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise ValueError(f"{name}: corrupt array in {npz.name} ({exc})") from None
