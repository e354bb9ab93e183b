"""Soundness of the motion-aware proof (issue 20, items 1 and 5).

The cell-graph bound must never prove infeasible a scenario with a design: the gain
bounds hold at sampled points of every cell, the max-filters are exact, and on
scenarios whose targets are raised to the largest common scale a flyable trajectory of
their own supports (time sharing on that fixed trajectory: a relaxation of the real
problem that the bound also relaxes), the bound's scale is at least that scale and no
proof fires. The reference cases (tests/reference) are not proved infeasible.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage, stats

from irs_casadi.optimizer import (
    cell_gains,
    feasibility,
    flight_constraints,
    gains,
    initial_trajectories,
    motion_bound,
    path_families,
)
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.system import Scenario, outage
from irs_casadi.workflows import regression

DATA = Path(__file__).parent / "data"
USERS7 = ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0), (100.0, 450.0, 0.0), (200.0, 100.0, 0.0),
          (150.0, 350.0, 0.0), (400.0, 400.0, 0.0), (100.0, 250.0, 0.0))
COARSE = motion_bound.MotionSettings(cells_per_side=50)


def _gain_table(sc: Scenario, traj: np.ndarray) -> dict[str, np.ndarray]:
    return {r: np.column_stack([outage.guaranteed_gain(sc, traj, k, r) for k in range(sc.K)])
            for r in ("sic", "nsic", "oma")}


def _trajectory_scale(sc: Scenario, g: dict[str, np.ndarray], allow_noma: bool,
                      lo: float = 0.0, hi: float = 4.0, steps: int = 12) -> float:
    """Largest s in [lo, hi] with an achievable time-sharing margin >= 0 for s R_min
    (bisection; lo when even lo fails)."""
    def ok(s: float) -> bool:
        return timesharing.relax(sc.replace(rmin_bps_hz=tuple(s * sc.rmin)), g,
                                 allow_noma).margin_bps_hz >= 0

    if ok(hi):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _random_route(sc: Scenario, rng: np.random.Generator, stops: int) -> np.ndarray:
    """t0 -> random stops (random altitudes) -> tF at vmax, the spare time hovering at
    the stops (random shares): a flyable trajectory (speed <= vmax, in the box)."""
    pts = [np.asarray(sc.t0_m)] + [rng.uniform(sc.tmin, sc.tmax) for _ in range(stops)] \
        + [np.asarray(sc.tF_m)]
    seg = np.array([np.linalg.norm(b - a) for a, b in itertools.pairwise(pts)])
    total = (sc.N - 1) * sc.tau_s
    while seg.sum() / sc.vmax_mps > total:            # shorten: pull stops towards t0-tF
        pts = [pts[0]] + [0.5 * (p + 0.5 * (pts[0] + pts[-1])) for p in pts[1:-1]] + [pts[-1]]
        seg = np.array([np.linalg.norm(b - a) for a, b in itertools.pairwise(pts)])
    dwell = rng.dirichlet(np.ones(stops)) * (total - seg.sum() / sc.vmax_mps)
    return initial_trajectories.hover_polyline_trajectory(sc, np.asarray(pts), dwell)


@pytest.mark.parametrize("kw", [{}, {"irs_variance": "m2", "nsic_mean": "paper"},
                                {"use_irs": False}, {"perfect_csi": True},
                                {"eps_oma": 0.2, "eps_nsic": 0.001, "a1_db": 3.0,
                                 "tmin_m": (0.0, 0.0, 50.0)}])
def test_column_gain_bounds_hold_at_sampled_points(kw: dict) -> None:
    sc = Scenario(N=20, users_m=((250.0, 250.0, 0.0), (10.0, 490.0, 0.0), (400.0, 30.0, 40.0)),
                  **kw)
    grid = cell_gains.CellGrid.over_box(sc, 10.0)
    ub = cell_gains.column_gain_bounds(sc, grid, layers=3)
    rng = np.random.default_rng(1)
    P = 6000
    pts = rng.uniform(sc.tmin, sc.tmax, (P, 3))
    pts[: P // 3, 2] = sc.tmin[2]                       # the best altitude of most cells
    pts[P // 3: P // 2, 2] = sc.tmax[2]
    near = rng.integers(0, sc.K, P // 4)                # points right above the users
    pts[-P // 4:, :2] = sc.users[near, :2] + rng.uniform(-3, 3, (P // 4, 2))
    pts = np.clip(pts, sc.tmin, sc.tmax)
    i = np.minimum(((pts[:, 0] - grid.x0) // grid.h).astype(int), grid.nx - 1)
    j = np.minimum(((pts[:, 1] - grid.y0) // grid.h).astype(int), grid.ny - 1)
    for role in ("sic", "nsic", "oma"):
        for k in range(sc.K):
            g = outage.guaranteed_gain(sc, pts, k, role)
            assert np.all(g <= ub[role][i, j, k]), (role, k)


def test_tabulated_quantile_is_an_upper_bound() -> None:
    rng = np.random.default_rng(2)
    rho = np.concatenate([10 ** rng.uniform(-10, 5.5, 3000), [0.0, 1e-9, 1e5, 3e5]])
    for eps in (0.01, 0.2, 0.001):
        exact = 0.5 * stats.ncx2.ppf(eps, 2.0, 2.0 * rho)
        assert np.all(cell_gains.g_upper(rho, eps) >= exact)
        assert np.all(cell_gains.g_upper(rho, eps) <= exact * 1.01 + 1e-3 * eps)


def test_psi_range_bound_covers_the_variance_interval() -> None:
    """The sparse-table bound of f over |mu| <= m, s2 in [v_lo, v_hi] lies above f on a
    fine sample of the interval, inside and outside the table."""
    rng = np.random.default_rng(4)
    m = 10 ** rng.uniform(-3, 1, 400)
    v_lo = m * m / 10 ** rng.uniform(-8, 5.5, 400)
    v_hi = v_lo * 10 ** rng.uniform(0, 3, 400)
    for eps in (0.01, 0.3):
        ub = cell_gains.gain_bound_from_stats(m, v_lo, v_hi, eps)
        for t in np.linspace(0.0, 1.0, 41):
            v = v_lo * (v_hi / v_lo) ** t
            assert np.all(outage.gain_from_stats(m, v, eps) <= ub)
    grid = cell_gains._rho_grid()
    r = np.concatenate([grid[rng.integers(0, grid.size, 500)], 10 ** rng.uniform(-9, 5, 500)])
    r = r[(r >= grid[0]) & (r <= grid[-1])]
    assert np.array_equal(cell_gains._cell_index(r, False),
                          np.clip(np.searchsorted(grid, r, "right") - 1, 0, grid.size - 2))
    assert np.array_equal(cell_gains._cell_index(r, True),
                          np.clip(np.searchsorted(grid, r, "left") - 1, 0, grid.size - 2))


def test_footprint_filter_is_exact() -> None:
    gr = motion_bound._Graph(Scenario(N=20), COARSE, True)
    a = np.random.default_rng(0).normal(size=gr.grid.shape)
    for r in (0.0, 3.0, 10.0, 17.3, 45.0):
        ref = ndimage.maximum_filter(a, footprint=gr.footprint(r), mode="constant",
                                     cval=-np.inf)
        assert np.array_equal(ref, gr.maxf(a, r))


def test_path_rates_are_a_subgradient() -> None:
    """The backtracked path's rate vector reproduces the DP value at its prices."""
    sc = Scenario(N=40, T_s=30.0)
    gr = motion_bound._Graph(sc, COARSE, True)
    lam = np.array([0.5, 0.3, 0.2])
    value, rate = motion_bound._evaluate(gr, lam)
    assert value == pytest.approx(float(lam @ rate), rel=1e-9)


