"""Subproblem 1 (scheduling and power allocation): optimality, constraints, failures."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy import optimize

from irs_casadi.optimizer import scheduling as sp1
from irs_casadi.optimizer.scheduling import dual as sp1_dual
from irs_casadi.optimizer.scheduling import problem as sp1_problem
from irs_casadi.optimizer.scheduling import proofs as sp1_proofs
from irs_casadi.system import Schedule, noma, outage
from irs_casadi.system.scenario import Scenario

ROLES = ("sic", "nsic", "oma")


def gain_table(sc: Scenario, traj: np.ndarray) -> dict[str, np.ndarray]:
    return {r: np.stack([outage.guaranteed_gain(sc, traj, k, r) for k in range(sc.K)], axis=1)
            for r in ROLES}


def line(sc: Scenario, z_m: float = 120.0) -> np.ndarray:
    t = np.linspace(sc.t0_m, sc.tF_m, sc.N)
    t[:, 2] = z_m
    return t


def random_instance(seed: int, N: int = 3, K: int = 2) -> tuple[Scenario, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    users = tuple((float(x), float(y), 0.0) for x, y in rng.uniform(0, 500, (K, 2)))
    sc = Scenario(N=N, users_m=users, rmin_bps_hz=float(rng.uniform(1.5, 5.0)))
    traj = np.stack([rng.uniform(0, 500, N), rng.uniform(0, 500, N),
                     rng.uniform(100, 300, N)], axis=1)
    return sc, gain_table(sc, traj)


# ---------------------------------------------------------------------- independent reference
def reference_power_w(sc: Scenario, g: dict[str, np.ndarray], sch: np.ndarray) -> float:
    """Minimum average power of a fixed schedule, by SLSQP in the per-slot rates.

    Written from the rate formulas directly (not the module's helpers): the SIC/OMA
    user needs p1 = (2^r1 - 1) s2 / f, the non-SIC user p2 = (2^r2 - 1)(p1 g + s2)/g
    with g = min(f_k'^nsic, f_k^sic).
    """
    N, K, s2, pk, R = sc.N, sc.K, sc.noise_w, sc.p_peak_w, sc.rmin
    served = sch[:, 0] >= 0
    nom = served & (sch[:, 0] != sch[:, 1])
    for k in range(K):
        if not np.any(sch == k):
            return np.inf

    def powers(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p1, p2 = np.zeros(N), np.zeros(N)
        for n in range(N):
            k, j = sch[n]
            if k < 0:
                continue
            if k == j:
                p1[n] = (2 ** x[n] - 1) * s2 / g["oma"][n, k]
            else:
                f = g["sic"][n, k]
                gg = min(g["nsic"][n, j], f)
                p1[n] = (2 ** x[n] - 1) * s2 / f
                p2[n] = (2 ** x[N + n] - 1) * (p1[n] * gg + s2) / gg
        return p1, p2

    ref = (2 ** R.max() - 1) * s2 / np.median(g["oma"])
    cons = [{"type": "ineq", "fun": lambda x: (pk - sum(powers(x))) / ref}]
    for k in range(K):
        a = np.concatenate([(sch[:, 0] == k).astype(float), ((sch[:, 1] == k) & nom) * 1.0])
        cons.append({"type": "ineq", "fun": lambda x, a=a, k=k: a @ x / N - R[k]})
    ub = np.concatenate([np.where(served, 40.0, 0.0), np.where(nom, 40.0, 0.0)])
    best = np.inf
    rng = np.random.default_rng(0)
    for _ in range(2):
        x0 = np.where(ub > 0, R.max() * K * rng.uniform(0.5, 1.5, 2 * N), 0.0)
        res = optimize.minimize(lambda x: sum(p.sum() for p in powers(x)) / N / ref, x0,
                                method="SLSQP", bounds=list(zip(np.zeros(2 * N), ub, strict=True)),
                                constraints=cons, options={"ftol": 1e-12, "maxiter": 500})
        if res.success and all(np.all(c["fun"](res.x) >= -1e-7) for c in cons):
            best = min(best, res.fun * ref)
    return best


def brute_force_w(sc: Scenario, g: dict[str, np.ndarray], allow_noma: bool) -> float:
    K = sc.K
    opts = [(-1, -1)] + [(k, k) for k in range(K)]
    if allow_noma:
        opts += [(k, j) for k in range(K) for j in range(K) if k != j]
    return min(reference_power_w(sc, g, np.array([opts[c] for c in combo]))
               for combo in itertools.product(range(len(opts)), repeat=sc.N))


def check_allocation(sc: Scenario, g: dict[str, np.ndarray], res: sp1.SchedulingResult) -> None:
    """Binary schedule, C3, C4, C5 and SIC stage I at the returned powers."""
    assert res.status == "solved", res.message
    sch, p, s2 = res.schedule, res.power_w, sc.noise_w
    N, K = sc.N, sc.K
    assert sch.shape == (N, 2) and sch.dtype.kind == "i"
    assert np.all((sch >= -1) & (sch < K))
    assert np.all((sch[:, 0] < 0) == (sch[:, 1] < 0))
    served = np.zeros((N, K), dtype=bool)
    on = sch[:, 0] >= 0
    served[np.flatnonzero(on), sch[on, 0]] = True
    served[np.flatnonzero(on), sch[on, 1]] = True
    assert np.all(p >= 0) and np.all(p[~served] == 0)
    assert np.all(p.sum(axis=1) <= sc.p_peak_w * (1 + 1e-9))                         # C4
    n = np.arange(N)
    rate = np.zeros((N, K))
    oma = on & (sch[:, 0] == sch[:, 1])
    nom = on & (sch[:, 0] != sch[:, 1])
    k, j = sch[:, 0], sch[:, 1]
    rate[n[oma], k[oma]] = np.log2(1 + p[n[oma], k[oma]] * g["oma"][n[oma], k[oma]] / s2)
    fk = g["sic"][n[nom], k[nom]]
    pk, pj = p[n[nom], k[nom]], p[n[nom], j[nom]]
    rate[n[nom], k[nom]] = np.log2(1 + pk * fk / s2)
    own = noma.rate_interfered_bps_hz(pj, pk, g["nsic"][n[nom], j[nom]], s2)
    stage1 = np.log2(1 + pj * fk / (pk * fk + s2))
    # the design's non-SIC rate: at the stage-I min rounded down for the conditioning of
    # its decoding threshold (noma.RateModel.design_nsic_gain), never above either rate
    gd = noma.RateModel(s2).design_nsic_gain(g["nsic"][n[nom], j[nom]], fk, sc.p_peak_w)
    rate[n[nom], j[nom]] = noma.rate_interfered_bps_hz(pj, pk, gd, s2)
    np.testing.assert_allclose(res.rate_bps_hz, rate, rtol=1e-12, atol=1e-12)
    # SIC stage I: the SIC user decodes the non-SIC user's message first
    assert np.all(res.rate_bps_hz[n[nom], j[nom]] <= stage1 * (1 + 1e-12) + 1e-12)
    assert np.all(res.rate_bps_hz[n[nom], j[nom]] <= own * (1 + 1e-12) + 1e-12)
    assert np.all(rate.mean(axis=0) >= sc.rmin)                                      # C5
    assert res.comm_power_w == pytest.approx(p.sum(axis=1).mean(), rel=1e-12)


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def paper60() -> tuple[Scenario, dict[str, np.ndarray]]:
    sc = Scenario(N=60)
    return sc, gain_table(sc, line(sc))


@pytest.fixture(scope="module")
def paper60_result(paper60) -> sp1.SchedulingResult:
    sc, g = paper60
    return sp1.solve_scheduling(sc, g)


# ---------------------------------------------------------------------- tests
def test_settings_validate_and_name_the_field():
    for kw, field in ((dict(zeta=0.0), "zeta"), (dict(eta=-1.0), "eta"),
                      (dict(max_sca_iter=0), "max_sca_iter"), (dict(tol=0.0), "tol"),
                      (dict(method="cvx"), "method"), (dict(rounding="random"), "rounding"),
                      (dict(idle_threshold=1.0), "idle_threshold"),
                      (dict(max_options_per_slot=0), "max_options_per_slot"),
                      (dict(prune_margin=-1.0), "prune_margin"),
                      (dict(allow_noma="yes"), "allow_noma"),
                      (dict(ipopt_print_level=20), "ipopt_print_level")):
        with pytest.raises(ValueError, match=f"^{field}"):
            sp1.SchedulingSettings(**kw)


def test_gains_are_validated(paper60):
    sc, g = paper60
    with pytest.raises(ValueError, match=r"^gains"):
        sp1.solve_scheduling(sc, {**g, "oma": g["oma"][:-1]})
    with pytest.raises(ValueError, match=r"^gains"):
        sp1.solve_scheduling(sc, {"oma": g["oma"]})            # NOMA needs sic and nsic
    with pytest.raises(ValueError, match=r"^gains"):
        sp1.solve_scheduling(sc, {**g, "sic": -g["sic"]})


def test_option_response_is_the_minimum_over_a_fine_grid():
    rng = np.random.default_rng(3)
    for _ in range(60):
        a = 10 ** rng.uniform(0, 4)
        b = a * rng.uniform(0.3, 1.0)
        lam1, lam2 = 10 ** rng.uniform(-3, 1, 2)
        xp = 10 ** rng.uniform(-1, 2)
        # grid over the rates reachable at peak power (each user alone)
        r1g, r2g = np.meshgrid(np.linspace(0.0, np.log2(1 + a * xp), 801),
                               np.linspace(0.0, np.log2(1 + b * xp), 801), indexing="ij")
        r1, r2, p, lagr = sp1_dual.option_response(np.array(lam1), np.array(lam2), np.array(a),
                                               np.array(b), xp)
        p1, p2 = noma.RateModel.slot_power_w(r1g, r2g, a, b)
        lg = np.where(p1 + p2 <= xp, p1 + p2 - lam1 * r1g - lam2 * r2g, np.inf).min()
        q1, q2 = noma.RateModel.slot_power_w(r1, r2, a, b)
        # the returned point is feasible and p is its power ...
        assert r1 >= 0 and r2 >= 0
        assert q1 + q2 == pytest.approx(float(p), rel=1e-9, abs=1e-12)
        assert p <= xp * (1 + 1e-12)
        # ... and the returned Lagrangian is the Lagrangian of that point, so it is
        # achievable (>= the true minimum) ...
        assert lagr == pytest.approx(float(p - lam1 * r1 - lam2 * r2), rel=1e-12, abs=1e-12)
        # ... and not above the grid minimum (<= the true minimum up to the grid)
        assert lagr <= lg + 1e-12 * max(1.0, abs(lg))
        # two-sided: the grid minimum is close to the closed form (measured <= 1.1e-3)
        assert lg - lagr <= 3e-3 * max(1.0, abs(lg))


@pytest.mark.parametrize("seed, allow_noma", [(11, True), (12, True), (4, False)])
def test_matches_brute_force_on_tiny_instances(seed, allow_noma):
    sc, g = random_instance(seed)
    best = brute_force_w(sc, g, allow_noma)
    res = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(allow_noma=allow_noma))
    check_allocation(sc, g, res)
    assert np.isfinite(best)
    assert res.comm_power_w >= best * (1 - 1e-6)          # cannot beat the optimum
    assert res.comm_power_w <= best * 1.02                 # and is within 2 % of it
    assert res.lower_bound_w <= best * (1 + 1e-6)         # the dual bound is a bound


def test_local_search_repairs_a_bad_rounding():
    # OMA-only instance where argmax rounding and the heuristic pick [1, 0, 1]
    # (2.03x the optimum [0, 0, 1]); the gap-triggered local search finds the optimum
    rng = np.random.default_rng(2)
    for N in (3, 4, 3):                      # the third draw of this seeded sequence
        users = tuple((float(x), float(y), 0.0) for x, y in rng.uniform(0, 500, (2, 2)))
        R = float(rng.uniform(1, 6))
        sc = Scenario(N=N, users_m=users, rmin_bps_hz=R)
        traj = np.stack([rng.uniform(0, 500, N), rng.uniform(0, 500, N),
                         rng.uniform(100, 300, N)], axis=1)
    g = gain_table(sc, traj)
    opt = reference_power_w(sc, g, np.array([[0, 0], [0, 0], [1, 1]]))
    res = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(allow_noma=False))
    off = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(allow_noma=False,
                                                             local_search_evals=0))
    check_allocation(sc, g, res)
    assert off.comm_power_w > 1.5 * opt
    assert res.comm_power_w == pytest.approx(opt, rel=1e-4)
    assert "local search" in res.source


def test_allocation_is_binary_and_feasible(paper60, paper60_result):
    sc, g = paper60
    res = paper60_result
    check_allocation(sc, g, res)
    assert res.history and all(h["ipopt_status"] == "Solve_Succeeded" for h in res.history)
    assert res.history[-1]["max_frac"] < 1e-3                # the SCA's s ends binary
    assert np.any(res.schedule[:, 0] != res.schedule[:, 1])  # NOMA is used
    # certified near-optimal: within 0.1 % of the Lagrangian lower bound
    assert res.lower_bound_w <= res.comm_power_w <= res.lower_bound_w * (1 + 1e-3)
    assert res.rounding_loss_w == pytest.approx(res.comm_power_w - res.relaxed_comm_power_w)


def test_oma_only_never_schedules_noma_and_noma_is_not_worse(paper60, paper60_result):
    sc, g = paper60
    oma = sp1.solve_scheduling(sc, {"oma": g["oma"]}, sp1.SchedulingSettings(allow_noma=False))
    check_allocation(sc, g, oma)
    on = oma.schedule[:, 0] >= 0
    assert np.all(oma.schedule[on, 0] == oma.schedule[on, 1])
    assert paper60_result.comm_power_w <= oma.comm_power_w * (1 + 1e-6)


def test_warm_start_and_dual_method_agree(paper60, paper60_result):
    sc, g = paper60
    warm = sp1.solve_scheduling(sc, g, warm=paper60_result)
    dual = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(method="dual"))
    check_allocation(sc, g, warm)
    check_allocation(sc, g, dual)
    assert dual.history == []
    for res in (warm, dual):
        assert res.comm_power_w == pytest.approx(paper60_result.comm_power_w, rel=1e-4)


def test_infeasible_user_is_named():
    sc = Scenario(N=40, rmin_bps_hz=(2.0, 40.0, 2.0))
    res = sp1.solve_scheduling(sc, gain_table(sc, line(sc)))
    assert res.status == "infeasible"
    assert res.message.startswith("user 1: R_min = 40 bit/s/Hz cannot be met")
    assert np.all(res.schedule == -1) and np.isnan(res.comm_power_w)


def test_jointly_infeasible_targets_are_detected():
    # each user alone reaches 8 bit/s/Hz, the three together cannot (time-sharing bound)
    sc = Scenario(N=40, rmin_bps_hz=8.0)
    res = sp1.solve_scheduling(sc, gain_table(sc, line(sc)))
    assert res.status == "infeasible"
    assert "jointly" in res.message and "users [0, 1, 2]" in res.message


def test_solver_failure_is_reported_not_hidden(paper60):
    sc, g = paper60
    res = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(ipopt_max_iter=1))
    assert res.status == "solver_failure"
    assert "Maximum_Iterations_Exceeded" in res.message


def _failing_first_sca_solves(monkeypatch, n_fail):
    """Make the first ``n_fail`` IPOPT solves of SCA subproblems fail (a planted
    "Infeasible_Problem_Detected"); returns the list of step-rule modes of every SCA
    solve. Other solves (the power re-solves) run as they are."""
    from irs_casadi.optimizer import ipopt
    from irs_casadi.optimizer.scheduling import sca, solver

    calls = []
    modes = {}                            # id(opti) of every SCA model -> its step rules
    real_attach, real_solve = sca.ScaModel.attach, solver.solve

    def attach(self, step_rules):
        modes[id(self.opti)] = step_rules
        real_attach(self, step_rules)

    def solve(opti):
        if id(opti) not in modes:
            return real_solve(opti)
        calls.append(modes[id(opti)])
        if len(calls) <= n_fail:
            return ipopt.SolveOutcome(None, None, "Infeasible_Problem_Detected", 0, 0.0,
                                      False)
        return real_solve(opti)

    solver.MODEL_CACHE.clear()            # every SCA model is built (and attached) here
    monkeypatch.setattr(sca.ScaModel, "attach", attach)
    monkeypatch.setattr(solver, "solve", solve)
    return calls


def test_a_failed_sca_subproblem_is_retried_with_ipopts_step_rules(paper60, monkeypatch):
    """Every SCA subproblem contains a feasible point, so an IPOPT failure there is
    retried once with IPOPT's default step rules; it is reported only if that fails too."""
    sc, g = paper60
    st = sp1.SchedulingSettings(sca_gap_tol=0.0)
    calls = _failing_first_sca_solves(monkeypatch, 1)
    res = sp1.solve_scheduling(sc, g, st)
    assert res.status == "solved", res.message
    assert calls[:2] == [True, False]          # the retry ran without SCA_STEP_OPTIONS
    assert res.history[0]["retried_after"] == "Infeasible_Problem_Detected"
    assert all("retried_after" not in h for h in res.history[1:])
    check_allocation(sc, g, res)
    monkeypatch.undo()
    calls = _failing_first_sca_solves(monkeypatch, 2)
    res = sp1.solve_scheduling(sc, g, st)
    assert res.status == "solver_failure"
    assert "retried with IPOPT's default step rules" in res.message
    assert calls == [True, False]


def test_peak_power_binds_with_1_mhz_bandwidth():
    sc = Scenario(N=80, bandwidth_hz=1e6, rmin_bps_hz=0.03)
    g = gain_table(sc, line(sc))
    res = sp1.solve_scheduling(sc, g)
    check_allocation(sc, g, res)
    slot = res.power_w.sum(axis=1)
    assert np.sum(slot >= sc.p_peak_w * (1 - 1e-6)) >= 5     # C4 is active in some slots
    assert res.comm_power_w > 0.5                             # watts, not milliwatts
    assert res.comm_power_w <= res.lower_bound_w * (1 + 1e-2)


def test_zero_rate_user_is_never_served():
    sc = Scenario(N=30, rmin_bps_hz=(3.0, 0.0, 3.0))
    g = gain_table(sc, line(sc))
    res = sp1.solve_scheduling(sc, g)
    check_allocation(sc, g, res)
    assert not np.any(res.schedule == 1) and np.all(res.power_w[:, 1] == 0)


def test_more_users_with_pruned_options():
    sc = Scenario(N=40, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0), (100.0, 450.0, 0.0),
                                 (200.0, 100.0, 0.0), (150.0, 350.0, 0.0)), rmin_bps_hz=1.0)
    g = gain_table(sc, line(sc))
    res = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(max_options_per_slot=4))
    check_allocation(sc, g, res)
    assert res.comm_power_w <= res.lower_bound_w * (1 + 1e-2)


