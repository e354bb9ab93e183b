"""Monte-Carlo and analytic outage, and the certificate: a hand-built feasible design
passes; every planted violation is caught by the check that names it (and only it)."""

from __future__ import annotations

import numpy as np
import pytest

from irs_casadi.certificate import (
    certify,
    montecarlo,
    objective_w,
    outage_analytic,
    outage_monte_carlo,
)
from irs_casadi.results.result import Result
from irs_casadi.system import noma, outage
from irs_casadi.system.scenario import Scenario

TWO_USERS = ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0))


def small(**kw) -> Scenario:
    base = {"N": 20, "users_m": TWO_USERS}
    base.update(kw)
    return Scenario(**base)


def straight_line_m(sc: Scenario) -> np.ndarray:
    s = np.linspace(0.0, 1.0, sc.N)[:, None]
    return np.asarray(sc.t0_m) + s * (np.asarray(sc.tF_m) - np.asarray(sc.t0_m))


def feasible_oma(sc: Scenario) -> Result:
    """Straight line at constant speed, OMA alternating users, power from the exact
    outage-guaranteed gain: every slot's outage is exactly eps, every C5 exactly met."""
    n, K = sc.N, sc.K
    t = straight_line_m(sc)
    users = np.arange(n) % K
    f = outage.guaranteed_gain(sc, t, sc.users[users], "oma")
    r_slot = sc.rmin[users] * n / np.bincount(users, minlength=K)[users]
    p_slot = sc.noise_w * np.expm1(r_slot * np.log(2.0)) / f
    power = np.zeros((n, K))
    rate = np.zeros((n, K))
    power[np.arange(n), users] = p_slot
    rate[np.arange(n), users] = noma.rate_direct_bps_hz(p_slot, f, sc.noise_w)
    return Result.from_arrays("oma", sc, t, np.stack([users, users], axis=1), power, rate,
                              objective_w(sc, t, power))


def noma_design(sc: Scenario, respect_stage1: bool = True, r_sic: float = 2.0,
                r_nsic: float = 1.0, g_nsic: np.ndarray | None = None) -> Result:
    """Every slot [0, 1] (user 0 SIC). Powers from the exact gains; with
    ``respect_stage1`` the non-SIC rate uses g = min(f_nsic(1), f_sic(0)).
    ``g_nsic`` (N,) overrides the non-SIC design gain."""
    n = sc.N
    t = straight_line_m(sc)
    f0 = outage.guaranteed_gain(sc, t, 0, "sic")
    f1 = outage.guaranteed_gain(sc, t, 1, "nsic") if g_nsic is None else g_nsic
    g = np.minimum(f1, f0) if respect_stage1 else f1
    s2 = sc.noise_w
    p0 = s2 * np.expm1(r_sic * np.log(2.0)) / f0
    p1 = np.expm1(r_nsic * np.log(2.0)) * (p0 * g + s2) / g
    power = np.stack([p0, p1], axis=1)
    rate = np.stack([noma.rate_direct_bps_hz(p0, f0, s2),
                     noma.rate_interfered_bps_hz(p1, p0, g, s2)], axis=1)
    sched = np.tile([0, 1], (n, 1))
    return Result.from_arrays("ps", sc, t, sched, power, rate, objective_w(sc, t, power))


def rebuilt(res: Result, trajectory_m=None, power_w=None, rate_bps_hz=None) -> Result:
    """A copy with consistent velocities and a correctly reported objective."""
    sc = res.scenario_obj()
    t = res.trajectory_m if trajectory_m is None else trajectory_m
    p = res.power_w if power_w is None else power_w
    r = res.rate_bps_hz if rate_bps_hz is None else rate_bps_hz
    return Result.from_arrays(res.scheme, sc, t, res.schedule, p, r, objective_w(sc, t, p))


