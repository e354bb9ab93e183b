"""Flight constraints C9-C14: one CasADi builder and one NumPy check.

C9 v[n] = (t[n+1] - t[n]) / tau, C10 t[1] = t0, C11 t[N] = tF, C12 tmin <= t[n] <= tmax,
C13 ||v[n+1] - v[n]|| <= amax tau, C14 ||v[n]|| <= vmax (PAPER-NOTES 8: only the N - 1
segment velocities exist).

``add_flight_constraints`` writes them once into an Opti, with the endpoints fixed by
construction (C10, C11), the interior positions as variables inside a box given by
parameters (C12, or a trust region inside it), the velocities as variables tied to the
positions by C9 as linear equalities (which keeps the stiff C13 rows well conditioned)
and C13, C14 normalized to 1. Subproblem 2 (``trajectory``) and the projection onto
the flight constraints (``alternating.project_flight_constraints``) both use it.
``flight_violation`` / ``is_flyable`` check a NumPy trajectory against the same rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.system import Scenario, flight

#: relative tolerance of the speed and acceleration rows in ``is_flyable``
FEAS_TOL = 1e-6


@dataclass
class FlightVariables:
    """The trajectory variables of an Opti and the flight constraints on them.

    Attributes
    ----------
    x : MX (rows, N - 2), the free interior positions (m); rows = 2 (x, y) with a fixed
        altitude, else 3.
    positions : MX (3, N), [t0, interior, tF] (m).
    velocities : MX (3, N - 1) (m/s): the C9 variables, or diff(positions) / tau.
    velocity_variables : MX (3, N - 1) or None (velocities substituted).
    lb, ub : parameters (rows, N - 2) bounding ``x`` (C12, or a trust region in it).
    fixed_altitude_m : the altitude of every slot, or None.
    """

    x: ca.MX
    positions: ca.MX
    velocities: ca.MX
    velocity_variables: ca.MX | None
    lb: ca.MX
    ub: ca.MX
    fixed_altitude_m: float | None

    @property
    def rows(self) -> int:
        """Number of free coordinates per interior slot (2 or 3)."""
        return int(self.x.shape[0])

    def interior(self, trajectory_m: np.ndarray) -> np.ndarray:
        """The free coordinates (rows, N - 2) of a NumPy trajectory (N, 3)."""
        return np.asarray(trajectory_m, dtype=float)[1:-1, : self.rows].T

    def set_bounds(self, opti: ca.Opti, lo_m: np.ndarray, hi_m: np.ndarray) -> None:
        """Bounds (rows, N - 2) of the interior positions (m)."""
        opti.set_value(self.lb, lo_m)
        opti.set_value(self.ub, hi_m)

    def trust_bounds(self, scenario: Scenario, trajectory_m: np.ndarray,
                     radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """|t - t_j|_inf <= radius within the flight box, always containing t_j itself
        (rows, N - 2) each."""
        xi = self.interior(trajectory_m)
        lo = np.asarray(scenario.tmin)[: self.rows, None]
        hi = np.asarray(scenario.tmax)[: self.rows, None]
        return (np.minimum(np.maximum(lo, xi - radius_m), xi),
                np.maximum(np.minimum(hi, xi + radius_m), xi))

    def set_initial(self, opti: ca.Opti, scenario: Scenario, trajectory_m: np.ndarray) -> None:
        """Initial values of the positions and the velocity variables from (N, 3)."""
        if self.velocity_variables is not None:
            opti.set_initial(self.velocity_variables,
                             flight.segment_velocities_mps(scenario, trajectory_m).T)
        opti.set_initial(self.x, self.interior(trajectory_m))

    def trajectory(self, scenario: Scenario, x_value: Any) -> np.ndarray:
        """The (N, 3) trajectory (m) for a value of ``x`` (e.g. ``sol.value(x)``)."""
        x = np.asarray(x_value, dtype=float).reshape(self.rows, scenario.N - 2)
        traj = np.empty((scenario.N, 3))
        traj[0], traj[-1] = scenario.t0_m, scenario.tF_m
        traj[1:-1, : self.rows] = x.T
        if self.rows == 2:
            traj[1:-1, 2] = self.fixed_altitude_m
        return traj


def add_flight_constraints(opti: ca.Opti, scenario: Scenario, *,
                           fixed_altitude_m: float | None = None,
                           velocity_variables: bool = True) -> FlightVariables:
    """Add the trajectory variables and C9-C14 to ``opti`` (MX matrix rows over all slots).

    Parameters
    ----------
    opti : the Opti to extend.
    scenario : start, end, box, tau, vmax, amax.
    fixed_altitude_m : None, or the altitude (m) of every slot (the z row is not a
        variable then; the endpoints must be at that altitude).
    velocity_variables : keep the velocities as variables tied to the positions by C9
        (default); False substitutes v = diff(t) / tau.

    Returns
    -------
    FlightVariables; set the box parameters (``set_bounds``) before solving.

    Raises
    ------
    ValueError when N < 3 (no free position).
    """
    n, tau = scenario.N, scenario.tau_s
    if n < 3:
        raise ValueError(f"N: the flight constraints need N >= 3 free positions, got {n}")
    rows = 2 if fixed_altitude_m is not None else 3
    x = opti.variable(rows, n - 2)
    xint = x if fixed_altitude_m is None else ca.vertcat(
        x, ca.DM.ones(1, n - 2) * fixed_altitude_m)
    T = ca.horzcat(ca.DM(scenario.t0_m), xint, ca.DM(scenario.tF_m))      # C10, C11
    lb = opti.parameter(rows, n - 2)
    ub = opti.parameter(rows, n - 2)
    opti.subject_to(opti.bounded(lb, x, ub))                                 # C12
    v_var = None
    if velocity_variables:
        v_var = opti.variable(3, n - 1)
        opti.subject_to(ca.vec(T[:, 1:] - T[:, :-1] - tau * v_var) == 0)    # C9
        V = v_var
    else:
        V = (T[:, 1:] - T[:, :-1]) / tau
    opti.subject_to(ca.sum1(V * V) / scenario.vmax_mps**2 <= 1)              # C14
    dV = V[:, 1:] - V[:, :-1]
    opti.subject_to(ca.sum1(dV * dV) / (scenario.amax_mps2 * tau) ** 2 <= 1)  # C13
    return FlightVariables(x=x, positions=T, velocities=V, velocity_variables=v_var,
                           lb=lb, ub=ub, fixed_altitude_m=fixed_altitude_m)


def flight_violation(scenario: Scenario, trajectory_m: ArrayLike,
                     fixed_altitude_m: float | None = None) -> dict[str, float]:
    """Largest violation of C10-C14 (and of the fixed altitude) of a trajectory, NumPy.

    Parameters
    ----------
    trajectory_m : array (N, 3), positions (m).

    Returns
    -------
    dict "start_m", "end_m", "box_m", "acc_mps2", "speed_mps", "altitude_m": the
    largest violation of each constraint in its unit (0 when satisfied).
    """
    t = np.asarray(trajectory_m, dtype=float)
    v = flight.segment_velocities_mps(scenario, t)
    out = {
        "start_m": float(np.max(np.abs(t[0] - scenario.t0_m))),
        "end_m": float(np.max(np.abs(t[-1] - scenario.tF_m))),
        "box_m": float(max(np.max(scenario.tmin - t), np.max(t - scenario.tmax), 0.0)),
        "speed_mps": float(max(np.max(np.linalg.norm(v, axis=1)) - scenario.vmax_mps, 0.0)),
        "acc_mps2": 0.0, "altitude_m": 0.0,
    }
    if len(v) >= 2:
        acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / scenario.tau_s
        out["acc_mps2"] = float(max(np.max(acc) - scenario.amax_mps2, 0.0))
    if fixed_altitude_m is not None:
        out["altitude_m"] = float(np.max(np.abs(t[:, 2] - fixed_altitude_m)))
    return out


def is_flyable(scenario: Scenario, trajectory_m: ArrayLike,
               fixed_altitude_m: float | None = None) -> bool:
    """True when every violation of ``flight_violation`` is within tolerance: 1e-6 m for
    positions, ``FEAS_TOL`` relative for speed and acceleration."""
    viol = flight_violation(scenario, trajectory_m, fixed_altitude_m)
    scale = {"start_m": 1e-6, "end_m": 1e-6, "box_m": 1e-6, "altitude_m": 1e-6,
             "speed_mps": FEAS_TOL * scenario.vmax_mps,
             "acc_mps2": FEAS_TOL * scenario.amax_mps2 + 1e-6}
    return all(viol[key] <= scale[key] for key in viol)
