"""The IPOPT helper: options, statuses, solve with the interrupt check, model cache."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from irs_casadi.common import interrupt
from irs_casadi.optimizer import ipopt


def _qp(lo: float, hi: float, max_iter: int = 100) -> tuple[ca.Opti, ca.MX]:
    """min (x - 2)^2 + exp(x) subject to lo <= x <= hi (infeasible when lo > hi)."""
    opti = ca.Opti()
    x = opti.variable()
    opti.minimize((x - 2) ** 2 + ca.exp(x))
    opti.subject_to(x >= lo)
    opti.subject_to(x <= hi)
    ipopt.use_ipopt(opti, ipopt.ipopt_options(max_iter=max_iter, tol=1e-10))
    return opti, x


def test_options_defaults_warm_extra_and_validation() -> None:
    o = ipopt.ipopt_options(max_iter=7, tol=1e-5)
    assert o == {"print_level": 0, "sb": "yes", "max_iter": 7, "tol": 1e-5,
                 "linear_solver": "mumps", "mumps_mem_percent": 20}
    w = ipopt.ipopt_options(max_iter=7, tol=1e-5, warm=True, hsllib="/x/libhsl.so",
                            linear_solver="ma27", extra={"mu_init": 1e-3, "acceptable_iter": 3})
    assert w["warm_start_init_point"] == "yes" and w["warm_start_bound_push"] == 1e-9
    assert w["mu_init"] == 1e-3            # extra overrides the warm-start set
    assert w["hsllib"] == "/x/libhsl.so" and w["linear_solver"] == "ma27"
    assert w["acceptable_iter"] == 3
    assert "mumps_mem_percent" not in w    # a MUMPS option only with MUMPS
    assert "warm_start_same_structure" not in w
    for kw, name in (({"max_iter": 0, "tol": 1e-6}, "max_iter"),
                     ({"max_iter": 5, "tol": 0.0}, "tol"),
                     ({"max_iter": 5, "tol": 1e-6, "print_level": 13}, "print_level")):
        with pytest.raises(ValueError, match=rf"^{name}"):
            ipopt.ipopt_options(**kw)
    assert ipopt.OK_STATUSES == {"Solve_Succeeded", "Solved_To_Acceptable_Level"}


def test_solve_reports_success_failure_and_limits() -> None:
    opti, x = _qp(-5.0, 5.0)
    out = ipopt.solve_opti(opti)
    assert out.ok and out.status == "Solve_Succeeded" and out.iterations > 0
    assert out.wall_time_s >= 0 and out.last is out.sol
    # stationarity of (x - 2)^2 + exp(x): 2 (x - 2) + exp(x) = 0
    xs = float(out.sol.value(x))
    assert abs(2 * (xs - 2) + ca.exp(xs)) < 1e-8
    bad, xb = _qp(1.0, 0.0)                       # infeasible
    out = ipopt.solve_opti(bad)
    assert not out.ok and out.sol is None and out.status not in ipopt.OK_STATUSES
    assert out.last is not None                   # opti.debug: the last iterate
    float(out.last.value(xb))
    lim, _ = _qp(-5.0, 5.0, max_iter=1)
    out = ipopt.solve_opti(lim, limited=True)
    assert out.status == "Maximum_Iterations_Exceeded" and not out.ok and out.sol is None
    out = ipopt.solve_opti(lim)                   # not limited: the same status, no raise
    assert out.status == "Maximum_Iterations_Exceeded" and not out.ok


def test_interrupt_is_checked_after_the_solve(monkeypatch: pytest.MonkeyPatch) -> None:
    opti, _ = _qp(-5.0, 5.0)
    seen = []

    def fake_check() -> None:
        seen.append(opti.stats()["return_status"])   # runs after the solve finished
        raise KeyboardInterrupt

    monkeypatch.setattr(interrupt, "check", fake_check)
    with pytest.raises(KeyboardInterrupt):
        ipopt.solve_opti(opti)
    assert seen == ["Solve_Succeeded"]


def test_model_cache_is_an_lru_of_models_only() -> None:
    cache = ipopt.ModelCache(maxsize=2)
    built = []

    def build(tag: str):
        def make():
            built.append(tag)
            return {"tag": tag}
        return make

    a = cache.get("a", build("a"))
    assert cache.get("a", build("a2")) is a and built == ["a"]
    cache.get("b", build("b"))
    cache.get("a", build("a3"))                   # a is now the most recent
    cache.get("c", build("c"))                    # evicts b
    assert "b" not in cache and "a" in cache and "c" in cache and len(cache) == 2
    assert cache.builds == 3
    cache.clear()
    assert len(cache) == 0
    assert cache.get("a", build("a4"))["tag"] == "a4"
    with pytest.raises(ValueError, match=r"^maxsize"):
        ipopt.ModelCache(0)


def test_mumps_workspace_keeps_the_iterates() -> None:
    """The small MUMPS workspace (``MUMPS_OPTIONS``) changes memory, not the solve: the
    same iterations and the same solution as IPOPT's 1000 % workspace."""
    sols = []
    for pct in (1000, ipopt.MUMPS_OPTIONS["mumps_mem_percent"]):
        opti = ca.Opti()
        x = opti.variable(40)
        opti.minimize(ca.sumsqr(x - ca.DM(range(40))) + ca.sum1(ca.exp(x / 10)))
        opti.subject_to(ca.sumsqr(x) <= 100)
        opti.subject_to(x[1:] - x[:-1] <= 0.5)
        ipopt.use_ipopt(opti, ipopt.ipopt_options(max_iter=200, tol=1e-10,
                                                  extra={"mumps_mem_percent": pct}))
        out = ipopt.solve_opti(opti)
        assert out.ok
        sols.append((out.iterations, np.asarray(out.sol.value(x))))
    assert sols[0][0] == sols[1][0]
    assert np.array_equal(sols[0][1], sols[1][1])


