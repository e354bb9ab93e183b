"""Scenario: Table I/II defaults, presets, TOML round trip, overrides, validation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from irs_casadi.system import PAPER_USERS_K10_XY_M, Scenario, UavParams, dumps_toml, preset
from irs_casadi.system.toml_io import _toml_scalar


def test_defaults_are_table_ii(paper_scenario):
    s = paper_scenario
    assert s.K == 3
    assert s.users_m == ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0), (100.0, 450.0, 0.0))
    assert s.irs_m == (0.0, 400.0, 30.0)
    assert s.irs_elements == (10, 10) and s.M == 100
    assert s.wavelength_m == 0.1 and s.irs_spacing_m == 0.05          # Delta = lambda / 2
    assert math.isclose(s.beta0, 1e-5, rel_tol=1e-12)
    assert (s.alpha_ag, s.alpha_ar, s.alpha_rg) == (3.6, 2.0, 3.6)
    assert math.isclose(s.kappa_rg, 10 ** 0.2, rel_tol=1e-12)
    assert s.kappa_min == 1.0                                           # A1 = 0 dB
    assert math.isclose(10 * math.log10(s.kappa_max), 30.0, abs_tol=0.05)  # Table II: 30 dB
    assert math.isclose(s.noise_w, 1e-19, rel_tol=1e-12)               # -160 dBm/Hz, 1 Hz
    assert math.isclose(s.p_peak_w, 10 ** 0.6, rel_tol=1e-12)           # 36 dBm
    assert (s.eps_sic, s.eps_nsic, s.eps_oma) == (0.01, 0.01, 0.01)
    np.testing.assert_array_equal(s.rmin, [3.0, 3.0, 3.0])
    assert s.T_s == 50.0 and s.N == 500 and math.isclose(s.tau_s, 0.1)
    assert s.vmax_mps == 30.0 and s.amax_mps2 == 4.0
    assert s.t0_m == (0.0, 0.0, 150.0) and s.tF_m == (500.0, 500.0, 150.0)
    assert s.tmin_m == (0.0, 0.0, 100.0) and s.tmax_m == (500.0, 500.0, 300.0)
    assert s.use_irs and not s.perfect_csi
    assert (s.flight_model, s.irs_variance, s.nsic_mean) == ("paper", "m", "worst")


def test_uav_defaults_are_table_i():
    u = UavParams()
    assert (u.weight_n, u.blade_angular_velocity_radps, u.rotor_radius_m) == (20.0, 300.0, 0.4)
    assert (u.air_density_kgpm3, u.rotor_solidity, u.rotor_disc_area_m2) == (1.225, 0.05, 0.503)
    assert (u.induced_velocity_mps, u.fuselage_drag_ratio) == (4.03, 0.3)
    assert (u.blade_profile_power_w, u.induced_power_w) == (79.86, 88.63)
    assert math.isclose(u.tip_speed_mps, 120.0)
    assert math.isclose(u.parasite_coeff, 0.5 * 0.3 * 1.225 * 0.05 * 0.503)


def test_presets():
    k10 = preset("k10")
    assert k10.K == 10
    assert [u[:2] for u in k10.users_m] == list(PAPER_USERS_K10_XY_M)
    xs = [300, 50, 100, 200, 150, 400, 100, 250, 300, 100]              # Sec. V text
    ys = [150, 400, 450, 100, 350, 400, 250, 250, 400, 50]
    assert [u[0] for u in k10.users_m] == xs and [u[1] for u in k10.users_m] == ys
    k4 = preset("k10", K=4, N=100)
    assert k4.K == 4 and k4.N == 100 and k4.users_m == k10.users_m[:4]
    assert preset("k10", K=3).users_m == Scenario().users_m              # Table II users
    t100 = preset("paper_t100")
    assert t100.T_s == 100.0 and t100.N == 1000 and math.isclose(t100.tau_s, 0.1)
    assert preset("ni").use_irs is False
    assert preset("paper") == Scenario()
    with pytest.raises(ValueError, match=r"^preset"):
        preset("nope")
    with pytest.raises(ValueError, match=r"^K"):
        preset("k10", K=11)


def _variant() -> Scenario:
    return Scenario(
        users_m=((10.0, 20.0, 1.5), (400.0, 300.0, 0.0)), rmin_bps_hz=(1.5, 2.5), N=77,
        T_s=12.5, use_irs=False, perfect_csi=True, flight_model="full", irs_variance="m2",
        nsic_mean="paper", irs_elements=(4, 6), bandwidth_hz=1e6, eps_nsic=0.05,
        uav=UavParams(weight_n=25.0, rotor_radius_m=0.5))


@pytest.mark.parametrize("scenario", [Scenario(), _variant(), preset("k10", K=7)])
def test_toml_round_trip(scenario, tmp_path: Path):
    path = tmp_path / "s.toml"
    text = scenario.to_toml(path)
    assert path.read_text() == text
    back = Scenario.from_toml(path)
    assert back == scenario
    assert back.content_hash() == scenario.content_hash()
    assert back.to_toml() == text


def test_toml_partial_table_and_preset(tmp_path: Path):
    p = tmp_path / "a.toml"
    p.write_text("N = 200\n[uav]\nweight_n = 30.0\n")
    s = Scenario.from_toml(p)
    assert s.N == 200 and s.uav.weight_n == 30.0 and s.uav.rotor_radius_m == 0.4
    assert s.T_s == 50.0                                                  # default kept
    p.write_text('[scenario]\nN = 300\n')
    assert Scenario.from_toml(p).N == 300
    p.write_text('preset = "k10"\nK = 5\nN = 100\n')
    s = Scenario.from_toml(p)
    assert s.K == 5 and s.N == 100


def test_overrides():
    s = Scenario().with_overrides(["N=200", "users_m=[[300,150,0],[50,400,0]]",
                                   "uav.weight_n=25", "flight_model=full",
                                   "rmin_bps_hz=[1.0, 2]", "use_irs=false"])
    assert s.N == 200 and s.K == 2 and s.users_m[1] == (50.0, 400.0, 0.0)
    assert s.uav.weight_n == 25.0 and s.uav.induced_power_w == 88.63
    assert s.flight_model == "full" and s.rmin_bps_hz == (1.0, 2.0) and s.use_irs is False
    # replace() with a mapping for the UAV
    s2 = Scenario().replace(uav={"weight_n": 22.0})
    assert s2.uav.weight_n == 22.0
    # an override that is a no-op gives an equal scenario
    assert Scenario().with_overrides(["N=500"]) == Scenario()


def test_label_hash_tracks_label_parameters_only():
    base = Scenario()
    assert base.replace(N=100).label_hash() == base.label_hash()
    assert base.replace(rmin_bps_hz=1.0).label_hash() == base.label_hash()
    assert base.replace(alpha_rg=2.0).label_hash() != base.label_hash()
    assert base.replace(irs_variance="m2").label_hash() != base.label_hash()
    assert base.replace(N=100).content_hash() != base.content_hash()


# (field name the error must start with, keyword changes)
INVALID = [
    ("N", {"N": 1}),
    ("N", {"N": 0}),
    ("N", {"N": 2.5}),
    ("eps_sic", {"eps_sic": 0.0}),
    ("eps_nsic", {"eps_nsic": 1.0}),
    ("eps_oma", {"eps_oma": -0.1}),
    ("eps_sic", {"eps_sic": 1.5}),
    ("tmin_m", {"tmin_m": [0.0, 0.0, 400.0]}),
    ("tmin_m", {"tmin_m": [600.0, 0.0, 100.0]}),
    ("users_m", {"users_m": [[600.0, 100.0, 0.0]]}),
    ("users_m", {"users_m": [[100.0, -1.0, 0.0]]}),
    ("users_m", {"users_m": [[100.0, 100.0, 120.0]]}),
    ("users_m", {"users_m": [[100.0, 100.0]]}),
    ("users_m", {"users_m": []}),
    ("T_s", {"T_s": 0.0}),
    ("T_s", {"T_s": -5.0}),
    ("t0_m", {"t0_m": [0.0, 0.0, 50.0]}),
    ("t0_m", {"t0_m": [0.0, 0.0]}),
    ("tF_m", {"tF_m": [600.0, 500.0, 150.0]}),
    ("irs_elements", {"irs_elements": [0, 10]}),
    ("irs_elements", {"irs_elements": [2.5, 10]}),
    ("irs_m", {"irs_m": [0.0, 400.0, 0.0]}),
    ("irs_m", {"users_m": [[0.0, 400.0, 30.0]], "irs_m": [0.0, 400.0, 30.0],
               "tmin_m": [0.0, 0.0, 50.0]}),
    ("rmin_bps_hz", {"rmin_bps_hz": [1.0, 2.0]}),
    ("rmin_bps_hz", {"rmin_bps_hz": -1.0}),
    ("vmax_mps", {"vmax_mps": 0.0}),
    ("wavelength_m", {"wavelength_m": -0.1}),
    ("alpha_rg", {"alpha_rg": 0.0}),
    ("bandwidth_hz", {"bandwidth_hz": 0.0}),
    ("use_irs", {"use_irs": "yes"}),
    ("flight_model", {"flight_model": "fast"}),
    ("irs_variance", {"irs_variance": "m3"}),
    ("nsic_mean", {"nsic_mean": "best"}),
    ("uav.weight_n", {"uav": {"weight_n": -1.0}}),
    ("uav.rotor_radius_m", {"uav": {"rotor_radius_m": 0.0}}),
    ("foo", {"foo": 1}),
    ("uav.bar", {"uav": {"bar": 1.0}}),
]


@pytest.mark.parametrize(("field", "changes"), INVALID, ids=[f"{f}-{i}" for i, (f, _) in
                                                             enumerate(INVALID)])
def test_invalid_dataclass(field, changes):
    with pytest.raises(ValueError) as err:
        Scenario(**changes)                  # a mapping for ``uav`` is built and validated
    assert str(err.value).startswith(field), str(err.value)


@pytest.mark.parametrize(("field", "changes"), INVALID, ids=[f"{f}-{i}" for i, (f, _) in
                                                             enumerate(INVALID)])
def test_invalid_toml(field, changes, tmp_path: Path):
    p = tmp_path / "bad.toml"
    p.write_text(dumps_toml(changes))
    with pytest.raises(ValueError) as err:
        Scenario.from_toml(p)
    assert str(err.value).startswith(f"{p}: {field}"), str(err.value)   # file, then field


@pytest.mark.parametrize(("field", "changes"), INVALID, ids=[f"{f}-{i}" for i, (f, _) in
                                                             enumerate(INVALID)])
def test_invalid_overrides(field, changes):
    items = []
    for key, value in changes.items():
        if key == "uav":
            items += [f"uav.{k}={_toml_scalar(v)}" for k, v in value.items()]
        else:
            items.append(f"{key}={_toml_scalar(value)}")
    with pytest.raises(ValueError) as err:
        Scenario().with_overrides(items)
    assert str(err.value).startswith(field), str(err.value)


def test_invalid_uav_params_directly():
    with pytest.raises(ValueError, match=r"^uav.weight_n"):
        UavParams(weight_n=0.0)
    with pytest.raises(ValueError, match=r"^uav.bar"):
        UavParams(bar=1.0)


def test_invalid_replace_and_dict():
    with pytest.raises(ValueError, match=r"^foo"):
        Scenario().replace(foo=1)
    with pytest.raises(ValueError, match=r"^uav.bar"):
        Scenario().replace(uav={"bar": 1})
    with pytest.raises(ValueError, match=r"^zzz"):
        Scenario.from_dict({"zzz": 2})
    with pytest.raises(ValueError, match=r"^override"):
        Scenario().with_overrides(["N"])


def test_bad_toml_files(tmp_path: Path):
    p = tmp_path / "x.toml"
    p.write_text("N = = 3\n")
    with pytest.raises(ValueError, match="invalid TOML"):
        Scenario.from_toml(p)
    with pytest.raises(ValueError, match="cannot read"):
        Scenario.from_toml(tmp_path / "missing.toml")


def test_frozen_and_normalized():
    s = Scenario(users_m=[[1, 2, 0]], irs_elements=[3, 4], N=np.int64(10))
    assert s.users_m == ((1.0, 2.0, 0.0),) and s.irs_elements == (3, 4) and s.N == 10
    assert isinstance(s.N, int)
    with pytest.raises(AttributeError):
        s.N = 3  # type: ignore[misc]
