"""Training: determinism, early stopping, CLI and --check (tiny networks, seconds)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from irs_casadi import surrogate as sur
from irs_casadi import train
from irs_casadi.surrogate import training
from irs_casadi.system.scenario import Scenario

REPO = Path(__file__).resolve().parent.parent
TINY = dict(hidden=(16, 8), samples=3000, epochs=6, batch_size=256, fresh_samples=2000)


def _data(n: int = 3000) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    s = Scenario()
    q, u = sur.generate_dataset(s, "sic", n, np.random.default_rng(0))
    lo, hi = sur.input_box(s)
    return q, u, lo, hi


#: big enough to learn u = 1/f (four decades over the box) in about 1.5 s: median relative
#: error 12-20 % on fresh samples over seeds 0-4, against 92 % for the best constant.
LEARN = dict(hidden=(128, 64), samples=20000, epochs=40, batch_size=512, lr=3e-3,
             patience=100, fresh_samples=2000)


def test_fit_is_deterministic_and_learns() -> None:
    q, u, lo, hi = _data()
    st = training.TrainSettings(**TINY, seed=3)
    a = training.fit(q, u, lo, hi, st)
    b = training.fit(q, u, lo, hi, st)
    for wa, wb in zip(a.weights, b.weights, strict=True):
        np.testing.assert_array_equal(wa, wb)
    c = training.fit(q, u, lo, hi, training.TrainSettings(**TINY, seed=4))
    assert not np.array_equal(a.weights[0], c.weights[0])
    hist = [h["val_loss"] for h in a.history]
    assert min(hist) < 0.5 * hist[0]
    assert a.network().hidden_sizes == (16, 8)
    # it learns: a larger run predicts fresh samples (another data seed) to < 30 % median
    # relative error; the scaling is folded in (raw metres in, u in SI out)
    s = Scenario()
    q_l, u_l = sur.generate_dataset(s, "sic", LEARN["samples"], np.random.default_rng(0))
    net = training.fit(q_l, u_l, lo, hi, training.TrainSettings(**LEARN, seed=0)).network()
    q_f, u_f = sur.generate_dataset(s, "sic", 3000, np.random.default_rng(11))
    rel = np.abs(net.forward(q_f) - u_f) / u_f
    const = np.abs(np.median(u_l) - u_f) / u_f
    assert np.median(rel) < 0.30, np.median(rel)
    assert np.median(rel) < 0.5 * np.median(const)


def test_early_stopping_keeps_best_heldout_state() -> None:
    q, u, lo, hi = _data()
    st = training.TrainSettings(**{**TINY, "epochs": 40}, lr=0.3, patience=2, seed=0)
    res = training.fit(q, u, lo, hi, st)
    # with a huge learning rate the held-out loss stops improving and training stops early
    assert len(res.history) < 40
    assert len(res.history) - 1 - res.best_epoch == 2
    best = min(h["val_loss"] for h in res.history)
    assert res.history[res.best_epoch]["val_loss"] == best
    # the returned weights are the best epoch's: recompute its held-out loss
    n_tr = 2100
    y = u[n_tr:] / res.out_scale
    p = (res.network().forward(q[n_tr:]) - res.out_offset) / res.out_scale
    loss = np.mean(((p - y) / y) ** 2) + st.nmse_weight * np.mean((p - y) ** 2)
    assert loss == pytest.approx(best, rel=1e-4)


def test_settings_validation() -> None:
    for kw, field in (({"hidden": (0, 4)}, "hidden"), ({"samples": 3}, "samples"),
                      ({"lr": -1.0}, "lr"), ({"test_fraction": 1.0}, "test_fraction"),
                      ({"dtype": "float16"}, "dtype"), ({"nmse_weight": -1.0}, "nmse_weight"),
                      ({"seed": -1}, "seed")):
        with pytest.raises(ValueError, match=rf"^{field}"):
            training.TrainSettings(**kw)
    q, u, lo, hi = _data(100)
    with pytest.raises(ValueError, match=r"^u"):
        training.fit(q, -u, lo, hi, training.TrainSettings(**TINY))


def test_cli_train_and_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = train.main(["--role", "nsic", "--samples", "2000", "--epochs", "3", "--hidden", "8,4",
                     "--out", str(tmp_path), "--quiet", "alpha_ag=3.5"])
    assert rc == 0
    s = Scenario(alpha_ag=3.5)
    npz = tmp_path / s.label_hash() / "nsic.npz"
    meta = json.loads(npz.with_suffix(".json").read_text())
    assert meta["label_hash"] == s.label_hash() and meta["label_params"] == s.label_params()
    assert meta["serves"] == ["nsic"] and meta["samples"] == 2000 and meta["seed"] == 0
    assert meta["architecture"]["hidden"] == [8, 4]
    assert "alpha_ag=3.5" in meta["command"] and meta["command"].startswith("python -m irs")
    for key in ("test_nmse", "max_rel_err", "training_wall_s", "input_lo", "scaling"):
        assert key in meta
    assert sur.load(npz).meta["metrics"]["fresh"]["nmse"] == meta["metrics"]["fresh"]["nmse"]
    # far from the target: training says the solver will refuse it, and the solver does
    assert "the solver will refuse this model" in capsys.readouterr().out
    with pytest.raises(ValueError, match="broken model refused"):
        sur.load_for_scenario(s, "nsic", models_dir=tmp_path)
    # a 3-epoch 8-4 network does not reach the target: --check fails with exit code 1
    assert train.main(["--check", str(npz), "--samples", "2000"]) == 1
    assert "FAIL" in capsys.readouterr().out
    # bad input: one-line error, exit code 2
    assert train.main(["--check", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err
    assert train.main(["--role", "pcsi", "--out", str(tmp_path)]) == 2
    assert train.main(["--hidden", "a,b", "--out", str(tmp_path)]) == 2
    assert train.main(["--bogus"]) == 2


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_default_output_is_the_user_folder_never_the_shipped_models(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from irs_casadi import solve

    user = tmp_path / "user"
    monkeypatch.setenv(sur.USER_MODELS_ENV, str(user))
    monkeypatch.delenv(sur.MODELS_ENV, raising=False)
    s = Scenario()
    shipped = sur.model_dir_for(s, sur.shipped_models_dir()) / "sic.npz"
    before = _sha(shipped)
    # a 2-epoch run (the issue's): written to the user folder, the shipped model untouched
    rc = train.main(["--role", "sic", "--samples", "2000", "--epochs", "2", "--hidden", "8,4",
                     "--quiet"])
    assert rc == 0
    assert (user / s.label_hash() / "sic.npz").is_file()
    assert _sha(shipped) == before
    capsys.readouterr()
    # solve finds it without flags and refuses it before any solve: exit 2, one line
    out = tmp_path / "run"
    assert solve.main(["--no-plot", "--quiet", "--out", str(out), "N=20"]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert "\n" not in err and "broken model refused" in err, err
    assert str(user / s.label_hash() / "sic.json") in err
    assert "iter" not in cap.out and not (out / "result.json").exists()


def test_protected_destinations_refused_before_training(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    def no_work(*a, **k):
        raise AssertionError("trained although the destination was refused")

    monkeypatch.setattr(train, "train_role", no_work)
    package_models = Path(train.__file__).resolve().parent / "models"
    for args, env in ((["--out", str(package_models)], None),
                      (["--out", str(package_models / "x" / "sic.npz")], None),
                      (["--role", "all"], str(sur.shipped_models_dir()))):
        if env is None:
            monkeypatch.delenv(sur.MODELS_ENV, raising=False)
        else:
            monkeypatch.setenv(sur.MODELS_ENV, env)
        assert train.main(args) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: --out:") and "\n" not in err, err
    # in a source checkout the shipped models are regenerated with an explicit --out
    monkeypatch.delenv(sur.MODELS_ENV, raising=False)
    if not sur.shipped_models_dir().resolve().is_relative_to(package_models.parent):
        s = Scenario()
        assert sur.output_path(s, "sic", REPO / "models") == \
            REPO / "models" / s.label_hash() / "sic.npz"


def test_check_passes_on_shipped_model(capsys: pytest.CaptureFixture[str]) -> None:
    path = sur.model_dir_for(Scenario(), REPO / "models") / "sic.npz"
    assert train.main(["--check", str(path), "--samples", "20000"]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "fresh_uniform" in out


def test_scenario_from_label_params_round_trip() -> None:
    s = Scenario(use_irs=False, eps_nsic=0.05, tmax_m=(400.0, 500.0, 250.0),
                 tF_m=(400.0, 500.0, 150.0), users_m=((300.0, 150.0, 0.0),))
    r = training.scenario_from_label_params(s.label_params())
    assert r.label_hash() == s.label_hash()
