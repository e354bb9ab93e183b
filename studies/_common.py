"""Shared machinery of the study entry points: CLI, sweep execution, data I/O.

Every study is ``python -m studies.<name> [--quick] [--out DIR] [--from DATA]``:
``compute`` runs (cached) sweeps and returns a JSON-ready dict; ``draw`` turns that
dict into PNGs. ``--from DATA`` redraws from a saved ``data.json`` without solving.
Every computed data.json records its provenance: ``preset`` (the ``--preset`` name, null
for Table II) and ``commit`` (``provenance.git_commit()``: ``{"sha", "dirty"}`` of the
checkout when the computation started, null outside a git checkout).

``--only-status STATUS --out DIR`` reruns only the runs whose row in the study's
committed data.json (``--only-from DATA`` for another one) has that status, e.g. after
an upgrade ``--only-status no_feasible_design``; the data.json written to DIR holds just
those rows and says so (``subset``). It never overwrites the committed folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi.common import ArgumentParser, closed_stdout, interrupt, validation
from irs_casadi.common.storage import atomic_write_json, check_output_folder
from irs_casadi.results import provenance
from irs_casadi.results.result import Result
from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows import sweep_spec, sweeps

RESULTS_DIR = Path(__file__).resolve().parent / "results"
#: the feasibility bracket's budget, and the continuation's, of a study run that ends
#: with no design (s each; ``irs_casadi.solve``'s default is 180 s): at N = 500-1000 a
#: bracket probe takes 70-200 s alone and up to 600 s under a study rerun's load, and
#: 180 s fitted one or two (docs/performance.md, sessions 12 and 13)
BRACKET_BUDGET_S = 300.0
DEFAULT_CACHE = Path("out") / "sweep-cache"


def parser(name: str, doc: str, selectable: bool = True) -> argparse.ArgumentParser:
    """The common CLI of a study (``selectable``: its runs go through :func:`run`, so
    ``--only-status`` can select them)."""
    p = ArgumentParser(prog=f"python -m studies.{name}", description=doc)
    p.add_argument("--quick", action="store_true", help="small N and few points (< 2 min)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default studies/results/{name}[-quick])")
    p.add_argument("--from", dest="from_data", type=Path, default=None, metavar="DATA",
                   help="redraw from a saved data.json without recomputing")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="run cache folder")
    p.add_argument("--workers", type=validation.int_arg(1), default=None,
                   help="local process-pool size")
    p.add_argument("--serial", action="store_true", help="run in this process")
    p.add_argument("--dask", default=None, metavar="ADDRESS|local",
                   help="run on a Dask cluster (scheduler address, or 'local')")
    if selectable:
        p.add_argument("--only-status", default=None, metavar="STATUS[,STATUS]",
                       help="rerun only the runs with this status in the committed "
                            "data.json (or --only-from); needs --out")
        p.add_argument("--only-from", type=Path, default=None, metavar="DATA",
                       help="the data.json whose rows --only-status selects from")
    p.add_argument("--preset", default=None, metavar="NAME",
                   help="base scenario preset instead of Table II, e.g. paper_calibrated "
                        "(default output folder studies/results/<name>-<preset without "
                        "'paper_'>)")
    return p


def preset_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The study's base scenario (``--preset``) as overrides of ``Scenario()`` ({} for
    Table II); every run spec of the study starts from them."""
    name = getattr(args, "preset", None)
    return sweep_spec.preset_overrides(name) if name else {}


def base_scenario(args: argparse.Namespace) -> Scenario:
    """The study's base scenario: Table II, or the ``--preset``."""
    return Scenario().replace(**preset_overrides(args))


