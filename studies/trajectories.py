"""UAV trajectories (captions of Figs. ``vertical_view_trajectory``, ``height``, ``3D_view``):
bird's-eye view, altitude against slot and 3D view for PS and the baselines at
T = 50 s and 100 s (R_min = 3).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irs_casadi import plotting, sweep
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
            specs.append(sweep.RunSpec(scenario=ov, scheme=sch,
                                       options={"gain": _common.gain_for(ov)},
                                       tags={"T_s": t_s, "scheme": sch}))
    runs = []
    for rec in _common.run(specs, args):
        res = _common.result_of(rec)
        entry = _common.run_summary(rec)
        if res is not None:
            entry["arrays"] = _common.run_arrays(res, fields=("trajectory_m",))
        runs.append(entry)
    return {"study": NAME, "quick": bool(args.quick), "runs": runs}


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Bird's-eye, altitude and 3D views, one figure each, one panel per duration."""
    durations = sorted({r["tags"]["T_s"] for r in data["runs"]})
    paths = []
    for fname, fn, proj in (("birdseye.png", plotting.plot_trajectory_xy, None),
                            ("altitude.png", plotting.plot_altitude, None),
                            ("3d.png", plotting.plot_trajectory_3d, "3d")):
        fig, axes = _common.figure(ncols=len(durations), projection=proj)
        axes = axes if isinstance(axes, list) else [axes]
        for ax, t_s in zip(axes, durations, strict=True):
            runs = [r for r in data["runs"] if r["tags"]["T_s"] == t_s and "arrays" in r]
            if runs:
                fn([_common.result_from_arrays(r["arrays"]) for r in runs], ax,
                   labels=[r["scheme"].upper() for r in runs])
            ax.set_title(f"T = {t_s:g} s")
            if runs and proj == "3d":   # keep the legend off the axes box
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(-0.15, 1.0))
        paths.append(_common.save_png(fig, out / fname))
    return paths


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