def assert_pooled_outage_is_eps(res: Result, n_real: int, seed: int) -> None:
    """``outage_monte_carlo`` pooled per user within 3 binomial sigma of the target eps,
    two-sided: an under-powered design fails, and so does an over-powered one."""
    sc = res.scenario_obj()
    rep = outage_monte_carlo(sc, res.trajectory_m, res.schedule, res.power_w,
                             res.rate_bps_hz, n_real=n_real, rng=np.random.default_rng(seed))
    served = rep.trials > 0
    eps = np.nanmean(np.where(rep.role == "", np.nan, rep.eps.astype(float)), axis=0)
    std = np.sqrt(eps * (1 - eps) / np.maximum(rep.trials, 1))
    dev = np.abs(rep.pooled - eps)[served]
    assert np.all(dev <= 3 * std[served]), (rep.pooled, eps, std)


@pytest.fixture(scope="module")
def feasible() -> Result:
    return feasible_oma(small())


@pytest.fixture(scope="module")
def feasible_cert(feasible):
    return certify(feasible, n_real=2000, seed=3)


# ---------------------------------------------------------------------- feasible design
def test_feasible_design_passes_every_check(feasible_cert):
    cert = feasible_cert
    assert cert.ok, cert.summary()
    assert cert.failed == ()
    assert all(c.passed is not False for c in cert.checks)
    names = [c.name for c in cert.checks]
    for prefix in ("C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9", "C10", "C11", "C12",
                   "C13", "C14", "C15", "objective", "flight power"):
        assert any(n.startswith(prefix) for n in names), prefix


def test_feasible_design_has_outage_exactly_eps(feasible, feasible_cert):
    sc = feasible.scenario_obj()
    ana = feasible_cert.analytic_outage
    served = ~np.isnan(ana)
    assert served.sum() == sc.N                      # one user per OMA slot
    assert np.allclose(ana[served], sc.eps_oma, rtol=1e-6, atol=0)
    # the analytic value comes from the same closed form as the design's power; the
    # public Monte-Carlo of the full vector channel is the independent check: pooled per
    # user within 3 sigma of eps in BOTH directions (an over-powered design fails too)
    assert_pooled_outage_is_eps(feasible, n_real=4000, seed=21)
    rep = feasible_cert.outage
    # the certificate's own MC agrees (two-sided as well)
    std = np.sqrt(sc.eps_oma * (1 - sc.eps_oma) / rep.trials)
    assert np.all(np.abs(rep.pooled - sc.eps_oma) <= 3 * std), (rep.pooled, std)
    assert np.array_equal(rep.trials, [10 * 2000, 10 * 2000])
    assert np.all(np.isnan(rep.per_slot) == ~served)
    assert np.all(rep.role[served] == "oma") and np.all(rep.role[~served] == "")


def test_certificate_dict_and_summary(feasible_cert):
    d = feasible_cert.to_dict()
    assert d["ok"] is True and d["schema"] == "irs-casadi/certificate/v1"
    assert len(d["checks"]) == len(feasible_cert.checks)
    assert len(d["outage"]["pooled_mc"]) == 2
    text = feasible_cert.summary()
    lines = text.splitlines()
    assert len(lines) == len(feasible_cert.checks) + 3
    assert "FAIL" not in text and text.splitlines()[-1].startswith("certificate: OK")


def test_sampler_is_an_option_recorded_in_the_certificate(feasible, feasible_cert, tmp_path):
    """certify(sampler=...): "aggregate" by default, "elements" on request, recorded in
    the certificate (to_dict, summary, and result.json through verify --sampler)."""
    import json

    from irs_casadi import verify

    assert feasible_cert.sampler == "aggregate" == feasible_cert.to_dict()["sampler"]
    assert feasible_cert.outage.sampler == "aggregate"
    el = certify(feasible, n_real=400, seed=3, sampler="elements")
    assert el.ok, el.summary()
    assert el.to_dict()["sampler"] == "elements" and el.outage.sampler == "elements"
    assert "sampler=elements" in el.summary().splitlines()[-1]
    with pytest.raises(ValueError, match=r"^sampler: must be one of aggregate, elements"):
        certify(feasible, n_real=10, sampler="fast")
    with pytest.raises(ValueError, match=r"^sampler"):
        outage_monte_carlo(feasible.scenario_obj(), feasible.trajectory_m, feasible.schedule,
                           feasible.power_w, feasible.rate_bps_hz, 10,
                           np.random.default_rng(0), sampler="fast")
    path = feasible.save(tmp_path / "r")
    assert verify.main([str(path), "--realizations", "200", "--sampler", "elements",
                        "--write"]) == 0
    assert json.loads(path.read_text())["certificate"]["sampler"] == "elements"
    with pytest.raises(SystemExit) as exc:
        verify.main([str(path), "--sampler", "fast"])
    assert exc.value.code == 2


