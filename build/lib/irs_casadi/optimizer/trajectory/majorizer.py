"""The flight power in the SP2 model: the convex majorizer B(|v_h|) + I(nu).

P_h(|v_h|) <= B(|v_h|) + I(d_j . v_h) with d_j the unit direction of the current
horizontal velocity v_j: the induced term I is decreasing and convex and
|v_h| >= d_j . v_h (tight at v_j), so the model is a convex majorizer of the flight
power, tight at t_j. It is the paper's slack nu with C21 linearized
(``velocity_lower_bound``), for either ``scenario.flight_model``; nu is a variable
with the simple bound nu >= delta (C22) so IPOPT never evaluates the induced term at
nu <= 0. Blade and parasite power B is taken at the smoothed horizontal speed
sqrt(v_x^2 + v_y^2 + delta^2). Without ``flight_majorize`` the exact, nonconvex
P_h(|v_h|) is used.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from irs_casadi.system import Scenario, flight


def unit_directions(scenario: Scenario, traj: np.ndarray) -> np.ndarray:
    """Unit horizontal directions (2, N-1) of the segment velocities; for a (near-)hovering
    segment the start-to-end direction (or +x)."""
    v = np.diff(traj[:, :2], axis=0)
    norm = np.linalg.norm(v, axis=1)
    fallback = np.asarray(scenario.tF_m[:2], dtype=float) - np.asarray(scenario.t0_m[:2])
    fb_norm = float(np.linalg.norm(fallback))
    fallback = fallback / fb_norm if fb_norm > 0 else np.array([1.0, 0.0])
    d = np.where(norm[:, None] > 1e-9, v / np.maximum(norm, 1e-300)[:, None], fallback)
    return d.T


class FlightPowerModel:
    """Sum over the N - 1 segments of the (majorized) flight power, as an MX expression.

    Parameters
    ----------
    opti : the Opti model.
    scenario : UAV parameters and flight model.
    velocities : MX (3, N - 1) (m/s).
    majorize : use the convex majorizer (else the exact P_h).
    smoothing_mps : delta of the smoothed speed (m/s).

    Attributes
    ----------
    fly_sum : MX scalar, sum of P_fly over the segments (W).
    """

    def __init__(self, opti: ca.Opti, scenario: Scenario, velocities: ca.MX, *,
                 majorize: bool, smoothing_mps: float) -> None:
        self.opti, self.scenario = opti, scenario
        self.delta = float(smoothing_mps)
        n = scenario.N
        V = velocities
        speed = ca.sqrt(V[0, :] * V[0, :] + V[1, :] * V[1, :] + self.delta * self.delta)
        uav, fm = scenario.uav, scenario.flight_model
        self.dir_h = self.nu = None
        if majorize:
            self.dir_h = opti.parameter(2, n - 1)
            self.nu = opti.variable(1, n - 1)
            opti.subject_to(opti.bounded(self.delta, self.nu, np.inf))             # C22
            opti.subject_to(self.nu <= ca.sum1(self.dir_h * V[:2, :]))              # C21
            p_h = (flight.blade_parasite_power_w(uav, speed)
                   + flight.induced_power_w(uav, self.nu, fm))
        else:
            p_h = flight.horizontal_power_w(uav, speed, fm)
        self.fly_sum = ca.sum2(p_h) + uav.weight_n * ca.sum2(V[2, :])

    def set_point(self, traj: np.ndarray) -> None:
        """Directions d_j of the trajectory (N, 3) and the initial nu (tight at t_j)."""
        if self.dir_h is None:
            return
        sc = self.scenario
        d = unit_directions(sc, traj)
        self.opti.set_value(self.dir_h, d)
        ell = np.sum(d * np.diff(traj[:, :2], axis=0).T, axis=0) / sc.tau_s
        self.opti.set_initial(self.nu, np.maximum(ell, 2 * self.delta)[None, :])
