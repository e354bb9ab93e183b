"""Figures from saved results: functions ``(Result(s), ax) -> ax``; never solve here.

Results and outage reports are read duck-typed, by attribute (a Result's ``scheme``,
arrays, ``history`` and ``scenario_obj()``; an OutageReport's ``per_slot`` and ``eps``):
this module imports neither the results nor the certificate layer.

Every function draws on the Matplotlib axes it is given and returns them; figures are
built on the Agg canvas (no pyplot, no global backend switch). Units on the axes are SI
(m, s, W, bit/s/Hz), or dBm where the field states powers that way (``power_unit``).

Paper figures: ``paper_style()`` applies the one style file of the project
(``irs_casadi/figures/styles/ieee.mplstyle``: IEEE fonts and sizes), ``figure(width=...)``
makes a figure one column (3.5 in) or two columns (7.16 in) wide, and
``save_figure`` writes the PNG and a vector PDF beside it. Each scheme keeps one colour,
marker and line style (``SCHEME_STYLES``), so overlapping curves stay readable.
"""

from __future__ import annotations

import contextlib
import importlib.resources
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from irs_casadi.common import units, vocabulary
from irs_casadi.system import Schedule

if TYPE_CHECKING:
    from irs_casadi.results import Result

    ResultsLike = Result | Sequence[Result]

#: IEEE column widths (in): one column and the full text width of a two-column page.
COLUMN_WIDTH_IN = {"single": 3.5, "double": 7.16}
#: One look per scheme (colour-blind-safe colours; marker and line style differ too),
#: in the order of ``vocabulary.SCHEMES`` (ps, oma, ni, cfa, pcsi, st).
SCHEME_STYLES: dict[str, dict[str, Any]] = dict(zip(vocabulary.SCHEMES, (
    {"color": "#0173b2", "marker": "o", "linestyle": "-"},
    {"color": "#de8f05", "marker": "s", "linestyle": "--"},
    {"color": "#029e73", "marker": "^", "linestyle": "-."},
    {"color": "#d55e00", "marker": "D", "linestyle": ":"},
    {"color": "#cc78bc", "marker": "v", "linestyle": (0, (5, 1, 1, 1, 1, 1))},
    {"color": "#ca9161", "marker": "x", "linestyle": (0, (7, 2))},
), strict=True))
#: Looks for curves that are not schemes (runs, users, setups), in order.
CYCLE_STYLES: tuple[dict[str, Any], ...] = tuple(
    {"color": c, "marker": m, "linestyle": ls} for c, m, ls in zip(
        ("#0173b2", "#de8f05", "#029e73", "#d55e00", "#cc78bc", "#ca9161", "#56b4e9",
         "#000000"),
        ("o", "s", "^", "D", "v", "x", "P", "*"),
        ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (7, 2)), (0, (1, 2)),
         (0, (3, 1, 1, 1))), strict=True))
#: Line styles that tell setups (durations, IRS sizes) of one scheme apart.
SETUP_LINESTYLES = ("-", "--", ":", "-.")
#: Markers per point along a long curve (a trajectory of N = 1000 slots).
MARKS_PER_CURVE = 10


def style_path() -> Path:
    """The project's Matplotlib style file (``irs_casadi/figures/styles/ieee.mplstyle``)."""
    return Path(str(importlib.resources.files("irs_casadi").joinpath(
        "figures", "styles", "ieee.mplstyle")))


@contextlib.contextmanager
def paper_style() -> Iterator[None]:
    """Within the block, figures use the project's style (``style_path``).

    Create, draw and save a figure inside the block: Matplotlib reads its settings
    when an artist is made and when the figure is saved.
    """
    import matplotlib.style

    with matplotlib.style.context(str(style_path())):
        yield


