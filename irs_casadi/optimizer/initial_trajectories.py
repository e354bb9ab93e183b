"""Initial trajectories of Algorithm 3 and the projection onto the flight constraints.

- :func:`initial_trajectory`: the paper's start, a constant-speed polyline through every
  user (visiting order of the shortest tour, :func:`visiting_order`) at 100 m, blended
  towards the straight line when T is too short, then projected;
- :func:`tour_order`: other visiting orders (second shortest, nearest neighbour from
  either end, 2-opt), starts of ``initial_trajectory(order=...)``;
- :func:`straight_trajectory`: the straight line t0 -> tF (baseline ST);
- :func:`project_flight_constraints`: the closest trajectory (least squares) meeting
  C9-C14 (``flight_constraints.add_flight_constraints``, one IPOPT solve).

``alternating`` re-exports these names; ``multistart`` names starts built from them.
Positions are (N, 3) arrays in metres.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import casadi as ca
import numpy as np

from irs_casadi.system import Scenario, flight

from . import ipopt
from .flight_constraints import add_flight_constraints, flight_violation, is_flyable


def visiting_order(scenario: Scenario) -> list[int]:
    """Order in which the initial trajectory passes the users: shortest horizontal path
    t0 -> users -> tF (exhaustive for K <= 7, nearest neighbour beyond)."""
    t0 = np.asarray(scenario.t0_m)[:2]
    tf = np.asarray(scenario.tF_m)[:2]
    xy = scenario.users[:, :2]

    def length(order: Sequence[int]) -> float:
        pts = np.vstack([t0, xy[list(order)], tf])
        return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))

    if scenario.K <= 7:
        return list(min(itertools.permutations(range(scenario.K)), key=length))
    order: list[int] = []
    here = t0
    left = set(range(scenario.K))
    while left:
        k = min(left, key=lambda j: float(np.linalg.norm(xy[j] - here)))
        order.append(k)
        left.remove(k)
        here = xy[k]
    return order


def _path_length(scenario: Scenario, order: Sequence[int]) -> float:
    """Horizontal length of the path t0 -> users in ``order`` -> tF (m)."""
    pts = np.vstack([np.asarray(scenario.t0_m)[:2], scenario.users[list(order), :2],
                     np.asarray(scenario.tF_m)[:2]])
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def _nearest_neighbour(scenario: Scenario, start_xy: np.ndarray) -> list[int]:
    xy = scenario.users[:, :2]
    order: list[int] = []
    here, left = np.asarray(start_xy, dtype=float)[:2], set(range(scenario.K))
    while left:
        k = min(left, key=lambda j: (float(np.linalg.norm(xy[j] - here)), j))
        order.append(k)
        left.remove(k)
        here = xy[k]
    return order


def two_opt(scenario: Scenario, order: Sequence[int]) -> list[int]:
    """``order`` improved by 2-opt moves (segment reversals) on the open path t0 -> tF
    until none shortens it."""
    best, improved = list(order), True
    while improved:
        improved = False
        for i, j in itertools.combinations(range(len(best)), 2):
            cand = best[:i] + best[i:j + 1][::-1] + best[j + 1:]
            if _path_length(scenario, cand) < _path_length(scenario, best) - 1e-9:
                best, improved = cand, True
    return best


#: visiting orders besides the shortest tour (:func:`tour_order`)
TOURS = ("tour2", "nearest", "nearest-end", "2opt")


def tour_order(scenario: Scenario, name: str) -> list[int]:
    """A visiting order of the users named ``name`` (``TOURS``): "tour2" the second
    shortest path t0 -> users -> tF (exhaustive for K <= 7; beyond, the reverse of the
    shortest found); "nearest" nearest neighbour from t0; "nearest-end" nearest
    neighbour from tF, flown backwards; "2opt" the nearest-neighbour order from t0
    improved by 2-opt."""
    if name == "nearest":
        return _nearest_neighbour(scenario, scenario.t0_m)
    if name == "nearest-end":
        return _nearest_neighbour(scenario, scenario.tF_m)[::-1]
    if name == "2opt":
        return two_opt(scenario, _nearest_neighbour(scenario, scenario.t0_m))
    if name != "tour2":
        raise ValueError(f"tour: expected one of {TOURS}, got {name!r}")
    first = visiting_order(scenario)
    if scenario.K <= 7 and scenario.K > 1:
        ranked = sorted(itertools.permutations(range(scenario.K)),
                        key=lambda o: _path_length(scenario, o))
        return list(next(o for o in ranked if list(o) != first))
    return first[::-1]


def polyline_trajectory(scenario: Scenario, waypoints_m: np.ndarray) -> np.ndarray:
    """N positions at constant speed along a polyline through ``waypoints_m`` (W, 3)."""
    seg = np.linalg.norm(np.diff(waypoints_m, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.linspace(0.0, s[-1], scenario.N)
    return np.column_stack([np.interp(target, s, waypoints_m[:, i]) for i in range(3)])


def hover_polyline_trajectory(scenario: Scenario, waypoints_m: np.ndarray,
                              dwell_s: np.ndarray) -> np.ndarray:
    """N positions (N, 3) m along a polyline through ``waypoints_m`` (W, 3) at vmax,
    hovering ``dwell_s`` (W - 2,) s at each interior waypoint; the knot times are scaled
    to the mission ((N - 1) tau), so with sum(dwell_s) = the spare time it flies at vmax."""
    way = np.asarray(waypoints_m, dtype=float)
    seg = np.linalg.norm(np.diff(way, axis=0), axis=1)
    knots_t, knots_p = [0.0], [way[0]]
    for i, length in enumerate(seg):
        knots_t.append(knots_t[-1] + length / scenario.vmax_mps)
        knots_p.append(way[i + 1])
        if i < len(way) - 2:
            knots_t.append(knots_t[-1] + float(dwell_s[i]))
            knots_p.append(way[i + 1])
    t = np.arange(scenario.N) * scenario.tau_s
    kt = np.asarray(knots_t) * ((scenario.N - 1) * scenario.tau_s / knots_t[-1])
    kp = np.asarray(knots_p)
    return np.column_stack([np.interp(t, kt, kp[:, d]) for d in range(3)])


def straight_trajectory(scenario: Scenario, fixed_altitude_m: float | None = None
                        ) -> np.ndarray:
    """Straight line t0 -> tF at the constant speed D / ((N-1) tau) (baseline ST), every
    slot at ``fixed_altitude_m`` when given."""
    line = polyline_trajectory(scenario, np.vstack([scenario.t0_m, scenario.tF_m]))
    if fixed_altitude_m is not None:
        line[:, 2] = fixed_altitude_m
    return line


def project_flight_constraints(scenario: Scenario, trajectory_m: np.ndarray,
                               fixed_altitude_m: float | None = None) -> np.ndarray:
    """Closest trajectory (least squares) that satisfies C9-C14.

    Endpoints (C10, C11), box (C12), acceleration (C13) and speed (C14), built by
    ``flight_constraints.add_flight_constraints`` and solved once with IPOPT. Raises
    RuntimeError if IPOPT fails (or, for N = 2, if the endpoints are not flyable).
    """
    ref_np = np.asarray(trajectory_m, dtype=float)
    if scenario.N < 3:             # no free position: the endpoints are the trajectory
        traj = np.vstack([scenario.t0_m, scenario.tF_m]).astype(float)
        if not is_flyable(scenario, traj, fixed_altitude_m):
            raise RuntimeError("initial trajectory projection failed: the endpoints "
                               f"violate C12-C14: {flight_violation(scenario, traj)}")
        return traj
    opti = ca.Opti()
    fv = add_flight_constraints(opti, scenario, fixed_altitude_m=fixed_altitude_m)
    scale = max(float(np.max(scenario.tmax - scenario.tmin)), 1.0)
    ref = ca.DM(fv.interior(ref_np))
    opti.minimize(ca.sumsqr((fv.x - ref) / scale) / scenario.N)
    rows = fv.rows
    fv.set_bounds(opti, np.repeat(np.asarray(scenario.tmin)[:rows, None], scenario.N - 2, 1),
                  np.repeat(np.asarray(scenario.tmax)[:rows, None], scenario.N - 2, 1))
    fv.set_initial(opti, scenario, ref_np)
    ipopt.use_ipopt(opti, ipopt.PROJECTION_SETTINGS.options())
    out = ipopt.solve_opti(opti)
    if not out.ok:
        raise RuntimeError(f"initial trajectory projection failed: {out.status}")
    return fv.trajectory(scenario, out.sol.value(fv.x))


def initial_trajectory(scenario: Scenario, altitude_m: float = 100.0,
                       fixed_altitude_m: float | None = None,
                       order: Sequence[int] | None = None) -> np.ndarray:
    """The paper's initial trajectory: piecewise linear at ``altitude_m`` through all users
    between the start and the final point, constant speed, then projected onto the
    flight constraints (so the first SP2 starts from a flyable trajectory).

    If the tour is too long to fly within T at 90 % of V_max, it is blended towards the
    straight start-to-end line until it is not (docs/deviations.md). ``order``: another
    visiting order of the users (default :func:`visiting_order`; :func:`tour_order`).
    """
    alt = min(max(altitude_m, scenario.tmin[2]), scenario.tmax[2])
    order = visiting_order(scenario) if order is None else list(order)
    pts = [np.asarray(scenario.t0_m)]
    for k in order:
        pts.append(np.array([scenario.users[k, 0], scenario.users[k, 1], alt]))
    pts.append(np.asarray(scenario.tF_m))
    poly = polyline_trajectory(scenario, np.vstack(pts))
    if fixed_altitude_m is not None:
        poly[:, 2] = fixed_altitude_m
    # When T is too short to fly through every user, pull the polyline towards the
    # straight line (which is flyable whenever the endpoints are reachable at all).
    straight = straight_trajectory(scenario, fixed_altitude_m)
    for lam in np.linspace(1.0, 0.0, 11):
        cand = straight + lam * (poly - straight)
        speed = np.linalg.norm(flight.segment_velocities_mps(scenario, cand), axis=1)
        if np.max(speed) <= 0.9 * scenario.vmax_mps:
            poly = cand
            break
    else:
        poly = straight
    return project_flight_constraints(scenario, poly, fixed_altitude_m)


def initial_or_straight(scenario: Scenario, fixed_altitude_m: float | None = None
                        ) -> tuple[np.ndarray, str | None]:
    """(:func:`initial_trajectory`, None), or, when IPOPT cannot project the tour onto
    C9-C14 while the straight line t0 -> tF at constant speed flies, (that line, a note
    saying why) for the run's warnings. Seen: amax = 1e-9 m/s^2, where the projection
    reaches IPOPT's iteration limit and the line (no acceleration at all) is the start
    that flies. Raises the projection's RuntimeError when the line does not fly either.
    """
    try:
        return initial_trajectory(scenario, fixed_altitude_m=fixed_altitude_m), None
    except RuntimeError as exc:
        line = straight_trajectory(scenario, fixed_altitude_m)
        if not is_flyable(scenario, line, fixed_altitude_m):
            raise
        return line, (f"start: the paper's tour could not be used ({exc}); started from "
                      f"the straight line t0 -> tF, which flies")