def test_solve_power_matches_reference_and_names_unserved_user():
    sc, g = random_instance(5)
    sch = np.array([[0, 1], [1, 1], [0, 0]])
    res = sp1.solve_power(sc, g, sch)
    check_allocation(sc, g, res)
    assert res.comm_power_w == pytest.approx(reference_power_w(sc, g, sch), rel=1e-4)
    bad = sp1.solve_power(sc, g, np.array([[0, 0], [0, 0], [-1, -1]]))
    assert bad.status == "infeasible" and bad.message.startswith("user 1")


def test_rounding_that_starves_a_user_at_peak_power_is_repaired():
    # 1 MHz, R_min = 0.02: user 1 runs at peak power in all its slots, and the
    # Lagrangian argmin schedule leaves it 0.7 % short, which no power can restore
    sc = Scenario(N=80, bandwidth_hz=1e6, rmin_bps_hz=0.02)
    g = gain_table(sc, line(sc))
    prob = sp1_problem.build_problem(sc, g, True)
    dual = sp1_dual.dual_heuristic(prob)
    value, _, deficient = sp1_dual.fixed_value(prob, dual.choice, dual.p_unit_w, dual.lam)
    assert not np.isfinite(value) and list(deficient) == [1]
    res = sp1.solve_scheduling(sc, g)
    check_allocation(sc, g, res)
    assert res.timings_s["repair_moves"] >= 1
    assert res.comm_power_w <= res.lower_bound_w * (1 + 1e-2)


