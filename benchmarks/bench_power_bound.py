"""A lower bound on the average total power from the cell graph with rate prices
(issue 20, item 6, the stretch): measured, not part of the package.

    OMP_NUM_THREADS=1 python benchmarks/bench_power_bound.py RESULT.json [...] \
        [--cells 100] [--block-cells 6,24]

For a certified design (a ``result.json`` of ``python -m irs_casadi.solve``) the table
compares its total power with two lower bounds valid for every design of its scenario:

- ``physical``: ``flight.lower_bound_w``, the straight flight from t0 to tF at the best
  speed (no rate target and no communication power enter);
- ``lagrangian``: weak duality on the rate targets C5 over the cell graph of
  ``optimizer.motion_bound`` (the same cells, blocks, footprints and slot values):
  for prices lambda >= 0 (W per bit/s/Hz and slot),

      LB(lambda) = min over cell paths [ sum over blocks L / (N - 1) g(sd / (L tau))
                                         - sum over slots phi_lambda ]
                   + lambda . N (R_min - 1e-6) + G (z_F - z_0) / ((N - 1) tau),

  where a block of L segments joins anchor cells at horizontal set distance sd (at most
  the UAV's displacement between them), g is the non-decreasing convex minorant of the
  horizontal power (P* up to the minimum-power speed v*, P_h above it; by Jensen the mean
  of P_h over a block is at least g of its mean speed, which is at least sd / (L tau)),
  and phi_lambda bounds lambda . r - p / N of a slot from above over the slot's disk
  around an anchor (``slot_values``: OMA options water-filled against the price 1 / N of
  the communication power, NOMA pairs at their peak-power value with no power cost, both
  at ``motion_bound``'s column gain bounds). lambda runs along the feasibility bound's
  prices, scaled by t (a log grid over 1e-2..1e4, then golden section); every value
  printed is an LB at some lambda, hence a bound.

``gap`` is (design total - bound) / design total; ``!`` marks a bound above
the design (it would be unsound). The issue asks for a certified gap only if the bound is
within 5 % of the designs on the bench_binding rows; this measures whether it is.
"""

from __future__ import annotations

import math
import time

import numpy as np
from _cli import existing_files, nonnegative_int, number_list, parser, positive_int

from irs_casadi.optimizer import motion_bound
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.results import load_result
from irs_casadi.system import Scenario, flight
from irs_casadi.workflows import schemes

#: rate tolerance of a certified design's C5 (bit/s/Hz): the bound prices R_min - this
RATE_TOL = 1e-6


def minorant_w(sc: Scenario, speed_mps: np.ndarray) -> np.ndarray:
    """g: P* (lowered by 1e-9 relative: the minimizer is numerical) up to v*, P_h above.

    g is a convex minorant of P_h only if P_h is convex above v*: checked on a grid up to
    twice vmax (second differences), RuntimeError otherwise."""
    v_star, p_star = flight.min_power_speed(sc)
    v = np.linspace(v_star, 2.0 * sc.vmax_mps, 4001)
    p = flight.horizontal_power_w(sc.uav, v, sc.flight_model)
    if np.min(p[:-2] - 2.0 * p[1:-1] + p[2:]) < -1e-9 * p_star:
        raise RuntimeError("P_h is not convex above its minimum-power speed: no minorant")
    x = np.asarray(speed_mps, dtype=float)
    out = np.full(x.shape, p_star * (1.0 - 1e-9))
    hi = x > v_star
    out[hi] = flight.horizontal_power_w(sc.uav, x[hi], sc.flight_model)
    return out


def block_costs(gr: motion_bound._Graph, sc: Scenario) -> dict[int, tuple[np.ndarray, ...]]:
    """Per block length L: the footprint's offsets (di, dj) and their flight costs (W)."""
    costs = {}
    for L in set(gr.lengths):
        foot = gr.footprint(L * gr.step)
        R = foot.shape[0] // 2
        di, dj = np.nonzero(foot)
        di, dj = di - R, dj - R
        sd = np.hypot(np.maximum(np.abs(di) - 1, 0), np.maximum(np.abs(dj) - 1, 0)) * gr.h
        costs[L] = (di, dj, L / (sc.N - 1) * minorant_w(sc, sd / (L * sc.tau_s)))
    return costs


