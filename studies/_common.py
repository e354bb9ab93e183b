"""Shared machinery of the study entry points: CLI, sweep execution, data I/O.

Every study is ``python -m studies.<name> [--quick] [--out DIR] [--from DATA]``:
``compute`` runs (cached) sweeps and returns a JSON-ready dict; ``draw`` turns that
dict into PNGs. ``--from DATA`` redraws from a saved ``data.json`` without solving.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi import sweep
from irs_casadi.result import Result
from irs_casadi.scenario import Scenario

RESULTS_DIR = Path(__file__).resolve().parent / "results"
DEFAULT_CACHE = Path("out") / "sweep-cache"


def parser(name: str, doc: str) -> argparse.ArgumentParser:
    """The common CLI of a study."""
    p = argparse.ArgumentParser(prog=f"python -m studies.{name}", description=doc)
    p.add_argument("--quick", action="store_true", help="small N and few points (< 2 min)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default studies/results/{name}[-quick])")
    p.add_argument("--from", dest="from_data", type=Path, default=None, metavar="DATA",
                   help="redraw from a saved data.json without recomputing")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="run cache folder")
    p.add_argument("--workers", type=int, default=None, help="local process-pool size")
    p.add_argument("--serial", action="store_true", help="run in this process")
    p.add_argument("--dask", default=None, metavar="ADDRESS|local",
                   help="run on a Dask cluster (scheduler address, or 'local')")
    return p


def main_for(name: str, doc: str, compute: Callable[[argparse.Namespace], dict[str, Any]],
             draw: Callable[[dict[str, Any], Path], list[Path]],
             argv: Sequence[str] | None = None,
             extra_args: Callable[[argparse.ArgumentParser], None] | None = None) -> int:
    """Run a study's CLI: compute (or load) the data, save it, draw it."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    p = parser(name, doc)
    if extra_args:
        extra_args(p)
    args = p.parse_args(argv)
    suffix = "-quick" if args.quick else ""
    sub = getattr(args, "param", None)
    default_out = RESULTS_DIR / (f"{name}-{sub}" if sub else name)
    out = args.out or Path(f"{default_out}{suffix}")
    try:
        if args.from_data is not None:
            data = load_data(args.from_data)
        else:
            data = compute(args)
            out.mkdir(parents=True, exist_ok=True)
            save_data(data, out / "data.json")
        out.mkdir(parents=True, exist_ok=True)
        pngs = draw(data, out)
    except KeyboardInterrupt:
        print("\ninterrupted: finished runs are cached; rerun to resume", file=sys.stderr)
        return 130
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for f in pngs:
        print(f"wrote {f}")
    if args.from_data is None:
        print(f"wrote {out / 'data.json'}")
    return 0


def run(specs: Sequence[sweep.RunSpec], args: argparse.Namespace) -> list[sweep.RunRecord]:
    """Execute specs with the executor the CLI asked for (cached by input hash)."""
    executor = "dask" if args.dask else ("serial" if args.serial else "process")
    records = sweep.run_sweep(specs, args.cache, executor=executor, workers=args.workers,
                              dask_address=args.dask)
    # A cached record carries the tags of whichever spec first computed it (another
    # study, or a duplicate spec here): give each record the tags of *this* spec.
    return [dataclasses.replace(rec, spec={**rec.spec, "tags": dict(spec.tags)})
            for rec, spec in zip(records, specs, strict=True)]


def gain_for(overrides: dict[str, Any]) -> str:
    """"surrogate" when a shipped network fits the scenario's label hash, else "exact".

    The surrogate is trained per channel setting (IRS size, eps, path loss...); a study
    that varies those runs on exact gains, and says so in its data.
    """
    from irs_casadi import surrogate

    scen = Scenario().replace(**overrides)
    try:
        surrogate.load_for_scenario(scen, "sic")
        if scen.use_irs:
            surrogate.load_for_scenario(scen, "nsic")
    except ValueError:
        return "exact"
    return "surrogate"


def result_of(rec: sweep.RunRecord) -> Result | None:
    """The saved Result of a finished run, or None."""
    if rec.status != "solved" or not rec.result_path:
        return None
    return Result.load(rec.result_path)


def run_summary(rec: sweep.RunRecord) -> dict[str, Any]:
    """JSON-ready summary of a run: status, objective, certificate, tags."""
    out: dict[str, Any] = {"key": rec.key, "status": rec.status, "message": rec.message,
                           "certified": rec.certified, "iterations": rec.iterations,
                           "wall_time_s": rec.wall_time_s, "tags": rec.tags,
                           "scheme": rec.spec.get("scheme"),
                           "gain": rec.spec.get("options", {}).get("gain")}
    if rec.objective:
        out.update({k: rec.objective[k] for k in ("total_w", "comm_w", "fly_w")})
    return out