def test_sic_stage_one_limits_the_non_sic_rate():
    # synthetic gains: the non-SIC user 1 hears the UAV 4x better than the SIC user 0,
    # so decoding user 1's message at user 0 (stage I) is the binding constraint
    sc = Scenario(N=4, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)), rmin_bps_hz=4.0)
    f0, f1 = 1e-14, 4e-14
    g = {"sic": np.tile([f0, f1], (4, 1)), "oma": np.tile([f0, f1], (4, 1)),
         "nsic": np.tile([f0, f1], (4, 1))}
    res = sp1.solve_power(sc, g, np.tile([0, 1], (4, 1)))
    check_allocation(sc, g, res)
    p0, p1, s2 = res.power_w[:, 0], res.power_w[:, 1], sc.noise_w
    stage1 = np.log2(1 + p1 * f0 / (p0 * f0 + s2))
    own = np.log2(1 + p1 * f1 / (p0 * f1 + s2))
    # stage I binds (its gain rounded down by the design's headroom, about 1e-9 here:
    # noma.RateModel.design_nsic_gain)
    assert np.all(res.rate_bps_hz[:, 1] <= stage1)
    np.testing.assert_allclose(res.rate_bps_hz[:, 1], stage1, rtol=1e-9)
    assert np.all(own > stage1 + 0.01)              # own decoding alone would allow more