def _convex_model() -> tuple[ca.Opti, ca.MX]:
    """min (x0 - 2)^2 + (x1 - 1)^2 + exp(x2) over x0^2 + x1^2 <= 1 (upper-only row),
    log(x2 + 3) - x0^2 >= -5 (lower-only, concave), x0 + x1 + x2 == 0.5 (equality),
    -1 <= x2 <= 4 (simple bounds, not a row of IPOPT's NLP)."""
    opti = ca.Opti()
    x = opti.variable(3)
    opti.minimize((x[0] - 2) ** 2 + (x[1] - 1) ** 2 + ca.exp(x[2]))
    opti.subject_to(x[0] ** 2 + x[1] ** 2 <= 1)
    opti.subject_to(ca.log(x[2] + 3) - x[0] ** 2 >= -5)
    opti.subject_to(x[0] + x[1] + x[2] == 0.5)
    opti.subject_to(opti.bounded(-1, x[2], 4))
    return opti, x


def test_sign_corrected_hessian_flips_only_wrong_signed_curvature() -> None:
    opti, _ = _convex_model()
    hess = ipopt.sign_corrected_hessian(opti)
    assert hess.size1_in(3) == 3          # the three general rows; the bounds are simple
    x0 = np.array([0.3, -0.2, 0.5])
    d2 = {"f": np.diag([2.0, 2.0, np.exp(0.5)]),           # objective
          "up": np.diag([2.0, 2.0, 0.0]),                   # x0^2 + x1^2
          "lo": np.diag([-2.0, 0.0, -1.0 / (0.5 + 3) ** 2])}  # log(x2 + 3) - x0^2

    def full(lam_f: float, y_up: float, y_lo: float) -> np.ndarray:
        return np.triu(lam_f * d2["f"] + y_up * d2["up"] + y_lo * d2["lo"])

    # multipliers of the rows (upper-only, lower-only, equality): right signs, all
    # wrong, mixed; the Hessian takes |y_up|, -|y_lo| and the equality's y (linear here)
    for y_up, y_lo, y_eq in ((0.7, -0.4, 3.0), (-0.7, 0.4, -3.0), (-0.7, -0.4, 1.0)):
        got = np.asarray(ca.DM(hess(x0, np.zeros(0), 1.5, [y_up, y_lo, y_eq])))
        want = full(1.5, abs(y_up), -abs(y_lo))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    # with the right signs it is the exact Hessian of the Lagrangian
    exact = ca.hessian(1.5 * opti.f + ca.dot(ca.DM([0.7, -0.4, 3.0]), opti.g[:3]), opti.x)[0]
    np.testing.assert_allclose(np.triu(np.asarray(ca.evalf(ca.substitute(
        exact, opti.x, ca.DM(x0))))), full(1.5, 0.7, -0.4), rtol=1e-12)


def test_sign_corrected_hessian_solves_to_the_same_kkt_point() -> None:
    sols = []
    for project in (False, True):
        opti, x = _convex_model()
        ipopt.use_ipopt(opti, ipopt.ipopt_options(max_iter=200, tol=1e-10),
                        hess_lag=ipopt.sign_corrected_hessian(opti) if project else None)
        out = ipopt.solve_opti(opti)
        assert out.ok, out.status
        sols.append(np.asarray(out.sol.value(x)))
    np.testing.assert_allclose(sols[1], sols[0], atol=1e-7)
    assert sols[0][0] ** 2 + sols[0][1] ** 2 == pytest.approx(1.0, abs=1e-8)   # row active