# ---------------------------------------------------------------------- planted violations
def _failed(res: Result, n_real: int = 400) -> set[str]:
    cert = certify(res, n_real=n_real, seed=1)
    assert not cert.ok
    return {name.split()[0] for name in cert.failed}


def test_too_fast_segment_fails_c14(feasible):
    t = feasible.trajectory_m.copy()
    t[10, 0] += 60.0            # segment 9 gets +24 m/s in x: 34.5 m/s > 30
    failed = _failed(rebuilt(feasible, trajectory_m=t))
    assert "C14" in failed and failed <= {"C13", "C14", "C6-C8", "C8"}
    cert = certify(rebuilt(feasible, trajectory_m=t), n_real=100)
    assert cert.check("C14").value == pytest.approx(np.hypot(10.526 + 24, 10.526), rel=1e-3)


def test_acceleration_jump_fails_only_c13(feasible):
    t = feasible.trajectory_m.copy()
    d = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)      # perpendicular to the flight line
    t[10] += 15.0 * d           # |v[10] - v[9]| = 2 * 6 m/s = 12 > amax tau = 10 m/s
    res = rebuilt(feasible, trajectory_m=t)
    # keep the power feasible for the moved point so only the kinematics are wrong
    sc = res.scenario_obj()
    users = res.schedule[:, 0]
    f = outage.guaranteed_gain(sc, t, sc.users[users], "oma")
    p = np.zeros_like(res.power_w)
    p[np.arange(sc.N), users] = sc.noise_w * np.expm1(
        res.rate_bps_hz[np.arange(sc.N), users] * np.log(2)) / f
    assert _failed(rebuilt(res, power_w=p)) == {"C13"}


def test_rate_above_capacity_fails_outage(feasible):
    r = feasible.rate_bps_hz.copy()
    r[:, 0] *= 1.2                           # user 0 asks for 20 % more than capacity
    res = rebuilt(feasible, rate_bps_hz=r)
    cert = certify(res, n_real=400, seed=2)
    assert {"C8", "C6-C8"} <= {n.split()[0] for n in cert.failed}
    assert not ({"C5", "C4"} & {n.split()[0] for n in cert.failed})
    assert cert.outage.pooled[0] > 5 * res.scenario_obj().eps_oma
    assert cert.outage.pooled[1] < 0.03


def test_too_low_average_rate_fails_c5(feasible):
    r = feasible.rate_bps_hz.copy()
    r[:, 1] *= 0.9
    sc = feasible.scenario_obj()
    users = feasible.schedule[:, 0]
    f = outage.guaranteed_gain(sc, feasible.trajectory_m, sc.users[users], "oma")
    p = np.zeros_like(r)
    p[np.arange(sc.N), users] = sc.noise_w * np.expm1(r[np.arange(sc.N), users] * np.log(2)) / f
    cert = certify(rebuilt(feasible, power_w=p, rate_bps_hz=r), n_real=400)
    assert {n.split()[0] for n in cert.failed} == {"C5"}
    assert cert.check("C5").value == pytest.approx(2.7)


def test_moved_endpoints_fail_c10_c11(feasible):
    for row, name in ((0, "C10"), (-1, "C11")):
        t = feasible.trajectory_m.copy()
        t[row, 1] += 1.0
        res = rebuilt(feasible, trajectory_m=t)
        cert = certify(res, n_real=200)
        assert name in {n.split()[0] for n in cert.failed}
        assert cert.check(name).value == pytest.approx(1.0)


