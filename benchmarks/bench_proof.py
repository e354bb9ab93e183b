"""Benchmark of the motion-aware proof of infeasibility: tightness and cost.

    OMP_NUM_THREADS=1 python benchmarks/bench_proof.py [--quick]

For each case the table gives the feasibility bracket on the largest common scale s of
the targets (s R_min reachable by some design):

- ``lower``: a design: the best of a few waypoint tours (t0 -> users at the lowest
  altitude -> tF at full speed, the spare time spread as hovering over the users), each
  with the time-sharing relaxation's achievable margin on that fixed trajectory (a
  lower bound on what that trajectory supports with time sharing; the binary rounding
  is within a slot or two at these N);
- ``upper``: ``motion_bound.max_common_scale_upper_bound`` (the scale the cell-graph
  bound proves unreachable), with its cost (wall and process CPU seconds: the machine
  is shared);
- ``per-slot``: the same scale for the per-slot proof (``feasibility.rate_bound_proof``)
  by bisection on its time-sharing part alone (N <= 100 only: seconds per call at N = 500);
- ``gap``: upper / lower - 1;
- ``fire`` and ``miss``: CPU seconds of the proof itself (``motion_bound.motion_proof``,
  the grids it refines through near its target) at the targets scaled to 1.005 x upper
  (it must fire: ``*`` if it does not) and to lower (it must not: ``!`` if it does), the
  latter its worst case (every grid tried).
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from _cli import parser

from irs_casadi.optimizer import feasibility, initial_trajectories, motion_bound
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.system import Scenario, outage


def tour_trajectory(sc: Scenario, order: list[int], dwell: np.ndarray) -> np.ndarray:
    """t0 -> users (in ``order``, at the lowest altitude) -> tF at vmax, hovering over
    user order[i] a share dwell[i] of the spare time; positions (N, 3) at the slots."""
    z = float(sc.tmin[2])
    way = [np.asarray(sc.t0_m)] + [np.array([*sc.users[k][:2], z]) for k in order] \
        + [np.asarray(sc.tF_m)]
    way = [np.clip(w, sc.tmin, sc.tmax) for w in way]
    seg = [float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(way)]
    total = (sc.N - 1) * sc.tau_s
    spare = total - sum(seg) / sc.vmax_mps
    if spare < 0:
        raise ValueError("tour too long")
    dwell = np.asarray(dwell, float) / max(float(np.sum(dwell)), 1e-12) * spare
    return initial_trajectories.hover_polyline_trajectory(sc, np.asarray(way), dwell)


def trajectory_scale(sc: Scenario, traj: np.ndarray, allow_noma: bool = True,
                     hi: float = 4.0, steps: int = 12) -> float:
    """Largest common scale in [0, hi] of the targets that the time-sharing relaxation
    reaches on a fixed trajectory (achievable margin >= 0), by bisection."""
    roles = ("sic", "nsic", "oma") if allow_noma else ("oma",)
    gains = {r: np.column_stack([outage.guaranteed_gain(sc, traj, k, r) for k in range(sc.K)])
             for r in roles}
    rmin = sc.rmin

    def ok(s: float) -> bool:
        return timesharing.relax(sc.replace(rmin_bps_hz=tuple(s * rmin)), gains,
                                 allow_noma).margin_bps_hz >= 0

    lo = 0.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def nearest_order(sc: Scenario) -> list[int]:
    left, p, order = list(range(sc.K)), np.asarray(sc.t0_m)[:2], []
    while left:
        k = min(left, key=lambda i: float(np.linalg.norm(sc.users[i][:2] - p)))
        order.append(k)
        left.remove(k)
        p = sc.users[k][:2]
    return order


def tour_lower(sc: Scenario, allow_noma: bool = True, hi: float = 4.0, tries: int = 6,
               seed: int = 0) -> float:
    """Best trajectory_scale over a few tours (nearest-neighbour order, random dwells)."""
    rng = np.random.default_rng(seed)
    order = nearest_order(sc)
    best = 0.0
    for i in range(tries):
        dwell = np.ones(sc.K) if i == 0 else rng.dirichlet(np.ones(sc.K))
        try:
            traj = tour_trajectory(sc, order, dwell)
        except ValueError:
            return best
        best = max(best, trajectory_scale(sc, traj, allow_noma, hi))
    return best


def per_slot_scale(sc: Scenario) -> float:
    """Smallest scale the per-slot proof (time sharing at the per-slot gain bounds of
    ``feasibility.gain_upper_bounds``) proves unreachable (bisection, 10 steps)."""
    ub = feasibility.gain_upper_bounds(sc)
    rmin = sc.rmin

    def fires(s: float) -> bool:
        return timesharing.relax(sc.replace(rmin_bps_hz=tuple(s * rmin)), ub, True).infeasible

    lo, hi = 0.0, 1.0
    while not fires(hi):
        lo, hi = hi, 2 * hi
    for _ in range(10):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fires(mid) else (mid, hi)
    return hi


def cases(quick: bool) -> dict[str, tuple[Scenario, bool]]:
    rng = np.random.default_rng(3)
    users6 = tuple((float(x), float(y), 0.0) for x, y in rng.uniform(0, 500, (6, 2)))
    k6 = dict(users_m=users6, bandwidth_hz=300.0, T_s=60.0, rmin_bps_hz=2.5)
    out = {
        "default N=100": (Scenario(N=100), True),
        "K6 300 Hz T60 N100 OMA": (Scenario(**k6, N=100), False),
        "K6 300 Hz T60 N100 NOMA": (Scenario(**k6, N=100), True),
        "K2 300 Hz T40 N100": (Scenario(users_m=users6[:2], bandwidth_hz=300.0, T_s=40.0,
                                        N=100), True),
    }
    if not quick:
        out["default N=500"] = (Scenario(), True)
        out["K6 300 Hz T60 N500 NOMA"] = (Scenario(**k6, N=500), True)
    return out


def main() -> None:
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 100 cases only")
    args = ap.parse_args()
    print(f"{'case':28s} {'lower':>8s} {'upper':>8s} {'gap':>7s} {'wall':>7s} {'cpu':>7s} "
          f"{'per-slot':>9s} {'fire':>8s} {'miss':>8s}")
    for name, (sc, noma) in cases(args.quick).items():
        t, c = time.perf_counter(), time.process_time()
        up = motion_bound.max_common_scale_upper_bound(sc, noma)
        el, cpu = time.perf_counter() - t, time.process_time() - c
        low = tour_lower(sc, noma, hi=up)
        ps = f"{per_slot_scale(sc):9.4f}" if sc.N <= 100 else f"{'-':>9s}"
        fire, miss = (proof_cost(sc, noma, s, want) for s, want in ((1.005 * up, True),
                                                                   (low, False)))
        print(f"{name:28s} {low:8.4f} {up:8.4f} {up / low - 1:7.1%} {el:6.2f}s {cpu:6.2f}s {ps}"
              f" {fire:>8s} {miss:>8s}")


def proof_cost(sc: Scenario, noma: bool, scale: float, want: bool) -> str:
    """CPU seconds of ``motion_proof`` at the targets scaled by ``scale``, flagged when it
    does not give the answer ``want`` (fires / does not fire)."""
    c = time.process_time()
    fired = motion_bound.motion_proof(sc.replace(rmin_bps_hz=tuple(scale * sc.rmin)),
                                      noma) is not None
    flag = "" if fired == want else ("*" if want else "!")
    return f"{time.process_time() - c:.2f}s{flag}"


if __name__ == "__main__":
    main()
