"""The certificate's statistical outage test: exact p-values, family-wise control over
users, the sequential extension, content-derived seeds, and its verdicts in certify."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from irs_casadi.certificate import binomial_test, evaluation
from irs_casadi.system.scenario import preset
from irs_casadi.workflows.schemes import exact_outage_oma_design


def test_tail_p_value_is_exact():
    assert binomial_test.tail_p_value(30, {0.01: 2000}) == pytest.approx(
        stats.binom.sf(29, 2000, 0.01), rel=1e-12)
    assert binomial_test.tail_p_value(0, {0.01: 2000}) == 1.0
    # the incomplete beta function equals scipy.stats' binomial tail over whole ranges
    for trials, eps in ((2000, 0.01), (60000, 0.01), (150000, 0.001), (7, 0.3)):
        k = np.arange(1, min(trials, 3000) + 1)
        got = [binomial_test.tail_p_value(int(x), {eps: trials}) for x in k]
        np.testing.assert_allclose(got, stats.binom.sf(k - 1, trials, eps), rtol=1e-12, atol=0)
    assert binomial_test.tail_p_value(8, {0.3: 7}) == 0.0
    # two tolerances: the convolution equals brute-force enumeration
    n1, e1, n2, e2 = 12, 0.1, 9, 0.3
    pmf = np.zeros(n1 + n2 + 1)
    for a in range(n1 + 1):
        for b in range(n2 + 1):
            pmf[a + b] += stats.binom.pmf(a, n1, e1) * stats.binom.pmf(b, n2, e2)
    for x in (1, 4, 7, 12):
        assert binomial_test.tail_p_value(x, {e1: n1, e2: n2}) == pytest.approx(
            pmf[x:].sum(), rel=1e-9)


def test_holm_step_down():
    rej, lev = binomial_test.holm([0.01, 0.06, 0.03, 0.07], alpha=0.1)
    # sorted: 0.01 <= 0.1/4, 0.03 <= 0.1/3, 0.06 > 0.1/2 stops: 0.07 <= 0.1 is kept too
    assert rej.tolist() == [True, False, True, False]
    assert lev.tolist() == pytest.approx([0.025, 0.05, 0.1 / 3, 0.1])


def _fake_sampler(prob: np.ndarray, eps: float, calls: list[int] | None = None):
    served = ~np.isnan(prob)

    def sample(n_real: int, rng: np.random.Generator) -> SimpleNamespace:
        if calls is not None:
            calls.append(n_real)
        counts = rng.binomial(n_real, np.where(served, prob, 0.0))
        return SimpleNamespace(per_slot=np.where(served, counts / n_real, np.nan),
                               eps=np.where(served, eps, np.nan), n_real=n_real)

    return sample


def _oma_table(n: int, K: int, value: float) -> np.ndarray:
    prob = np.full((n, K), np.nan)
    prob[np.arange(n), np.arange(n) % K] = value
    return prob


def _rejection_rate(value: float, reps: int, settings: binomial_test.OutageTestSettings,
                    n: int = 20, K: int = 4, n_real: int = 200) -> float:
    sample = _fake_sampler(_oma_table(n, K, value), 0.01)
    bad = 0
    for i in range(reps):
        test, _ = binomial_test.run(sample, n_real, np.random.SeedSequence([7, i]), settings)
        bad += not test.ok
    return bad / reps


def test_family_wise_level_holds_over_users_and_stages():
    # at a large alpha the level is measurable: 4 users exactly at eps, 1500 designs.
    # Without the correction over users (each at alpha / 2) the rate would be ~0.34.
    st = binomial_test.OutageTestSettings(alpha=0.2, borderline_p=0.3)
    rate = _rejection_rate(0.01, 1500, st)
    assert rate <= 0.2 + 3 * np.sqrt(0.2 * 0.8 / 1500), rate
    assert rate > 0.05, rate     # and the test is not vacuous


def test_power_at_one_and_a_half_eps_with_the_extension():
    st = binomial_test.OutageTestSettings()
    assert _rejection_rate(0.015, 200, st, n=48, K=2, n_real=1000) == 1.0
    # small design: stage 1 alone has little power; the extension recovers it
    no_ext = binomial_test.OutageTestSettings(extension_factor=0)
    small = {"n": 12, "K": 4, "n_real": 1000}
    assert _rejection_rate(0.015, 200, st, **small) >= 0.97
    assert _rejection_rate(0.015, 200, no_ext, **small) <= 0.6


def test_borderline_user_gets_more_realizations():
    calls: list[int] = []
    sample = _fake_sampler(_oma_table(10, 2, 0.01), 0.01, calls)
    # find a seed whose stage 1 is borderline, and check what stage 2 did
    for i in range(200):
        calls.clear()
        test, _ = binomial_test.run(sample, 500, np.random.SeedSequence([1, i]))
        if test.stages == 2:
            break
    else:
        pytest.fail("no borderline stage 1 in 200 seeds")
    assert calls == [500, 2000] and test.n_real_extension == 2000
    for u in test.users:
        if u.user in test.extended_users:
            assert u.stage == 2 and u.trials == 5 * 500 * 5
            assert u.level == pytest.approx(1e-3 / (2 * 2))
    # a clear pass draws once
    calls.clear()
    test, _ = binomial_test.run(_fake_sampler(_oma_table(10, 2, 0.001), 0.01, calls), 500,
                              np.random.SeedSequence(3))
    assert calls == [500] and test.stages == 1 and test.ok


def test_content_seed_separates_designs_and_reproduces():
    a = np.arange(12.0).reshape(4, 3)
    s1 = binomial_test.content_seed([a, None], {"N": 4}, 0)
    assert s1.entropy == binomial_test.content_seed([a.copy(), None], {"N": 4}, 0).entropy
    b = a.copy()
    b[2, 1] += 1e-9
    assert binomial_test.content_seed([b, None], {"N": 4}, 0).entropy != s1.entropy
    assert binomial_test.content_seed([a, None], {"N": 5}, 0).entropy != s1.entropy
    assert binomial_test.content_seed([a, None], {"N": 4}, 1).entropy != s1.entropy
    with pytest.raises(ValueError, match="seed"):
        binomial_test.content_seed([a], None, -1)


def test_certify_passes_at_eps_and_fails_at_one_and_a_half_eps():
    sc = preset("k10", K=2, N=24)
    name = "C6-C8 outage, MC binomial test per user"
    good = evaluation.certify(exact_outage_oma_design(sc, 0.01), n_real=1000)
    assert np.nanmax(good.analytic_outage) == pytest.approx(0.01, rel=1e-9)
    assert good.ok and good.check(name).passed is True
    bad = evaluation.certify(exact_outage_oma_design(sc, 0.015), n_real=1000)
    assert bad.check(name).passed is False and name in bad.failed
    assert bad.outage_test.ok is False
    d = bad.to_dict()["outage_test"]
    assert d["alpha"] == binomial_test.DEFAULT_ALPHA and any(u["rejected"] for u in d["users"])
    # reproducible: the draws are seeded by the content
    again = evaluation.certify(exact_outage_oma_design(sc, 0.01), n_real=1000)
    assert [u.failures for u in again.outage_test.users] == \
        [u.failures for u in good.outage_test.users]
    other = evaluation.certify(exact_outage_oma_design(sc.replace(rmin_bps_hz=2.0), 0.01),
                               n_real=1000)
    assert other.outage_test.seed_entropy != good.outage_test.seed_entropy