@pytest.mark.parametrize("case", ["ps_k3_calibrated", "oma_k2_exact", "oma_k3_calibrated_rmin3p5",
                                  "ps_k3_1mhz_exact"])
def test_reference_cases_are_not_proved_infeasible(case: str) -> None:
    sc = regression.case_scenario(regression.CASES[case])
    assert feasibility.rate_bound_proof(sc) is None
    assert motion_bound.max_common_scale_upper_bound(sc) >= 1.0


def test_edge_of_a_certified_oma_design_is_not_proved_infeasible() -> None:
    """The 7-user OMA edge trajectory (a binary design at a thin margin): targets raised
    to the largest scale it supports are not proved infeasible."""
    sc = Scenario(users_m=USERS7, bandwidth_hz=1.0)
    traj = np.load(DATA / "binding_oma7_edge_trajectory.npy")
    assert flight_constraints.is_flyable(sc, traj)
    g = gains.ExactGains(sc).gain_table(traj)
    s = _trajectory_scale(sc, g, False, lo=1.0, hi=1.2, steps=8)
    assert s > 1.0
    edge = sc.replace(rmin_bps_hz=tuple(s * sc.rmin))
    assert motion_bound.motion_proof(edge, allow_noma=False) is None
    assert motion_bound.motion_bound(sc, False, stop_above=s).scale >= s
    # a finer grid steered by a coarser one's prices and cuts is still a bound
    steered = motion_bound.refined_bound(
        sc, False, motion_bound.MotionSettings(cells_per_side=50,
                                           refine=((100, 6.0), (150, 12.0))))
    assert steered.scale >= s and steered.cell_m < 500.0 / 50


