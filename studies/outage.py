"""Outage probability against slot per user (caption of Fig. ``outage``): PS, OMA and NI
at T = 100 s, 1,000 Monte-Carlo realizations per slot over the full vector channel.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi.certificate import outage_monte_carlo
from irs_casadi.figures import plotting
from irs_casadi.workflows import sweeps
from studies import _common

NAME = "outage"


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Solve PS, OMA, NI and evaluate their per-slot outage by Monte-Carlo."""
    ov = {"T_s": 50.0, "N": 40} if args.quick else {"T_s": 100.0, "N": 1000}
    n_real = 300 if args.quick else 1000
    specs = [sweeps.RunSpec(scenario=ov, scheme=s, options={"gain": _common.gain_for(ov)},
                            tags={"scheme": s}) for s in ("ps", "oma", "ni")]
    runs = []
    for rec in _common.run(specs, args):
        entry = _common.run_summary(rec)
        res = _common.result_of(rec)
        if res is not None:
            rep = outage_monte_carlo(res.scenario_obj(), res.trajectory_m, res.schedule,
                                     res.power_w, res.rate_bps_hz, n_real,
                                     np.random.default_rng(1))
            entry.update({"per_slot": rep.per_slot, "pooled": rep.pooled,
                          "threshold_pooled": rep.threshold_pooled, "n_real": n_real,
                          "eps": float(np.nanmax(rep.eps)), "tau_s": res.scenario_obj().tau_s})
        runs.append(entry)
    notes = _common.failure_notes([{**r, "group": str(r["scheme"]).upper()} for r in runs],
                                  x_key=None)
    return {"study": NAME, "quick": bool(args.quick), "runs": runs, "notes": notes}


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """One panel per scheme: outage of every served user against time, on a common
    scale, with the tolerated eps and the 95 % Monte-Carlo band around it."""
    runs = [r for r in data["runs"] if "per_slot" in r]
    fig, axes = _common.figure(ncols=max(len(runs), 1), size=(1.0, 1.0))
    axes = axes if isinstance(axes, list) else [axes]
    tables = [np.array([[np.nan if v is None else v for v in row] for row in r["per_slot"]],
                       dtype=float) for r in runs]
    top = max((float(np.nanmax(t)) for t in tables if np.any(~np.isnan(t))), default=0.05)
    for ax, r, tab in zip(axes, runs, tables, strict=False):
        plotting.plot_outage_vs_slot({r["scheme"].upper(): tab}, ax, eps=r["eps"],
                                     dt_s=r["tau_s"])
        half = 1.96 * np.sqrt(r["eps"] * (1 - r["eps"]) / r["n_real"])
        ax.axhspan(r["eps"] - half, r["eps"] + half, color="0.85", zorder=0,
                   label=f"95 % MC band ({r['n_real']} draws)")
        ax.set_ylim(0.0, 1.1 * max(top, r["eps"] + half))
        pooled = ", ".join(f"{p:.4f}" for p in r["pooled"])
        ax.set_title(f"{r['scheme'].upper()}: pooled per GU {pooled}")
        ax.legend(fontsize="x-small", loc="upper right", ncol=2)
    notes = _common.failure_notes([{**r, "group": r["scheme"].upper()} for r in data["runs"]],
                                  x_key=None)
    caption = ("Monte-Carlo outage probability per slot of every served GU (full vector "
               "channel, saved design), the tolerated eps (dashed) and the 95 % "
               "Monte-Carlo band around it (grey).")
    if notes:
        caption += " " + ". ".join(notes) + "."
    return _common.save_figure(fig, out / "outage.png", caption)


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
