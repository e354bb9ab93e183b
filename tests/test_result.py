"""Result: JSON/npz round trip, atomic save, one-line load errors, scenario rebuild."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from irs_casadi.common.vocabulary import RESULT_SCHEMA as SCHEMA
from irs_casadi.results import result as result_mod
from irs_casadi.results.result import Result
from irs_casadi.system.scenario import Scenario

#: The scenario keys the result format promises (docs/result-format.md).
PROMISED_KEYS = {
    "T_s", "N", "users_m", "irs_m", "irs_elements", "irs_spacing_m", "wavelength_m",
    "beta0_db", "alpha_ag", "alpha_ar", "alpha_rg", "kappa_rg_db", "a1_db", "a2_db",
    "noise_dbm", "bandwidth_hz", "p_peak_dbm", "eps_sic", "eps_nsic", "eps_oma",
    "rmin_bps_hz", "vmax_mps", "amax_mps2", "t0_m", "tF_m", "tmin_m", "tmax_m", "use_irs",
    "perfect_csi", "uav"}
PROMISED_UAV_KEYS = {
    "blade_profile_power_w", "induced_power_w", "induced_velocity_mps",
    "blade_angular_velocity_radps", "rotor_radius_m", "fuselage_drag_ratio",
    "air_density_kgpm3", "rotor_solidity", "rotor_disc_area_m2", "weight_n"}


def make_result(with_phases: bool = False, seed: int = 1) -> Result:
    sc = Scenario(N=12, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)),
                  irs_elements=(3, 2), rmin_bps_hz=(1.0, 2.5))
    rng = np.random.default_rng(seed)
    t = np.linspace(sc.t0_m, sc.tF_m, sc.N) + rng.normal(0, 1e-3, (sc.N, 3))
    sched = np.array([[0, 1], [1, 1], [-1, -1], [1, 0]] * 3)
    power = rng.uniform(0, 1, (sc.N, 2))
    rate = rng.uniform(0, 5, (sc.N, 2))
    hist = [{"iteration": 0, "objective": {"total_w": 130.1, "comm_w": 0.1, "fly_w": 130.0},
             "accepted": True, "sp1": {"status": "solved", "inner": [{"obj": 0.2}]}},
            {"iteration": 1, "objective": {"total_w": 125.0, "comm_w": 0.1, "fly_w": 124.9},
             "accepted": True, "wall_time_s": 1.25}]
    return Result.from_arrays(
        "ps", sc, t, sched, power, rate, {"total_w": 125.0, "comm_w": 0.1, "fly_w": 124.9},
        phases_rad=rng.uniform(0, 2 * np.pi, (sc.N, sc.M)) if with_phases else None,
        history=hist, solver=result_mod.solver_info({"ipopt.tol": 1e-8}, ["solved"], 3.5),
        settings={"formulation": "fast", "gain": "exact"},
        certificate={"ok": True, "checks": []})


def test_scenario_to_dict_provides_every_promised_key():
    d = Scenario().to_dict()
    assert PROMISED_KEYS <= set(d)
    assert set(d["uav"]) == PROMISED_UAV_KEYS
    # the only extras are the model switches, which the rebuild needs
    assert set(d) - PROMISED_KEYS == {"flight_model", "irs_variance", "nsic_mean"}


@pytest.mark.parametrize("with_phases, all_npz", [(False, False), (True, False), (True, True)])
def test_round_trip_is_exact(tmp_path, with_phases, all_npz):
    res = make_result(with_phases)
    path = res.save(tmp_path / "run", arrays_to_npz=all_npz)
    assert path == tmp_path / "run" / "result.json"
    assert (tmp_path / "run" / "result.npz").exists() == with_phases
    back = Result.load(tmp_path / "run")
    assert back == res
    assert back.schedule.dtype == np.int64
    assert np.array_equal(back.trajectory_m, res.trajectory_m)   # bit-exact floats
    if with_phases:
        doc = json.loads(path.read_text())
        assert doc["phases_rad"]["$npz"] == "result.npz"
        assert isinstance(doc["trajectory_m"], dict) == all_npz
    assert back.scenario_obj() == res.scenario_obj()
    assert back.scenario_obj().rmin_bps_hz == (1.0, 2.5)
    # a changed array breaks equality (the comparison is not vacuous)
    changed = back.replace(power_w=back.power_w * (1 + 1e-12))
    assert changed != res


def test_save_to_named_json_file_and_no_temp_files(tmp_path):
    res = make_result(with_phases=True)
    path = res.save(tmp_path / "a.json")
    assert path.name == "a.json" and (tmp_path / "a.npz").exists()
    assert Result.load(path) == res
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "a.npz"]
    assert (os.stat(path).st_mode & 0o777) == 0o644


def test_interrupted_save_keeps_the_old_file(tmp_path, monkeypatch):
    old = make_result(seed=1)
    old.save(tmp_path)
    before = (tmp_path / "result.json").read_bytes()

    def boom(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(result_mod.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        make_result(seed=2).save(tmp_path)
    monkeypatch.undo()
    assert (tmp_path / "result.json").read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]   # temp file removed


def test_assigned_certificate_is_validated_and_saved(tmp_path):
    res = make_result()
    res.certificate = {"ok": False, "value": float("nan"), "arr": np.arange(3)}
    res.save(tmp_path)
    back = Result.load(tmp_path)
    assert back.certificate == {"ok": False, "value": None, "arr": [0, 1, 2]}


def test_failed_run_with_nan_objective_round_trips(tmp_path):
    res = make_result().replace(objective={"total_w": math.nan, "comm_w": math.nan,
                                           "fly_w": 120.0})
    res.save(tmp_path)
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["objective"]["total_w"] is None          # strict JSON, no NaN literal
    back = Result.load(tmp_path)
    assert math.isnan(back.objective["total_w"]) and back.objective["fly_w"] == 120.0


def _doc(tmp_path) -> dict:
    path = make_result().save(tmp_path)
    return json.loads(path.read_text())


def _write(tmp_path, doc) -> str:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    return str(p)


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d.pop("power_w"), "power_w: missing key"),
    (lambda d: d.pop("schema"), "schema: missing key"),
    (lambda d: d.__setitem__("schema", "irs-casadi/result/v0"), "schema: unknown schema"),
    (lambda d: d.__setitem__("trajectory_m", d["trajectory_m"][:-1]),
     "trajectory_m: expected shape"),
    (lambda d: d.__setitem__("rate_bps_hz", [r[:1] for r in d["rate_bps_hz"]]), "rate_bps_hz"),
    (lambda d: d["schedule"].__setitem__(0, [0.5, 1]), "schedule: entries must be integers"),
    (lambda d: d["objective"].pop("fly_w"), "objective.fly_w: missing key"),
    (lambda d: d["scenario"].pop("amax_mps2"), "scenario.amax_mps2: missing key"),
    (lambda d: d["scenario"]["uav"].pop("weight_n"), "scenario.uav.weight_n: missing key"),
    (lambda d: d["scenario"].__setitem__("eps_sic", 2.0), "scenario.eps_sic"),
    (lambda d: d.__setitem__("bogus", 1), "bogus: unknown key"),
    (lambda d: d.__setitem__("phases_rad", {"$npz": "none.npz", "key": "phases_rad"}),
     "phases_rad: cannot read npz"),
])
def test_load_errors_are_one_line_value_errors(tmp_path, mutate, needle):
    doc = _doc(tmp_path)
    mutate(doc)
    with pytest.raises(ValueError) as info:
        Result.load(_write(tmp_path, doc))
    msg = str(info.value)
    assert needle in msg and "\n" not in msg


def test_unreadable_or_corrupt_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read result"):
        Result.load(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="cannot read result"):
        Result.load(tmp_path)                  # a directory without result.json
    (tmp_path / "c.json").write_text('{"schema": "irs-casadi/result/v1",\n "scheme": ')
    with pytest.raises(ValueError, match="corrupt JSON") as info:
        Result.load(tmp_path / "c.json")
    assert "\n" not in str(info.value)
    doc = _doc(tmp_path / "ok")
    doc["phases_rad"] = {"$npz": "p.npz", "key": "phases_rad"}
    (tmp_path / "p.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(ValueError, match="phases_rad: cannot read npz"):
        Result.load(_write(tmp_path, doc))


def test_constructor_validates_with_field_names():
    res = make_result()
    with pytest.raises(ValueError, match=r"^power_w: expected shape"):
        res.replace(power_w=np.zeros((res.N, 3)))
    with pytest.raises(ValueError, match=r"^scheme"):
        res.replace(scheme="")
    with pytest.raises(ValueError, match=r"^objective.comm_w: expected a number"):
        res.replace(objective={"total_w": 1.0, "comm_w": "x", "fly_w": 1.0})
    with pytest.raises(ValueError, match=r"^phases_rad: expected shape"):
        res.replace(phases_rad=np.zeros((res.N, 5)))
    assert SCHEMA == "irs-casadi/result/v1"


def test_from_arrays_velocity_convention():
    res = make_result()
    tau = res.scenario_obj().tau_s
    seg = np.diff(res.trajectory_m, axis=0) / tau
    assert np.allclose(res.velocity_mps[:-1], seg)
    assert np.array_equal(res.velocity_mps[-1], res.velocity_mps[-2])


def test_npz_is_written_before_the_json_that_points_to_it(tmp_path, monkeypatch):
    order: list[str] = []
    real = os.replace

    def recording(src, dst):
        order.append(os.path.basename(dst))
        real(src, dst)

    monkeypatch.setattr(os, "replace", recording)
    make_result(with_phases=True).save(tmp_path)
    assert order == ["result.npz", "result.json"]


def test_one_atomic_writer_and_one_json_converter(tmp_path):
    import math

    import numpy as np

    from irs_casadi.common import storage

    assert result_mod.jsonable is storage.jsonable
    doc = storage.jsonable({"a": np.float64(1.5), "b": np.array([1, 2]), "c": math.nan,
                            "d": (np.int64(3), np.bool_(True)), "e": np.str_("x")})
    assert doc == {"a": 1.5, "b": [1, 2], "c": None, "d": [3, True], "e": "x"}
    assert type(doc["e"]) is str
    with pytest.raises(ValueError, match="cannot store"):
        storage.jsonable({"x": object()})
    p = storage.atomic_write_json(tmp_path / "d.json", {"v": np.inf}, compact=True)
    assert p.read_text() == '{"v":null}' and (os.stat(p).st_mode & 0o777) == 0o644
    assert [q.name for q in tmp_path.iterdir()] == ["d.json"]