def test_power_above_peak_fails_only_c4(feasible):
    p = feasible.power_w.copy()
    sc = feasible.scenario_obj()
    assert feasible.schedule[3, 0] == 1
    p[3, 1] = 1.1 * sc.p_peak_w                  # more power: outage only improves
    assert _failed(rebuilt(feasible, power_w=p)) == {"C4"}


def test_misreported_objective_fails(feasible):
    for key in ("comm_w", "fly_w"):
        obj = dict(feasible.objective)
        obj[key] *= 1.0001
        obj["total_w"] = obj["comm_w"] + obj["fly_w"]
        failed = _failed(feasible.replace(objective=obj), n_real=100)
        assert f"objective {key} reported = recomputed" in certify(
            feasible.replace(objective=obj), n_real=100).failed
        assert failed == {"objective"}


def test_inconsistent_velocity_fails_c9(feasible):
    v = feasible.velocity_mps.copy()
    v[4, 2] -= 5.0
    assert _failed(feasible.replace(velocity_mps=v), n_real=100) == {"C9"}


def test_power_to_unscheduled_user_fails_c2(feasible):
    p = feasible.power_w.copy()
    p[0, 1] = 1e-3               # slot 0 serves user 0 only
    failed = certify(rebuilt(feasible, power_w=p), n_real=100).failed
    assert "C2 power to unscheduled users" in failed


def test_invalid_schedule_from_arrays_fails_c1(feasible):
    arrays = {"scenario": feasible.scenario, "trajectory_m": feasible.trajectory_m,
              "schedule": feasible.schedule.astype(float), "power_w": feasible.power_w,
              "rate_bps_hz": feasible.rate_bps_hz}
    assert certify(arrays, n_real=100).ok        # the arrays path works on good data
    for bad in (2, 0.5, -3):
        s = feasible.schedule.astype(float)
        s[5, 1] = bad
        cert = certify({**arrays, "schedule": s}, n_real=100)
        assert cert.failed == ("C1 schedule entries valid",), cert.summary()
        assert cert.outage is None


def test_phases_out_of_range_fail_c15(feasible):
    from irs_casadi.system import phase

    sc = feasible.scenario_obj()
    ph = phase.schedule_phases_rad(sc, feasible.trajectory_m, feasible.schedule)
    assert certify(feasible.replace(phases_rad=ph), n_real=100).ok
    cert = certify(feasible.replace(phases_rad=ph + 2 * np.pi), n_real=100)
    assert "C15 IRS phases in [0, 2 pi)" in cert.failed


def test_nonfinite_design_fails_without_raising(feasible):
    p = feasible.power_w.copy()
    p[2, 0] = np.nan
    cert = certify(feasible.replace(power_w=p), n_real=100)
    assert cert.failed == ("arrays finite",) and not cert.ok


# ---------------------------------------------------------------------- outage physics
def test_mc_matches_analytic_noma_with_partner_phases():
    """The full vector-channel MC agrees with the closed form for both NOMA roles with
    the phases set for the SIC partner (alpha_RG = 2 so the IRS matters)."""
    from irs_casadi.system import channel, phase

    sc = small(alpha_rg=2.0, rmin_bps_hz=(2.0, 1.0))
    t = straight_line_m(sc)
    # non-SIC design gain: the 10 % quantile of its true channel (partner's phases)
    ph = phase.schedule_phases_rad(sc, t, np.tile([0, 1], (sc.N, 1)))
    mu = channel.effective_mean(sc, t, sc.users[1], ph)
    g1 = outage.gain_from_stats(np.abs(mu), channel.effective_variance(sc, t, sc.users[1]), 0.1)
    res = noma_design(sc, respect_stage1=False, g_nsic=g1)
    p = res.power_w * [0.6, 1.0]               # push the SIC outage up so MC resolves it
    args = (sc, res.trajectory_m, res.schedule, p, res.rate_bps_hz)
    ana = outage_analytic(*args)
    rep = outage_monte_carlo(*args, n_real=4000, rng=np.random.default_rng(7))
    for k, role in ((0, "sic"), (1, "nsic")):
        a = ana[:, k]
        assert np.all(rep.role[:, k] == role)
        assert 0.02 < a.mean() < 0.5
        std = np.sqrt(np.sum(a * (1 - a)) * rep.n_real) / rep.trials[k]
        assert abs(rep.pooled[k] - a.mean()) < 4 * std, (k, rep.pooled[k], a.mean(), std)


