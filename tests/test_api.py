"""The one-call API: ``irs_casadi.optimize`` returns a certified Result; top-level names;
Result display (repr, HTML, summary), plot and MATLAB export; the import stays light."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import irs_casadi as ic
from irs_casadi.certificate import evaluation
from irs_casadi.results import result
from irs_casadi.system import scenario
from irs_casadi.workflows import api

SMALL = {"N": 40}


@pytest.fixture(scope="module")
def solved() -> ic.Result:
    """One small certified PS run shared by the tests below (about 2 s)."""
    return ic.optimize(ic.Scenario(**SMALL), realizations=200)


def test_top_level_names_are_the_real_objects() -> None:
    assert ic.Scenario is scenario.Scenario
    assert ic.preset is scenario.preset
    assert ic.Result is result.Result
    assert ic.load_result is result.load_result
    assert ic.certify is evaluation.certify
    assert ic.optimize is api.optimize
    assert set(ic.__all__) <= set(dir(ic))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = ic.nope


def test_import_is_light_and_never_imports_torch() -> None:
    code = ("import sys, irs_casadi as ic; heavy = [m for m in ('casadi', 'torch', "
            "'matplotlib', 'scipy') if m in sys.modules]; print(heavy); "
            "ic.Scenario; print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split("\n")
    assert out[0] == "[]"
    assert out[1] == "False"


def test_optimize_returns_a_certified_result(solved: ic.Result) -> None:
    assert solved.solver["status"] == "solved"
    assert solved.certificate is not None and solved.certificate["ok"] is True
    assert solved.certificate["n_real"] == 200
    # the certificate is the one certify computes from the saved arrays
    again = ic.certify(solved, n_real=200, seed=0)
    assert again.ok and again.objective_recomputed["total_w"] == pytest.approx(
        solved.objective["total_w"], rel=1e-9)
    assert solved.N == 40 and solved.trajectory_m.shape == (40, 3)
    # the optimizer beat the straight line at constant speed, and flies above its bound
    assert solved.objective["fly_w"] >= solved.solver["lower_bound_fly_w"] * (1 - 1e-9)


def test_optimize_matches_the_pipeline_it_wraps(solved: ic.Result) -> None:
    from irs_casadi.workflows import run_options, schemes

    direct = schemes.run_scheme(ic.Scenario(**SMALL), "ps", run_options())
    assert direct.objective["total_w"] == pytest.approx(solved.objective["total_w"],
                                                        rel=1e-9)
    assert np.array_equal(direct.schedule, solved.schedule)


def test_summary_repr_and_html(solved: ic.Result) -> None:
    text = solved.summary()
    assert "certificate" in text and ": OK" in text
    assert f"{solved.objective['total_w']:.6f} W" in text
    assert "flight lower bound" in text and "stop:" in text
    r = repr(solved)
    assert r.startswith("Result(scheme='ps'") and "certificate='OK'" in r and len(r) < 200
    html = solved._repr_html_()
    assert html.startswith("<table") and "OK" in html and "total power" in html
    uncertified = solved.with_certificate(None)
    assert "not certified" in uncertified.summary()
    bad = solved.with_certificate({**solved.certificate, "ok": False,
                                   "failed": ["C4 peak power"]})
    assert "FAILED (C4 peak power)" in bad.summary()
    assert "#cf222e" in bad._repr_html_()


def test_to_mat_round_trip(solved: ic.Result, tmp_path: Path) -> None:
    from scipy.io import loadmat

    path = solved.to_mat(tmp_path / "sub" / "run.mat")
    m = loadmat(path)
    assert np.allclose(m["trajectory_m"], solved.trajectory_m)
    assert np.allclose(m["power_w"], solved.power_w)
    assert np.array_equal(m["schedule"].astype(int), solved.schedule)
    assert m["time_s"].shape == (40, 1)
    total = np.squeeze(m["objective"]["total_w"][0, 0]).item()
    assert total == pytest.approx(solved.objective["total_w"])
    assert np.squeeze(m["certificate_ok"]).item() == 1
    assert np.squeeze(m["scenario"]["N"][0, 0]).item() == 40


def test_plot_returns_a_figure_and_saves(solved: ic.Result, tmp_path: Path) -> None:
    fig = solved.plot(tmp_path / "traj.pdf")
    assert len(fig.axes) == 2
    line = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == "ps")
    assert np.allclose(line.get_xdata(), solved.trajectory_m[:, 0])
    assert (tmp_path / "traj.pdf").read_bytes()[:5] == b"%PDF-"


def test_bad_input_raises_before_solving(monkeypatch: pytest.MonkeyPatch) -> None:
    from irs_casadi.workflows import schemes

    def no_solve(*_a: object, **_k: object) -> None:
        raise AssertionError("must not solve")

    monkeypatch.setattr(schemes, "run_scheme", no_solve)
    with pytest.raises(ValueError, match=r"^scheme: unknown scheme 'xx'"):
        ic.optimize(ic.Scenario(**SMALL), "xx")
    with pytest.raises(ValueError, match=r"^max_iter"):
        ic.optimize(ic.Scenario(**SMALL), max_iter=0)
    with pytest.raises(ValueError, match=r"^realizations"):
        ic.optimize(ic.Scenario(**SMALL), realizations=0)
    with pytest.raises(ValueError, match=r"^rel_tol"):
        ic.optimize(ic.Scenario(**SMALL), rel_tol=0.0)
    with pytest.raises(ValueError, match=r"^gain"):
        ic.optimize(ic.Scenario(**SMALL), gain="magic")
    with pytest.raises(ValueError, match=r"^scenario"):
        ic.optimize({"N": 40})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^preset"):
        ic.optimize("nope")


def test_start_options_reach_the_pipeline(monkeypatch: pytest.MonkeyPatch) -> None:
    """``init``, ``starts`` and ``dask`` are the CLI's ``--init``/``--starts``/``--dask``:
    they arrive in ``RunOptions`` and bad values are refused before any solve."""
    from irs_casadi.workflows import schemes

    seen: list[schemes.RunOptions] = []

    def record(_scen: object, _scheme: str, options: schemes.RunOptions, *_a: object,
               **_k: object) -> None:
        seen.append(options)
        raise RuntimeError("stop after recording")

    monkeypatch.setattr(schemes, "run_scheme", record)
    with pytest.raises(api.SolverFailureError):
        ic.optimize(ic.Scenario(**SMALL), init="straight", starts=2, dask="local")
    assert (seen[0].init, seen[0].starts, seen[0].executor, seen[0].dask_address) == \
        ("straight", 2, "dask", "local")
    with pytest.raises(api.SolverFailureError):
        ic.optimize(ic.Scenario(**SMALL))
    assert (seen[1].init, seen[1].starts, seen[1].executor) == (None, 1, "process")
    with pytest.raises(ValueError, match=r"^starts"):
        ic.optimize(ic.Scenario(**SMALL), starts=11)
    assert len(seen) == 2


def test_failures_raise_with_the_result(monkeypatch: pytest.MonkeyPatch,
                                        solved: ic.Result) -> None:
    from irs_casadi.workflows import schemes

    failed = solved.replace(solver={**solved.solver, "status": "solver_failure",
                                    "message": "IPOPT: restoration failed"},
                            certificate=None)
    monkeypatch.setattr(schemes, "run_scheme", lambda *a, **k: failed.replace())
    with pytest.raises(api.SolverFailureError, match="restoration failed") as info:
        ic.optimize(ic.Scenario(**SMALL))
    assert info.value.result.solver["status"] == "solver_failure"
    # strict=False hands the failed run back, uncertified
    r = ic.optimize(ic.Scenario(**SMALL), strict=False)
    assert r.solver["status"] == "solver_failure" and r.certificate is None

    infeasible = failed.replace(solver={**failed.solver, "status": "infeasible",
                                        "message": "C5 R_min unreachable"})
    monkeypatch.setattr(schemes, "run_scheme", lambda *a, **k: infeasible.replace())
    with pytest.raises(api.InfeasibleError, match="R_min unreachable"):
        ic.optimize(ic.Scenario(**SMALL))

    # a design the certificate rejects (peak power exceeded) is not returned as good
    over = solved.replace(power_w=solved.power_w * 1e6, certificate=None)
    monkeypatch.setattr(schemes, "run_scheme", lambda *a, **k: over.replace())
    with pytest.raises(api.CertificateError, match="C4 peak power") as info:
        ic.optimize(ic.Scenario(**SMALL), realizations=50)
    assert info.value.result.certificate["ok"] is False
    assert isinstance(info.value, ic.OptimizationError)


def test_load_result_reads_what_save_wrote(solved: ic.Result, tmp_path: Path) -> None:
    solved.save(tmp_path)
    back = ic.load_result(tmp_path)
    assert back == solved
