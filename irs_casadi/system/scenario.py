"""System parameters of the paper (Tables I and II) as a frozen, validated dataclass.

``Scenario()`` is the paper's default setting (K = 3 users of Table II, T = 50 s,
N = 500, M_R = 10 x 10, R_min = 3 bit/s/Hz). Names carry their units; values in dB
are converted to linear SI by properties (``beta0``, ``noise_w``, ...).

Scenarios load from and save to TOML (``Scenario.from_toml`` / ``to_toml``), accept
overrides (``replace(N=200)``, ``with_overrides(["N=200", "users_m=[[0,0,0]]"])``)
and raise ``ValueError`` naming the offending field on any invalid value. ``preset``
builds the paper's named scenarios (``presets``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi.common import units
from irs_casadi.common import vocabulary as vocab

from .field_checks import (
    Vec3,
    has_bool,
    in_range,
    positive,
    probability,
    reject_unknown,
    show,
    vec3,
)
from .presets import CALIBRATED_BANDWIDTH_HZ, PRESETS, paper_users_k
from .toml_io import dumps_toml, parse_value, read_toml
from .uav import UavParams

FLIGHT_MODELS = ("paper", "full")
#: Physically sensible ranges of the dB/dBm fields (beyond them the linear values
#: overflow or the solvers lose all precision); (low, high), inclusive.
DB_RANGES: dict[str, tuple[float, float]] = {
    "beta0_db": (-200.0, 0.0), "kappa_rg_db": (-40.0, 40.0), "a1_db": (-40.0, 40.0),
    "a2_db": (-40.0, 10.0), "noise_dbm": (-250.0, 0.0), "p_peak_dbm": (-60.0, 60.0),
}
IRS_VARIANCE_MODELS = ("m", "m2")
NSIC_MEAN_MODELS = ("worst", "paper")


# ---------------------------------------------------------------------- field checks
def _users(value: Any) -> np.ndarray:
    """User positions (K, 3), K >= 1, finite."""
    if has_bool(value):
        raise ValueError(f"users_m: expected a list of [x, y, z], got {show(value)}")
    try:
        users = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"users_m: expected a list of [x, y, z], got {show(value)}") from exc
    if users.ndim != 2 or users.shape[1] != 3 or users.shape[0] < 1:
        raise ValueError(f"users_m: expected a K x 3 list with K >= 1, got shape {users.shape}")
    if not np.all(np.isfinite(users)):
        raise ValueError("users_m: positions must be finite")
    return users


def _irs_elements(name: str, value: Any) -> tuple[int, int]:
    """Two integer element counts (M_Rx, M_Ry), each >= 1."""
    try:
        if has_bool(value) or isinstance(value, str):
            raise ValueError
        mx, my = (int(v) for v in value)
        if any(float(v) != int(v) for v in value):
            raise ValueError
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name}: expected two integers, got {show(value)}") from exc
    if mx < 1 or my < 1:
        raise ValueError(f"{name}: both counts must be >= 1, got {show(value)}")
    return (mx, my)


def _rmin(value: Any, n_users: int) -> float | tuple[float, ...]:
    """R_min >= 0: one number, or one per user."""
    if isinstance(value, str):
        raise ValueError(f"rmin_bps_hz: expected a number or one per user, got {value!r}")
    if isinstance(value, (list, tuple, np.ndarray)):
        rr = tuple(positive("rmin_bps_hz", v, allow_zero=True) for v in value)
        if len(rr) != n_users:
            raise ValueError(
                f"rmin_bps_hz: expected one value per user ({n_users}), got {len(rr)}")
        return rr
    return positive("rmin_bps_hz", value, allow_zero=True)


def _slots(value: Any) -> int:
    """The number of slots N >= 2 (an integral float is accepted)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        if not (isinstance(value, (float, np.floating)) and math.isfinite(value)
                and float(value).is_integer()):
            raise ValueError(f"N: expected an integer, got {show(value)}")
    n = int(value)
    if n < 2:
        raise ValueError(f"N: must be >= 2, got {n}")
    return n


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected true or false, got {value!r}")
    return bool(value)


