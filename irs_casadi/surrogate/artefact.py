"""Outage-guaranteed gain surrogates (Sec. IV-A, eq. ``neural_network_model``): data
generation, artefact format and loading. No torch here (training is ``irs_casadi.train``).

A surrogate is a plain ReLU network u(q) ~ 1/f with q = [t; l_k] (UAV position and
user position, metres) and u the inverse outage-guaranteed gain (SI, 1/(W/W)). One
network is trained per role and outage level; its labels are the exact gains of
``outage.guaranteed_gain``.

Sampling scheme (``SamplingSettings``), one mixture of four components:

- ``uniform``: UAV uniform in the trajectory box [tmin, tmax], user uniform in the
  service area [tmin_x, tmax_x] x [tmin_y, tmax_y] at ground level (z = 0);
- ``near_user``: user uniform, UAV horizontally within ``near_user_radius_m`` of it
  (offset r = R U^p, denser at the user for p > 0.5; clipped to the box), altitude
  z = zmin + (zmax - zmin) U^p' (p' = 1: uniform; larger: denser at the box floor):
  the region where the gain is large, where the optimizer flies when it serves a
  user, and where the bowl-shaped minimum of 1/f is hardest to fit;
- ``near_irs_user``: user within ``near_irs_radius_m`` of the IRS's ground point (where
  the reflected link matters: d_RG is small), UAV uniform;
- ``near_irs_uav``: user within ``near_irs_radius_m`` of the IRS's ground point and the
  UAV within ``near_irs_radius_m`` of the IRS horizontally.

Artefact: ``models/<scenario.label_hash()>/<role>.npz`` (plain arrays, read with
``allow_pickle=False``) and a JSON sidecar ``<role>.json`` (architecture, scaling, valid
input box, label parameters and hash, metrics, training command). The npz holds the
network in scaled coordinates plus the scaling; ``Surrogate.network`` has the scaling
folded in and maps raw q (metres) to u in SI.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import os
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.system import Scenario, outage

from .network import ReluNetwork, stack_inputs

#: Roles that have a network (``"pcsi"`` is analytic).
NETWORK_ROLES = ("sic", "nsic", "oma")
#: Version of the artefact format written by ``save``.
FORMAT_VERSION = 1
#: Environment variable that overrides the default models folder.
MODELS_ENV = "IRS_CASADI_MODELS"
#: Acceptance target for the NMSE on 1/f (held-out and fresh samples).
NMSE_TARGET = 0.002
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


# ---------------------------------------------------------------------- roles
def serves(scenario: Scenario, role: str) -> tuple[str, ...]:
    """Roles whose labels are identical to those of ``role`` in this scenario.

    "sic" and "oma" share the distribution (IRS aligned to the user) and differ only in
    the outage level; without the IRS all three roles share it. Roles with the same
    distribution and the same eps have identical labels, so one network serves them.

    Returns
    -------
    tuple of roles in ``NETWORK_ROLES`` order, always containing ``role``.
    """
    _check_role(role)

    def family(r: str) -> str:
        if not scenario.use_irs:
            return "direct"
        return "nsic" if r == "nsic" else "aligned"

    return tuple(r for r in NETWORK_ROLES
                 if family(r) == family(role) and scenario.eps(r) == scenario.eps(role))


def roles_to_train(scenario: Scenario) -> tuple[str, ...]:
    """The minimal list of roles whose networks serve every role of ``NETWORK_ROLES``."""
    out: list[str] = []
    covered: set[str] = set()
    for r in NETWORK_ROLES:
        if r not in covered:
            out.append(r)
            covered.update(serves(scenario, r))
    return tuple(out)


def _check_role(role: str) -> None:
    if role not in NETWORK_ROLES:
        raise ValueError(f"role: must be one of {NETWORK_ROLES} (pcsi is analytic), got {role!r}")


# ---------------------------------------------------------------------- data
@dataclass(frozen=True)
class SamplingSettings:
    """Mixture weights and radii of the training-data sampler (see module docstring).

    Attributes
    ----------
    frac_uniform, frac_near_user, frac_near_irs_user, frac_near_irs_uav : mixture
        weights (>= 0, normalized by their sum, which must be > 0).
    near_user_radius_m : horizontal radius of the near-user disc (m, > 0).
    near_irs_radius_m : horizontal radius of the near-IRS discs (m, > 0).
    near_user_radial_power : near-user horizontal offset r = R U^p with U uniform in
        [0, 1] (p = 0.5: uniform on the disc; p = 1: uniform in r, denser at the user).
    near_user_altitude_power : near-user altitude z = zmin + (zmax - zmin) U^p
        (p = 1 uniform; p = 2 denser near the lowest altitude, the box floor, where the
        gain is largest and the function curves most).
    """

    frac_uniform: float = 0.4
    frac_near_user: float = 0.35
    frac_near_irs_user: float = 0.15
    frac_near_irs_uav: float = 0.10
    near_user_radius_m: float = 150.0
    near_irs_radius_m: float = 120.0
    near_user_radial_power: float = 0.75
    near_user_altitude_power: float = 1.0

    def __post_init__(self) -> None:
        for name in ("frac_uniform", "frac_near_user", "frac_near_irs_user", "frac_near_irs_uav"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")
        if self.fractions.sum() <= 0:
            raise ValueError("frac_uniform: the mixture weights must not all be zero")
        for name in ("near_user_radius_m", "near_irs_radius_m", "near_user_radial_power",
                     "near_user_altitude_power"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")

    @property
    def fractions(self) -> np.ndarray:
        """The four mixture weights as an array (4,) (not normalized)."""
        return np.array([self.frac_uniform, self.frac_near_user,
                         self.frac_near_irs_user, self.frac_near_irs_uav], dtype=float)

    def to_dict(self) -> dict[str, float]:
        """Plain dict for the sidecar."""
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


UNIFORM = SamplingSettings(frac_uniform=1.0, frac_near_user=0.0, frac_near_irs_user=0.0,
                           frac_near_irs_uav=0.0)


def input_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Valid input box of q = [t; l_k]: trajectory box x service area x {z = 0}.

    Returns
    -------
    (lo, hi): arrays (6,), metres.
    """
    lo = np.concatenate([scenario.tmin, [scenario.tmin[0], scenario.tmin[1], 0.0]])
    hi = np.concatenate([scenario.tmax, [scenario.tmax[0], scenario.tmax[1], 0.0]])
    return lo, hi


