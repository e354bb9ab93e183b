"""NOMA transmission of Section II-C: rates, minimal powers and decoding thresholds.

The one home of the rate model: :class:`RateModel` holds every rate formula of a
NOMA / OMA slot (rates, SIC stage I, minimal powers for given rates, peak capacity,
the perspective rates and their tangents for the SCA). Written with
``irs_casadi._math`` so the same formula serves NumPy arrays (the certificate, the
Monte-Carlo evaluator) and CasADi symbols (the optimizer). ``gain`` is an effective
channel power gain |h|^2 or an outage-guaranteed gain f (linear, W/W); powers in W;
rates in bit/s/Hz. The module functions ``rate_direct_bps_hz`` and
``rate_interfered_bps_hz`` are thin aliases kept for existing callers.

A NOMA slot [k, k'] (k the SIC user) with gains f_k^sic, f_k'^nsic:
r_k = log2(1 + p_k f_k^sic / s2) (stage II, own message), r_k' = log2(1 + p_k' g /
(p_k g + s2)) with g = min(f_k'^nsic, f_k^sic) (own decoding at k' and stage I at k,
PAPER-NOTES 5). OMA: r = log2(1 + p f^oma / s2).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from irs_casadi.common import backend as _math

LN2 = _math.LN2
#: headroom of a design's non-SIC gain in unit roundoffs per unit of the interferer's SNR
#: (``RateModel.design_nsic_gain``): the inverse loses a few tens of them (measured 40)
DESIGN_HEADROOM_ULPS = 256.0
#: the headroom never exceeds this relative amount (SNR above about 1.8e10, 102 dB)
MAX_DESIGN_HEADROOM = 1e-3


def _expm1(x: Any) -> Any:
    """exp(x) - 1, accurate near 0 for NumPy; exp(x) - 1 for CasADi symbols."""
    return _math.exp(x) - 1.0 if _math.is_symbolic(x) else np.expm1(x)


class RateModel:
    """Rate formulas of one NOMA / OMA slot for a noise power (NumPy and CasADi alike).

    Parameters
    ----------
    noise_w : noise power sigma^2 (W), finite and > 0. The scheduling code works in
        normalized units (gains P_u f / s2, powers in units of P_u) with
        ``RateModel(1.0)``.
    """

    def __init__(self, noise_w: float) -> None:
        if isinstance(noise_w, bool) or not isinstance(noise_w, (int, float, np.floating)) \
                or not np.isfinite(noise_w) or noise_w <= 0:
            raise ValueError(f"noise_w: must be a finite number > 0, got {noise_w!r}")
        self.noise_w = float(noise_w)

    def __repr__(self) -> str:
        return f"RateModel(noise_w={self.noise_w!r})"

    # ------------------------------------------------------------------ rates
    def direct_bps_hz(self, p_w: Any, gain: Any) -> Any:
        """log2(1 + p g / s2): SIC user's own message (stage II) and OMA (eq. ``r_kn``)."""
        return _math.log2_1p(p_w * gain / self.noise_w)

    def interfered_bps_hz(self, p_w: Any, p_interf_w: Any, gain: Any) -> Any:
        """log2(1 + p g / (p_i g + s2)): non-SIC user, and stage I at the SIC user.

        Eq. ``r_kn_2`` (``p_w`` the non-SIC user's power, ``p_interf_w`` the SIC user's).
        """
        return _math.log2_1p(p_w * gain / (p_interf_w * gain + self.noise_w))

    @staticmethod
    def effective_nsic_gain(f_nsic: Any, f_sic: Any) -> Any:
        """Gain g = min(f_k'^nsic, f_k^sic) of the non-SIC user's message.

        SIC stage I (PAPER-NOTES 5): the SIC user k must decode k''s message first,
        with its own gain, so k''s rate is limited by the smaller of the two.
        """
        if _math.is_symbolic(f_nsic) or _math.is_symbolic(f_sic):
            return ca.fmin(f_nsic, f_sic)
        return np.minimum(f_nsic, f_sic)

    def design_nsic_gain(self, f_nsic: Any, f_sic: Any, p_peak_w: float) -> np.ndarray:
        """The stage-I-limited gain a design's non-SIC rate is computed with (NumPy).

        g = min(f_k'^nsic, f_k^sic) (:meth:`effective_nsic_gain`) rounded down by
        eta = ``DESIGN_HEADROOM_ULPS`` u (1 + P_peak g / s2) (u the unit roundoff, at most
        ``MAX_DESIGN_HEADROOM``). The inverse of :meth:`interfered_bps_hz`
        (:meth:`threshold_interfered`, what the certificate evaluates) subtracts p_i (2^r - 1)
        from p, which near the saturation r -> log2(1 + p / p_i) cancels to about
        p s2 / (p_i g): a rounding of the rate comes back amplified by the interferer's SNR
        p_i g / s2 <= P_peak g / s2 (measured: 1.5e-6 relative excess of the non-SIC outage
        at a SIC-user SNR of 1.5e7, K = 8, T = 100 s). With the headroom the threshold stays
        below f; the rate changes by about eta s2 / (p_i g) of itself near the saturation
        and by at most eta / ln 2 elsewhere. Bounds for every trajectory keep using
        :meth:`effective_nsic_gain`.
        """
        g = self.effective_nsic_gain(np.asarray(f_nsic, dtype=float),
                                     np.asarray(f_sic, dtype=float))
        eta = np.minimum(DESIGN_HEADROOM_ULPS * np.finfo(float).eps
                         * (1.0 + float(p_peak_w) * g / self.noise_w), MAX_DESIGN_HEADROOM)
        return g * (1.0 - eta)

    def peak_capacity_bps_hz(self, gain: Any, p_peak_w: Any) -> Any:
        """log2(1 + g P_peak / s2): the largest rate of a user alone at peak power."""
        return _math.log2_1p(gain * p_peak_w / self.noise_w)

    # ------------------------------------------------------------------ thresholds
    def threshold_direct(self, rate_bps_hz: Any, p_w: Any) -> np.ndarray:
        """Smallest |h|^2 that decodes ``rate`` without interference: s2 (2^r - 1)/p.

        Inverse of :meth:`direct_bps_hz` in the gain. Infinite where p = 0 and r > 0;
        zero where r = 0. NumPy only.
        """
        r = np.asarray(rate_bps_hz, dtype=float)
        p = np.asarray(p_w, dtype=float)
        num = self.noise_w * np.expm1(r * LN2)
        with np.errstate(divide="ignore", invalid="ignore"):
            thr = np.where(p > 0, num / np.where(p > 0, p, 1.0), np.inf)
        return np.where(r <= 0, 0.0, thr)

    def threshold_interfered(self, rate_bps_hz: Any, p_w: Any, p_interf_w: Any) -> np.ndarray:
        """Smallest |h|^2 that decodes ``rate`` under interference p_i (eq. ``c6outage``).

        s2 (2^r - 1) / (p - p_i (2^r - 1)), the inverse of :meth:`interfered_bps_hz`;
        infinite when the denominator is <= 0 (the rate cannot be decoded at any
        channel gain). NumPy only.
        """
        r = np.asarray(rate_bps_hz, dtype=float)
        x = np.expm1(r * LN2)
        den = np.asarray(p_w, dtype=float) - np.asarray(p_interf_w, dtype=float) * x
        with np.errstate(divide="ignore", invalid="ignore"):
            thr = np.where(den > 0, self.noise_w * x / np.where(den > 0, den, 1.0), np.inf)
        return np.where(r <= 0, 0.0, thr)

    # ------------------------------------------------------------------ powers
    @staticmethod
    def slot_power_w(r1: Any, r2: Any, a: Any, b: Any) -> Any:
        """Minimum powers of one slot for given rates, in units of 1/a (normalized gains).

        Parameters
        ----------
        r1 : rate of the SIC-or-OMA user (bit/s/Hz).
        r2 : rate of the non-SIC user (bit/s/Hz), 0 for OMA.
        a : primary gain over noise (times the power unit), P_u f / s2.
        b : secondary (stage-I-limited) gain over noise times P_u, g <= f; b = a for OMA.

        Returns
        -------
        (p1, p2): p1 = (2^r1 - 1)/a, p2 = (2^r2 - 1)(p1 + 1/b). Their sum is
        :meth:`slot_total_power`, convex in (r1, r2) since b <= a.
        """
        p1 = _expm1(r1 * LN2) / a
        p2 = _expm1(r2 * LN2) * (p1 + 1.0 / b)
        return p1, p2

    @staticmethod
    def slot_total_power(r1: Any, r2: Any, inv_a: Any, c: Any) -> Any:
        """p1 + p2 of :meth:`slot_power_w` in its convex form.

        (2^(r1+r2) - 1)/a + (2^r2 - 1) c with ``inv_a`` = 1/a and c = 1/b - 1/a >= 0.
        """
        return _expm1(LN2 * (r1 + r2)) * inv_a + _expm1(LN2 * r2) * c

    def min_power_w(self, r1: Any, r2: Any, gain1: Any, gain2_eff: Any) -> Any:
        """Minimal powers (W) of a NOMA slot for the rates r1 (SIC user) and r2 (non-SIC).

        p1 = s2 (2^r1 - 1)/f1, p2 = (2^r2 - 1)(p1 + s2/g) with ``gain2_eff`` the
        stage-I-limited gain g (:meth:`effective_nsic_gain`); r2 = 0 gives OMA (p2 = 0).
        Inverse of :meth:`direct_bps_hz` / :meth:`interfered_bps_hz`.
        """
        p1, p2 = self.slot_power_w(r1, r2, gain1 / self.noise_w, gain2_eff / self.noise_w)
        return p1, p2

    # ------------------------------------------------------------------ SCA pieces
    def perspective_rate_bps_hz(self, y_w: Any, s: Any, gain: Any) -> Any:
        """Perspective s log2(1 + y g / (s s2)) of the direct rate (jointly concave).

        With y = s p it is the time-shared rate of an option used a fraction s of a
        slot (``sub_1_final``, R~SIC / R~OMA / R~I); s > 0.
        """
        return s * _math.log2(1.0 + y_w * gain / (s * self.noise_w))

    def rate_tangents(self) -> ca.Function:
        """CasADi function (s, y, g) -> (h, dh/ds, dh/dy) of the perspective rate h.

        h = :meth:`perspective_rate_bps_hz`; the partial derivatives come from CasADi
        AD (``ca.jacobian``). The first-order expansion at (s_l, y_l) is an upper bound
        of the concave h (the SCA's ``r_up``). Scalar inputs; ``.map(n)`` for vectors.
        """
        s, y, g = ca.SX.sym("s"), ca.SX.sym("y"), ca.SX.sym("g")
        h = self.perspective_rate_bps_hz(y, s, g)
        return ca.Function("perspective_rate_tangent", [s, y, g],
                           [h, ca.jacobian(h, s), ca.jacobian(h, y)],
                           ["s", "y", "g"], ["h", "dh_ds", "dh_dy"])

    def tangent_upper_bound(self, s: Any, y_w: Any, gain: Any, s_lin: Any,
                            y_lin: Any) -> Any:
        """First-order expansion of the perspective rate at (s_lin, y_lin) (CasADi).

        ``s``, ``y_w``: the variables (column vectors, MX); ``gain``, ``s_lin``,
        ``y_lin``: parameters of the same length. An upper bound of the concave
        perspective rate, tight at the linearization point.
        """
        n = int(s.shape[0])
        tangent = self.rate_tangents().map(n)
        h0, ds, dy = tangent(s_lin.T, y_lin.T, gain.T)
        return h0.T + ds.T * (s - s_lin) + dy.T * (y_w - y_lin)