def figure(width: str | float = "single", height_in: float | None = None, nrows: int = 1,
           ncols: int = 1, projection: str | None = None, **subplot_kw: Any
           ) -> tuple[Figure, Any]:
    """A figure on the Agg canvas and its axes (one Axes, or a flat list for several).

    Parameters
    ----------
    width : "single" (3.5 in, one IEEE column), "double" (7.16 in, the text width) or
        a width in inches.
    height_in : figure height (in); default 0.75 of a panel's width per row.
    nrows, ncols : panel grid.
    projection : e.g. "3d".

    Use inside ``paper_style()`` for the project's fonts, sizes and layout.
    """
    if isinstance(width, str):
        if width not in COLUMN_WIDTH_IN:
            raise ValueError(f"width: expected one of {sorted(COLUMN_WIDTH_IN)} or inches, "
                             f"got {width!r}")
        w = COLUMN_WIDTH_IN[width]
    else:
        w = float(width)
    if height_in is None:
        height_in = 0.75 * w / ncols * nrows
    fig = Figure(figsize=(w, height_in))
    FigureCanvasAgg(fig)
    kw = dict(subplot_kw)
    if projection:
        kw["projection"] = projection
    axes = [fig.add_subplot(nrows, ncols, i + 1, **kw) for i in range(nrows * ncols)]
    return fig, axes[0] if len(axes) == 1 else axes


def save_figure(fig: Figure, path: str | os.PathLike[str], formats: Sequence[str] = ("png",
                "pdf"), dpi: float | None = None) -> list[Path]:
    """Save ``fig`` as ``path`` in every format of ``formats`` (same stem; the PNG at the
    style's 300 dpi unless ``dpi``), in the project's style. Returns the paths written."""
    base = Path(path)
    base.parent.mkdir(parents=True, exist_ok=True)
    out = []
    with paper_style():
        for fmt in formats:
            p = base.with_suffix(f".{fmt}")
            kw: dict[str, Any] = {"metadata": {"Creator": "irs-casadi"}} \
                if fmt in ("png", "pdf") else {}
            if fmt == "pdf":
                kw["metadata"]["CreationDate"] = None   # reproducible PDF bytes
            fig.savefig(p, format=fmt, dpi=dpi, **kw)
            out.append(p)
    return out


def scheme_style(name: str, index: int = 0) -> dict[str, Any]:
    """Colour, marker and line style of a curve: the scheme's (``SCHEME_STYLES``) when
    ``name`` is a scheme or starts with one ("PS", "OMA, T=100 s"), else the
    ``index``-th entry of ``CYCLE_STYLES``."""
    key = str(name).split(",")[0].split(" ")[0].strip().lower()
    if key in SCHEME_STYLES:
        return dict(SCHEME_STYLES[key])
    return dict(CYCLE_STYLES[index % len(CYCLE_STYLES)])


