"""Rotary-wing flight power (Sec. II-D, eq. ``flight_power``, Table I).

Two horizontal models (PAPER-NOTES 7):

- ``"paper"``: P_o (1 + 3V^2/U_tip^2) + P_i v_0 / V + 0.5 d_0 rho s A V^3, the high-speed
  form the paper's solution uses (P_i v_0 / nu with nu^2 <= V^2); infinite at hover.
- ``"full"``: P_o (1 + 3V^2/U_tip^2) + P_i (sqrt(1 + V^4/(4 v_0^4)) - V^2/(2 v_0^2))^(1/2)
  + 0.5 d_0 rho s A V^3, finite at hover (P_o + P_i = 168.5 W).

The vertical term is G v_z. The average over a trajectory counts only the N - 1
segment velocities v[n] = (t[n+1] - t[n]) / tau that actually move the UAV
(PAPER-NOTES 8), so it is a function of positions alone and the vertical term nets
to G (z_F - z_0) / ((N-1) tau).

Formulas use ``irs_casadi._math`` and serve NumPy arrays and CasADi symbols alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from irs_casadi.common import backend as _math

from .scenario import Scenario
from .uav import UavParams


def blade_parasite_power_w(uav: UavParams, speed_mps: Any) -> Any:
    """Blade-profile plus parasite power P_o (1 + 3V^2/U_tip^2) + 0.5 d_0 rho s A V^3 (W).

    Common to both models; NumPy or CasADi.
    """
    v = speed_mps
    return (uav.blade_profile_power_w * (1.0 + 3.0 * v * v / uav.tip_speed_mps**2)
            + uav.parasite_coeff * v * v * v)


def induced_power_w(uav: UavParams, speed_mps: Any, model: str = "paper") -> Any:
    """Induced power (W) at horizontal speed V (m/s): P_i v_0 / V ("paper") or
    P_i (sqrt(1 + V^4/(4 v_0^4)) - V^2/(2 v_0^2))^(1/2) ("full"); NumPy or CasADi."""
    v = speed_mps
    if model == "paper":
        return uav.induced_power_w * uav.induced_velocity_mps / v
    if model == "full":
        v0 = uav.induced_velocity_mps
        x = v * v / (2.0 * v0 * v0)
        return uav.induced_power_w * _math.sqrt(_math.sqrt(1.0 + x * x) - x)
    raise ValueError(f"flight_model: must be 'paper' or 'full', got {model!r}")


def horizontal_power_w(uav: UavParams, speed_mps: Any, model: str = "paper") -> Any:
    """Horizontal flight power P_h(V) (W) at horizontal speed V (m/s); NumPy or CasADi.

    ``model="paper"`` diverges at V = 0 (the caller keeps V > 0).
    """
    return blade_parasite_power_w(uav, speed_mps) + induced_power_w(uav, speed_mps, model)


def induced_power_paper_w(uav: UavParams, nu_mps: Any) -> Any:
    """P_i v_0 / nu, the induced term of the paper's model with the slack nu (C21, C22)."""
    return induced_power_w(uav, nu_mps, "paper")


def power_from_speeds_w(uav: UavParams, speed_h_mps: Any, v_z_mps: Any,
                        model: str = "paper") -> Any:
    """Flight power P_h(V) + G v_z (W) at horizontal speed V and vertical speed v_z (m/s);
    NumPy or CasADi (the caller chooses how V is computed, e.g. smoothed near 0)."""
    return horizontal_power_w(uav, speed_h_mps, model) + uav.weight_n * v_z_mps


def power_w(scenario: Scenario, v_mps: ArrayLike, model: str | None = None) -> np.ndarray:
    """Flight power P_fly(v) = P_h(|v_h|) + G v_z (W); NumPy.

    Parameters
    ----------
    v_mps : array (..., 3), velocities (m/s).
    model : "paper" or "full"; defaults to ``scenario.flight_model``.

    Returns
    -------
    array (...,), W (inf for the paper model at zero horizontal speed).
    """
    v = np.asarray(v_mps, dtype=float)
    speed_h = np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2)
    m = model or scenario.flight_model
    with np.errstate(divide="ignore"):
        return power_from_speeds_w(scenario.uav, speed_h, v[..., 2], m)


def segment_velocities_mps(scenario: Scenario, trajectory_m: ArrayLike) -> np.ndarray:
    """Velocities v[n] = (t[n+1] - t[n]) / tau of the N - 1 segments.

    Parameters
    ----------
    trajectory_m : array (N, 3), positions (m).

    Returns
    -------
    array (N - 1, 3), m/s.
    """
    t = np.asarray(trajectory_m, dtype=float)
    if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] < 2:
        raise ValueError(f"trajectory_m: expected shape (N, 3) with N >= 2, got {t.shape}")
    return np.diff(t, axis=0) / scenario.tau_s


def average_power(scenario: Scenario, trajectory_m: ArrayLike,
                  model: str | None = None) -> float:
    """Average flight power (W) of a trajectory, from its positions only.

    The mean of P_fly over the N - 1 segments (PAPER-NOTES 8, 9): a velocity that does
    not move the UAV between two positions is never counted.

    Parameters
    ----------
    trajectory_m : array (N, 3), positions (m).
    model : "paper" or "full"; defaults to ``scenario.flight_model``.
    """
    v = segment_velocities_mps(scenario, trajectory_m)
    return float(np.mean(power_w(scenario, v, model)))


def min_power_speed(scenario: Scenario, model: str | None = None) -> tuple[float, float]:
    """Speed (m/s) that minimizes the horizontal power, and that power (W)."""
    m = model or scenario.flight_model
    res = optimize.minimize_scalar(lambda v: horizontal_power_w(scenario.uav, v, m),
                                   bounds=(0.1, 100.0), method="bounded",
                                   options={"xatol": 1e-8})
    return float(res.x), float(res.fun)


def flight_time_s(scenario: Scenario) -> float:
    """Time covered by the N - 1 segments, (N - 1) tau (s)."""
    return (scenario.N - 1) * scenario.tau_s


def lower_bound_w(scenario: Scenario, model: str | None = None) -> float:
    """Physical lower bound of the average flight power (W) (PAPER-NOTES 9).

    min over V >= D/T' of P_h(V) + G (z_F - z_0)/T', with D the horizontal start-to-end
    distance and T' = (N-1) tau. By Jensen, the mean of P_h over the segments is at
    least the convex envelope of P_h at the mean speed (>= D/T'); the envelope's
    minimum is P_h's, and right of the minimizer both models are convex, so the bound
    is min(P*, P_h(D/T')) as computed. The vertical term is fixed by the endpoints.
    """
    m = model or scenario.flight_model
    t0, tf = np.asarray(scenario.t0_m), np.asarray(scenario.tF_m)
    tt = flight_time_s(scenario)
    d_h = float(np.hypot(*(tf[:2] - t0[:2])))
    v_star, p_star = min_power_speed(scenario, m)
    v_min = d_h / tt
    p_h = p_star if v_min <= v_star else float(horizontal_power_w(scenario.uav, v_min, m))
    return p_h + scenario.uav.weight_n * (tf[2] - t0[2]) / tt
