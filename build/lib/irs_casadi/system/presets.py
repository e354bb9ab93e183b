"""The paper's named settings: the user list of Section V, the calibrated noise
bandwidth and the names of the presets (``scenario.preset`` builds them).
"""

from __future__ import annotations

from .field_checks import Vec3

#: The K = 1..10 user list of Section V ("Average Total Power Consumption").
PAPER_USERS_K10_XY_M: tuple[tuple[float, float], ...] = (
    (300.0, 150.0), (50.0, 400.0), (100.0, 450.0), (200.0, 100.0), (150.0, 350.0),
    (400.0, 400.0), (100.0, 250.0), (250.0, 250.0), (300.0, 400.0), (100.0, 50.0),
)

PRESETS = ("paper", "k10", "paper_t100", "ni", "paper_calibrated")

#: noise bandwidth of the ``paper_calibrated`` preset (Hz): a calibration, not a value the
#: paper states. ``python -m studies.calibration`` finds B* = 144.96 Hz (bracket
#: 144.86-144.96 Hz), above which the straight trajectory (ST) is proved infeasible at
#: R_min = 3.5 bit/s/Hz, and ST still meets 3.0 up to 381 Hz; B* rounded up to two
#: significant digits, 150 Hz, lies in that window under every reading of the paper the
#: study checks (docs/reproduction.md, "Calibration").
CALIBRATED_BANDWIDTH_HZ = 150.0


def paper_users_k(K: int) -> tuple[Vec3, ...]:
    """The first K users of the paper's K = 1..10 list (ground level)."""
    if not 1 <= int(K) <= len(PAPER_USERS_K10_XY_M):
        raise ValueError(f"K: must be in 1..{len(PAPER_USERS_K10_XY_M)}, got {K!r}")
    return tuple((x, y, 0.0) for x, y in PAPER_USERS_K10_XY_M[: int(K)])