def _choice(allowed: tuple[str, ...]) -> Any:
    def check(name: str, value: Any) -> Any:
        if value not in allowed:
            raise ValueError(f"{name}: must be one of {allowed}, got {show(value)}")
        return value
    return check


def _db_range(lo: float, hi: float) -> Any:
    return lambda name, value: in_range(name, value, lo, hi)


#: (field, check) in the order they are checked, before the rates and the slots
_FIELD_CHECKS = (
    *((name, vec3) for name in ("irs_m", "t0_m", "tF_m", "tmin_m", "tmax_m")),
    ("irs_elements", _irs_elements),
    *((name, positive) for name in ("irs_spacing_m", "wavelength_m", "alpha_ag", "alpha_ar",
                                    "alpha_rg", "bandwidth_hz", "T_s", "vmax_mps",
                                    "amax_mps2")),
    *((name, _db_range(lo, hi)) for name, (lo, hi) in DB_RANGES.items()),
    *((name, probability) for name in ("eps_sic", "eps_nsic", "eps_oma")),
)
#: (field, check) of the system variants and model switches, after the placement
_SWITCH_CHECKS = (
    ("use_irs", _flag), ("perfect_csi", _flag),
    ("flight_model", _choice(FLIGHT_MODELS)), ("irs_variance", _choice(IRS_VARIANCE_MODELS)),
    ("nsic_mean", _choice(NSIC_MEAN_MODELS)),
)


def _check_placement(s: Scenario, users: np.ndarray) -> None:
    """The flight box, start and end inside it, users in the service area below it, the
    IRS above the ground and apart from every user."""
    lo, hi = np.asarray(s.tmin_m), np.asarray(s.tmax_m)
    for i, axis in enumerate("xyz"):
        if not lo[i] < hi[i]:
            raise ValueError(f"tmin_m: tmin_m[{axis}] = {lo[i]} must be < "
                             f"tmax_m[{axis}] = {hi[i]}")
    for name in ("t0_m", "tF_m"):
        p = np.asarray(getattr(s, name))
        if np.any(p < lo) or np.any(p > hi):
            raise ValueError(f"{name}: {getattr(s, name)} lies outside the box "
                             f"tmin_m={s.tmin_m}, tmax_m={s.tmax_m}")
    for k, u in enumerate(users):
        if u[0] < lo[0] or u[0] > hi[0] or u[1] < lo[1] or u[1] > hi[1]:
            raise ValueError(f"users_m: user {k} at {show(u)} lies outside the service area "
                             f"x in [{lo[0]}, {hi[0]}], y in [{lo[1]}, {hi[1]}]")
        if u[2] < 0 or u[2] >= lo[2]:
            raise ValueError(f"users_m: user {k} height {u[2]} must be in [0, tmin_m[z])")
    if s.irs_m[2] <= 0:
        raise ValueError(f"irs_m: IRS height must be > 0, got {s.irs_m[2]}")
    for k, u in enumerate(users):
        if np.array_equal(u, np.asarray(s.irs_m)):
            raise ValueError(f"irs_m: coincides with user {k} at {show(u)}")