def test_analytic_uses_the_phases_actually_set():
    """Aligning the IRS to the non-SIC user instead would give a different (smaller)
    outage: the evaluator must use the partner's phases."""
    from irs_casadi.system import phase

    sc = small(alpha_rg=2.0, rmin_bps_hz=(2.0, 1.0))
    res = noma_design(sc)
    p = res.power_w * [1.0, 0.9]
    args = (sc, res.trajectory_m, res.schedule, p, res.rate_bps_hz)
    own = phase.schedule_phases_rad(sc, res.trajectory_m, res.schedule[:, ::-1])
    ana_partner = outage_analytic(*args)
    ana_own = outage_analytic(*args, phases_rad=own)
    assert np.all(ana_own[:, 1] < ana_partner[:, 1])


def test_feasible_noma_design_passes():
    cert = certify(noma_design(small(rmin_bps_hz=(2.0, 1.0))), n_real=1000, seed=4)
    assert cert.ok, cert.summary()
    assert cert.check("C6").value == pytest.approx(0.01, rel=1e-6)   # stage II binds
    assert cert.check("C7").value <= 0.01


def test_dropping_sic_stage_one_is_caught():
    """PAPER-NOTES 5: a non-SIC rate designed with the non-SIC gain alone fails the
    SIC user's stage I when that user's own gain is smaller."""
    sc = small(users_m=((480.0, 20.0, 0.0), (250.0, 250.0, 0.0)), rmin_bps_hz=(2.0, 1.0))
    t = straight_line_m(sc)
    f0 = outage.guaranteed_gain(sc, t, 0, "sic")
    f1 = outage.guaranteed_gain(sc, t, 1, "nsic")
    assert np.any(f1 > 1.05 * f0)
    cert = certify(noma_design(sc, respect_stage1=False), n_real=1000, seed=5)
    failed = {n.split()[0] for n in cert.failed}
    assert "C6" in failed and "C7" not in failed
    ok = certify(noma_design(sc, respect_stage1=True), n_real=1000, seed=5)
    assert ok.ok, ok.summary()


def test_perfect_csi_is_deterministic():
    sc = small(perfect_csi=True)
    res = feasible_oma(sc)
    cert = certify(res, n_real=50)
    assert cert.ok, cert.summary()
    ana = cert.analytic_outage
    assert np.all(ana[~np.isnan(ana)] == 0.0)
    assert np.nanmax(cert.outage.per_slot) == 0.0
    r = res.rate_bps_hz * 1.001
    bad = certify(rebuilt(res, rate_bps_hz=r), n_real=50)
    assert np.all(bad.analytic_outage[~np.isnan(ana)] == 1.0)
    assert np.all(bad.outage.pooled == 1.0)


def test_no_irs_scenario():
    res = feasible_oma(small(use_irs=False))
    cert = certify(res, n_real=1000, seed=6)
    assert cert.ok, cert.summary()
    ana = cert.analytic_outage
    np.testing.assert_allclose(ana[~np.isnan(ana)], 0.01, rtol=1e-6, atol=0)
    # independent of the closed form the power came from: the Monte-Carlo outage of the
    # direct Rician link is eps within 3 sigma, both ways (20 slots x 20000 draws)
    assert_pooled_outage_is_eps(res, n_real=20_000, seed=16)
    # and the IRS really is off: the design power is that of the direct link alone
    sc = res.scenario_obj()
    users = res.schedule[:, 0]
    f_direct = outage.guaranteed_gain(sc, res.trajectory_m, sc.users[users], "oma")
    f_irs = outage.guaranteed_gain(sc.replace(use_irs=True, alpha_rg=2.0), res.trajectory_m,
                                   sc.users[users], "oma")
    assert np.all(f_irs > f_direct * 1.01)


