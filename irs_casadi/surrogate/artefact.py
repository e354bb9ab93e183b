"""The surrogate artefact on disk (Sec. IV-A, eq. ``neural_network_model``): format,
saving, loading with its consistency checks, and the models folder. No torch here
(training is ``surrogate.training``).

A surrogate is a plain ReLU network u(q) ~ 1/f with q = [t; l_k] (UAV position and
user position, metres) and u the inverse outage-guaranteed gain (SI, 1/(W/W)). One
network is trained per role and outage level; its labels are the exact gains of
``outage.guaranteed_gain`` (``sampling``).

Artefact: ``models/<scenario.label_hash()>/<role>.npz`` (plain arrays, read with
``allow_pickle=False``) and a JSON sidecar ``<role>.json`` (architecture, scaling, valid
input box, label parameters and hash, metrics, training command). The npz holds the
network in scaled coordinates plus the scaling; ``Surrogate.network`` has the scaling
folded in and maps raw q (metres) to u in SI.
"""

from __future__ import annotations

import hashlib
import json
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.system import Scenario

from . import quality
from .folders import (  # noqa: F401 (the folder names stay importable from here)
    MODELS_ENV,
    default_models_dir,
    model_dir_for,
    models_search_path,
    shipped_models_dir,
)
from .network import ReluNetwork, stack_inputs
from .roles import NETWORK_ROLES, check_role
from .sampling import input_box, inv_gain_labels