@dataclass(frozen=True)
class Scenario:
    """All parameters of one problem instance (defaults: the paper's Table II).

    Positions are in metres as (x, y, z); GU indices are 0-based in code.
    ``noise_dbm`` is the noise power spectral density in dBm/Hz and the noise power
    is ``noise_dbm + 10 log10(bandwidth_hz)`` (PAPER-NOTES 13: the paper's literal
    reading is ``bandwidth_hz = 1``).

    Not here: the iteration caps I_1,max and I_2,max of Table II (solver settings) and
    kappa_min, kappa_max (derived from A_1, A_2: properties ``kappa_min``, ``kappa_max``).
    """

    def __new__(cls, *args: Any, **kwargs: Any) -> Scenario:
        reject_unknown(cls, kwargs)
        return super().__new__(cls)

    # --- users and IRS (Table II) ---
    users_m: tuple[Vec3, ...] = ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0), (100.0, 450.0, 0.0))
    irs_m: Vec3 = (0.0, 400.0, 30.0)
    irs_elements: tuple[int, int] = (10, 10)
    irs_spacing_m: float = 0.05
    wavelength_m: float = 0.1
    # --- channel ---
    beta0_db: float = -50.0
    alpha_ag: float = 3.6
    alpha_ar: float = 2.0
    alpha_rg: float = 3.6
    kappa_rg_db: float = 2.0
    a1_db: float = 0.0
    a2_db: float = 6.43
    noise_dbm: float = -160.0
    bandwidth_hz: float = 1.0
    # --- communication ---
    p_peak_dbm: float = 36.0
    eps_sic: float = 0.01
    eps_nsic: float = 0.01
    eps_oma: float = 0.01
    rmin_bps_hz: float | tuple[float, ...] = 3.0
    # --- time and flight region ---
    T_s: float = 50.0
    N: int = 500
    vmax_mps: float = 30.0
    amax_mps2: float = 4.0
    t0_m: Vec3 = (0.0, 0.0, 150.0)
    tF_m: Vec3 = (500.0, 500.0, 150.0)  # noqa: N815 - the paper's t_F
    tmin_m: Vec3 = (0.0, 0.0, 100.0)
    tmax_m: Vec3 = (500.0, 500.0, 300.0)
    # --- system variants ---
    use_irs: bool = True
    perfect_csi: bool = False
    # --- model switches (PAPER-NOTES; physically correct defaults) ---
    flight_model: str = "paper"
    irs_variance: str = "m"
    nsic_mean: str = "worst"
    # --- UAV (Table I) ---
    uav: UavParams = field(default_factory=UavParams)

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        set_ = object.__setattr__
        users = _users(self.users_m)
        set_(self, "users_m", tuple(tuple(float(c) for c in row) for row in users))
        for name, check in _FIELD_CHECKS:
            set_(self, name, check(name, getattr(self, name)))
        set_(self, "rmin_bps_hz", _rmin(self.rmin_bps_hz, users.shape[0]))
        set_(self, "N", _slots(self.N))
        _check_placement(self, users)
        for name, check in _SWITCH_CHECKS:
            set_(self, name, check(name, getattr(self, name)))
        if isinstance(self.uav, Mapping):
            set_(self, "uav", _build(UavParams, self.uav, prefix="uav."))
        elif not isinstance(self.uav, UavParams):
            raise ValueError(f"uav: expected a table of UAV parameters, got {self.uav!r}")

    # ------------------------------------------------------------------ derived values
    @property
    def K(self) -> int:
        """Number of ground users."""
        return len(self.users_m)

    @property
    def users(self) -> np.ndarray:
        """User positions, shape (K, 3), metres."""
        return np.asarray(self.users_m, dtype=float)

    @property
    def irs(self) -> np.ndarray:
        """IRS position l_R, shape (3,), metres."""
        return np.asarray(self.irs_m, dtype=float)

    @property
    def M(self) -> int:
        """Number of IRS elements M_R = M_Rx * M_Ry."""
        return self.irs_elements[0] * self.irs_elements[1]

    @property
    def tau_s(self) -> float:
        """Slot duration tau = T / N (s)."""
        return self.T_s / self.N

    @property
    def beta0(self) -> float:
        """Reference channel power gain beta_0 (linear)."""
        return float(units.db_to_lin(self.beta0_db))

    @property
    def kappa_rg(self) -> float:
        """Rician factor of the IRS-GU link (linear)."""
        return float(units.db_to_lin(self.kappa_rg_db))

    @property
    def a1(self) -> float:
        """A_1 of the altitude-dependent Rician factor (linear) = kappa_min."""
        return float(units.db_to_lin(self.a1_db))

    @property
    def a2(self) -> float:
        """A_2 of the altitude-dependent Rician factor (linear, per radian)."""
        return float(units.db_to_lin(self.a2_db))

    @property
    def kappa_min(self) -> float:
        """Smallest Rician factor of the UAV-GU link, A_1 (linear; 0 dB in Table II)."""
        return self.a1

    @property
    def kappa_max(self) -> float:
        """Largest Rician factor of the UAV-GU link, A_1 exp(A_2 pi/2) (linear; ~30 dB)."""
        return self.a1 * math.exp(self.a2 * math.pi / 2.0)

    @property
    def noise_w(self) -> float:
        """Noise power sigma^2 (W) = PSD (dBm/Hz) times bandwidth (Hz)."""
        return float(units.dbm_to_w(self.noise_dbm)) * self.bandwidth_hz

    @property
    def p_peak_w(self) -> float:
        """Peak transmit power P_peak (W)."""
        return float(units.dbm_to_w(self.p_peak_dbm))

    @property
    def rmin(self) -> np.ndarray:
        """Minimum average rate per user, shape (K,), bit/s/Hz."""
        r = self.rmin_bps_hz
        if isinstance(r, tuple):
            return np.asarray(r, dtype=float)
        return np.full(self.K, float(r))

    @property
    def tmin(self) -> np.ndarray:
        """Lower corner of the flight box, shape (3,), metres."""
        return np.asarray(self.tmin_m, dtype=float)

    @property
    def tmax(self) -> np.ndarray:
        """Upper corner of the flight box, shape (3,), metres."""
        return np.asarray(self.tmax_m, dtype=float)

    def eps(self, role: str) -> float:
        """Maximum tolerable outage probability of a role ("sic", "nsic", "oma")."""
        try:
            return {vocab.ROLE_SIC: self.eps_sic, vocab.ROLE_NSIC: self.eps_nsic,
                    vocab.ROLE_OMA: self.eps_oma}[role]
        except KeyError:
            raise ValueError(f"role: must be 'sic', 'nsic' or 'oma', got {role!r}") from None

    # ------------------------------------------------------------------ copies
    def replace(self, **overrides: Any) -> Scenario:
        """A copy with some fields replaced (validated). Unknown names raise ValueError.

        ``uav`` may be given as a mapping of the UAV fields to change.
        """
        names = {f.name for f in fields(self)}
        for key in overrides:
            if key not in names:
                raise ValueError(f"{key}: unknown scenario parameter")
        if "uav" in overrides and isinstance(overrides["uav"], Mapping):
            base = dataclasses.asdict(self.uav)
            for key in overrides["uav"]:
                if key not in base:
                    raise ValueError(f"uav.{key}: unknown UAV parameter")
            base.update(overrides["uav"])
            overrides = {**overrides, "uav": UavParams(**base)}
        return dataclasses.replace(self, **overrides)

    def with_overrides(self, assignments: Iterable[str]) -> Scenario:
        """Apply CLI-style ``KEY=VALUE`` strings; VALUE is TOML (bare words are strings).

        ``uav.weight_n=25`` sets a UAV field. Examples: ``N=200``,
        ``users_m=[[300,150,0],[50,400,0]]``, ``flight_model=full``.
        """
        updates: dict[str, Any] = {}
        uav_updates: dict[str, Any] = {}
        for item in assignments:
            if "=" not in item:
                raise ValueError(f"override {item!r}: expected KEY=VALUE")
            key, raw = item.split("=", 1)
            key = key.strip()
            value = parse_value(raw.strip())
            if key.startswith("uav."):
                uav_updates[key[4:]] = value
            else:
                updates[key] = value
        if uav_updates:
            updates["uav"] = uav_updates
        return self.replace(**updates)

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/TOML-ready dict (lists instead of tuples)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "uav":
                out["uav"] = dataclasses.asdict(v)
            elif isinstance(v, tuple):
                out[f.name] = json.loads(json.dumps(v))
            else:
                out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """Build from a mapping; unknown keys raise ValueError naming them."""
        return _build(cls, data)

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Load a scenario from a TOML file (missing keys take the paper's defaults).

        An optional top-level ``preset = "k10"`` (with ``K = n``) starts from a preset.
        """
        path = Path(path)
        data = read_toml(path, "scenario file")
        if "scenario" in data and isinstance(data["scenario"], dict) and len(data) == 1:
            data = data["scenario"]
        preset_name = data.pop("preset", None)
        try:
            if preset_name is not None:
                k = data.pop("K", None)
                base = preset(str(preset_name), **({"K": k} if k is not None else {}))
                return base.replace(**data)
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def to_toml(self, path: str | Path | None = None) -> str:
        """Serialise to TOML text; write it to ``path`` when given."""
        text = dumps_toml(self.to_dict())
        if path is not None:
            Path(path).write_text(text)
        return text

    # ------------------------------------------------------------------ surrogate identity
    def label_params(self) -> dict[str, Any]:
        """The parameters the outage-guaranteed gain labels depend on.

        Not included: user positions (network inputs), noise, power, rates, duration.
        """
        return {
            "irs_m": list(self.irs_m), "irs_elements": list(self.irs_elements),
            "irs_spacing_m": self.irs_spacing_m, "wavelength_m": self.wavelength_m,
            "beta0_db": self.beta0_db, "alpha_ag": self.alpha_ag, "alpha_ar": self.alpha_ar,
            "alpha_rg": self.alpha_rg, "kappa_rg_db": self.kappa_rg_db, "a1_db": self.a1_db,
            "a2_db": self.a2_db, "eps_sic": self.eps_sic, "eps_nsic": self.eps_nsic,
            "eps_oma": self.eps_oma, "tmin_m": list(self.tmin_m), "tmax_m": list(self.tmax_m),
            "use_irs": self.use_irs, "irs_variance": self.irs_variance,
            "nsic_mean": self.nsic_mean,
        }

    def label_hash(self) -> str:
        """Short SHA-256 of ``label_params`` (12 hex digits): the surrogate's scenario key."""
        blob = json.dumps(self.label_params(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:12]

    def content_hash(self) -> str:
        """Short SHA-256 of every parameter (16 hex digits), e.g. for run caches."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _build(cls: type, data: Mapping[str, Any], prefix: str = "") -> Any:
    reject_unknown(cls, data, prefix)
    kwargs = dict(data)
    if cls is Scenario and isinstance(kwargs.get("uav"), Mapping):
        kwargs["uav"] = _build(UavParams, kwargs["uav"], prefix="uav.")
    try:
        return cls(**kwargs)
    except TypeError as exc:  # e.g. wrong nesting
        raise ValueError(f"{prefix}{exc}") from exc



def preset(name: str, **kwargs: Any) -> Scenario:
    """Named scenarios.

    - ``paper``: Table II (K = 3, T = 50 s, N = 500).
    - ``paper_t100``: Table II with T = 100 s, N = 1000.
    - ``k10``: the Section V user list; ``preset("k10", K=5)`` takes its first 5 users.
    - ``ni``: the paper's default without the IRS (baseline NI).
    - ``paper_calibrated``: Table II with ``bandwidth_hz = CALIBRATED_BANDWIDTH_HZ``
      (150 Hz). A calibration, not the paper's stated value (Table II read literally is
      1 Hz, PAPER-NOTES 13): the bandwidth at which the paper's own statement "ST is
      infeasible for R_min >= 3.5" holds (``studies.calibration``), so communication
      power binds as in the paper's figures.
    """
    if name == "paper":
        return Scenario(**kwargs)
    if name == "paper_t100":
        return Scenario(T_s=100.0, N=1000, **kwargs)
    if name == "k10":
        K = kwargs.pop("K", 10)
        numeric = isinstance(K, (int, float, np.integer, np.floating)) and not isinstance(
            K, (bool, np.bool_))
        if not (numeric and math.isfinite(K) and float(K).is_integer()):
            raise ValueError(f"K: expected an integer number of users, got {show(K)}")
        K = int(K)
        return Scenario(users_m=paper_users_k(K), **kwargs)
    if name == "ni":
        return Scenario(use_irs=False, **kwargs)
    if name == "paper_calibrated":
        return Scenario(**{"bandwidth_hz": CALIBRATED_BANDWIDTH_HZ, **kwargs})
    raise ValueError(f"preset: unknown preset {name!r} (known: {', '.join(PRESETS)})")
