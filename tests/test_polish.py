"""The exact-gain polish of Algorithm 3 (issue 18 item 1): it runs subproblem 2 in the
affine formulation whatever the main one, and a failure inside it keeps the best
design so far."""

from __future__ import annotations

import dataclasses

import pytest

from irs_casadi.common import vocabulary as vocab
from irs_casadi.optimizer import alternating, gains, initial_trajectory
from irs_casadi.optimizer.trajectory import TrajectorySettings
from irs_casadi.system import Scenario


def _scenario() -> Scenario:
    return Scenario(N=16, T_s=40.0, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))


def _bigm_settings() -> alternating.AlternatingSettings:
    traj = TrajectorySettings(formulation=vocab.FORMULATION_BIGM, optimize_power=True,
                              bigm_bounds="trust")
    return alternating.AlternatingSettings(trajectory=traj, direct=None,
                                           stopping=alternating.MaxIterations(1))


def _run(monkeypatch: pytest.MonkeyPatch, polish_step):
    """Algorithm 3 with the polish forced on: the main phase 2 on ``main`` (its big-M
    subproblem 2 stands in for the surrogate's, solved in the affine formulation on the
    exact gains), the polish on ``exact``, whose subproblem-2 calls go to
    ``polish_step(real, args)``. Returns (outcome, formulations the polish saw)."""
    s = _scenario()
    main, exact = gains.ExactGains(s), gains.ExactGains(s)
    real = alternating.solve_trajectory
    polish_formulations: list[str] = []

    def step(target, schedule, power, provider, traj, st):
        if provider is main:
            st = dataclasses.replace(st, formulation=vocab.FORMULATION_AFFINE)
            return real(target, schedule, power, provider, traj, st)
        assert provider is exact
        polish_formulations.append(st.formulation)
        return polish_step(real, (target, schedule, power, provider, traj, st))

    monkeypatch.setattr(alternating, "solve_trajectory", step)
    monkeypatch.setattr(alternating.recovery, "polish_applies", lambda *args: True)
    out = alternating.alternate(s, main, exact, initial_trajectory(s), _bigm_settings())
    return out, polish_formulations


def test_polish_runs_affine_on_exact_gains_under_bigm(monkeypatch):
    """Under ``formulation="bigm"`` the polish used to build big-M on the exact gains
    ("needs a ReLU network", the run lost its design); it now runs affine and the
    history records it."""
    out, seen = _run(monkeypatch, lambda real, args: real(*args))
    assert out.status == vocab.SOLVED, out.message
    assert seen and set(seen) == {vocab.FORMULATION_AFFINE}
    polish = [h for h in out.history if h.get("sp2_gain") == vocab.GAIN_EXACT]
    assert polish and all(h["sp2_formulation"] == vocab.FORMULATION_AFFINE for h in polish)
    assert "exact-gain polish" in out.stop_reason and "failed" not in out.stop_reason
    assert not out.warnings


def test_a_failure_inside_the_polish_keeps_the_best_design(monkeypatch):
    def fail(real, args):
        raise RuntimeError("fake failure inside the polish")

    out, seen = _run(monkeypatch, fail)
    assert seen                                         # the polish was reached
    assert out.status == vocab.SOLVED, out.message
    accepted = [h["objective"]["total_w"] for h in out.history if h.get("accepted")]
    assert out.objective_w["total_w"] == pytest.approx(min(accepted))
    assert "exact-gain polish: failed" in out.stop_reason
    assert any("fake failure inside the polish" in w for w in out.warnings)


@pytest.mark.parametrize("scheme, gain", [(vocab.SCHEME_PS, vocab.GAIN_EXACT),
                                          (vocab.SCHEME_PCSI, vocab.GAIN_SURROGATE)])
def test_bigm_without_a_network_is_refused_before_any_solve(monkeypatch, scheme, gain):
    """Big-M on the exact or perfect-CSI gains (no network) used to fail in the first
    subproblem 2, after subproblem 1 and the direct start had run."""
    from irs_casadi.workflows import schemes

    def no_solve(*args, **kwargs):
        raise AssertionError("Algorithm 3 started")

    monkeypatch.setattr(alternating, "alternate", no_solve)
    options = schemes.RunOptions(formulation=vocab.FORMULATION_BIGM, gain=gain)
    with pytest.raises(ValueError, match=r"^formulation: bigm .* has none"):
        schemes.run_scheme(_scenario(), scheme, options)


def test_solve_cli_refuses_bigm_with_exact_gains(monkeypatch, capsys):
    from irs_casadi import solve

    monkeypatch.setattr(alternating, "alternate", lambda *args, **kwargs: pytest.fail(
        "Algorithm 3 started"))
    rc = solve.main(["--formulation", "bigm", "--gain", "exact", "--no-plot", "--quiet",
                     "N=10"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "formulation: bigm" in err[0]


@pytest.mark.slow
def test_bigm_run_on_the_calibrated_preset_keeps_its_design_through_the_polish():
    """``--preset paper_calibrated --formulation bigm N=10`` reached the exact-gain
    polish and failed there ("needs a ReLU network"), losing every iteration."""
    from irs_casadi.system import preset
    from irs_casadi.workflows import schemes

    res = schemes.run_scheme(preset("paper_calibrated", N=10), vocab.SCHEME_PS,
                             schemes.RunOptions(formulation=vocab.FORMULATION_BIGM))
    assert res.solver["status"] == vocab.SOLVED, res.solver["message"]
    assert "exact-gain polish" in res.solver["stop_reason"]
    polish = [h for h in res.history if h.get("sp2_gain") == vocab.GAIN_EXACT]
    assert polish and all(h["sp2_formulation"] == vocab.FORMULATION_AFFINE for h in polish)
    main = [h for h in res.history if h.get("iteration", 0) > 0 and not h.get("sp2_gain")]
    assert main and all(h["sp2"]["status"] == vocab.SOLVED for h in main if h.get("accepted"))