def _markevery(n: int, index: int) -> tuple[int, int] | None:
    """Spread about MARKS_PER_CURVE markers over n points, shifted per curve."""
    step = max(1, n // MARKS_PER_CURVE)
    return None if step == 1 else ((index * step) // 4 % step, step)


def _is_result(obj: Any) -> bool:
    """True for a Result (read duck-typed: a scheme, a trajectory and a history)."""
    return all(hasattr(obj, name) for name in ("scheme", "trajectory_m", "history"))


def _as_list(results: ResultsLike, labels: Sequence[str] | None) -> list[tuple[Result, str]]:
    items = [results] if _is_result(results) else list(results)
    if not items:
        raise ValueError("results: need at least one Result")
    if labels is None:
        names = [r.scheme for r in items]
        labels = [n if names.count(n) == 1 else f"{n} #{i}" for i, n in enumerate(names)]
    if len(labels) != len(items):
        raise ValueError(f"labels: expected {len(items)} labels, got {len(labels)}")
    return list(zip(items, labels, strict=True))


def _mark_sites(ax: Axes, result: Result, three_d: bool = False) -> None:
    sc = result.scenario_obj()
    users = sc.users
    if three_d:
        ax.scatter(users[:, 0], users[:, 1], users[:, 2], marker="^", s=25, c="k", label="GUs")
        if sc.use_irs:
            ax.scatter(*sc.irs, marker="s", s=30, c="#d55e00", label="IRS")
        return
    ax.scatter(users[:, 0], users[:, 1], marker="^", s=30, c="k", zorder=5, label="GUs")
    for k, (x, y) in enumerate(users[:, :2]):
        ax.annotate(f"GU {k}", (x, y), textcoords="offset points", xytext=(4, 3),
                    fontsize="x-small")
    if sc.use_irs:
        ax.scatter(sc.irs[0], sc.irs[1], marker="s", s=30, c="#d55e00", zorder=5,
                   label="IRS")
    t0, tf = np.asarray(sc.t0_m, dtype=float), np.asarray(sc.tF_m, dtype=float)
    ax.scatter([t0[0]], [t0[1]], marker="o", s=30, facecolors="none", edgecolors="k",
               zorder=6, label="start")
    ax.scatter([tf[0]], [tf[1]], marker="X", s=30, c="k", zorder=6, label="end")


def _curve_kw(res: Result, label: str, index: int) -> dict[str, Any]:
    st = scheme_style(res.scheme if label in (res.scheme, res.scheme.upper()) else label,
                      index)
    st["markevery"] = _markevery(res.N, index)
    return {**st, "label": label}


def plot_trajectory_xy(results: ResultsLike, ax: Axes, labels: Sequence[str] | None = None
                       ) -> Axes:
    """Bird's-eye view (x, y) of one or several trajectories, GUs, IRS, start and end.

    Parameters
    ----------
    results : a Result or a sequence of Results (overlaid, legend by ``labels``, default
        the scheme names). Each scheme keeps its colour, marker and line style.
    ax : Matplotlib axes.
    """
    items = _as_list(results, labels)
    for i, (res, label) in enumerate(items):
        t = res.trajectory_m
        ax.plot(t[:, 0], t[:, 1], **_curve_kw(res, label, i))
    _mark_sites(ax, items[0][0])
    sc = items[0][0].scenario_obj()
    pad = 0.03 * (sc.tmax[:2] - sc.tmin[:2])
    ax.set_xlim(sc.tmin[0] - pad[0], sc.tmax[0] + pad[0])
    ax.set_ylim(sc.tmin[1] - pad[1], sc.tmax[1] + pad[1])
    ax.add_patch(Rectangle(tuple(sc.tmin[:2]), *(sc.tmax[:2] - sc.tmin[:2]), fill=False,
                           ls=":", ec="0.5", lw=0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("trajectory, bird's-eye view")
    ax.legend(fontsize="x-small", ncol=2)
    return ax


def plot_altitude(results: ResultsLike, ax: Axes, labels: Sequence[str] | None = None) -> Axes:
    """Altitude z[n] (m) against time n tau (s) of one or several results."""
    items = _as_list(results, labels)
    for i, (res, label) in enumerate(items):
        tau = res.scenario_obj().tau_s
        ax.plot(np.arange(res.N) * tau, res.trajectory_m[:, 2], **_curve_kw(res, label, i))
    sc = items[0][0].scenario_obj()
    ax.axhline(sc.tmin[2], c="0.5", ls=":", lw=0.8)
    ax.axhline(sc.tmax[2], c="0.5", ls=":", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("altitude z (m)")
    ax.set_title("altitude (dotted: flight box)")
    ax.legend(fontsize="x-small", ncol=2)
    return ax


def plot_trajectory_3d(results: ResultsLike, ax: Axes, labels: Sequence[str] | None = None
                       ) -> Axes:
    """3D trajectory; ``ax`` must be a 3D axes (``fig.add_subplot(projection="3d")``)."""
    if not hasattr(ax, "plot3D"):
        raise ValueError("ax: expected a 3D axes (add_subplot(projection='3d'))")
    items = _as_list(results, labels)
    for i, (res, label) in enumerate(items):
        t = res.trajectory_m
        ax.plot(t[:, 0], t[:, 1], t[:, 2], **_curve_kw(res, label, i))
    _mark_sites(ax, items[0][0], three_d=True)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize="x-small")
    return ax


def trajectory_figure(results: ResultsLike, labels: Sequence[str] | None = None,
                      title: str | None = None, width: str | float = "double") -> Figure:
    """Bird's-eye view and altitude side by side, in the project's style (two columns
    wide by default)."""
    with paper_style():
        w = COLUMN_WIDTH_IN[width] if isinstance(width, str) else float(width)
        fig = Figure(figsize=(w, 0.42 * w))
        FigureCanvasAgg(fig)
        ax_xy, ax_z = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.25]})
        plot_trajectory_xy(results, ax_xy, labels)
        plot_altitude(results, ax_z, labels)
        if title:
            fig.suptitle(title)
    return fig


def save_trajectory_png(results: ResultsLike, path: str | os.PathLike[str],
                        labels: Sequence[str] | None = None, dpi: int | None = None,
                        title: str | None = None) -> Path:
    """Write a PNG with the bird's-eye view and the altitude side by side
    (``trajectory_figure``; ``dpi`` default: the style's 300).

    Returns
    -------
    Path of the PNG.
    """
    fig = trajectory_figure(results, labels, title)
    return save_figure(fig, Path(path), formats=("png",), dpi=dpi)[0]


def _histories(histories: Any, labels: Sequence[str] | None) -> list[tuple[list[dict], str]]:
    if _is_result(histories):
        return [(histories.history, labels[0] if labels else histories.scheme)]
    if isinstance(histories, Mapping):
        return [(list(h.history if _is_result(h) else h), str(k))
                for k, h in histories.items()]
    items = list(histories)
    if items and isinstance(items[0], Mapping):  # a single history
        items = [items]
    out = []
    for i, h in enumerate(items):
        hist = h.history if _is_result(h) else list(h)
        name = labels[i] if labels else (h.scheme if _is_result(h) else f"run {i}")
        out.append((hist, name))
    return out


def _history_value(entry: Mapping[str, Any], key: str) -> float | None:
    """entry[key], or entry["objective"][key] (the alternating loop's layout)."""
    v = entry.get(key)
    if v is None and isinstance(entry.get("objective"), Mapping):
        v = entry["objective"].get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    return float(v)


def plot_convergence(histories: Any, ax: Axes, key: str = "total_w", level: str = "outer",
                     labels: Sequence[str] | None = None) -> Axes:
    """Objective against iteration for one or several runs.

    Parameters
    ----------
    histories : a Result, a history (list of dicts), a sequence of those, or a mapping
        label -> history / Result.
    key : the history value to plot (default total_w, W), read from ``entry[key]`` or
        ``entry["objective"][key]``.
    level : plot entries with ``entry["level"] == level`` ("outer" or "inner"); when no
        entry carries that level, every entry that has ``key`` is plotted. The x axis is
        ``entry["iteration"]`` when present; rejected iterates (``accepted`` False) get
        an extra black cross.
    """
    for run, (hist, name) in enumerate(_histories(histories, labels)):
        entries = [e for e in hist if e.get("level") == level
                   and _history_value(e, key) is not None]
        if not entries:
            entries = [e for e in hist if _history_value(e, key) is not None]
        y = np.array([_history_value(e, key) for e in entries], dtype=float)
        x = np.array([e.get("iteration", i) for i, e in enumerate(entries)], dtype=float)
        ax.plot(x, y, label=name, **CYCLE_STYLES[run % len(CYCLE_STYLES)])
        rejected = np.array([e.get("accepted") is False for e in entries])
        if np.any(rejected):
            ax.plot(x[rejected], y[rejected], "x", c="k", ms=6)
    ax.set_xlabel("iteration")
    ax.set_ylabel(key.replace("_w", " (W)"))
    ax.set_title("convergence")
    ax.legend(fontsize="x-small")
    return ax


def plot_outage_vs_slot(result_outage_tables: Any, ax: Axes, eps: float | None = None,
                        dt_s: float | None = None) -> Axes:
    """Per-slot outage probability of every served user, one or several designs.

    Parameters
    ----------
    result_outage_tables : an OutageReport or an (N, K) array (NaN where not served), or a
        mapping label -> either.
    eps : the tolerated outage drawn as a line (default: the largest eps of the reports).
    dt_s : slot duration (s) to plot against time; None plots against the slot index.
    """
    if isinstance(result_outage_tables, Mapping):
        tables = dict(result_outage_tables)
    else:
        tables = {"": result_outage_tables}
    eps_seen = []
    for name, tab in tables.items():
        if hasattr(tab, "per_slot") and hasattr(tab, "eps"):   # an OutageReport
            eps_seen.append(float(np.nanmax(tab.eps)) if np.any(~np.isnan(tab.eps)) else None)
            tab = tab.per_slot
        arr = np.asarray(tab, dtype=float)
        if arr.ndim != 2:
            raise ValueError(f"result_outage_tables[{name!r}]: expected shape (N, K)")
        x = np.arange(arr.shape[0]) * (dt_s if dt_s else 1.0)
        for k in range(arr.shape[1]):
            sel = ~np.isnan(arr[:, k])
            lab = f"{name} GU {k}".strip()
            st = CYCLE_STYLES[k % len(CYCLE_STYLES)]
            ax.plot(x[sel], arr[sel, k], ls="none", marker=st["marker"], color=st["color"],
                    ms=2.5, mfc="none", mew=0.5, label=lab)
    eps_line = eps if eps is not None else max((e for e in eps_seen if e), default=None)
    if eps_line is not None:
        ax.axhline(eps_line, c="k", ls="--", lw=0.8, label=f"eps = {eps_line:g}")
    ax.set_xlabel("time (s)" if dt_s else "slot")
    ax.set_ylabel("outage probability")
    ax.set_title("outage per slot")
    ax.legend(fontsize="x-small")
    return ax


def plot_power_rate_vs_slot(result: Result, ax_p: Axes, ax_r: Axes, power_unit: str = "W"
                            ) -> tuple[Axes, Axes]:
    """Transmit power (``power_unit`` "W" or "dBm") and allocated rate (bit/s/Hz) of every
    user against time (s).

    Only the slots where a user is scheduled are drawn (one marker per slot).
    """
    if power_unit not in ("W", "dBm"):
        raise ValueError(f"power_unit: expected 'W' or 'dBm', got {power_unit!r}")
    tau = result.scenario_obj().tau_s
    time_s = np.arange(result.N) * tau
    try:
        mask = Schedule.from_array(result.schedule, result.K).served_mask()
    except ValueError:  # an invalid schedule: draw what was allocated
        mask = (result.power_w != 0) | (result.rate_bps_hz != 0)
    power = result.power_w
    if power_unit == "dBm":
        with np.errstate(divide="ignore"):
            power = units.w_to_dbm(power)
    for k in range(result.K):
        sel = mask[:, k]
        st = CYCLE_STYLES[k % len(CYCLE_STYLES)]
        kw = {"color": st["color"], "marker": st["marker"], "linestyle": st["linestyle"],
              "ms": 2.5, "lw": 0.6, "mfc": "none", "mew": 0.5,
              "markevery": _markevery(int(sel.sum()), k), "label": f"GU {k}"}
        ax_p.plot(time_s[sel], power[sel, k], **kw)
        ax_r.plot(time_s[sel], result.rate_bps_hz[sel, k], **kw)
    ax_p.set_ylabel(f"power ({power_unit})")
    ax_r.set_ylabel("rate (bit/s/Hz)")
    for ax, what in ((ax_p, "transmit power"), (ax_r, "allocated rate")):
        ax.set_xlabel("time (s)")
        ax.set_title(f"{what} ({result.scheme})")
        ax.legend(fontsize="x-small")
    return ax_p, ax_r


def plot_power_vs_x(table: Sequence[Mapping[str, Any]] | Mapping[str, Sequence[Any]], ax: Axes,
                    x_key: str = "x", y_key: str = "total_w", group_key: str = "scheme",
                    x_label: str | None = None, y_label: str | None = None) -> Axes:
    """A study's power (or any value) against a swept parameter, one line per group.

    Parameters
    ----------
    table : rows (dicts with ``x_key``, ``y_key``, ``group_key``), or columns (a dict of
        equal-length sequences with those keys). A group named after a scheme ("PS",
        "OMA, T=100 s") gets the scheme's colour and marker; when the groups name
        several setups after the comma, the line style tells the setup.
    """
    if isinstance(table, Mapping):
        n = len(next(iter(table.values())))
        rows = [{k: table[k][i] for k in table} for i in range(n)]
    else:
        rows = list(table)
    groups: dict[str, list[tuple[float, float]]] = {}
    for i, row in enumerate(rows):
        for key in (x_key, y_key):
            if key not in row:
                raise ValueError(f"table[{i}]: missing key {key!r}")
        groups.setdefault(str(row.get(group_key, "")), []).append(
            (float(row[x_key]), np.nan if row[y_key] is None else float(row[y_key])))
    setups = list(dict.fromkeys(name.partition(", ")[2] for name in groups))
    for i, (name, pts) in enumerate(groups.items()):
        pts.sort()
        xs, ys = zip(*pts, strict=True)
        st = scheme_style(name, i)
        setup = name.partition(", ")[2]
        if len(setups) > 1:   # colour and marker: scheme; line style: setup
            st["linestyle"] = SETUP_LINESTYLES[setups.index(setup) % len(SETUP_LINESTYLES)]
            if setup and setups.index(setup) % 2:
                st["mfc"] = "none"
        ax.plot(xs, ys, label=name or None, **st)
    ax.set_xlabel(x_label or x_key)
    ax.set_ylabel(y_label or y_key.replace("_w", " (W)"))
    if any(groups):
        ax.legend(fontsize="x-small")
    return ax