#: Version of the artefact format written by ``save``.
FORMAT_VERSION = 1
#: Fixed probe points (fractions of the input box) whose exact labels are stored in the
#: sidecar; ``load_for_scenario`` recomputes them to detect changed physics code.
_PROBE_FRACTIONS = np.array([
    [0.5, 0.5, 0.5, 0.5, 0.5, 0.0],
    [0.0, 0.8, 0.0, 0.1, 0.8, 0.0],
    [0.6, 0.3, 0.25, 0.6, 0.3, 0.0],
    [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
    [0.2, 0.9, 1.0, 0.2, 0.9, 0.0],
    [0.34, 0.4, 0.2, 0.36, 0.4, 0.0],
])


@dataclass(frozen=True)
class Surrogate:
    """A loaded surrogate: network (scaling folded in) plus its sidecar.

    Attributes
    ----------
    network : ReluNetwork mapping raw q (B, 6) in metres to u = 1/f in SI.
    input_lo, input_hi : arrays (6,), the valid input box (metres).
    role : the role it was trained for.
    serves : roles whose labels are identical (``serves``), e.g. ("sic", "oma").
    meta : the sidecar dict.
    inv_gain_floor : smallest admissible u (SI): half the smallest training label.
        ``predict_gain`` clips u to it, so a non-positive output (possible outside the
        box) gives a finite, documented gain, never a NaN.
    """

    network: ReluNetwork
    input_lo: np.ndarray
    input_hi: np.ndarray
    role: str
    serves: tuple[str, ...]
    meta: dict[str, Any] = field(repr=False)
    inv_gain_floor: float = 0.0

    @property
    def label_hash(self) -> str:
        """Scenario label hash the network was trained for."""
        return str(self.meta["label_hash"])

    def inputs(self, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
        """q = [t; l_k] (B, 6) from UAV positions (B, 3) and user positions (B, 3) or (3,)."""
        return stack_inputs(t_m, user_m)

    def contains(self, t_m: ArrayLike, user_m: ArrayLike, tol_m: float = 1e-6) -> np.ndarray:
        """Mask (B,): True where q lies in the valid input box (within ``tol_m``)."""
        q = self.inputs(t_m, user_m)
        return np.all((q >= self.input_lo - tol_m) & (q <= self.input_hi + tol_m), axis=1)

    def predict_inv_gain(self, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
        """Network output u ~ 1/f (SI), shape (B,).

        Parameters
        ----------
        t_m : array (B, 3) (or (3,)), UAV positions (m).
        user_m : array (B, 3) or (3,), user positions (m).
        """
        return self.network.forward(self.inputs(t_m, user_m))

    def predict_gain(self, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
        """Gain f = 1 / max(u, inv_gain_floor) (W/W), shape (B,); see ``inv_gain_floor``."""
        u = self.predict_inv_gain(t_m, user_m)
        return 1.0 / np.maximum(u, self.inv_gain_floor)

    def casadi_inv_gain(self, Q: ca.MX) -> ca.MX:
        """u as a matrix-valued CasADi expression: Q (6, B) -> (1, B) (raw metres -> SI).

        No floor is applied: a caller that divides by u must guard its sign.
        """
        if Q.shape[0] != 6:
            raise ValueError(f"Q: expected 6 rows (q = [t; l_k]), got shape {Q.shape}")
        return self.network.casadi_expr(Q)

    def preactivation_bounds(self, lo6: ArrayLike | None = None,
                             hi6: ArrayLike | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
        """Interval bounds of every hidden layer's pre-activations over a box of q.

        Parameters
        ----------
        lo6, hi6 : arrays (6,) or (B, 6) (metres); default the valid input box.

        Returns
        -------
        list of (lower, upper) per hidden layer (``ReluNetwork.interval_bounds``).
        """
        lo = self.input_lo if lo6 is None else np.asarray(lo6, dtype=float)
        hi = self.input_hi if hi6 is None else np.asarray(hi6, dtype=float)
        return self.network.interval_bounds(lo, hi)


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def probe_points(scenario: Scenario) -> np.ndarray:
    """Fixed probe inputs q (6, 6) inside the input box (label-drift detection)."""
    lo, hi = input_box(scenario)
    return lo + _PROBE_FRACTIONS * (hi - lo)


def save(path: str | Path, weights: Sequence[np.ndarray], biases: Sequence[np.ndarray],
         in_offset: ArrayLike, in_scale: ArrayLike, out_offset: float, out_scale: float,
         meta: Mapping[str, Any]) -> Path:
    """Write ``<path>.npz`` (plain arrays) and its sidecar ``<path>.json``.

    Parameters
    ----------
    path : file name, with or without ``.npz``.
    weights, biases : the network in scaled coordinates (layer l: (n_l, n_{l-1}), (n_l,)).
    in_offset, in_scale : arrays (6,), x = (q - in_offset) / in_scale (metres).
    out_offset, out_scale : u = out_scale * net(x) + out_offset (SI).
    meta : sidecar fields (must contain role, serves, label_hash, label_params,
        input_lo, input_hi, inv_gain_floor); format fields are added here.

    Returns
    -------
    Path of the npz file.
    """
    npz = Path(path).with_suffix(".npz")
    npz.parent.mkdir(parents=True, exist_ok=True)
    ReluNetwork(tuple(weights), tuple(biases))     # validates shapes / finiteness
    arrays: dict[str, np.ndarray] = {"n_layers": np.array(len(weights))}
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        arrays[f"weight_{i}"] = np.asarray(w, dtype=float)
        arrays[f"bias_{i}"] = np.asarray(b, dtype=float)
    arrays["in_offset"] = np.asarray(in_offset, dtype=float)
    arrays["in_scale"] = np.asarray(in_scale, dtype=float)
    arrays["out_offset"] = np.array(float(out_offset))
    arrays["out_scale"] = np.array(float(out_scale))
    np.savez(npz, **arrays)
    side = dict(meta)
    side.update({
        "format_version": FORMAT_VERSION,
        "npz_file": npz.name,
        "npz_sha256": _file_sha256(npz),
        "architecture": {"inputs": int(np.asarray(weights[0]).shape[1]),
                         "hidden": [int(np.asarray(w).shape[0]) for w in weights[:-1]],
                         "outputs": 1, "activation": "relu",
                         "input": "q = [t_m; user_m] (metres)", "output": "u = 1/f (SI)"},
        "scaling": {"in_offset": np.asarray(in_offset, dtype=float).tolist(),
                    "in_scale": np.asarray(in_scale, dtype=float).tolist(),
                    "out_offset": float(out_offset), "out_scale": float(out_scale),
                    "formula": "u = out_scale * net((q - in_offset) / in_scale) + out_offset"},
    })
    npz.with_suffix(".json").write_text(json.dumps(side, indent=2, sort_keys=True) + "\n")
    return npz


_REQUIRED_META = ("role", "serves", "label_hash", "label_params", "input_lo", "input_hi",
                  "inv_gain_floor", "npz_sha256")


def load(path: str | Path) -> Surrogate:
    """Load a surrogate from ``<role>.npz`` (or its ``.json``) and the sidecar next to it.

    Raises
    ------
    ValueError (one line) for a missing, corrupted or inconsistent file.
    """
    p = Path(path)
    npz = p.with_suffix(".npz")
    side = p.with_suffix(".json")
    if not npz.is_file():
        raise ValueError(f"{npz}: surrogate model file not found")
    if not side.is_file():
        raise ValueError(f"{side}: sidecar of the surrogate model not found")
    try:
        meta = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{side}: corrupted sidecar ({type(exc).__name__}: {exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{side}: corrupted sidecar (not a JSON object)")
    missing = [k for k in _REQUIRED_META if k not in meta]
    if missing:
        raise ValueError(f"{side}: sidecar lacks field {missing[0]!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{side}: format_version {meta.get('format_version')!r} "
                         f"(this code reads {FORMAT_VERSION})")
    sha = _file_sha256(npz)
    if sha != meta["npz_sha256"]:
        raise ValueError(f"{npz}: corrupted or replaced model file (sha256 does not match "
                         "its sidecar)")
    try:
        with np.load(npz, allow_pickle=False) as data:
            n_layers = int(data["n_layers"])
            ws = tuple(np.array(data[f"weight_{i}"], dtype=float) for i in range(n_layers))
            bs = tuple(np.array(data[f"bias_{i}"], dtype=float) for i in range(n_layers))
            in_offset = np.array(data["in_offset"], dtype=float)
            in_scale = np.array(data["in_scale"], dtype=float)
            out_offset = float(data["out_offset"])
            out_scale = float(data["out_scale"])
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile, EOFError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"{npz}: corrupted model file ({msg})") from None
    try:
        raw = ReluNetwork(ws, bs)
    except ValueError as exc:
        raise ValueError(f"{npz}: invalid network ({exc})") from None
    if in_offset.shape != (raw.n_inputs,) or in_scale.shape != (raw.n_inputs,) \
            or not np.all(in_scale > 0) or not out_scale > 0 \
            or not np.all(np.isfinite([*in_offset, *in_scale, out_offset, out_scale])):
        raise ValueError(f"{npz}: invalid input/output scaling (non-finite or "
                         f"non-positive scale)")
    role = str(meta["role"])
    srv = tuple(str(r) for r in meta["serves"])
    if role not in NETWORK_ROLES or role not in srv or any(r not in NETWORK_ROLES for r in srv):
        raise ValueError(f"{side}: invalid role {role!r} / serves {list(srv)}")
    lo = np.asarray(meta["input_lo"], dtype=float)
    hi = np.asarray(meta["input_hi"], dtype=float)
    if lo.shape != (raw.n_inputs,) or hi.shape != lo.shape or np.any(lo > hi):
        raise ValueError(f"{side}: invalid input box")
    floor = meta["inv_gain_floor"]
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) \
            or not np.isfinite(floor) or floor < 0:
        raise ValueError(f"{side}: invalid inv_gain_floor {floor!r} (expected a finite "
                         f"number >= 0)")
    return Surrogate(network=raw.with_affine_io(in_offset, in_scale, out_offset, out_scale),
                     input_lo=lo, input_hi=hi, role=role, serves=srv, meta=meta,
                     inv_gain_floor=float(meta["inv_gain_floor"]))


def _candidates(directory: Path) -> list[Path]:
    return sorted(directory.glob("*.json")) if directory.is_dir() else []


def _find_file(directory: Path, role: str) -> Path | None:
    """The sidecar in ``directory`` that serves ``role`` (file named after the role first)."""
    own = directory / f"{role}.json"
    if own.is_file():
        return own
    for side in _candidates(directory):
        try:
            meta = json.loads(side.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(meta, dict) and role in meta.get("serves", ()):
            return side
    return None


def load_for_scenario(scenario: Scenario, role: str, models_dir: str | Path | None = None,
                      allow_mismatch: bool = False) -> Surrogate:
    """Load the network that serves ``role`` for ``scenario``.

    Looks in ``<folder>/<scenario.label_hash()>/`` (or the folder itself, which may hold
    the model files directly) for each folder of ``folders.models_search_path``:
    ``models_dir`` or ``$IRS_CASADI_MODELS`` alone, else the user folder, then the
    shipped models. The sidecar's label hash must equal the scenario's, and the exact
    labels at the sidecar's probe points must still equal the stored ones (the physics
    code has not changed since training). ``allow_mismatch=True`` turns both checks
    into warnings (e.g. to reuse eps = 0.01 networks for another outage level). A
    broken model (``quality.problem``: output not positive at the probe points, no
    measured error, an error above the training target or 10 x the shipped models')
    is always refused.

    Raises
    ------
    ValueError (one line, naming the file): no model found, hash mismatch, stale
    labels, bad file, broken model.
    """
    check_role(role)
    if scenario.perfect_csi:
        raise ValueError("perfect_csi: perfect-CSI gains are analytic; there is no surrogate "
                         "(solve with the exact gains: --gain exact; gain=\"exact\")")
    want = scenario.label_hash()
    side, root = _search(models_search_path(models_dir), want, role)
    if side is None:
        have = sorted(d.name for d in root.iterdir() if d.is_dir()) if root.is_dir() else []
        raise ValueError(f"{root / want}: no surrogate serving role {role!r} for scenario hash "
                         f"{want} (have: {', '.join(have) or 'none'}); train one with "
                         f"'python -m irs_casadi.train --role {role} ...', or solve with "
                         f"the exact gains (--gain exact; gain=\"exact\")")
    sur = load(side)
    problems = []
    if sur.label_hash != want:
        problems.append(f"{side}: trained for scenario hash {sur.label_hash}, scenario in use "
                        f"has {want}")
    elif role not in sur.serves:
        problems.append(f"{side}: serves {list(sur.serves)}, not {role!r}")
    else:
        try:
            stale = _stale_labels(scenario, sur)
        except (KeyError, TypeError, ValueError, IndexError):
            raise ValueError(f"{side}: invalid probe (expected q_m, a list of 6-vectors, and "
                             f"u, one positive label per point)") from None
        if stale:
            problems.append(f"{side}: {stale}")
    if problems:
        if not allow_mismatch:
            raise ValueError(problems[0] + " (retrain, or pass allow_mismatch=True)")
        warnings.warn(problems[0] + " (allow_mismatch=True)", stacklevel=2)
    broken = unfit_reason(sur)
    if broken:
        raise ValueError(f"{side}: broken model refused: {broken} (retrain or remove it, or "
                         f"solve with --gain exact)")
    return sur


def unfit_reason(sur: Surrogate) -> str:
    """Why ``sur`` must not drive the solver ("" when it may): ``quality.problem`` at the
    probe points of its own input box."""
    probe_q = sur.input_lo + _PROBE_FRACTIONS * (sur.input_hi - sur.input_lo)
    return quality.problem(sur.network, sur.meta, probe_q)


def _search(roots: Sequence[Path], want: str, role: str) -> tuple[Path | None, Path]:
    """(the first sidecar serving ``role`` in ``<root>/<want>`` or ``<root>`` over
    ``roots``, or None; the last root searched)."""
    for root in roots:
        for directory in (root / want, root):
            side = _find_file(directory, role)
            if side is not None:
                return side, root
    return None, roots[-1]


def _stale_labels(scenario: Scenario, sur: Surrogate) -> str:
    """Empty string if the stored probe labels match the current physics code."""
    probe = sur.meta.get("probe")
    if not probe:
        return ""
    q = np.asarray(probe["q_m"], dtype=float)
    stored = np.asarray(probe["u"], dtype=float)
    now = inv_gain_labels(scenario, q[:, :3], q[:, 3:], sur.role)
    rel = np.max(np.abs(now - stored) / stored)
    if rel > 1e-9:
        return (f"exact labels changed since training (max relative change {rel:.2e} at the "
                "probe points: the physics code changed)")
    return ""
