"""The C5 rate rows of the SP2 model: concave lower bounds of the rates, tight at t_j.

Rates are those of ``noma.RateModel`` at u = 1/f (SIC / OMA: direct, non-SIC:
interfered with u = max(u^nsic, u^sic) by SIC stage I). Every derivative the model
needs comes from CasADi AD (``ca.jacobian``), not from hand-derived slopes.

- Fixed powers: each rate is convex and decreasing in u, so its tangent in u at u_j
  (``data_rate_lower_bound``) is a global lower bound: r = r_j + w_j (u~ - 1) with
  u~ = u / u_j and w_j = u_j dr/du (AD of the RateModel formula).
- Joint powers (``optimize_power``): the rates as differences of logs of received
  powers, log2(S) - log2(I) (S: signal plus interference plus noise, I: interference
  plus noise), in powers x = p / p_unit. The concave log2(S) takes the affine model
  ``u_lin`` (a lower bound of u~, inside an increasing log); the convex -log2(I) is
  replaced by its tangent plane (AD of log2(x + gam w)) at the current point:
  direct log2(1 + p/(s2 u)) = log2(s2 u_j u~_lin + p) - log2(s2 u_j) - log2(u~);
  interfered log2(p' + p_s + s2 u) - log2(p_s + s2 u), the second in (p_s, u).
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import numpy as np

from irs_casadi.common import backend as _math
from irs_casadi.system import Scenario, noma

from .terms import Eval, Terms

_U_LIN_FLOOR = 0.05       # joint powers: the affine model of u / u_j stays above this


@functools.lru_cache(maxsize=16)
def _rate_slopes(noise_w: float) -> tuple[ca.Function, ca.Function]:
    """AD functions (p, u) -> dr_direct/du and (p, p_i, u) -> dr_interfered/du of the
    RateModel rates at gain 1/u (scalar; ``.map`` for vectors)."""
    rates = noma.RateModel(noise_w)
    p, p_i, u = ca.SX.sym("p"), ca.SX.sym("p_i"), ca.SX.sym("u")
    r_d = rates.direct_bps_hz(p, 1.0 / u)
    r_i = rates.interfered_bps_hz(p, p_i, 1.0 / u)
    return (ca.Function("direct_rate_du", [p, u], [ca.jacobian(r_d, u)]),
            ca.Function("interfered_rate_du", [p, p_i, u], [ca.jacobian(r_i, u)]))


@functools.lru_cache(maxsize=1)
def _log2_plane() -> ca.Function:
    """AD function (x, w, g) -> (log2(x + g w), d/dx, d/dw): the tangent plane of the
    concave log of interference plus noise (x an interfering power, g w the noise term)."""
    x, w, g = ca.SX.sym("x"), ca.SX.sym("w"), ca.SX.sym("g")
    h = _math.log2(x + g * w)
    return ca.Function("log2_plane", [x, w, g], [h, ca.jacobian(h, x), ca.jacobian(h, w)])


def _row(f: ca.Function, *args: np.ndarray) -> list[np.ndarray]:
    """Evaluate a scalar AD function on (B,) arrays; returns its outputs as (B,) arrays."""
    b = len(args[0])
    out = f.map(b)(*[np.asarray(a, dtype=float)[None, :] for a in args])
    out = out if isinstance(out, (list, tuple)) else [out]
    return [np.asarray(o, dtype=float).reshape(-1) for o in out]


def direct_rate_slope(noise_w: float, p_w: np.ndarray, u: np.ndarray) -> np.ndarray:
    """d/du of ``RateModel.direct_bps_hz(p, 1/u)`` (bit/s/Hz per unit of u), (B,)."""
    return _row(_rate_slopes(float(noise_w))[0], p_w, u)[0] if len(p_w) else np.zeros(0)


def interfered_rate_slope(noise_w: float, p_w: np.ndarray, p_interf_w: np.ndarray,
                          u: np.ndarray) -> np.ndarray:
    """d/du of ``RateModel.interfered_bps_hz(p, p_i, 1/u)`` (bit/s/Hz per unit of u), (B,)."""
    if not len(p_w):
        return np.zeros(0)
    return _row(_rate_slopes(float(noise_w))[1], p_w, p_interf_w, u)[0]


class RateRows:
    """Rate lower bounds r_d (1, D) and r_i (1, I) of the model (MX, None when empty).

    Parameters
    ----------
    opti : the SP2 Opti. scenario, terms : the problem.
    u_til, u_lin : (1, E) models of u / u_j (``formulations.GainModel``).
    omega : (1, I) epigraph of the non-SIC user's max(u^nsic, u^sic) / u_j, or None.
    joint : powers are variables (``xp``, in units of ``p_unit_w``).
    """

    def __init__(self, opti: ca.Opti, scenario: Scenario, terms: Terms, u_til: ca.MX,
                 u_lin: ca.MX, omega: ca.MX | None, *, joint: bool, p_unit_w: float) -> None:
        self.opti, self.scenario, self.terms = opti, scenario, terms
        self.joint, self.p_unit = joint, float(p_unit_w)
        nd, ni = len(terms.d_ev), len(terms.i_ev_nsic)
        self.xp = None
        if joint:
            self.r_d, self.r_i = self._joint(u_til, u_lin, omega, nd, ni)
        else:
            # rate tangents in u at u_j (data_rate_lower_bound): r = r0 + w (u~ - 1)
            self.r0_d = opti.parameter(1, nd)
            self.w_d = opti.parameter(1, nd)
            self.r0_i = opti.parameter(1, ni)
            self.w_i = opti.parameter(1, ni)
            self.r_d = self.r0_d + self.w_d * (u_til[:, terms.d_ev.tolist()] - 1) if nd else None
            self.r_i = self.r0_i + self.w_i * (omega - 1) if ni else None

    def _joint(self, u_til: ca.MX, u_lin: ca.MX, omega: ca.MX | None, nd: int,
               ni: int) -> tuple[Any, Any]:
        """Powers as variables with C3, C4; concave lower bounds of the rates in (t, p)."""
        opti, terms, sc = self.opti, self.terms, self.scenario
        n_pairs = len(terms.pair_slot)
        self.xp = opti.variable(1, n_pairs)
        opti.subject_to(opti.bounded(0, self.xp, np.inf))                           # C3
        slots = np.unique(terms.pair_slot)
        row = np.searchsorted(slots, terms.pair_slot)
        a_peak = ca.DM(ca.Sparsity.triplet(len(slots), n_pairs, row.tolist(),
                                           list(range(n_pairs))), 1.0)
        opti.subject_to(ca.mtimes(a_peak, self.xp.T) <= sc.p_peak_w / self.p_unit)  # C4
        if terms.n_ev:
            opti.subject_to(u_lin >= _U_LIN_FLOOR)
        ln2 = noma.LN2
        r_d = r_i = None
        if nd:
            self.a_d = opti.parameter(1, nd)          # p_unit / (s2 u_j)
            self.bw_d = opti.parameter(1, nd)         # slope of log2(u~) at 1
            u_lin_d = u_lin[:, terms.d_ev.tolist()]
            u_d = u_til[:, terms.d_ev.tolist()]
            r_d = ca.log(u_lin_d + self.a_d * self.xp[:, terms.d_pair.tolist()]) / ln2 \
                - self.bw_d * (u_d - 1)
        if ni:
            self.gam = opti.parameter(1, ni)          # s2 u_j / p_unit
            self.mu_n = opti.parameter(1, ni)         # weights of the active affine model
            self.mu_s = opti.parameter(1, ni)
            self.xs_j = opti.parameter(1, ni)         # SIC partner's power at the point
            self.b0_i = opti.parameter(1, ni)         # tangent plane of log2(x_s + gam w)
            self.bx_i = opti.parameter(1, ni)
            self.bw_i = opti.parameter(1, ni)
            ell = self.mu_n * u_lin[:, terms.i_ev_nsic.tolist()] \
                + self.mu_s * u_lin[:, terms.i_ev_sic.tolist()]
            x_ns = self.xp[:, terms.i_pair.tolist()]
            x_s = self.xp[:, terms.i_spair.tolist()]
            r_i = ca.log(x_ns + x_s + self.gam * ell) / ln2 - self.b0_i \
                - self.bx_i * (x_s - self.xs_j) - self.bw_i * (omega - 1)
        return r_d, r_i

    def set_point(self, ev: Eval) -> None:
        """Linearize at the true values ``ev`` (u, rates and powers at t_j)."""
        opti, terms, s2 = self.opti, self.terms, self.scenario.noise_w
        u, pv = ev.u, ev.pv
        un, us = u[terms.i_ev_nsic], u[terms.i_ev_sic]
        ui = np.maximum(un, us)
        if not self.joint:
            ud = u[terms.d_ev]
            opti.set_value(self.r0_d, ev.d_rate[None, :])
            opti.set_value(self.w_d, (direct_rate_slope(s2, pv[terms.d_pair], ud)
                                      * ud)[None, :])
            if len(terms.i_ev_nsic):
                opti.set_value(self.r0_i, ev.i_rate[None, :])
                opti.set_value(self.w_i, (interfered_rate_slope(
                    s2, pv[terms.i_pair], pv[terms.i_spair], ui) * ui)[None, :])
            return
        if len(terms.d_ev):
            nd = len(terms.d_ev)
            opti.set_value(self.a_d, (self.p_unit / (s2 * u[terms.d_ev]))[None, :])
            _, _, bw = _row(_log2_plane(), np.zeros(nd), np.ones(nd), np.ones(nd))
            opti.set_value(self.bw_d, bw[None, :])
        if len(terms.i_ev_nsic):
            act_n = un >= us
            gam = s2 * ui / self.p_unit
            xs_j = pv[terms.i_spair] / self.p_unit
            b0, bx, bw = _row(_log2_plane(), xs_j, np.ones(len(ui)), gam)
            opti.set_value(self.gam, gam[None, :])
            opti.set_value(self.xs_j, xs_j[None, :])
            opti.set_value(self.mu_n, np.where(act_n, un / ui, 0.0)[None, :])
            opti.set_value(self.mu_s, np.where(act_n, 0.0, us / ui)[None, :])
            opti.set_value(self.b0_i, b0[None, :])
            opti.set_value(self.bx_i, bx[None, :])
            opti.set_value(self.bw_i, bw[None, :])
        opti.set_initial(self.xp, (pv / self.p_unit)[None, :])