@closed_stdout.tolerates_closed_stdout
def main_for(name: str, doc: str, compute: Callable[[argparse.Namespace], dict[str, Any]],
             draw: Callable[[dict[str, Any], Path], list[Path]],
             argv: Sequence[str] | None = None,
             extra_args: Callable[[argparse.ArgumentParser], None] | None = None,
             selectable: bool = True) -> int:
    """Run a study's CLI: compute (or load) the data, save it, draw it."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    p = parser(name, doc, selectable)
    if extra_args:
        extra_args(p)
    args = p.parse_args(argv)
    suffix = "-quick" if args.quick else ""
    sub = getattr(args, "param", None)
    default_out = RESULTS_DIR / (f"{name}-{sub}" if sub else name)
    if args.preset:
        default_out = Path(f"{default_out}-{args.preset.removeprefix('paper_')}")
    out = args.out or Path(f"{default_out}{suffix}")
    try:
        check_output_folder(out, "--out", "data.json and the figures")
        args.subset = _subset(args, Path(f"{default_out}{suffix}") / "data.json", out)
        if args.from_data is not None:
            data = load_data(args.from_data)
        else:
            preset_overrides(args)     # an unknown preset is bad input before any solve
            check_output_folder(args.cache, "--cache", "a folder per run")
            commit = provenance.git_commit()   # the code that computes, read before it runs
            with interrupt.catching_sigint():  # SIGTERM as Ctrl-C: the workers are stopped
                data = compute(args)
            data.setdefault("preset", args.preset)
            data["commit"] = commit
            if args.subset is not None:
                data["subset"] = {k: v for k, v in args.subset.items() if k != "tags"}
            out.mkdir(parents=True, exist_ok=True)
            save_data(data, out / "data.json")
        out.mkdir(parents=True, exist_ok=True)
        from irs_casadi.figures import plotting

        with plotting.paper_style():   # one style file for every figure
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


def _tag_key(tags: Any) -> str:
    return json.dumps(tags, sort_keys=True, default=str)


def _subset(args: argparse.Namespace, committed: Path, out: Path) -> dict[str, Any] | None:
    """The runs ``--only-status`` selects: {"only_status", "of", "tags"}, or None.
    ValueError (exit 2) for a missing --out, an --out that is the source's folder, or a
    source without run rows, before any solve."""
    if getattr(args, "only_status", None) is None:
        if getattr(args, "only_from", None) is not None:
            raise ValueError("--only-from: needs --only-status")
        return None
    if args.from_data is not None:
        raise ValueError("--only-status: not with --from (nothing is recomputed)")
    source = args.only_from or committed
    if args.out is None or out.resolve() == source.parent.resolve():
        raise ValueError(f"--out: --only-status writes a subset; give a folder other than "
                         f"{source.parent}")
    try:
        data = load_data(source)
        rows = data.get("rows") or data.get("runs")
    except (OSError, ValueError) as exc:
        raise ValueError(f"--only-from: cannot read {source}: {exc}") from None
    if not rows:
        raise ValueError(f"--only-from: {source} has no run rows to select from")
    wanted = {w.strip() for w in args.only_status.split(",") if w.strip()}
    tags = {_tag_key(r.get("tags")) for r in rows if r.get("status") in wanted}
    return {"only_status": sorted(wanted), "of": str(source), "tags": tags}


def run(specs: Sequence[sweeps.RunSpec], args: argparse.Namespace) -> list[sweeps.RunRecord]:
    """Execute specs with the executor the CLI asked for (cached by input hash); with
    ``--only-status`` only those whose tags match a selected row. A spec without its
    own ``bracket_budget_s`` gets :data:`BRACKET_BUDGET_S`."""
    subset = getattr(args, "subset", None)
    if subset is not None:
        specs = [s for s in specs if _tag_key(s.tags) in subset["tags"]]
    executor = "dask" if args.dask else ("serial" if args.serial else "process")
    base = preset_overrides(args)
    # the spec's own overrides win over the preset's, its own options over the studies'
    specs = [dataclasses.replace(s, scenario={**base, **dict(s.scenario)},
                                 options={"bracket_budget_s": BRACKET_BUDGET_S,
                                          **dict(s.options)}) for s in specs]
    records = sweeps.run_sweep(specs, args.cache, executor=executor, workers=args.workers,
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
    from irs_casadi.surrogate import artefact as surrogate

    scen = Scenario().replace(**overrides)
    try:
        surrogate.load_for_scenario(scen, "sic")
        if scen.use_irs:
            surrogate.load_for_scenario(scen, "nsic")
    except ValueError:
        return "exact"
    return "surrogate"


def result_of(rec: sweeps.RunRecord) -> Result | None:
    """The saved Result of a finished run, or None."""
    if rec.status != "solved" or not rec.result_path:
        return None
    return Result.load(rec.result_path)


def run_summary(rec: sweeps.RunRecord) -> dict[str, Any]:
    """JSON-ready summary of a run: status, objective, certificate, tags, and the commit
    the run was computed at (``RunRecord.commit``: a cached run keeps its own)."""
    out: dict[str, Any] = {"key": rec.key, "status": rec.status, "message": rec.message,
                           "certified": rec.certified, "iterations": rec.iterations,
                           "wall_time_s": rec.wall_time_s, "tags": rec.tags,
                           "scheme": rec.spec.get("scheme"),
                           "gain": rec.spec.get("options", {}).get("gain"),
                           "commit": rec.commit}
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


def save_data(data: dict[str, Any], path: Path) -> None:
    """Write a study's data as compact JSON atomically (NaN -> null;
    ``irs_casadi.storage``)."""
    atomic_write_json(path, data, compact=True)


def load_data(path: Path) -> dict[str, Any]:
    """Read a study's data.json (a folder holding one is accepted)."""
    p = path / "data.json" if path.is_dir() else path
    try:
        return json.loads(p.read_text())
    except OSError as exc:
        raise ValueError(f"{p}: cannot read study data ({exc.strerror})") from exc
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON ({exc})") from exc