#: bench_edge case 42 (seed 0): the 100-cell grid bounds its scale at 1.0026, 200 cells
#: at 0.9967
EDGE42 = dict(users_m=((410.6, 199.2, 0.0), (147.0, 138.6, 0.0), (180.5, 288.5, 0.0),
                       (263.9, 177.7, 0.0), (318.7, 337.9, 0.0)),
              T_s=73.5, bandwidth_hz=373.3, rmin_bps_hz=3.06, N=100)


def test_finer_grid_proves_what_the_coarse_one_cannot() -> None:
    sc = Scenario(**EDGE42)
    coarse = motion_bound.MotionSettings(refine=())
    assert motion_bound.motion_proof(sc, settings=coarse) is None
    found = motion_bound.motion_proof(sc)
    assert found is not None and "2.5 m cells" in found[1]
    res = motion_bound.refined_bound(sc, target=1.0)
    assert res.scale < 1.0 <= motion_bound.motion_bound(sc, settings=coarse).scale


@pytest.mark.parametrize("field, kw", [("refine", {"refine": ((50, 6.0),)}),
                                       ("refine", {"refine": ((300, 6.0), (200, 6.0))}),
                                       ("refine", {"refine": ((200, 0.0),)}),
                                       ("refine", {"refine": (200,)}),
                                       ("refine_within", {"refine_within": -0.1}),
                                       ("cells_per_side", {"cells_per_side": 0})])
def test_motion_settings_are_validated(field: str, kw: dict) -> None:
    with pytest.raises(ValueError, match=field):
        motion_bound.MotionSettings(**kw)


def test_small_instances_search_over_routes() -> None:
    """K = 2, few slots: the best of many random flyable routes (time sharing on each)
    supports a scale the bound never undercuts; at that scale no proof fires."""
    rng = np.random.default_rng(0)
    users = tuple((float(x), float(y), 0.0) for x, y in rng.uniform(50, 450, (2, 2)))
    sc = Scenario(users_m=users, N=12, T_s=30.0, bandwidth_hz=300.0, rmin_bps_hz=2.0)
    routes = [_random_route(sc, rng, int(rng.integers(1, 4))) for _ in range(400)]
    for traj in routes:
        assert flight_constraints.flight_violation(sc, traj)["speed_mps"] <= 1e-9
    # screen the routes by the OMA rate sum at peak power, search the best few exactly
    score = [np.min(np.log2(1 + sc.p_peak_w * _gain_table(sc, t)["sic"] / sc.noise_w).sum(0))
             for t in routes]
    best = 0.0
    for i in np.argsort(score)[-6:]:
        best = max(best, _trajectory_scale(sc, _gain_table(sc, routes[i]), True, steps=10))
    up = motion_bound.max_common_scale_upper_bound(sc)
    assert up >= best
    assert feasibility.rate_bound_proof(sc.replace(rmin_bps_hz=best * 2.0)) is None


