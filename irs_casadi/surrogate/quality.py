"""Whether a loaded surrogate is fit to drive the solver (``load_for_scenario`` refuses
one that is not, before any solve). No torch here.

A model is refused when its output u = 1/f is not finite and positive at its probe
points, when its sidecar reports no measured error, or when that error (the largest
NMSE and the largest relative error of the sidecar's evaluation sets) is above the
training target ``NMSE_TARGET`` or more than ``REFERENCE_FACTOR`` times the largest
error of the shipped models (read from their sidecars). Non-finite weights are refused
by ``load`` itself.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .folders import shipped_models_dir
from .metrics import NMSE_TARGET
from .network import ReluNetwork

#: A model whose measured error exceeds this many times the shipped models' is refused.
REFERENCE_FACTOR = 10.0
_SETS = ("fresh", "fresh_uniform", "holdout")


def sidecar_errors(meta: Mapping[str, Any]) -> tuple[float, float] | None:
    """(NMSE, max relative error) a sidecar reports: the largest of ``test_nmse`` /
    ``max_rel_err`` and of its ``metrics`` sets; None when it reports neither, NaN for a
    value that is not a finite number >= 0."""
    entries = [meta] if "test_nmse" in meta or "max_rel_err" in meta else []
    metrics = meta.get("metrics")
    if isinstance(metrics, Mapping):
        entries += [metrics[s] for s in _SETS if isinstance(metrics.get(s), Mapping)]
    found = [(_number(e.get("test_nmse" if e is meta else "nmse")),
              _number(e.get("max_rel_err"))) for e in entries]
    if not found:
        return None
    return _worst([f[0] for f in found]), _worst([f[1] for f in found])


def _worst(values: list[float]) -> float:
    return math.nan if any(math.isnan(v) for v in values) else max(values)


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < 0:
        return math.nan
    return float(value)


@functools.lru_cache(maxsize=4)
def _reference(root: str) -> tuple[float, float] | None:
    errors = []
    for side in sorted(Path(root).glob("*/*.json")):
        try:
            meta = json.loads(side.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        err = sidecar_errors(meta) if isinstance(meta, dict) else None
        if err is not None and not any(math.isnan(e) for e in err):
            errors.append(err)
    if not errors:
        return None
    return (max(e[0] for e in errors), max(e[1] for e in errors))


def shipped_errors() -> tuple[float, float] | None:
    """The largest (NMSE, max relative error) of the shipped models' sidecars (None if
    no shipped model reports one)."""
    return _reference(str(shipped_models_dir()))


def problem(network: ReluNetwork, meta: Mapping[str, Any], probe_q_m: np.ndarray) -> str:
    """Why a model must not drive the solver, or "" when it may.

    Parameters
    ----------
    network : the model's network (raw q in metres -> u in SI).
    meta : its sidecar.
    probe_q_m : array (P, 6), inputs inside its valid box (metres).
    """
    u = network.forward(probe_q_m)
    if not np.all(np.isfinite(u) & (u > 0)):
        bad = int(np.flatnonzero(~(np.isfinite(u) & (u > 0)))[0])
        return (f"output u = {u[bad]:.3g} at probe point q = {probe_q_m[bad].tolist()} m "
                "is not a positive inverse gain")
    err = sidecar_errors(meta)
    if err is None:
        return "the sidecar reports no measured error (test_nmse, max_rel_err)"
    nmse, rel = err
    if math.isnan(nmse) or math.isnan(rel):
        return "the sidecar's measured error (test_nmse, max_rel_err) is not a number >= 0"
    if nmse > NMSE_TARGET:
        return f"measured NMSE {nmse:.3g} is above the training target {NMSE_TARGET:g}"
    ref = shipped_errors()
    if ref is not None:
        for name, value, shipped in (("NMSE", nmse, ref[0]), ("max rel. error", rel, ref[1])):
            if value > REFERENCE_FACTOR * shipped:
                return (f"measured {name} {value:.3g} is more than {REFERENCE_FACTOR:g} x "
                        f"the shipped models' {shipped:.3g}")
    return ""
