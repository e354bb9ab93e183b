"""Communication power and allocated rate against slot per user (caption of Fig.
``comm_power_rate``): PS and OMA at T = 100 s.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irs_casadi.figures import plotting
from irs_casadi.workflows import sweeps
from studies import _common

NAME = "comm_power_rate"


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Solve PS and OMA and keep their power and rate arrays."""
    ov = {"T_s": 50.0, "N": 40} if args.quick else {"T_s": 100.0, "N": 1000}
    specs = [sweeps.RunSpec(scenario=ov, scheme=s, options={"gain": _common.gain_for(ov)},
                            tags={"scheme": s}) for s in ("ps", "oma")]
    runs = []
    for rec in _common.run(specs, args):
        entry = _common.run_summary(rec)
        res = _common.result_of(rec)
        if res is not None:
            entry["arrays"] = _common.run_arrays(res)
        runs.append(entry)
    notes = _common.failure_notes([{**r, "group": str(r["scheme"]).upper()} for r in runs],
                                  x_key=None)
    return {"study": NAME, "quick": bool(args.quick), "runs": runs, "notes": notes}


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Power (top) and rate (bottom) per scheme."""
    runs = [r for r in data["runs"] if "arrays" in r]
    ncol = max(len(runs), 1)
    fig, axes = _common.figure(ncols=ncol, nrows=2, size=(1.0, 0.62))
    axes = axes if isinstance(axes, list) else [axes]
    for i, r in enumerate(runs):
        res = _common.result_from_arrays(r["arrays"])
        plotting.plot_power_rate_vs_slot(res, axes[i], axes[ncol + i], power_unit="dBm")
        for ax in (axes[i], axes[ncol + i]):
            _common.break_gaps(ax, res.scenario_obj().tau_s)
            ax.set_title(f"{ax.get_title().split(' (')[0]} ({r['scheme'].upper()}, "
                         f"T = {res.scenario_obj().T_s:g} s)")
        axes[i].set_ylabel("transmit power (dBm)")
    notes = _common.failure_notes([{**r, "group": r["scheme"].upper()} for r in data["runs"]],
                                  x_key=None)
    caption = ("Transmit power (dBm, top) and allocated rate (bit/s/Hz, bottom) of each GU "
               "in the slots where it is scheduled, PS and OMA.")
    if notes:
        caption += " " + ". ".join(notes) + "."
    return _common.save_figure(fig, out / "comm_power_rate.png", caption)


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