def test_sca_is_monotone_from_the_heuristic_start(paper60_result):
    res = paper60_result
    objs = [h["objective_w"] for h in res.history]
    assert objs[0] <= res.heuristic_comm_power_w * (1 + 1e-6)
    assert all(b <= a * (1 + 1e-6) for a, b in itertools.pairwise(objs))
    assert all(h["ipopt_iter"] > 0 and h["wall_time_s"] > 0 for h in res.history)


def _same_result(x: sp1.SchedulingResult, y: sp1.SchedulingResult) -> bool:
    keys = ("objective_w", "ipopt_iter")
    return (np.array_equal(x.schedule, y.schedule) and np.array_equal(x.power_w, y.power_w)
            and x.comm_power_w == y.comm_power_w and x.lower_bound_w == y.lower_bound_w
            and [[h.get(k) for k in keys] for h in x.history]
            == [[h.get(k) for k in keys] for h in y.history])


def test_result_does_not_depend_on_call_history(paper60):
    # A, then B (another problem with the same model structure), then A again: the
    # cached models carry no state between calls, so A is reproduced bit for bit and
    # B equals B solved with a fresh cache
    sc, g = paper60
    g_b = {r: 1.3 * v for r, v in g.items()}
    sp1.MODEL_CACHE.clear()
    a1 = sp1.solve_scheduling(sc, g)
    builds = sp1.MODEL_CACHE.builds
    b1 = sp1.solve_scheduling(sc, g_b)
    assert sp1.MODEL_CACHE.builds == builds       # B re-used A's models (same structure)
    a2 = sp1.solve_scheduling(sc, g)
    assert a1.status == b1.status == "solved" and a1.history and b1.history
    assert b1.comm_power_w < a1.comm_power_w       # B really is another problem
    assert _same_result(a1, a2)
    sp1.MODEL_CACHE.clear()
    b2 = sp1.solve_scheduling(sc, g_b)
    assert _same_result(b1, b2)