def slot_values(gr: motion_bound._Graph, sc: Scenario, lam: np.ndarray) -> np.ndarray:
    """phi (nx, ny): per column, the largest lambda . r - p / N of one slot (W).

    OMA options: max over 0 <= x <= 1 of lambda_k log2(1 + a x) - P x / N (a = the SNR
    at peak power P at the column's gain bound; the maximizer is the water level
    x = lambda_k N / (P ln 2) - 1 / a clipped to [0, 1]). NOMA pairs: their peak-power
    value (``motion_bound``'s), with no power cost subtracted (p >= 0: still an upper
    bound). Not transmitting is worth 0.
    """
    best = np.zeros(gr.a.shape[0])
    oma, noma = ~gr.noma, gr.noma
    if oma.any():
        w = lam[gr.u1[oma]][None, :]
        a = gr.a[:, oma]
        with np.errstate(divide="ignore"):
            x = np.clip(w * sc.N / (sc.p_peak_w * math.log(2.0)) - 1.0 / a, 0.0, 1.0)
        val = w * np.log2(1.0 + a * x) - sc.p_peak_w / sc.N * x
        best = np.maximum(best, val.max(axis=1))
    if noma.any():
        w1 = lam[gr.u1[noma]][None, :]
        w2 = lam[gr.u2[noma]][None, :]
        pv = timesharing.weighted_best_split(w1, w2, gr.a[:, noma], gr.b[:, noma],
                                             np.ones_like(w1, dtype=bool))[0]
        best = np.maximum(best, pv.max(axis=1))
    return best.reshape(gr.grid.shape)


def best_path_value(gr: motion_bound._Graph, phi: np.ndarray, costs: dict) -> float:
    """max over cell paths of (rates valued by phi - flight cost): -min of the bracket."""
    cache: dict[int, np.ndarray] = {}

    def mr(i: int) -> np.ndarray:
        if i not in cache:
            cache[i] = gr.maxf(phi, i * gr.step)
        return cache[i]

    V = np.where(gr.start, 0.0, -np.inf)
    nx, ny = phi.shape
    for L in gr.lengths:
        out, inn = motion_bound._halves(L)
        W = V + phi + sum((mr(i) for i in out), np.zeros_like(phi))
        di, dj, cost = costs[L]
        R = int(np.abs(di).max())
        pad = np.full((nx + 2 * R, ny + 2 * R), -np.inf)
        pad[R:R + nx, R:R + ny] = W
        nxt = np.full(phi.shape, -np.inf)
        for a, b, c in zip(di, dj, cost, strict=True):
            np.maximum(nxt, pad[R - a:R - a + nx, R - b:R - b + ny] - c, out=nxt)
        V = nxt + sum((mr(i) for i in inn), np.zeros_like(phi))
    return float(np.where(gr.end, V + phi, -np.inf).max())


