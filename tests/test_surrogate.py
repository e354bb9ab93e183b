"""Surrogate artefacts: data generation, save/load, errors, shipped models, CasADi form."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from irs_casadi import surrogate as sur
from irs_casadi.surrogate import artefact, random_network
from irs_casadi.system import outage
from irs_casadi.system.scenario import Scenario

REPO = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------------- data
def test_sampler_in_box_seeded_and_mixture() -> None:
    s = Scenario()
    lo, hi = sur.input_box(s)
    t1, u1 = sur.sample_inputs(s, 20_000, np.random.default_rng(5))
    t2, u2 = sur.sample_inputs(s, 20_000, np.random.default_rng(5))
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(u1, u2)
    q = np.concatenate([t1, u1], axis=1)
    assert np.all(q >= lo) and np.all(q <= hi)
    assert np.all(u1[:, 2] == 0.0)
    horiz = np.hypot(t1[:, 0] - u1[:, 0], t1[:, 1] - u1[:, 1])
    tu, uu = sur.sample_inputs(s, 20_000, np.random.default_rng(5), sur.UNIFORM)
    horiz_u = np.hypot(tu[:, 0] - uu[:, 0], tu[:, 1] - uu[:, 1])
    # the mixture is denser near the users and near the IRS than uniform sampling
    assert np.mean(horiz < 30.0) > 4 * np.mean(horiz_u < 30.0)
    d_irs = np.hypot(u1[:, 0] - s.irs[0], u1[:, 1] - s.irs[1])
    d_irs_u = np.hypot(uu[:, 0] - s.irs[0], uu[:, 1] - s.irs[1])
    assert np.mean(d_irs < 60.0) > 4 * np.mean(d_irs_u < 60.0)
    with pytest.raises(ValueError, match=r"^frac_near_user"):
        sur.SamplingSettings(frac_near_user=-1.0)
    with pytest.raises(ValueError, match=r"^near_irs_radius_m"):
        sur.SamplingSettings(near_irs_radius_m=0.0)


def test_labels_are_exact_inverse_gains() -> None:
    s = Scenario()
    q, u = sur.generate_dataset(s, "nsic", 500, np.random.default_rng(0))
    f = outage.guaranteed_gain(s, q[:, :3], q[:, 3:], "nsic")
    np.testing.assert_allclose(u, 1.0 / f, rtol=1e-14)
    with pytest.raises(ValueError, match=r"^role"):
        sur.inv_gain_labels(s, q[:, :3], q[:, 3:], "pcsi")
    with pytest.raises(ValueError, match=r"^perfect_csi"):
        sur.inv_gain_labels(s.replace(perfect_csi=True), q[:, :3], q[:, 3:], "sic")


def test_serves_follows_label_identity() -> None:
    s = Scenario()
    assert sur.serves(s, "sic") == ("sic", "oma")
    assert sur.serves(s, "oma") == ("sic", "oma")
    assert sur.serves(s, "nsic") == ("nsic",)
    assert sur.roles_to_train(s) == ("sic", "nsic")
    assert sur.serves(s.replace(eps_oma=0.001), "sic") == ("sic",)
    ni = Scenario(use_irs=False)
    assert sur.serves(ni, "nsic") == ("sic", "nsic", "oma")
    assert sur.roles_to_train(ni) == ("sic",)
    # the claims are true: identical labels where a network serves several roles
    t, u = sur.sample_inputs(s, 300, np.random.default_rng(1))
    np.testing.assert_array_equal(sur.inv_gain_labels(s, t, u, "sic"),
                                  sur.inv_gain_labels(s, t, u, "oma"))
    lab = [sur.inv_gain_labels(ni, t, u, r) for r in ("sic", "nsic", "oma")]
    np.testing.assert_array_equal(lab[0], lab[1])
    np.testing.assert_array_equal(lab[0], lab[2])
    assert not np.allclose(sur.inv_gain_labels(s, t, u, "sic"),
                           sur.inv_gain_labels(s, t, u, "nsic"))


def test_accuracy_metric() -> None:
    y = np.array([1.0, 2.0, 4.0])
    acc = sur.accuracy(np.array([1.1, 2.0, 4.0]), y)
    assert acc["nmse"] == pytest.approx(0.01 / 21.0)
    assert acc["max_rel_err"] == pytest.approx(0.1)
    assert acc["argmax_rel_err"] == 0


# ---------------------------------------------------------------------- save / load
#: the measured errors a sidecar claims (those of a good model)
GOOD_ERRORS = {"test_nmse": 2e-4, "max_rel_err": 0.1}


def _write_tiny(tmp_path: Path, scenario: Scenario, role: str = "sic",
                name: str | None = None, out_offset: float = 1e14,
                **meta_fields: object) -> Path:
    """A random (untrained) network written as an artefact for ``scenario``, its sidecar
    claiming ``GOOD_ERRORS`` unless ``meta_fields`` say otherwise."""
    rng = np.random.default_rng(11)
    net = random_network([6, 12, 6, 1], rng)
    lo, hi = sur.input_box(scenario)
    probe = sur.probe_points(scenario)
    meta = {"role": role, "serves": list(sur.serves(scenario, role)),
            "label_hash": scenario.label_hash(), "label_params": scenario.label_params(),
            "input_lo": lo.tolist(), "input_hi": hi.tolist(), "inv_gain_floor": 1e10,
            "probe": {"q_m": probe.tolist(),
                      "u": sur.inv_gain_labels(scenario, probe[:, :3], probe[:, 3:],
                                               role).tolist()},
            **GOOD_ERRORS, **meta_fields}
    meta = {k: v for k, v in meta.items() if v is not None}
    half = np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    path = tmp_path / scenario.label_hash() / f"{name or role}.npz"
    return sur.save(path, net.weights, net.biases, 0.5 * (hi + lo), half, out_offset, 1e13,
                    meta)


def test_save_load_round_trip(tmp_path: Path) -> None:
    s = Scenario()
    path = _write_tiny(tmp_path, s)
    m = sur.load(path)
    assert m.role == "sic" and m.serves == ("sic", "oma")
    assert m.input_lo.shape == m.input_hi.shape == (6,)
    with np.load(path, allow_pickle=False) as data:
        raw = random_network([6, 12, 6, 1], np.random.default_rng(11))
        np.testing.assert_array_equal(data["weight_1"], raw.weights[1])
    rng = np.random.default_rng(2)
    t, u = sur.sample_inputs(s, 64, rng)
    x = (np.concatenate([t, u], 1) - data_offset(m)) / data_scale(m)
    expect = 1e13 * raw.forward(x) + 1e14
    np.testing.assert_allclose(m.predict_inv_gain(t, u), expect, rtol=1e-10)
    # a single user position broadcasts
    np.testing.assert_allclose(m.predict_inv_gain(t, u[0]),
                               m.predict_inv_gain(t, np.broadcast_to(u[0], t.shape)))
    # CasADi form equals the NumPy forward pass
    Q = ca.MX.sym("Q", 6, 64)
    f = ca.Function("f", [Q], [m.casadi_inv_gain(Q)])
    np.testing.assert_allclose(np.asarray(f(np.concatenate([t, u], 1).T)).ravel(),
                               m.predict_inv_gain(t, u), rtol=1e-9)
    # the gain never becomes NaN or negative: non-positive outputs hit the floor
    g = m.predict_gain(t, u)
    uu = m.predict_inv_gain(t, u)
    assert np.all(np.isfinite(g)) and np.all(g > 0)
    np.testing.assert_allclose(g, 1.0 / np.maximum(uu, 1e10))
    # found through load_for_scenario for both roles it serves
    for role in ("sic", "oma"):
        assert sur.load_for_scenario(s, role, models_dir=tmp_path).role == "sic"
    with pytest.raises(ValueError, match="no surrogate serving role 'nsic'"):
        sur.load_for_scenario(s, "nsic", models_dir=tmp_path)


def data_offset(m: sur.Surrogate) -> np.ndarray:
    return np.asarray(m.meta["scaling"]["in_offset"])


def data_scale(m: sur.Surrogate) -> np.ndarray:
    return np.asarray(m.meta["scaling"]["in_scale"])


def _one_line_value_error(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_corrupted_missing_and_mismatched_files(tmp_path: Path) -> None:
    s = Scenario()
    path = _write_tiny(tmp_path, s)
    side = path.with_suffix(".json")
    good_npz, good_side = path.read_bytes(), side.read_text()
    # truncated npz
    path.write_bytes(good_npz[: len(good_npz) // 2])
    with pytest.raises(ValueError, match="corrupted or replaced") as exc:
        sur.load(path)
    _one_line_value_error(exc)
    # garbage npz with a matching checksum in its sidecar
    path.write_bytes(b"not a zip file at all")
    meta = json.loads(good_side)
    meta["npz_sha256"] = artefact._file_sha256(path)
    side.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="corrupted model file") as exc:
        sur.load(path)
    _one_line_value_error(exc)
    path.write_bytes(good_npz)
    # corrupted sidecar
    side.write_text("{ not json")
    with pytest.raises(ValueError, match="corrupted sidecar") as exc:
        sur.load(path)
    _one_line_value_error(exc)
    side.write_text(good_side)
    # missing files
    with pytest.raises(ValueError, match="not found"):
        sur.load(tmp_path / "nothing.npz")
    with pytest.raises(ValueError, match="no surrogate serving role") as exc:
        sur.load_for_scenario(s.replace(eps_sic=0.02), "sic", models_dir=tmp_path)
    assert s.replace(eps_sic=0.02).label_hash() in _one_line_value_error(exc)
    # perfect CSI has no surrogate: the message says what to solve with instead
    with pytest.raises(ValueError, match=r"perfect_csi: .* --gain exact") as exc:
        sur.load_for_scenario(s.replace(perfect_csi=True), "sic", models_dir=tmp_path)
    _one_line_value_error(exc)
    # a file of another scenario placed where this scenario's should be
    other = Scenario(alpha_ag=3.0)
    other_dir = tmp_path / other.label_hash()
    other_dir.mkdir()
    for p in (path, side):
        (other_dir / p.name).write_bytes(p.read_bytes())
    with pytest.raises(ValueError, match="trained for scenario hash") as exc:
        sur.load_for_scenario(other, "sic", models_dir=tmp_path)
    _one_line_value_error(exc)
    with pytest.warns(UserWarning, match="trained for scenario hash"):
        m = sur.load_for_scenario(other, "sic", models_dir=tmp_path, allow_mismatch=True)
    assert m.label_hash == s.label_hash()
    # stale labels: the stored probe labels differ from what the physics code gives now
    meta = json.loads(good_side)
    meta["probe"]["u"][0] *= 1.01
    side.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="exact labels changed since training"):
        sur.load_for_scenario(s, "sic", models_dir=tmp_path)
    # models_dir may hold the files directly
    side.write_text(good_side)
    assert sur.load_for_scenario(s, "oma", models_dir=path.parent).serves == ("sic", "oma")


def test_models_dir_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    s = Scenario()
    _write_tiny(tmp_path, s)
    monkeypatch.setenv(sur.MODELS_ENV, str(tmp_path))
    assert sur.default_models_dir() == tmp_path
    assert sur.load_for_scenario(s, "sic").meta["inv_gain_floor"] == 1e10
    monkeypatch.delenv(sur.MODELS_ENV)
    assert sur.default_models_dir() == REPO / "models"


def test_search_order_user_folder_then_shipped(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    s = Scenario()
    user = tmp_path / "user"
    monkeypatch.setenv(sur.USER_MODELS_ENV, str(user))
    monkeypatch.delenv(sur.MODELS_ENV, raising=False)
    assert sur.user_models_dir() == user
    assert sur.models_search_path() == (user, sur.shipped_models_dir())
    # nothing in the user folder: the shipped models
    assert sur.load_for_scenario(s, "sic").meta["inv_gain_floor"] > 1e10
    # a model in the user folder is found without flags and comes first, per role
    _write_tiny(user, s)
    assert sur.load_for_scenario(s, "sic").meta["inv_gain_floor"] == 1e10
    assert sur.load_for_scenario(s, "nsic").meta["label_hash"] == s.label_hash()
    # an explicit folder or $IRS_CASADI_MODELS is the only folder searched
    assert sur.models_search_path(tmp_path / "x") == (tmp_path / "x",)
    monkeypatch.setenv(sur.MODELS_ENV, str(tmp_path / "env"))
    assert sur.models_search_path() == (tmp_path / "env",)
    with pytest.raises(ValueError, match="no surrogate serving role"):
        sur.load_for_scenario(s, "sic")


def test_user_models_dir_per_platform(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from irs_casadi.surrogate import folders

    monkeypatch.delenv(sur.USER_MODELS_ENV)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setattr(folders.Path, "home", classmethod(lambda cls: tmp_path))
    for platform, env, want in (
            ("linux", {"XDG_DATA_HOME": str(tmp_path / "xdg")}, tmp_path / "xdg"),
            ("linux", {"XDG_DATA_HOME": "relative"}, tmp_path / ".local" / "share"),
            ("linux", {}, tmp_path / ".local" / "share"),
            ("darwin", {}, tmp_path / "Library" / "Application Support"),
            ("win32", {"LOCALAPPDATA": str(tmp_path / "local")}, tmp_path / "local"),
            ("win32", {}, tmp_path / "AppData" / "Local")):
        monkeypatch.setattr(folders.sys, "platform", platform)
        for key in ("XDG_DATA_HOME", "LOCALAPPDATA"):
            monkeypatch.delenv(key, raising=False)
        for key, value in env.items():
            monkeypatch.setenv(key, value)
        assert sur.user_models_dir() == want / "irs-casadi" / "models", (platform, env)


@pytest.mark.parametrize(("fields", "needle"), [
    ({"test_nmse": 1.01}, "measured NMSE 1.01 is above the training target"),
    ({"max_rel_err": 5.0}, "more than 10 x the shipped models'"),
    ({"test_nmse": None, "max_rel_err": None}, "reports no measured error"),
    ({"test_nmse": float("nan")}, "not a number"),
    ({"metrics": {"fresh_uniform": {"nmse": 0.5, "max_rel_err": 0.1}}}, "NMSE 0.5"),
    ({"out_offset": -1e16}, "is not a positive inverse gain"),
], ids=["nmse", "rel-err", "no-error", "nan-error", "set-nmse", "non-positive"])
def test_broken_model_refused_at_load(tmp_path: Path, fields: dict, needle: str) -> None:
    s = Scenario()
    path = _write_tiny(tmp_path, s, **fields)
    sur.load(path)                        # the file itself reads (train --check measures it)
    with pytest.raises(ValueError, match="broken model refused") as exc:
        sur.load_for_scenario(s, "sic", models_dir=tmp_path)
    msg = _one_line_value_error(exc)
    assert str(path.with_suffix(".json")) in msg and needle in msg, msg
    assert sur.unfit_reason(sur.load(path))


def test_non_finite_scaling_refused(tmp_path: Path) -> None:
    path = _write_tiny(tmp_path, Scenario(), out_offset=float("nan"))
    with pytest.raises(ValueError, match="invalid input/output scaling") as exc:
        sur.load(path)
    assert str(path) in _one_line_value_error(exc)


# ---------------------------------------------------------------------- shipped models
SHIPPED = [(Scenario(), "sic"), (Scenario(), "nsic"), (Scenario(), "oma"),
           (Scenario(use_irs=False), "sic"), (Scenario(use_irs=False), "nsic")]


@pytest.mark.parametrize(("scenario", "role"), SHIPPED,
                         ids=[f"{'irs' if s.use_irs else 'ni'}-{r}" for s, r in SHIPPED])
def test_shipped_models_accurate_on_fresh_samples(scenario: Scenario, role: str) -> None:
    m = sur.load_for_scenario(scenario, role, models_dir=REPO / "models")
    assert role in m.serves
    assert m.meta["test_nmse"] <= sur.NMSE_TARGET
    q, u = sur.generate_dataset(scenario, role, 20_000, np.random.default_rng(12345))
    acc = sur.accuracy(m.network.forward(q), u)
    assert acc["nmse"] <= sur.NMSE_TARGET
    assert acc["median_rel_err"] < 0.05
    assert np.all(m.network.forward(q) > 0)


def test_shipped_bounds_contain_preactivations() -> None:
    s = Scenario()
    m = sur.load_for_scenario(s, "sic", models_dir=REPO / "models")
    lo, hi = m.input_lo, m.input_hi
    np.testing.assert_allclose(lo, sur.input_box(s)[0])
    q = np.random.default_rng(3).uniform(lo, hi, (100_000, 6))
    bounds = m.preactivation_bounds(lo, hi)
    assert bounds[0][0].shape == (200,) and bounds[1][0].shape == (100,)
    for (zl, zu), z in zip(bounds, m.network.preactivations(q), strict=True):
        slack = 1e-9 * (np.abs(zl) + np.abs(zu) + 1.0)
        assert np.all(z >= zl - slack) and np.all(z <= zu + slack)
    # default box = the valid box; a smaller box gives tighter bounds
    small = m.preactivation_bounds(lo + 0.4 * (hi - lo), hi - 0.4 * (hi - lo))
    for (zl, zu), (sl, su) in zip(bounds, small, strict=True):
        assert np.all(sl >= zl - 1e-6) and np.all(su <= zu + 1e-6)
        assert np.sum(su - sl) < 0.5 * np.sum(zu - zl)


def test_loading_works_without_torch() -> None:
    # ``sys.modules['torch'] = None`` would also break scipy (its array-API helper looks
    # torch up in sys.modules and calls getattr on the None entry), so torch is blocked
    # with an import hook instead: any ``import torch`` raises ImportError.
    code = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path, target=None):\n"
        "        if name == 'torch' or name.startswith('torch.'):\n"
        "            raise ImportError('torch blocked')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import numpy as np\n"
        "from irs_casadi.surrogate import artefact as surrogate\n"
        "from irs_casadi.system import Scenario\n"
        "s = Scenario()\n"
        "m = surrogate.load_for_scenario(s, 'sic')\n"
        "f = m.predict_gain(np.array([[300.0, 150.0, 100.0]]), s.users[0])\n"
        "assert f.shape == (1,) and f[0] > 0\n"
        "assert 'torch' not in sys.modules\n"
        "try:\n"
        "    import irs_casadi.train\n"
        "    raise SystemExit('torch was importable')\n"
        "except ImportError:\n"
        "    pass\n"
        "print('ok', f[0])\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop(sur.MODELS_ENV, None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")


def test_comparison_study_quick(tmp_path: Path) -> None:
    from studies import surrogate_comparison as study

    assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "data.json").read_text())
    for role in ("sic", "nsic"):
        for row in data["summary"][role].values():
            assert row["nmse_inv_gain"] < sur.NMSE_TARGET
            assert row["max_rel_err_gain"] < 0.3
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == ["comparisons_xy_nsic.png", "comparisons_xy_sic.png", "comparisons_z.png"]
    for p in tmp_path.glob("*.png"):
        p.unlink()
    assert study.main(["--from", str(tmp_path / "data.json"), "--out", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("*.png"))) == 3