def test_memory_chunking_and_validation(feasible):
    args = (feasible.scenario_obj(), feasible.trajectory_m, feasible.schedule,
            feasible.power_w, feasible.rate_bps_hz)
    tiny = outage_monte_carlo(*args, n_real=200, rng=np.random.default_rng(0),
                              max_chunk_bytes=1)         # one slot per chunk
    again = outage_monte_carlo(*args, n_real=200, rng=np.random.default_rng(0),
                               max_chunk_bytes=1)
    assert np.array_equal(tiny.per_slot, again.per_slot, equal_nan=True)   # seeded
    # chunking must not change which slot a count belongs to: a design whose outage is
    # certain in every third slot (rate + 40 bit/s/Hz) and impossible elsewhere (1e-12)
    # gives exactly that pattern for one slot per chunk, a few slots per chunk (the
    # chunks do not divide N) and the default single chunk
    sc = feasible.scenario_obj()
    n = np.arange(sc.N)
    certain = n % 3 == 0
    rate = feasible.rate_bps_hz.copy()
    served = rate > 0
    rate[served] = np.where(certain[np.nonzero(served)[0]], rate[served] + 40.0, 1e-12)
    pattern = np.where(served, certain[:, None].astype(float), np.nan)
    seven_slots = 7 * montecarlo._BYTES_PER_SAMPLE * 200 * 2 + 1   # 2 draws (aggregate)
    for chunk_bytes in (1, seven_slots, 256 * 2**20):
        rep = outage_monte_carlo(*args[:4], rate, n_real=200, rng=np.random.default_rng(1),
                                 max_chunk_bytes=chunk_bytes)
        assert np.array_equal(rep.per_slot, pattern, equal_nan=True), chunk_bytes
    # and on the real design the default chunking agrees with one slot per chunk within
    # Monte-Carlo noise (the random stream is consumed per chunk, so not bit for bit)
    big = outage_monte_carlo(*args, n_real=2000, rng=np.random.default_rng(2))
    one = outage_monte_carlo(*args, n_real=2000, rng=np.random.default_rng(3),
                             max_chunk_bytes=1)
    std = np.sqrt(2 * 0.01 * 0.99 / big.trials)
    assert np.all(np.abs(big.pooled - one.pooled) <= 4 * std), (big.pooled, one.pooled)
    with pytest.raises(ValueError, match=r"^rng"):
        outage_monte_carlo(*args, n_real=10, rng=0)
    with pytest.raises(ValueError, match=r"^rng"):
        outage_monte_carlo(*args, 10)                    # no default random stream
    positional = outage_monte_carlo(*args, 200, np.random.default_rng(0), max_chunk_bytes=1)
    assert np.array_equal(positional.per_slot, tiny.per_slot, equal_nan=True)
    with pytest.raises(ValueError, match=r"^power_w"):
        outage_monte_carlo(*args[:3], args[3][:, :1], args[4], n_real=10,
                           rng=np.random.default_rng(0))


def test_served_entries_roles():
    e = montecarlo.served_entries(np.array([[0, 0], [1, 2], [-1, -1], [2, 1]]), 3)
    got = sorted(zip(e.slot.tolist(), e.user.tolist(), e.partner.tolist(), e.role.tolist(),
                     strict=True))
    assert got == [(0, 0, 0, 0), (1, 1, 2, 1), (1, 2, 1, 2), (3, 1, 2, 2), (3, 2, 1, 1)]
    with pytest.raises(ValueError, match=r"^schedule"):
        montecarlo.served_entries(np.array([[0, -1]]), 3)
