"""Figures from saved results: functions ``(Result(s), ax) -> ax``; never solve here.

Every function draws on the Matplotlib axes it is given and returns them;
``save_trajectory_png`` builds its own figure on the Agg canvas (no pyplot, no global
backend switch). Units on the axes are SI (m, s, W, bit/s/Hz).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from irs_casadi.evaluation import OutageReport, served_mask
from irs_casadi.result import Result

ResultsLike = Result | Sequence[Result]


def _as_list(results: ResultsLike, labels: Sequence[str] | None) -> list[tuple[Result, str]]:
    items = [results] if isinstance(results, Result) else list(results)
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
        ax.scatter(users[:, 0], users[:, 1], users[:, 2], marker="^", s=50, c="k", label="GUs")
        if sc.use_irs:
            ax.scatter(*sc.irs, marker="s", s=60, c="tab:red", label="IRS")
        return
    ax.scatter(users[:, 0], users[:, 1], marker="^", s=60, c="k", zorder=5, label="GUs")
    for k, (x, y) in enumerate(users[:, :2]):
        ax.annotate(f"GU {k}", (x, y), textcoords="offset points", xytext=(5, 5), fontsize=8)
    if sc.use_irs:
        ax.scatter(sc.irs[0], sc.irs[1], marker="s", s=70, c="tab:red", zorder=5, label="IRS")


def plot_trajectory_xy(results: ResultsLike, ax: Axes, labels: Sequence[str] | None = None
                       ) -> Axes:
    """Bird's-eye view (x, y) of one or several trajectories, GUs and IRS marked.

    Parameters
    ----------
    results : a Result or a sequence of Results (overlaid, legend by ``labels``, default
        the scheme names).
    ax : Matplotlib axes.
    """
    items = _as_list(results, labels)
    for res, label in items:
        t = res.trajectory_m
        (line,) = ax.plot(t[:, 0], t[:, 1], lw=1.5, label=label)
        ax.plot(t[0, 0], t[0, 1], "o", c=line.get_color(), ms=5)
        ax.plot(t[-1, 0], t[-1, 1], "x", c=line.get_color(), ms=7)
    _mark_sites(ax, items[0][0])
    sc = items[0][0].scenario_obj()
    pad = 0.03 * (sc.tmax[:2] - sc.tmin[:2])
    ax.set_xlim(sc.tmin[0] - pad[0], sc.tmax[0] + pad[0])
    ax.set_ylim(sc.tmin[1] - pad[1], sc.tmax[1] + pad[1])
    ax.add_patch(Rectangle(tuple(sc.tmin[:2]), *(sc.tmax[:2] - sc.tmin[:2]), fill=False,
                           ls=":", ec="0.5", lw=1))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("trajectory, bird's-eye view (o start, x end)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_altitude(results: ResultsLike, ax: Axes, labels: Sequence[str] | None = None) -> Axes:
    """Altitude z[n] (m) against time n tau (s) of one or several results."""
    items = _as_list(results, labels)
    for res, label in items:
        tau = res.scenario_obj().tau_s
        ax.plot(np.arange(res.N) * tau, res.trajectory_m[:, 2], lw=1.5, label=label)
    sc = items[0][0].scenario_obj()
    ax.axhline(sc.tmin[2], c="0.5", ls=":", lw=1)
    ax.axhline(sc.tmax[2], c="0.5", ls=":", lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("altitude z (m)")
    ax.set_title("altitude (dotted: flight box)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_trajectory_3d(results: ResultsLike, ax: Axes, labels: Sequence[str] | None = None
                       ) -> Axes:
    """3D trajectory; ``ax`` must be a 3D axes (``fig.add_subplot(projection="3d")``)."""
    if not hasattr(ax, "plot3D"):
        raise ValueError("ax: expected a 3D axes (add_subplot(projection='3d'))")
    items = _as_list(results, labels)
    for res, label in items:
        t = res.trajectory_m
        ax.plot(t[:, 0], t[:, 1], t[:, 2], lw=1.5, label=label)
    _mark_sites(ax, items[0][0], three_d=True)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize=8)
    return ax


def save_trajectory_png(results: ResultsLike, path: str | os.PathLike[str],
                        labels: Sequence[str] | None = None, dpi: int = 120,
                        title: str | None = None) -> Path:
    """Write a PNG with the bird's-eye view and the altitude side by side.

    Returns
    -------
    Path of the PNG.
    """
    fig = Figure(figsize=(11.0, 4.6))
    FigureCanvasAgg(fig)
    ax_xy, ax_z = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.25]})
    plot_trajectory_xy(results, ax_xy, labels)
    plot_altitude(results, ax_z, labels)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def _histories(histories: Any, labels: Sequence[str] | None) -> list[tuple[list[dict], str]]:
    if isinstance(histories, Result):
        return [(histories.history, labels[0] if labels else histories.scheme)]
    if isinstance(histories, Mapping):
        return [(list(h.history if isinstance(h, Result) else h), str(k))
                for k, h in histories.items()]
    items = list(histories)
    if items and isinstance(items[0], Mapping):  # a single history
        items = [items]
    out = []
    for i, h in enumerate(items):
        hist = h.history if isinstance(h, Result) else list(h)
        name = labels[i] if labels else (h.scheme if isinstance(h, Result) else f"run {i}")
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
    for hist, name in _histories(histories, labels):
        entries = [e for e in hist if e.get("level") == level
                   and _history_value(e, key) is not None]
        if not entries:
            entries = [e for e in hist if _history_value(e, key) is not None]
        y = np.array([_history_value(e, key) for e in entries], dtype=float)
        x = np.array([e.get("iteration", i) for i, e in enumerate(entries)], dtype=float)
        ax.plot(x, y, "o-", ms=3, label=name)
        rejected = np.array([e.get("accepted") is False for e in entries])
        if np.any(rejected):
            ax.plot(x[rejected], y[rejected], "x", c="k", ms=7)
    ax.set_xlabel("iteration")
    ax.set_ylabel(key.replace("_w", " (W)"))
    ax.set_title("convergence")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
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
        if isinstance(tab, OutageReport):
            eps_seen.append(float(np.nanmax(tab.eps)) if np.any(~np.isnan(tab.eps)) else None)
            tab = tab.per_slot
        arr = np.asarray(tab, dtype=float)
        if arr.ndim != 2:
            raise ValueError(f"result_outage_tables[{name!r}]: expected shape (N, K)")
        x = np.arange(arr.shape[0]) * (dt_s if dt_s else 1.0)
        for k in range(arr.shape[1]):
            sel = ~np.isnan(arr[:, k])
            lab = f"{name} GU {k}".strip()
            ax.plot(x[sel], arr[sel, k], ".", ms=4, label=lab)
    eps_line = eps if eps is not None else max((e for e in eps_seen if e), default=None)
    if eps_line is not None:
        ax.axhline(eps_line, c="k", ls="--", lw=1, label=f"eps = {eps_line:g}")
    ax.set_xlabel("time (s)" if dt_s else "slot")
    ax.set_ylabel("outage probability")
    ax.set_title("outage per slot")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_power_rate_vs_slot(result: Result, ax_p: Axes, ax_r: Axes) -> tuple[Axes, Axes]:
    """Transmit power (W) and allocated rate (bit/s/Hz) of every user against time (s).

    Only the slots where a user is scheduled are drawn (one marker per slot).
    """
    tau = result.scenario_obj().tau_s
    time_s = np.arange(result.N) * tau
    try:
        mask = served_mask(result.schedule, result.K)
    except ValueError:  # an invalid schedule: draw what was allocated
        mask = (result.power_w != 0) | (result.rate_bps_hz != 0)
    for k in range(result.K):
        sel = mask[:, k]
        ax_p.plot(time_s[sel], result.power_w[sel, k], ".-", ms=4, lw=0.6, label=f"GU {k}")
        ax_r.plot(time_s[sel], result.rate_bps_hz[sel, k], ".-", ms=4, lw=0.6,
                  label=f"GU {k}")
    ax_p.set_ylabel("power (W)")
    ax_r.set_ylabel("rate (bit/s/Hz)")
    for ax, what in ((ax_p, "transmit power"), (ax_r, "allocated rate")):
        ax.set_xlabel("time (s)")
        ax.set_title(f"{what} ({result.scheme})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return ax_p, ax_r


def plot_power_vs_x(table: Sequence[Mapping[str, Any]] | Mapping[str, Sequence[Any]], ax: Axes,
                    x_key: str = "x", y_key: str = "total_w", group_key: str = "scheme",
                    x_label: str | None = None, y_label: str | None = None) -> Axes:
    """A study's power (or any value) against a swept parameter, one line per group.

    Parameters
    ----------
    table : rows (dicts with ``x_key``, ``y_key``, ``group_key``), or columns (a dict of
        equal-length sequences with those keys).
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
    for name, pts in groups.items():
        pts.sort()
        xs, ys = zip(*pts, strict=True)
        ax.plot(xs, ys, "o-", ms=4, label=name or None)
    ax.set_xlabel(x_label or x_key)
    ax.set_ylabel(y_label or y_key.replace("_w", " (W)"))
    ax.grid(True, alpha=0.3)
    if any(groups):
        ax.legend(fontsize=8)
    return ax