ARRAY_FIELDS = ("trajectory_m", "schedule", "power_w", "rate_bps_hz")


def _sig(a: np.ndarray, digits: int) -> list[Any]:
    """``a`` as nested lists rounded to ``digits`` significant digits (small JSON)."""
    a = np.asarray(a, dtype=float)
    return np.vectorize(lambda v: float(f"{v:.{digits}g}"), otypes=[float])(a).tolist() \
        if a.size else a.tolist()


def compact_history(history: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The outer-iteration objective trace of a history (what convergence figures need)."""
    out = []
    for h in history:
        obj = h.get("objective")
        if not isinstance(obj, dict):
            continue
        out.append({"iteration": h.get("iteration"), "accepted": h.get("accepted"),
                    "objective": {k: obj.get(k) for k in ("total_w", "comm_w", "fly_w")}})
    return out


def run_arrays(res: Result, fields: Sequence[str] = ARRAY_FIELDS,
               digits: int = 7) -> dict[str, Any]:
    """The arrays a figure needs from a Result (to redraw without the cache).

    Only ``fields`` are stored, rounded to ``digits`` significant digits (the trajectory
    to the millimetre), and the history reduced to its outer objective trace: committed
    data stays small. ``result_from_arrays`` fills what was left out.
    """
    unknown = set(fields) - set(ARRAY_FIELDS)
    if unknown:
        raise ValueError(f"fields: unknown array {sorted(unknown)[0]!r}")
    out: dict[str, Any] = {"scheme": res.scheme, "scenario": res.scenario,
                           "objective": res.objective,
                           "history": compact_history(res.history)}
    if "trajectory_m" in fields:
        out["trajectory_m"] = np.round(res.trajectory_m, 3).tolist()
    if "schedule" in fields:
        out["schedule"] = res.schedule.tolist()
    for f in ("power_w", "rate_bps_hz"):
        if f in fields:
            out[f] = _sig(getattr(res, f), digits)
    return out


def result_from_arrays(d: dict[str, Any]) -> Result:
    """Rebuild a (certificate-less) Result from ``run_arrays`` output (an absent
    schedule is all idle, absent powers and rates are zero)."""
    scen = Scenario.from_dict(d["scenario"])
    traj = np.asarray(d["trajectory_m"], dtype=float)
    n = traj.shape[0]
    sched = np.asarray(d["schedule"], dtype=int) if "schedule" in d \
        else np.full((n, 2), -1, dtype=int)
    zeros = np.zeros((n, scen.K))
    power = np.asarray(d["power_w"], dtype=float) if "power_w" in d else zeros
    rate = np.asarray(d["rate_bps_hz"], dtype=float) if "rate_bps_hz" in d else zeros
    return Result.from_arrays(d["scheme"], scen, traj, sched, power, rate,
                              d["objective"], history=d.get("history", []))


def _clean(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    return obj


def save_data(data: dict[str, Any], path: Path) -> None:
    """Write a study's data as JSON atomically (NaN -> null)."""
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump(_clean(data), fh, separators=(",", ":"), allow_nan=False)
    os.chmod(tmp, 0o644)   # mkstemp makes 0600; data is meant to be shared
    os.replace(tmp, path)


def load_data(path: Path) -> dict[str, Any]:
    """Read a study's data.json (a folder holding one is accepted)."""
    p = path / "data.json" if path.is_dir() else path
    try:
        return json.loads(p.read_text())
    except OSError as exc:
        raise ValueError(f"{p}: cannot read study data ({exc.strerror})") from exc
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON ({exc})") from exc


def figure(ncols: int = 1, nrows: int = 1, size: tuple[float, float] = (6.0, 4.0),
           projection: str | None = None) -> tuple[Any, Any]:
    """A matplotlib figure on the Agg canvas (no display needed) and its axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows))
    FigureCanvasAgg(fig)
    kw = {"projection": projection} if projection else {}
    axes = [fig.add_subplot(nrows, ncols, i + 1, **kw) for i in range(nrows * ncols)]
    return fig, axes[0] if len(axes) == 1 else axes


def break_gaps(ax: Any, dt: float) -> None:
    """Break every line of ``ax`` where consecutive x values are more than 1.5 dt apart
    (a user not served for a while is a gap, not a straight segment)."""
    for line in ax.get_lines():
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        if x.size < 2:
            continue
        cut = np.nonzero(np.diff(x) > 1.5 * dt)[0] + 1
        if cut.size:
            line.set_data(np.insert(x, cut, np.nan), np.insert(y, cut, np.nan))


def save_png(fig: Any, path: Path) -> Path:
    """Save a figure to PNG (tight layout)."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def power_vs_x(args: argparse.Namespace, x_key: str, xs: Sequence[Any],
               overrides: Callable[[Any], dict[str, Any]], schemes: Sequence[str],
               setups: Sequence[tuple[str, dict[str, Any]]] = (("", {}),)) -> dict[str, Any]:
    """Average power of every scheme (and setup) against a swept value.

    Each (x, setup, scheme) is one cached run; an infeasible run is kept as a row with
    status "infeasible" and no power (not plotted).
    """
    specs, rows = [], []
    for x in xs:
        for setup_label, setup in setups:
            ov = {**setup, **overrides(x)}
            gain = gain_for(ov)
            for sch in schemes:
                specs.append(sweep.RunSpec(scenario=ov, scheme=sch, options={"gain": gain},
                                           tags={x_key: x, "setup": setup_label,
                                                 "scheme": sch}))
    for rec in run(specs, args):
        s = run_summary(rec)
        group = rec.tags["scheme"].upper() + (f", {rec.tags['setup']}"
                                              if rec.tags["setup"] else "")
        rows.append({**s, "x": rec.tags[x_key], "group": group})
    return {"x_key": x_key, "rows": rows}


