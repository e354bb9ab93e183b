"""Phase 1 (restoration) and the direct NLP: from an infeasible start to a binary design."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from irs_casadi.optimizer import alternating, direct, gains, restoration
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.optimizer.scheduling.settings import SchedulingSettings
from irs_casadi.optimizer.scheduling.solve import solve_scheduling
from irs_casadi.system import outage
from irs_casadi.system.scenario import Scenario

OMA = SchedulingSettings(allow_noma=False)


@pytest.fixture
def scen_1khz() -> Scenario:
    """Table II at 1 kHz with N = 100: the straight line misses R_min by ~0.76 bit/s/Hz."""
    return Scenario(N=100, bandwidth_hz=1000.0)


def test_straight_line_at_1khz_is_infeasible_with_a_proof_for_it(scen_1khz):
    ex = gains.ExactGains(scen_1khz)
    ts = timesharing.relax(scen_1khz, ex.gain_table(initial.straight_trajectory(scen_1khz)),
                           allow_noma=False)
    assert ts.infeasible and ts.bound_bps_hz < -0.5


def test_phase1_from_the_straight_line_at_1khz_reaches_a_binary_design(scen_1khz):
    ex = gains.ExactGains(scen_1khz)
    start = initial.straight_trajectory(scen_1khz)
    rest = restoration.restore(scen_1khz, ex, ex, start, allow_noma=False)
    assert rest.ok, rest.message
    assert rest.history[0]["binary_margin_bps_hz"] < 0 <= rest.margin_bps_hz
    sp1 = solve_scheduling(scen_1khz, ex.gain_table(rest.trajectory_m), OMA)
    assert sp1.status == "solved"
    assert np.all(sp1.rate_bps_hz.mean(axis=0) >= scen_1khz.rmin * (1 - 1e-9))


def test_alternate_from_the_straight_line_runs_phase1_then_phase2(scen_1khz):
    ex = gains.ExactGains(scen_1khz)
    settings = alternating.AlternatingSettings(
        scheduling=OMA, direct=None, capacity=None, stopping=alternating.MaxIterations(1))
    out = alternating.alternate(scen_1khz, ex, ex, initial.straight_trajectory(scen_1khz),
                                settings)
    assert out.status == "solved"
    assert any(h.get("stage") == "phase 1" for h in out.history)
    assert np.isfinite(out.objective_w["total_w"])
    assert np.all(out.scheduling.rate_bps_hz.mean(axis=0) >= scen_1khz.rmin * (1 - 1e-9))


def test_direct_start_from_the_straight_line_finds_a_design(scen_1khz):
    ex = gains.ExactGains(scen_1khz)
    start = initial.straight_trajectory(scen_1khz)

    def sp1(sc, tr):
        return solve_scheduling(sc, gains.ExactGains(sc).gain_table(tr), OMA)

    out, fine = direct.coarse_trajectory(
        scen_1khz, start, sp1, allow_noma=False, rate_margin_bps_hz=0.02,
        settings=direct.DirectSettings(coarse_slots=50),
        project=lambda sc, tr: initial.project_flight_constraints(sc, tr))
    assert out.trajectory_m.shape == (50, 3) and fine.shape == (scen_1khz.N, 3)
    res = solve_scheduling(scen_1khz, ex.gain_table(fine), OMA)
    assert res.status == "solved", res.message


def test_gain_expression_matches_the_exact_gain():
    """The CasADi link statistics + quantile B-spline equal outage.guaranteed_gain, and
    so does the pure-LoS gain of baseline PCSI (``perfect_csi``; before, the direct NLP
    gave PCSI the outage gains)."""
    rng = np.random.default_rng(7)
    for scen in (Scenario(), Scenario(alpha_rg=2.0), Scenario(use_irs=False),
                 Scenario(nsic_mean="paper"), Scenario(perfect_csi=True),
                 Scenario(perfect_csi=True, nsic_mean="paper"),
                 Scenario(perfect_csi=True, use_irs=False)):
        pts = rng.uniform(scen.tmin, scen.tmax, (60, 3))
        pts[:2] = [[300.0, 150.0, 100.0], [0.0, 400.0, 100.0]]      # above a user, the IRS
        for k in range(scen.K):
            for role in ("sic", "nsic", "oma"):
                ref = outage.guaranteed_gain(scen, pts, k, role)
                got = np.asarray(ca.evalf(direct.gain_expr(scen, ca.DM(pts.T), k, role)))
                np.testing.assert_allclose(got.ravel(), ref, rtol=1e-6)


def test_settings_validate():
    with pytest.raises(ValueError, match="coarse_slots"):
        direct.DirectSettings(coarse_slots=2)
    with pytest.raises(ValueError, match="max_iter"):
        restoration.RestorationSettings(max_iter=0)
    with pytest.raises(ValueError, match="recovery_shrink"):
        alternating.AlternatingSettings(recovery_shrink=1.0)


def test_direct_nlp_with_the_sign_corrected_hessian_reaches_the_same_point(scen_1khz,
                                                                           monkeypatch):
    # the default (sign_corrected_hessian) and the exact Hessian: the same KKT point of the
    # direct NLP (objective to 1e-9 relative), only the path differs
    from irs_casadi.optimizer import ipopt
    start = initial.straight_trajectory(scen_1khz)
    passed = []
    use = ipopt.use_ipopt

    def spy(opti, options, **kw):
        passed.append(kw.get("hess_lag"))
        return use(opti, options, **kw)

    monkeypatch.setattr(ipopt, "use_ipopt", spy)

    def sp1(sc, tr):
        return solve_scheduling(sc, gains.ExactGains(sc).gain_table(tr), OMA)

    out = {}
    for project in (False, True):
        passed.clear()
        res, _ = direct.coarse_trajectory(
            scen_1khz, start, sp1, allow_noma=False, rate_margin_bps_hz=0.02,
            settings=direct.DirectSettings(coarse_slots=50, sign_corrected_hessian=project),
            project=lambda sc, tr: initial.project_flight_constraints(sc, tr))
        assert res.status == "solved", res.message
        hess = [h for h in passed if h is not None]
        assert len(hess) == (1 if project else 0)      # the direct NLP's solve only
        out[project] = res
    assert out[True].objective_w == pytest.approx(out[False].objective_w, rel=1e-9)
    with pytest.raises(ValueError, match=r"^sign_corrected_hessian"):
        direct.DirectSettings(sign_corrected_hessian=1)