def _golden(f, a: float, b: float, steps: int = 16) -> None:
    """Golden-section search of a concave f on [a, b] (f caches its values)."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(steps):
        c1, c2 = b - ratio * (b - a), a + ratio * (b - a)
        if f(c1) < f(c2):
            a = c1
        else:
            b = c2


def lagrangian_bound(sc: Scenario, allow_noma: bool, cells: int, block_cells: float,
                     rounds: int = 0) -> tuple[float, float]:
    """(best LB found (W), its price scale t along the feasibility bound's prices).

    LB is concave in the log prices' scale along a ray; after the scale search,
    ``rounds`` rounds of golden sections over each user's log price in turn (every value
    tried is a bound; the search only picks the largest)."""
    st = motion_bound.MotionSettings(cells_per_side=cells, block_cells=block_cells, refine=())
    prices = motion_bound.motion_bound(sc, allow_noma, st).prices
    gr = motion_bound._Graph(sc, st, allow_noma)
    costs = block_costs(gr, sc)
    act = np.flatnonzero(sc.rmin > 0)
    need = sc.N * np.maximum(sc.rmin[act] - RATE_TOL, 0.0)
    vert = sc.uav.weight_n * (sc.tF_m[2] - sc.t0_m[2]) / flight.flight_time_s(sc)
    d0 = np.log(np.maximum(prices[act], 1e-300) / float(prices[act] @ need))
    seen: dict[tuple[float, ...], float] = {}

    def lb(logs: np.ndarray) -> float:
        key = tuple(np.round(logs, 12))
        if key not in seen:
            lam = np.zeros(sc.K)
            lam[act] = np.exp(logs)
            phi = slot_values(gr, sc, lam)
            seen[key] = -best_path_value(gr, phi, costs) + float(lam[act] @ need) + vert
        return seen[key]

    grid = np.linspace(math.log(1e-2), math.log(1e4), 13)
    k = int(np.argmax([lb(d0 + u) for u in grid]))
    _golden(lambda u: lb(d0 + u), grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)])
    for _ in range(rounds):
        for i in range(act.size):
            base = np.array(max(seen, key=seen.get))

            def along(u: float, i: int = i, base: np.ndarray = base) -> float:
                logs = base.copy()
                logs[i] = u
                return lb(logs)

            _golden(along, base[i] - 3.0, base[i] + 3.0, steps=12)
    best = np.array(max(seen, key=seen.get))
    return seen[tuple(best)], float(np.exp(best - d0).mean())


def row(path: str, cells: int, blocks: list[float], rounds: int) -> dict:
    """The bounds of one certified result."""
    res = load_result(path)
    sc = res.scenario_obj()
    allow_noma = schemes.get_scheme(res.scheme).allow_noma
    total = float(res.objective["total_w"])
    out = {"result": path, "scheme": res.scheme, "K": sc.K, "N": sc.N,
           "design total W": total, "design fly W": float(res.objective["fly_w"]),
           "physical W": flight.lower_bound_w(sc)}
    out["physical gap %"] = 100.0 * (total - out["physical W"]) / total
    for b in blocks:
        t = time.perf_counter()
        val, scale = lagrangian_bound(sc, allow_noma, cells, b, rounds)
        out[f"lagr {b:g} cells W"] = val
        out[f"lagr {b:g} gap %"] = 100.0 * (total - val) / total
        out[f"lagr {b:g} t"] = scale
        out[f"lagr {b:g} s"] = time.perf_counter() - t
    return out


def main() -> None:
    ap = parser(__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="result.json files of certified designs")
    ap.add_argument("--cells", type=positive_int, default=100, help="cells per side (default 100)")
    ap.add_argument("--block-cells", default="6,24",
                    help="block lengths in cells, comma-separated (default 6,24)")
    ap.add_argument("--rounds", type=nonnegative_int, default=0,
                    help="rounds of per-user price searches after the scale search")
    args = ap.parse_args()
    blocks = number_list(ap, "--block-cells", args.block_cells)
    if not blocks or min(blocks) <= 0:
        ap.error(f"--block-cells: positive numbers separated by commas, got {args.block_cells!r}")
    existing_files(ap, args.results)
    rows = [row(p, args.cells, blocks, args.rounds) for p in args.results]
    keys = [k for k in rows[0] if k != "result"]
    print("| result | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for r in rows:
        vals = []
        for k in keys:
            v = r[k]
            text = f"{v:.4g}" if isinstance(v, float) else str(v)
            if k.endswith("W") and not k.startswith("design") and isinstance(v, float) \
                    and v > r["design total W"]:
                text += " !"
            vals.append(text)
        print(f"| {r['result']} | " + " | ".join(vals) + " |")


if __name__ == "__main__":
    main()
