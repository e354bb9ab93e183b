"""Plotting: functions draw what they are given on the given axes; PNG written."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from irs_casadi.certificate import objective_w, outage_monte_carlo
from irs_casadi.figures import plotting
from irs_casadi.results.result import Result
from irs_casadi.system import noma, outage
from irs_casadi.system.scenario import Scenario


def make(scheme: str = "st", lift_m: float = 0.0) -> Result:
    sc = Scenario(N=16, users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)))
    t = np.linspace(sc.t0_m, sc.tF_m, sc.N)
    t[:, 2] += lift_m * np.sin(np.linspace(0, np.pi, sc.N))
    users = np.arange(sc.N) % 2
    f = outage.guaranteed_gain(sc, t, sc.users[users], "oma")
    p_slot = sc.noise_w * np.expm1(6.0 * np.log(2.0)) / f
    power = np.zeros((sc.N, 2))
    rate = np.zeros((sc.N, 2))
    power[np.arange(sc.N), users] = p_slot
    rate[np.arange(sc.N), users] = noma.rate_direct_bps_hz(p_slot, f, sc.noise_w)
    hist = [{"iteration": i, "objective": {"total_w": 130.0 - i, "comm_w": 0.0,
                                           "fly_w": 130.0 - i}, "accepted": i < 3}
            for i in range(4)]
    return Result.from_arrays(scheme, sc, t, np.stack([users, users], 1), power, rate,
                              objective_w(sc, t, power), history=hist)


def _has_line(ax, x: np.ndarray, y: np.ndarray) -> bool:
    """Some line of ``ax`` draws exactly the points (x, y)."""
    for ln in ax.get_lines():
        xd, yd = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        if xd.shape == x.shape and np.allclose(xd, x, rtol=1e-12, atol=1e-9) \
                and np.allclose(yd, y, rtol=1e-12, atol=1e-9):
            return True
    return False


def test_save_trajectory_png_overlays_results(tmp_path, monkeypatch):
    a, b = make("st"), make("ps", lift_m=50.0)
    saved: list[Figure] = []
    real_savefig = Figure.savefig

    def spy(fig, *args, **kw):                 # record the figure that is written
        saved.append(fig)
        return real_savefig(fig, *args, **kw)

    monkeypatch.setattr(Figure, "savefig", spy)
    path = plotting.save_trajectory_png([a, b], tmp_path / "sub" / "traj.png", title="t")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert len(saved) == 1
    fig = saved[0]
    assert fig.get_suptitle() == "t"
    # one axes draws x-y, another z against time; both results are overlaid on each
    tau = a.scenario_obj().tau_s
    time_s = np.arange(a.N) * tau
    for res in (a, b):
        t = res.trajectory_m
        assert any(_has_line(ax, t[:, 0], t[:, 1]) for ax in fig.axes), res.scheme
        assert any(_has_line(ax, time_s, t[:, 2]) for ax in fig.axes), res.scheme
    # the two altitude profiles differ (the overlay is not one result drawn twice)
    assert not np.allclose(a.trajectory_m[:, 2], b.trajectory_m[:, 2])


def test_xy_and_altitude_draw_each_result():
    a, b = make("st"), make("ps", lift_m=50.0)
    fig = Figure()
    ax_xy, ax_z = fig.subplots(1, 2)
    assert plotting.plot_trajectory_xy([a, b], ax_xy) is ax_xy
    labels = [ln.get_label() for ln in ax_xy.get_lines()]
    assert "st" in labels and "ps" in labels
    line = next(ln for ln in ax_xy.get_lines() if ln.get_label() == "ps")
    assert np.allclose(line.get_xdata(), b.trajectory_m[:, 0])
    plotting.plot_altitude([a, b], ax_z, labels=["A", "B"])
    zline = next(ln for ln in ax_z.get_lines() if ln.get_label() == "B")
    assert np.allclose(zline.get_ydata(), b.trajectory_m[:, 2])
    assert zline.get_xdata()[-1] == pytest.approx(15 * b.scenario_obj().tau_s)
    with pytest.raises(ValueError, match=r"^labels"):
        plotting.plot_altitude([a, b], ax_z, labels=["only one"])


def test_trajectory_3d_needs_a_3d_axes():
    fig = Figure()
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    assert plotting.plot_trajectory_3d(make(), ax3) is ax3
    with pytest.raises(ValueError, match=r"^ax"):
        plotting.plot_trajectory_3d(make(), fig.add_subplot(1, 2, 2))


def test_convergence_reads_nested_objective_and_marks_rejected():
    res = make()
    ax = Figure().subplots()
    plotting.plot_convergence({"run": res}, ax)
    main = ax.get_lines()[0]
    assert np.array_equal(main.get_ydata(), [130.0, 129.0, 128.0, 127.0])
    cross = ax.get_lines()[1]
    assert np.array_equal(cross.get_ydata(), [127.0])      # the rejected iterate


def test_outage_vs_slot_plots_served_entries_only():
    res = make()
    sc = res.scenario_obj()
    rep = outage_monte_carlo(sc, res.trajectory_m, res.schedule, res.power_w,
                             res.rate_bps_hz, n_real=50, rng=np.random.default_rng(0))
    ax = Figure().subplots()
    plotting.plot_outage_vs_slot({"st": rep}, ax)
    pts = [ln for ln in ax.get_lines() if ln.get_label().startswith("st GU")]
    assert sum(len(ln.get_xdata()) for ln in pts) == sc.N
    eps_line = next(ln for ln in ax.get_lines() if ln.get_label().startswith("eps"))
    assert eps_line.get_ydata()[0] == pytest.approx(0.01)


def test_power_rate_and_power_vs_x():
    res = make()
    fig = Figure()
    ax_p, ax_r = fig.subplots(1, 2)
    plotting.plot_power_rate_vs_slot(res, ax_p, ax_r)
    l0 = ax_p.get_lines()[0]
    # user 0 is served in the even slots
    np.testing.assert_allclose(l0.get_ydata(), res.power_w[::2, 0], rtol=1e-12, atol=0)
    assert np.allclose(ax_r.get_lines()[1].get_ydata(), 6.0)
    ax = fig.subplots()
    rows = [{"x": 100, "total_w": 120.0, "scheme": "ps"}, {"x": 50, "total_w": 121.5,
                                                           "scheme": "ps"},
            {"x": 50, "total_w": 123.0, "scheme": "st"}]
    plotting.plot_power_vs_x(rows, ax, x_label="T (s)")
    ps = next(ln for ln in ax.get_lines() if ln.get_label() == "ps")
    assert list(ps.get_xdata()) == [50.0, 100.0] and list(ps.get_ydata()) == [121.5, 120.0]
    with pytest.raises(ValueError, match="missing key"):
        plotting.plot_power_vs_x([{"x": 1}], ax)


MAGIC = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}


@pytest.mark.parametrize(("name", "written"), [
    ("a.svg", {"a.svg": "svg"}),
    ("b.pdf", {"b.pdf": "pdf"}),
    ("c.png", {"c.png": "png"}),
    ("D.PDF", {"D.PDF": "pdf"}),
    ("traj_rmin3.5", {"traj_rmin3.5.png": "png", "traj_rmin3.5.pdf": "pdf"}),
    ("plain", {"plain.png": "png", "plain.pdf": "pdf"}),
])
def test_result_plot_writes_exactly_the_path_given(tmp_path, name, written):
    fig = make().plot(tmp_path / "sub" / name)
    assert isinstance(fig, Figure)
    files = {p.name: p.read_bytes() for p in (tmp_path / "sub").iterdir()}
    assert sorted(files) == sorted(written)
    for fname, fmt in written.items():
        assert files[fname].startswith(MAGIC[fmt]), fname