def figure(ncols: int = 1, nrows: int = 1, size: tuple[float, float] | None = None,
           projection: str | None = None, width: str | float | None = None,
           height_in: float | None = None) -> tuple[Any, Any]:
    """A figure in the project's paper format (``plotting.figure``) and its axes.

    ``width``: "single" (3.5 in) or "double" (7.16 in, the default for several
    columns) or inches; ``height_in`` the height (in). ``size`` (a panel's width and
    height in any unit) only sets the panels' aspect ratio. Draw inside
    ``plotting.paper_style()`` (``main_for`` does) for the project's fonts and sizes.
    """
    from irs_casadi.figures import plotting

    if width is None:
        width = "double" if ncols > 1 else "single"
    w = plotting.COLUMN_WIDTH_IN[width] if isinstance(width, str) else float(width)
    if height_in is None:
        aspect = size[1] / size[0] if size else 0.75
        height_in = min(w / ncols * aspect * nrows, 9.0)
    return plotting.figure(width=width, height_in=height_in, nrows=nrows, ncols=ncols,
                           projection=projection)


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


def save_figure(fig: Any, path: Path, caption: str | None = None) -> list[Path]:
    """Save a figure as PNG and vector PDF (``plotting.save_figure``), and its caption
    text (what the figure shows, and notes such as runs that failed) as
    ``<stem>.caption.txt``. Returns the paths written (PNG first)."""
    from irs_casadi.figures import plotting

    paths = plotting.save_figure(fig, path.with_suffix(".png"))
    if caption:
        cap = path.with_name(f"{path.stem}.caption.txt")
        cap.write_text(caption.strip() + "\n")
        paths.append(cap)
    return paths


def save_png(fig: Any, path: Path, caption: str | None = None) -> Path:
    """``save_figure`` (PNG, PDF and caption); returns the PNG's path."""
    return save_figure(fig, path, caption)[0]


def _hashable(x: Any) -> Any:
    return tuple(x) if isinstance(x, list) else x


def _x_text(x: Any) -> str:
    """A swept value for a note: numbers as %g, anything else (e.g. an IRS size) as is."""
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return f"{x:g}"
    return str(x)


