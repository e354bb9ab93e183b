"""Bad input named precisely (issue 10, item 5): the train CLI's options, a surrogate
sidecar's floor and probe, and scenario values out of range (with plain numbers)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from irs_casadi import train
from irs_casadi.surrogate import artefact as surrogate
from irs_casadi.system.scenario import Scenario, preset

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("args, needle", [
    (["--check", "models/x/sic.npz", "--samples", "0"], "--samples"),
    (["--samples", "0"], "--samples"),
    (["--samples", "-5", "--role", "sic"], "--samples"),
    (["--seed", "-1"], "--seed"),
])
def test_train_cli_refuses_bad_counts(tmp_path, capsys, monkeypatch, args, needle):
    def no_work(*a, **k):
        raise AssertionError("ran although the input was refused")

    monkeypatch.setattr(train, "check", no_work)
    monkeypatch.setattr(train, "train_role", no_work)
    assert train.main([*args, "--out", str(tmp_path)] if "--check" not in args else args) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("kind, needle", [("root is a file", "is not a folder"),
                                          (".npz is a folder", "is a folder")])
def test_train_cli_refuses_an_out_that_cannot_take_the_model(tmp_path, capsys, monkeypatch,
                                                            kind, needle):
    """Before any training: a models root that is a file, an .npz path that is a folder."""
    def no_work(*a, **k):
        raise AssertionError("trained although --out was refused")

    monkeypatch.setattr(train, "train_role", no_work)
    if kind == "root is a file":
        out = tmp_path / "a-file"
        out.write_text("x")
    else:
        out = tmp_path / "m.npz"
        out.mkdir()
    assert train.main(["--role", "sic", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --out:") and needle in err[0], err


@pytest.fixture
def model_copy(tmp_path) -> Path:
    src = REPO / "models" / Scenario().label_hash()
    if not src.is_dir():
        pytest.skip("no shipped model for the default scenario")
    dst = tmp_path / "models" / src.name
    shutil.copytree(src, dst)
    return dst


def _corrupt_sidecar_and_load(model_copy, key, value, load):
    """Write ``value`` into the sidecar's ``key``, load, and require a message naming
    the sidecar file and the key."""
    side = model_copy / "sic.json"
    meta = json.loads(side.read_text())
    meta[key] = value
    side.write_text(json.dumps(meta))
    with pytest.raises(ValueError) as err:
        load(side)
    assert str(side) in str(err.value) and key in str(err.value)


@pytest.mark.parametrize("floor", ["abc", -1.0, None, True])
def test_sidecar_floor_is_named(model_copy, floor):
    _corrupt_sidecar_and_load(model_copy, "inv_gain_floor", floor, surrogate.load)


@pytest.mark.parametrize("probe", [{"q_m": "x", "u": [1.0]}, {"q_m": [[1, 2, 3]]},
                                   {"q_m": [[100, 100, 150, 300, 150, 0]], "u": [1.0, 2.0]},
                                   [1, 2]])
def test_sidecar_probe_is_named(model_copy, probe):
    _corrupt_sidecar_and_load(
        model_copy, "probe", probe,
        lambda side: surrogate.load_for_scenario(Scenario(), "sic",
                                                 models_dir=model_copy.parent))


@pytest.mark.parametrize("kwargs, needle", [
    ({"p_peak_dbm": 1e6}, "p_peak_dbm: must lie in [-60, 60], got 1000000.0"),
    ({"p_peak_dbm": 400}, "p_peak_dbm"),
    ({"beta0_db": 1e6}, "beta0_db"),
    ({"noise_dbm": 50.0}, "noise_dbm"),
    ({"a2_db": 30.0}, "a2_db"),
    ({"T_s": True}, "T_s: expected a number, got True"),
    ({"eps_sic": False}, "eps_sic"),
    ({"irs_elements": [True, True]}, "irs_elements"),
    ({"users_m": [[True, 2, 0]]}, "users_m"),
    ({"N": np.float64(40.5)}, "N: expected an integer, got 40.5"),
    ({"T_s": np.float64(-2.0)}, "T_s: must be finite and > 0, got -2.0"),
    ({"rmin_bps_hz": "3"}, "rmin_bps_hz"),
])
def test_scenario_values_out_of_range(kwargs, needle):
    with pytest.raises(ValueError) as err:
        Scenario(**kwargs)
    assert needle in str(err.value) and "np." not in str(err.value), str(err.value)


def test_preset_user_count_must_be_an_integer(tmp_path):
    for bad in (4.7, True, "3"):
        with pytest.raises(ValueError, match=r"^K: "):
            preset("k10", K=bad)
    assert preset("k10", K=4.0).K == 4
    p = tmp_path / "k.toml"
    p.write_text('preset = "k10"\nK = 4.7\n')
    with pytest.raises(ValueError, match=r"k\.toml: K: "):
        Scenario.from_toml(p)


def test_random_bytes_in_a_scenario_file_name_the_file(tmp_path):
    p = tmp_path / "noise.toml"
    p.write_bytes(np.random.default_rng(0).bytes(200))
    with pytest.raises(ValueError) as err:
        Scenario.from_toml(p)
    assert str(err.value).startswith(f"{p}: ")