SCHEME_COLORS = {"PS": "tab:blue", "OMA": "tab:orange", "NI": "tab:green", "CFA": "tab:red",
                 "PCSI": "tab:purple", "ST": "tab:brown"}
SETUP_STYLES = ("-", "--", ":", "-.")


def _restyle(ax: Any, setups: list[str]) -> None:
    """Colour by scheme, line style by setup (the group label is "SCHEME[, setup]")."""
    for line in ax.get_lines():
        scheme, _, setup = str(line.get_label()).partition(", ")
        if scheme in SCHEME_COLORS:
            line.set_color(SCHEME_COLORS[scheme])
        if setup in setups:
            line.set_linestyle(SETUP_STYLES[setups.index(setup) % len(SETUP_STYLES)])
            line.set_marker("os^D"[setups.index(setup) % 4])


def draw_power_vs_x(data: dict[str, Any], out: Path, fname: str, x_label: str,
                    log_x: bool = False) -> list[Path]:
    """Total, communication (log scale) and flight power against the swept value.

    Colour = scheme, line style = setup, one legend for the figure. Runs that did not
    solve are not drawn; they are listed under the panels (e.g. "infeasible: ST at 4, 5"),
    as is the gain source when the runs mix surrogate and exact gains.
    """
    import textwrap

    from irs_casadi import plotting

    rows = [r for r in data["rows"] if r["status"] == "solved"]
    setups = list(dict.fromkeys(str(r["group"]).partition(", ")[2] for r in data["rows"]))
    failed: dict[str, list[str]] = {}
    for r in data["rows"]:
        if r["status"] != "solved":
            failed.setdefault(f"{r['status']}: {r['group']}", []).append(f"{r['x']:g}")
    n_groups = len({r["group"] for r in rows})
    parts = []
    if failed:
        parts.append("not drawn: " + "; ".join(f"{k} at {', '.join(v)}"
                                               for k, v in failed.items()))
    gains = {r.get("gain") for r in rows}
    if len(gains) > 1:   # e.g. the shipped surrogate fits only Table II: say which is which
        sur = sorted({r["x"] for r in rows if r.get("gain") == "surrogate"})
        parts.append("surrogate gains at x = " + ", ".join(f"{x:g}" for x in sur)
                     + "; exact gains elsewhere")
    note = "\n".join(textwrap.wrap(". ".join(parts), 200)[:6])
    n_rows_legend = -(-n_groups // 6)
    n_note = note.count("\n") + 1 if note else 0
    height = 3.6 + 0.25 * n_rows_legend + 0.15 * n_note
    fig, axes = figure(ncols=3, size=(5.0, height))
    titles = {"total_w": "average total power", "comm_w": "communication power",
              "fly_w": "flight power"}
    for ax, key in zip(axes, ("total_w", "comm_w", "fly_w"), strict=True):
        if rows:
            plotting.plot_power_vs_x(rows, ax, x_key="x", y_key=key, group_key="group",
                                     x_label=x_label, y_label=f"{titles[key]} (W)")
            _restyle(ax, setups)
            if ax.get_legend():
                ax.get_legend().remove()
            if key == "comm_w" and all((r.get(key) or 0) > 0 for r in rows):
                ax.set_yscale("log")
            else:
                ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        if log_x:
            ax.set_xscale("log")
        ax.set_title(titles[key])
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", fontsize=8,
                   ncol=min(len(labels), 6), bbox_to_anchor=(0.5, 1.0), frameon=False)
    if note:
        fig.text(0.01, 0.01, note, fontsize=7, va="bottom", color="tab:red")
    fig.tight_layout(rect=(0.0, (0.02 + 0.15 * n_note) / height, 1.0,
                           1.0 - (0.05 + 0.22 * n_rows_legend) / height))
    fig.savefig(out / fname, dpi=120)
    return [out / fname]