@pytest.mark.parametrize("N", [120, 300])
def test_sca_is_skipped_only_when_the_heuristic_is_certified(N):
    # on the straight line at N = 120 / 300 the heuristic's allocation lies within
    # 3.7e-5 / 3.2e-6 of the dual lower bound (< sca_gap_tol = 1e-4): the SCA is not run,
    # and running it anyway (sca_gap_tol = 0, the paper's Algorithm 1) can gain at most
    # that gap, since no schedule goes below the bound
    sc = Scenario(N=N)
    g = gain_table(sc, line(sc))
    res = sp1.solve_scheduling(sc, g)
    check_allocation(sc, g, res)
    gap = (res.heuristic_comm_power_w - res.lower_bound_w) / res.heuristic_comm_power_w
    assert 0 <= gap <= sp1.SchedulingSettings().sca_gap_tol
    assert res.history == [] and "SCA not needed" in res.message
    dual = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(method="dual"))
    np.testing.assert_array_equal(res.schedule, dual.schedule)
    np.testing.assert_array_equal(res.power_w, dual.power_w)
    sca = sp1.solve_scheduling(sc, g, sp1.SchedulingSettings(sca_gap_tol=0.0))
    check_allocation(sc, g, sca)
    assert sca.history                                         # the SCA ran
    assert sca.lower_bound_w <= sca.comm_power_w * (1 + 1e-9)
    assert sca.comm_power_w >= res.comm_power_w * (1 - gap) * (1 - 1e-9)
    with pytest.raises(ValueError, match=r"^sca_gap_tol"):
        sp1.SchedulingSettings(sca_gap_tol=1.0)