def rate_direct_bps_hz(p_w: Any, gain: Any, noise_w: float) -> Any:
    """Alias of :meth:`RateModel.direct_bps_hz`: log2(1 + p g / sigma^2)."""
    return RateModel(noise_w).direct_bps_hz(p_w, gain)


def rate_interfered_bps_hz(p_w: Any, p_interf_w: Any, gain: Any, noise_w: float) -> Any:
    """Alias of :meth:`RateModel.interfered_bps_hz`: log2(1 + p g / (p_i g + sigma^2))."""
    return RateModel(noise_w).interfered_bps_hz(p_w, p_interf_w, gain)


def threshold_direct(rate_bps_hz: Any, p_w: Any, noise_w: float) -> np.ndarray:
    """Alias of :meth:`RateModel.threshold_direct`: sigma^2 (2^r - 1)/p."""
    return RateModel(noise_w).threshold_direct(rate_bps_hz, p_w)


def threshold_interfered(rate_bps_hz: Any, p_w: Any, p_interf_w: Any,
                         noise_w: float) -> np.ndarray:
    """Alias of :meth:`RateModel.threshold_interfered`: s2 (2^r - 1)/(p - p_i (2^r - 1))."""
    return RateModel(noise_w).threshold_interfered(rate_bps_hz, p_w, p_interf_w)