def test_proof_fires_and_names_its_numbers() -> None:
    sc = Scenario(N=100, rmin_bps_hz=7.6)           # per-slot bound 7.76, motion ~7.52
    proof = feasibility.rate_bound_proof(sc)
    assert proof is not None and proof.name == "rate targets along every flyable path"
    assert "R_min = [7.6, 7.6, 7.6]" in proof.message and "x R_min" in proof.message
    assert feasibility.rate_bound_proof(sc.replace(rmin_bps_hz=7.0)) is None


#: certified study runs at the edge of their study (studies/results/*/data.json): the
#: largest K and R_min solved and certified, and the largest bandwidth (every one
#: solved and certified for PS and OMA at the committed commit)
EDGE_STUDY_RUNS = [
    ("number_of_users", "paper", {"users_m": 7, "N": 500}),
    ("number_of_users", "paper", {"users_m": 7, "T_s": 100.0, "N": 1000}),
    ("number_of_users-calibrated", "paper_calibrated", {"users_m": 4, "N": 500}),
    ("number_of_users-calibrated", "paper_calibrated", {"users_m": 5, "T_s": 100.0, "N": 1000}),
    ("rmin", "paper", {"rmin_bps_hz": 5.0}),
    ("rmin-calibrated", "paper_calibrated", {"rmin_bps_hz": 4.5}),
    ("sensitivity-bandwidth", "paper", {"bandwidth_hz": 3000.0}),
]


@pytest.mark.slow
@pytest.mark.parametrize("study, preset_name, ov", EDGE_STUDY_RUNS)
def test_certified_study_runs_at_the_edge_are_not_proved_infeasible(
        study: str, preset_name: str, ov: dict) -> None:
    from irs_casadi.system import paper_users_k, preset
    from irs_casadi.workflows import schemes

    ov = dict(ov)
    if "users_m" in ov:
        ov["users_m"] = paper_users_k(ov["users_m"])
    sc = preset(preset_name).replace(**ov)
    for name in ("ps", "oma"):
        sch = schemes.get_scheme(name)
        scen = sch.scenario(sc)
        assert motion_bound.motion_proof(scen, sch.allow_noma) is None, (study, name)
        assert motion_bound.max_common_scale_upper_bound(scen, sch.allow_noma) >= 1.0
        # nor by the families of paths, forced to split (a certified design exists)
        res = path_families.branch_and_bound(scen, sch.allow_noma, 1.0, time_budget_s=5.0,
                                             within=1.0)
        assert not res.proved, (study, name, res)


def test_gap_chain_on_flyable_routes() -> None:
    """On any flyable route: what time sharing achieves with exact gains <= the smallest
    scale refuted on exact gains <= the same with the column gain bounds along the route
    <= the cell-graph bound over every trajectory (bench_bound_gap's decomposition); each
    step up to the bisection's resolution. Fails if the column bounds undercut an exact
    gain on the route or the graph's DP undercuts a route it contains."""
    rng = np.random.default_rng(3)
    users = tuple((float(x), float(y), 0.0) for x, y in rng.uniform(50, 450, (3, 2)))
    sc = Scenario(users_m=users, N=40, T_s=40.0, bandwidth_hz=300.0, rmin_bps_hz=2.0)
    grid = cell_gains.CellGrid.over_box(sc, motion_bound._cell_m(sc, COARSE))
    cols = cell_gains.column_gain_bounds(sc, grid)
    up = motion_bound.motion_bound(sc, True, COARSE).scale
    top, steps = 4.0, 12
    res = top / 2**steps
    for _ in range(3):
        traj = _random_route(sc, rng, int(rng.integers(1, 4)))
        exact = _gain_table(sc, traj)
        cells = cell_gains.path_gain_bounds(sc, grid, traj, cols)
        for r in exact:
            assert np.all(cells[r] >= exact[r])
        achieved = _trajectory_scale(sc, exact, True, hi=top, steps=steps)
        refuted = timesharing.smallest_refuted_scale(sc, exact, True, top=top, steps=steps)
        refuted_cells = timesharing.smallest_refuted_scale(sc, cells, True, top=top,
                                                           steps=steps)
        assert achieved <= refuted
        assert refuted <= refuted_cells + res
        assert refuted_cells <= up + res