def test_water_level_solves_the_clipped_sum():
    rng = np.random.default_rng(5)
    for _ in range(20):
        m = int(rng.integers(1, 40))
        b = rng.normal(0.0, 3.0, m)
        cap = rng.uniform(0.0, 6.0, m)
        target = float(rng.uniform(0.01, 0.99) * cap.sum())
        t = sp1_dual.water_level(b, cap, target)
        assert np.clip(t + b, 0.0, cap).sum() == pytest.approx(target, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("bandwidth_hz, load", [(1.0, None), (1e6, 0.9)])
def test_oma_fixed_schedule_value_matches_an_independent_solver(bandwidth_hz, load):
    # the OMA fixed-schedule dual (one exact water-filling per user) against SLSQP on
    # the per-slot rates; at 1 MHz R_min is 90 % of what the schedule allows at peak
    # power, so peak power binds in some slots
    rng = np.random.default_rng(3)
    users = tuple((float(x), float(y), 0.0) for x, y in rng.uniform(0, 500, (3, 2)))
    sc = Scenario(N=12, users_m=users, bandwidth_hz=bandwidth_hz)
    g = gain_table(sc, line(sc))
    pu = sc.p_peak_w / 10                      # the power unit of the normalized gains
    saturated = 0
    for _ in range(4):
        sch = rng.permutation(np.arange(sc.N) % sc.K)
        sched = np.stack([sch, sch], axis=1)
        if load is not None:
            cap = np.log2(1 + sc.p_peak_w * g["oma"][np.arange(sc.N), sch] / sc.noise_w)
            sc = dataclasses.replace(sc, rmin_bps_hz=load * float(
                np.min(np.bincount(sch, cap, sc.K))) / sc.N)
        prob = sp1_problem.build_problem(sc, g, False)
        val, lam, deficient = sp1_dual.fixed_value(
            prob, prob.choice(Schedule.from_array(sched, sc.K)), pu, np.ones(sc.K))
        assert deficient.size == 0 and np.all(lam > 0)
        assert val * pu == pytest.approx(reference_power_w(sc, g, sched), rel=1e-6)
        # slots at peak power: the price exceeds the slot's saturation price
        a = pu * prob.gam_oma[np.arange(sc.N), sch]
        saturated += int(np.sum(lam[sch] * a / np.log(2) > 1 + a * sc.p_peak_w / pu))
    assert (saturated > 0) == (load is not None)


def test_proofs_bound_with_the_unrounded_secondary_gain():
    # user 1 is reachable only as the non-SIC partner of user 0 (its OMA and SIC gains
    # ~0), at an SNR of 1e10 where the design's rounding of the secondary gain
    # (design_nsic_gain) costs 2e-5 of its rate. Alone, user 1 can reach 1 - 1e-6 of its
    # peak rate in every slot: a proof from the rounded gains would say it cannot
    sc = Scenario(N=2, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))
    f = 1e10 * sc.noise_w / sc.p_peak_w
    weak = np.array([[f, 1e-40], [f, 1e-40]])
    g = {"sic": weak, "nsic": np.full((2, 2), f), "oma": weak.copy()}
    cap = float(noma.RateModel(sc.noise_w).peak_capacity_bps_hz(f, sc.p_peak_w))
    sc = dataclasses.replace(sc, rmin_bps_hz=(1e-3, cap * (1 - 1e-6)))
    prob = sp1_problem.build_problem(sc, g, allow_noma=True)
    assert np.all(prob.for_bounds().gam_b >= prob.gam_b)
    rounded = sp1_proofs.infeasibility(prob)
    assert rounded is not None and "user 1" in rounded
    assert sp1_proofs.infeasibility(prob.for_bounds()) is None
    # jointly the targets are infeasible (user 0's message interferes): subproblem 1
    # proves it with the time-sharing relaxation on the true gains, not with user 1 alone
    res = sp1.solve_scheduling(sc, g)
    assert res.status == "infeasible"
    assert rounded not in res.message and "users [0, 1]" in res.message