def _disc(rng: np.random.Generator, centre_xy: np.ndarray, radius_m: float,
          radial_power: float = 0.5) -> np.ndarray:
    """Points on discs around ``centre_xy`` (n, 2), r = R U^p (p = 0.5: uniform)."""
    n = centre_xy.shape[0]
    r = radius_m * rng.uniform(0.0, 1.0, n) ** radial_power
    a = rng.uniform(0.0, 2.0 * np.pi, n)
    return centre_xy + np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def sample_inputs(scenario: Scenario, n: int, rng: np.random.Generator,
                  settings: SamplingSettings | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Draw UAV and user positions from the sampling mixture (vectorized).

    Parameters
    ----------
    scenario : defines the trajectory box, service area and IRS position.
    n : number of samples (>= 1).
    rng : the only source of randomness.
    settings : mixture (default ``SamplingSettings()``).

    Returns
    -------
    (t_m, user_m): arrays (n, 3) and (n, 3), metres, inside ``input_box``.
    """
    if int(n) < 1:
        raise ValueError(f"n: need at least one sample, got {n!r}")
    n = int(n)
    settings = SamplingSettings() if settings is None else settings
    lo, hi = input_box(scenario)
    t = rng.uniform(lo[:3], hi[:3], (n, 3))
    user = np.zeros((n, 3))
    user[:, :2] = rng.uniform(lo[3:5], hi[3:5], (n, 2))
    p = settings.fractions / settings.fractions.sum()
    kind = rng.choice(4, size=n, p=p)
    irs_xy = np.broadcast_to(scenario.irs[:2], (n, 2))
    # users near the IRS (components 2 and 3)
    near_irs = kind >= 2
    user[near_irs, :2] = _disc(rng, irs_xy[near_irs], settings.near_irs_radius_m)
    # UAV near the user (component 1) or near the IRS (component 3)
    m1 = kind == 1
    t[m1, :2] = _disc(rng, user[m1, :2], settings.near_user_radius_m,
                      settings.near_user_radial_power)
    t[m1, 2] = lo[2] + (hi[2] - lo[2]) * rng.uniform(0.0, 1.0, int(m1.sum())) \
        ** settings.near_user_altitude_power
    m3 = kind == 3
    t[m3, :2] = _disc(rng, irs_xy[m3], settings.near_irs_radius_m)
    t[:, :2] = np.clip(t[:, :2], lo[:2], hi[:2])
    user[:, :2] = np.clip(user[:, :2], lo[3:5], hi[3:5])
    return t, user


def inv_gain_labels(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike,
                    role: str) -> np.ndarray:
    """Exact labels u = 1/f of ``outage.guaranteed_gain``.

    Parameters
    ----------
    t_m : array (B, 3), UAV positions (m).
    user_m : array (B, 3) or (3,), user positions (m).
    role : "sic", "nsic" or "oma".

    Returns
    -------
    array (B,), u in 1/(W/W).
    """
    _check_role(role)
    if scenario.perfect_csi:
        raise ValueError("perfect_csi: perfect-CSI gains are analytic; no surrogate is trained")
    f = outage.guaranteed_gain(scenario, t_m, np.asarray(user_m, dtype=float), role)
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"role: exact gains of {role!r} are not all positive and finite")
    return 1.0 / f


def generate_dataset(scenario: Scenario, role: str, n: int, rng: np.random.Generator,
                     settings: SamplingSettings | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and labels for training or testing.

    Returns
    -------
    (q, u): q of shape (n, 6) = [t; l_k] in metres, u of shape (n,) = 1/f in SI.
    """
    t, user = sample_inputs(scenario, n, rng, settings)
    return stack_inputs(t, user), inv_gain_labels(scenario, t, user, role)


def accuracy(predicted: ArrayLike, exact: ArrayLike) -> dict[str, float]:
    """Accuracy metrics of predicted u against exact u (both (B,)).

    Returns
    -------
    dict with ``nmse`` = mean((p - y)^2) / mean(y^2), ``max_rel_err`` = max |p - y| / y,
    ``p99_rel_err``, ``median_rel_err`` and ``argmax_rel_err`` (index of the worst point).
    """
    p = np.asarray(predicted, dtype=float)
    y = np.asarray(exact, dtype=float)
    rel = np.abs(p - y) / y
    return {
        "nmse": float(np.mean((p - y) ** 2) / np.mean(y * y)),
        "max_rel_err": float(rel.max()),
        "p99_rel_err": float(np.quantile(rel, 0.99)),
        "median_rel_err": float(np.median(rel)),
        "argmax_rel_err": int(np.argmax(rel)),
    }


# ---------------------------------------------------------------------- artefact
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


def default_models_dir() -> Path:
    """The models folder: ``$IRS_CASADI_MODELS``, else ``shipped_models_dir()``."""
    env = os.environ.get(MODELS_ENV)
    if env:
        return Path(env)
    return shipped_models_dir()


def shipped_models_dir() -> Path:
    """The networks that ship with the package.

    An installed package (``pip install .``) carries them as package data
    ``irs_casadi/models/``, found through ``importlib.resources``; a source checkout
    (editable install) reads the repository's top-level ``models/`` folder, which is
    what the wheel maps into the package (``pyproject.toml``, ``package-dir``).
    """
    packaged = importlib.resources.files("irs_casadi").joinpath("models")
    if isinstance(packaged, Path) and packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "models"


def model_dir_for(scenario: Scenario, models_dir: str | Path | None = None) -> Path:
    """``<models_dir>/<scenario.label_hash()>``."""
    root = default_models_dir() if models_dir is None else Path(models_dir)
    return root / scenario.label_hash()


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
            or not np.all(in_scale > 0) or not out_scale > 0:
        raise ValueError(f"{npz}: invalid input/output scaling")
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

    Looks in ``<models_dir>/<scenario.label_hash()>/`` (default models folder:
    ``default_models_dir()``); ``models_dir`` may also be a folder that holds the model
    files directly. The sidecar's label hash must equal the scenario's, and the exact
    labels at the sidecar's probe points must still equal the stored ones (the physics
    code has not changed since training). ``allow_mismatch=True`` turns both checks
    into warnings (e.g. to reuse eps = 0.01 networks for another outage level).

    Raises
    ------
    ValueError (one line): no model found, hash mismatch, stale labels, bad file.
    """
    _check_role(role)
    if scenario.perfect_csi:
        raise ValueError("perfect_csi: perfect-CSI gains are analytic; there is no surrogate")
    root = default_models_dir() if models_dir is None else Path(models_dir)
    want = scenario.label_hash()
    side = None
    for directory in (root / want, root):
        side = _find_file(directory, role)
        if side is not None:
            break
    if side is None:
        have = sorted(d.name for d in root.iterdir() if d.is_dir()) if root.is_dir() else []
        raise ValueError(f"{root / want}: no surrogate serving role {role!r} for scenario hash "
                         f"{want} (have: {', '.join(have) or 'none'}); train one with "
                         f"'python -m irs_casadi.train --role {role} ...'")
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
    return sur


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
