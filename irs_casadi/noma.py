"""NOMA transmission of Section II-C: rates and decoding thresholds.

Written with ``irs_casadi._math`` so the same formula serves NumPy arrays (the
certificate, the Monte-Carlo evaluator) and CasADi symbols (the optimizer).
``gain`` is an effective channel power gain |h|^2 or an outage-guaranteed gain f
(linear, W/W); powers in W; rates in bit/s/Hz.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from irs_casadi import _math


def rate_direct_bps_hz(p_w: Any, gain: Any, noise_w: float) -> Any:
    """log2(1 + p g / sigma^2): SIC user's own message (stage II) and OMA (eq. ``r_kn``)."""
    return _math.log2(1.0 + p_w * gain / noise_w)


def rate_interfered_bps_hz(p_w: Any, p_interf_w: Any, gain: Any, noise_w: float) -> Any:
    """log2(1 + p g / (p_i g + sigma^2)): non-SIC user, and stage I at the SIC user.

    Eq. ``r_kn_2`` (``p_w`` the non-SIC user's power, ``p_interf_w`` the SIC user's).
    """
    return _math.log2(1.0 + p_w * gain / (p_interf_w * gain + noise_w))


def threshold_direct(rate_bps_hz: Any, p_w: Any, noise_w: float) -> np.ndarray:
    """Smallest |h|^2 that decodes ``rate`` without interference: sigma^2 (2^r - 1)/p.

    Infinite where p = 0 and r > 0; zero where r = 0. NumPy only.
    """
    r = np.asarray(rate_bps_hz, dtype=float)
    p = np.asarray(p_w, dtype=float)
    num = noise_w * np.expm1(r * np.log(2.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        thr = np.where(p > 0, num / np.where(p > 0, p, 1.0), np.inf)
    return np.where(r <= 0, 0.0, thr)


def threshold_interfered(rate_bps_hz: Any, p_w: Any, p_interf_w: Any,
                         noise_w: float) -> np.ndarray:
    """Smallest |h|^2 that decodes ``rate`` under interference p_i (eq. ``c6outage``).

    sigma^2 (2^r - 1) / (p - p_i (2^r - 1)); infinite when the denominator is <= 0
    (the rate cannot be decoded at any channel gain). NumPy only.
    """
    r = np.asarray(rate_bps_hz, dtype=float)
    x = np.expm1(r * np.log(2.0))
    den = np.asarray(p_w, dtype=float) - np.asarray(p_interf_w, dtype=float) * x
    with np.errstate(divide="ignore", invalid="ignore"):
        thr = np.where(den > 0, noise_w * x / np.where(den > 0, den, 1.0), np.inf)
    return np.where(r <= 0, 0.0, thr)