def failure_notes(runs: Sequence[dict[str, Any]], label_key: str = "group",
                  x_key: str | None = "x") -> list[str]:
    """One note per failure status, e.g. "not drawn, infeasible: ST at 4, 5; PS at 5"
    (runs whose status is not "solved"), for the data and the caption, never inside
    the axes."""
    by_status: dict[str, dict[str, list[str]]] = {}
    for r in runs:
        if r.get("status") != "solved":
            where = _x_text(r[x_key]) if x_key and r.get(x_key) is not None else ""
            by_status.setdefault(str(r.get("status")), {}).setdefault(
                str(r.get(label_key)), []).append(where)
    return [f"not drawn, {status}: " + "; ".join(
        label + (f" at {', '.join(xs)}" if any(xs) else "") for label, xs in groups.items())
        for status, groups in by_status.items()]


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
                specs.append(sweeps.RunSpec(scenario=ov, scheme=sch, options={"gain": gain},
                                            tags={x_key: x, "setup": setup_label,
                                                  "scheme": sch}))
    for rec in run(specs, args):
        s = run_summary(rec)
        group = rec.tags["scheme"].upper() + (f", {rec.tags['setup']}"
                                              if rec.tags["setup"] else "")
        rows.append({**s, "x": rec.tags[x_key], "group": group})
    data = {"x_key": x_key, "rows": rows}
    return {**data, "notes": power_vs_x_notes(data)}


def power_vs_x_notes(data: dict[str, Any]) -> list[str]:
    """Caption notes of a power-vs-x study: runs not drawn, and which points used the
    surrogate when the runs mix surrogate and exact gains."""
    notes = failure_notes(data["rows"])
    rows = [r for r in data["rows"] if r["status"] == "solved"]
    if len({r.get("gain") for r in rows}) > 1:
        sur = sorted({_hashable(r["x"]) for r in rows if r.get("gain") == "surrogate"},
                     key=lambda v: (not isinstance(v, (int, float)), v if isinstance(
                         v, (int, float)) else 0.0, str(v)))
        notes.append("surrogate gains at x = " + ", ".join(_x_text(x) for x in sur)
                     + "; exact gains elsewhere")
    return notes


def draw_power_vs_x(data: dict[str, Any], out: Path, fname: str, x_label: str,
                    log_x: bool = False) -> list[Path]:
    """Total, communication (dBm) and flight power against the swept value.

    Colour and marker = scheme, line style = setup, one legend for the figure. Runs that
    did not solve are not drawn; the caption file lists them (e.g. "not drawn:
    infeasible: ST at 4, 5"), as it lists the gain source when the runs mix surrogate
    and exact gains (``power_vs_x_notes``, also stored in data.json as ``notes``).
    """
    from irs_casadi.common import units
    from irs_casadi.figures import plotting

    rows = [{**r, "comm_dbm": float(units.w_to_dbm(r["comm_w"]))
             if (r.get("comm_w") or 0) > 0 else None}
            for r in data["rows"] if r["status"] == "solved"]
    n_groups = len({r["group"] for r in rows})
    n_rows_legend = -(-n_groups // 4)
    fig, axes = figure(ncols=3, width="double",
                       height_in=2.3 + 0.16 * n_rows_legend)
    panels = (("total_w", "average total power (W)"),
              ("comm_dbm", "communication power (dBm)"), ("fly_w", "flight power (W)"))
    for ax, (key, label) in zip(axes, panels, strict=True):
        pts = [r for r in rows if r.get(key) is not None]
        if pts:
            plotting.plot_power_vs_x(pts, ax, x_key="x", y_key=key, group_key="group",
                                     x_label=x_label, y_label=label)
            if ax.get_legend():
                ax.get_legend().remove()
            ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        if log_x:
            ax.set_xscale("log")
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside upper center", ncol=min(len(labels), 4))
    notes = data.get("notes", power_vs_x_notes(data))
    caption = f"{data.get('label') or x_label}: average total, communication and flight " \
              f"power of each scheme."
    if notes:
        caption += " " + ". ".join(notes) + "."
    return save_figure(fig, out / fname, caption)