def test_smallest_refuted_scale_checks_its_arguments() -> None:
    sc = Scenario(N=20)
    g = _gain_table(sc, np.linspace(sc.t0_m, sc.tF_m, sc.N))
    with pytest.raises(ValueError, match="top"):
        timesharing.smallest_refuted_scale(sc, g, top=0.0)
    with pytest.raises(ValueError, match="steps"):
        timesharing.smallest_refuted_scale(sc, g, steps=-1)
    assert timesharing.smallest_refuted_scale(sc, g, top=1e-3) == np.inf


def test_layer_edges_cover_the_range_thin_at_the_bottom() -> None:
    e = cell_gains.layer_edges_m(100.0, 300.0, 24)
    assert e[0] == 100.0 and e[-1] == 300.0 and e.size == 25
    t = np.diff(e)
    assert np.all(t > 0) and np.allclose(t[1:] / t[:-1], cell_gains.Z_LAYER_RATIO)
    assert np.all(cell_gains.layer_edges_m(120.0, 120.0, 4) == 120.0)


def test_column_bound_is_tight_over_a_user() -> None:
    """Over a user at the lowest altitude the column's bound is within 1 % of the largest
    gain sampled in it (24 equal layers gave 1.7 %: the layers' thickness)."""
    sc = Scenario()
    grid = cell_gains.CellGrid.over_box(sc, 5.0)
    ub = cell_gains.column_gain_bounds(sc, grid)["oma"]
    rng = np.random.default_rng(2)
    for k in range(sc.K):
        u = sc.users[k]
        i, j = int((u[0] - grid.x0) // grid.h), int((u[1] - grid.y0) // grid.h)
        P = 3000
        t = np.column_stack([grid.x0 + grid.h * (i + rng.uniform(0, 1, P)),
                             grid.y0 + grid.h * (j + rng.uniform(0, 1, P)),
                             np.concatenate([np.full(P // 2, grid.zlo),
                                             rng.uniform(grid.zlo, grid.zhi, P - P // 2)])])
        best = outage.guaranteed_gain(sc, t, k, "oma").max()
        assert best <= ub[i, j, k] <= 1.01 * best


def test_smallest_refuted_scale_matches_a_hand_computed_capacity() -> None:
    """Two users, OMA, constant gains: time sharing reaches s R_min exactly while
    s (R_min / r_1 + R_min / r_2) <= 1, so the smallest refuted scale is
    1 / (R_min / r_1 + R_min / r_2), found to the bisection's resolution from above."""
    sc = Scenario(users_m=((100.0, 100.0, 0.0), (400.0, 400.0, 0.0)), N=10, rmin_bps_hz=1.0)
    snr = np.array([2.0**2.5 - 1.0, 2.0**4.0 - 1.0])          # rates 2.5 and 4 bit/s/Hz
    g = {"oma": np.tile(snr * sc.noise_w / sc.p_peak_w, (sc.N, 1))}
    want = 1.0 / (1.0 / 2.5 + 1.0 / 4.0)
    top, steps = 4.0, 12
    got = timesharing.smallest_refuted_scale(sc, g, allow_noma=False, top=top, steps=steps)
    assert want <= got <= want + top / 2**steps


#: three users and N = 40 where the bound of every path (a mixture of paths) lies 0.5-1.3 %
#: above R_min = 4.08-4.11 and the branch and bound proves them unreachable
#: (a seeded search over random scenarios, session 8)
BRANCH3 = dict(users_m=((475.2, 72.1, 0.0), (474.3, 155.9, 0.0), (211.7, 413.9, 0.0)),
               T_s=50.5, bandwidth_hz=588.1, N=40)


def test_families_partition_the_cell_paths() -> None:
    """At fixed prices the DP value of all paths is the larger of the values of the two
    families split by a box at one anchor, each no larger than the whole."""
    sc = Scenario(**BRANCH3, rmin_bps_hz=4.08)
    lam = np.array([0.2, 0.5, 0.3])
    whole = motion_bound._evaluate(motion_bound._Graph(sc, COARSE, True), lam)[0]
    gr = motion_bound._Graph(sc, COARSE, True)
    anchor = len(gr.lengths) // 2
    box = np.zeros(gr.grid.shape, dtype=bool)
    box[:20, :] = True
    parts = [motion_bound._evaluate(motion_bound._Graph(sc, COARSE, True, masks={anchor: m}),
                                    lam)[0] for m in (box, ~box)]
    assert max(parts) == pytest.approx(whole, rel=1e-12)
    assert min(parts) < whole                        # the split is not trivial here
    # an empty family has no path
    none = motion_bound._Graph(sc, COARSE, True, masks={anchor: np.zeros_like(box)})
    assert not np.isfinite(motion_bound._evaluate(none, lam)[0])


@pytest.mark.parametrize("box", [(0, 200, 0, 200), (3, 8, 10, 11), (5, 6, 0, 9), (0, 7, 0, 7)])
def test_split_halves_partition_the_box(box: tuple) -> None:
    i0, i1, j0, j1 = box
    whole = np.zeros((210, 210), dtype=int)
    whole[i0:i1, j0:j1] = 1
    cover = np.zeros_like(whole)
    halves = path_families.split_box(box)
    for b0, b1, c0, c1 in halves:
        assert b1 > b0 and c1 > c0                     # neither half is empty
        cover[b0:b1, c0:c1] += 1
    assert np.array_equal(cover, whole)                # disjoint, union the box


def test_branch_and_bound_proves_what_the_bound_of_every_path_cannot() -> None:
    sc = Scenario(**BRANCH3, rmin_bps_hz=4.08)
    assert feasibility.rate_bound_proof(sc) is None
    assert motion_bound.refined_bound(sc).scale > 1.01
    res = path_families.branch_and_bound(sc, True, 1.0, time_budget_s=60.0)
    assert res.proved and res.stop_reason == "proved" and res.closed >= 2 and res.splits
    proof = feasibility.no_design_proof(sc, True, 60.0)
    assert proof is not None and proof.name == "rate targets along every flyable path"
    assert "families by the UAV's position at t = " in proof.message
    assert "R_min = [4.08, 4.08, 4.08]" in proof.message


def test_branch_and_bound_never_refutes_what_a_flyable_trajectory_supports() -> None:
    """The capacity search's trajectory (flyable, OMA time-shared at peak power on the
    exact gains) supports scale c; forced to split (``within`` large), the search
    must not prove c unreachable, nor the targets of the small route search."""
    from irs_casadi.optimizer import capacity

    sc = Scenario(**BRANCH3, rmin_bps_hz=4.08)
    cr = capacity.max_common_scale(sc, initial_trajectories.initial_trajectory(sc))
    assert flight_constraints.is_flyable(sc, cr.trajectory_m) and cr.scale > 0.85
    res = path_families.branch_and_bound(sc, True, cr.scale, time_budget_s=8.0,
                                        within=1.0, min_box_m=60.0)
    assert not res.proved and res.nodes > 1
    assert res.stop_reason in ("time budget", "leaf open")


def test_branch_proof_budget_is_validated_and_kept_within_the_run_budget() -> None:
    from irs_casadi.optimizer import alternating
    from irs_casadi.workflows import options

    with pytest.raises(ValueError, match="branch_proof_s"):
        alternating.AlternatingSettings(branch_proof_s=-1.0)
    assert options.run_options(time_budget_s=5.0).alternating.branch_proof_s == 5.0
    assert options.run_options().alternating.branch_proof_s == 30.0
