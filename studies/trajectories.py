"""UAV trajectories (captions of Figs. ``vertical_view_trajectory``, ``height``, ``3D_view``):
bird's-eye view, altitude against slot and 3D view for PS and the baselines at
T = 50 s and 100 s (R_min = 3).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irs_casadi.figures import plotting
from irs_casadi.workflows import sweeps
from studies import _common

NAME = "trajectories"
SCHEMES = ("ps", "oma", "ni", "cfa", "pcsi", "st")


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Solve every scheme at both durations and keep the arrays."""
    durations = [(50.0, 40)] if args.quick else [(50.0, 500), (100.0, 1000)]
    schemes = ("ps", "oma", "st") if args.quick else SCHEMES
    specs = []
    for t_s, n in durations:
        ov = {"T_s": t_s, "N": n}
        for sch in schemes:
            specs.append(sweeps.RunSpec(scenario=ov, scheme=sch,
                                        options={"gain": _common.gain_for(ov)},
                                        tags={"T_s": t_s, "scheme": sch}))
    runs = []
    for rec in _common.run(specs, args):
        res = _common.result_of(rec)
        entry = _common.run_summary(rec)
        if res is not None:
            entry["arrays"] = _common.run_arrays(res, fields=("trajectory_m",))
        runs.append(entry)
    notes = _common.failure_notes(
        [{**r, "group": f"{str(r['scheme']).upper()} at T = {r['tags']['T_s']:g} s"}
         for r in runs], x_key=None)
    return {"study": NAME, "quick": bool(args.quick), "runs": runs, "notes": notes}


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Bird's-eye, altitude and 3D views, one figure each, one panel per duration."""
    durations = sorted({r["tags"]["T_s"] for r in data["runs"]})
    notes = _common.failure_notes(
        [{**r, "group": f"{r['scheme'].upper()} at T = {r['tags']['T_s']:g} s"}
         for r in data["runs"]], x_key=None)
    paths = []
    for fname, fn, proj, what in (
            ("birdseye.png", plotting.plot_trajectory_xy, None, "Bird's-eye view"),
            ("altitude.png", plotting.plot_altitude, None, "Altitude against time"),
            ("3d.png", plotting.plot_trajectory_3d, "3d", "3D view")):
        fig, axes = _common.figure(ncols=len(durations), projection=proj,
                                   size=(1.0, 1.12 if fname == "birdseye.png" else 0.8))
        axes = axes if isinstance(axes, list) else [axes]
        for ax, t_s in zip(axes, durations, strict=True):
            runs = [r for r in data["runs"] if r["tags"]["T_s"] == t_s and "arrays" in r]
            if runs:
                fn([_common.result_from_arrays(r["arrays"]) for r in runs], ax,
                   labels=[r["scheme"].upper() for r in runs])
            ax.set_title(f"T = {t_s:g} s")
        caption = (f"{what} of the UAV trajectory of each scheme, one panel per duration "
                   f"T (R_min = 3 bit/s/Hz); GUs: triangles, IRS: square.")
        if notes:
            caption += " " + ". ".join(notes) + "."
        paths += _common.save_figure(fig, out / fname, caption)
    return paths


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
