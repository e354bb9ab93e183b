"""The feasibility frontier (issue 20 item 3): the largest supportable R_min against the
noise bandwidth and against the number of users K, both ends of the feasibility bracket.

For each point, ``irs_casadi.feasibility_bracket`` brackets the largest common scale s of
the targets (R_min = 3 bit/s/Hz for every user) reached by the scheme: the lower end is
the largest s probed at which a full run is solved and certified, the upper end the
smallest s proved unreachable for every trajectory (the cell-graph bound, the per-slot
time-sharing bound, or a probe that ended with a proof). The figure draws s R_min at both
ends against the swept value; the true frontier lies between the two curves.

Setups (``paper`` regime, PS; ``--preset`` changes the base): against the bandwidth at
K = 3 (the paper's users), B in {100, 300, 1e3, 3e3, 1e4} Hz; against K = 2, 4, 6, 8 (the
paper's first K users) at B = 150 Hz (the calibrated bandwidth). N = 100 slots over
T = 50 s (a bracket is a dozen full solves; ``--slots`` for more), a time budget per
point (``--budget``, default 120 s). ``--quick``: N = 40, two points per axis, 40 s.

``python -m studies.frontier [--quick] [--out DIR] [--from DATA] [--workers W]``
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from irs_casadi.common import validation
from irs_casadi.system import Scenario, paper_users_k
from irs_casadi.workflows import executor, schemes
from studies import _common

NAME = "frontier"
RMIN_BPS_HZ = 3.0
CAL_BANDWIDTH_HZ = 150.0


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--budget", type=float, default=None,
                   help="time budget of each point's bracket (s; default 120, quick 40)")
    p.add_argument("--slots", type=int, default=None, help="N (default 100, quick 40)")
    p.add_argument("--scheme", default="ps", help="the scheme bracketed (default ps)")


def _points(quick: bool) -> list[tuple[str, Any, dict[str, Any]]]:
    """(axis, x, scenario overrides) of every point."""
    bws = [1e3, 1e4] if quick else [1e2, 3e2, 1e3, 3e3, 1e4]
    ks = [2, 4] if quick else [2, 4, 6, 8]
    users3 = [list(u) for u in paper_users_k(3)]
    pts = [("bandwidth", b, {"bandwidth_hz": b, "users_m": users3}) for b in bws]
    pts += [("K", k, {"bandwidth_hz": CAL_BANDWIDTH_HZ,
                      "users_m": [list(u) for u in paper_users_k(k)]}) for k in ks]
    return pts


def bracket_point(overrides: dict[str, Any], scheme: str, budget_s: float) -> dict[str, Any]:
    """One point: the bracket of the scenario ``overrides`` (module level: pickled by name
    for the process pool)."""
    from irs_casadi import feasibility_bracket

    b = feasibility_bracket(Scenario().replace(**overrides), scheme, time_budget_s=budget_s)
    return b.to_dict()


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Bracket every point of both axes."""
    n = args.slots if args.slots is not None else (40 if args.quick else 100)
    budget = args.budget if args.budget is not None else (40.0 if args.quick else 120.0)
    validation.positive("--budget", budget)
    validation.integer("--slots", n, least=2)
    schemes.get_scheme(args.scheme)          # ValueError naming it, before any solve
    base = _common.preset_overrides(args)
    pts = _points(args.quick)
    calls = [({**base, "N": n, "T_s": 50.0, "rmin_bps_hz": RMIN_BPS_HZ, **ov}, args.scheme,
              budget) for _, _, ov in pts]
    kind = "dask" if args.dask else ("serial" if args.serial else "process")
    out = executor.run_calls(bracket_point, calls, kind, workers=args.workers or 1,
                             dask_workers=args.workers or 2, dask_address=args.dask)
    rows = []
    for (axis, x, _), b in zip(pts, out, strict=True):
        lo, hi = b["certified_scale"], b["unreachable_scale"]
        rows.append({"axis": axis, "x": x, "scheme": args.scheme,
                     "certified_rmin_bps_hz": None if lo is None else lo * RMIN_BPS_HZ,
                     "unreachable_rmin_bps_hz": None if hi is None else hi * RMIN_BPS_HZ,
                     "bracket": b})
    return {"study": NAME, "quick": bool(args.quick), "N": n, "T_s": 50.0,
            "rmin_bps_hz": RMIN_BPS_HZ, "budget_s": budget, "rows": rows,
            "notes": _notes(rows)}


def _notes(rows: list[dict[str, Any]]) -> list[str]:
    notes = []
    for r in rows:
        if r["certified_rmin_bps_hz"] is None:
            notes.append(f"{r['axis']} = {r['x']:g}: no certified design at any probed scale")
        if r["unreachable_rmin_bps_hz"] is None:
            notes.append(f"{r['axis']} = {r['x']:g}: no proof of unreachability")
    return notes


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Two panels: supportable R_min against the bandwidth and against K (both ends)."""
    fig, axes = _common.figure(ncols=2, width="double", height_in=2.6)
    for ax, axis, label, log_x in ((axes[0], "bandwidth", "noise bandwidth (Hz)", True),
                                   (axes[1], "K", "number of users K", False)):
        rows = sorted((r for r in data["rows"] if r["axis"] == axis), key=lambda r: r["x"])
        for key, style, name in (("certified_rmin_bps_hz", "o-", "certified design"),
                                 ("unreachable_rmin_bps_hz", "v--", "proved unreachable")):
            pts = [(r["x"], r[key]) for r in rows if r[key] is not None
                   and math.isfinite(r[key])]
            if pts:
                ax.plot(*zip(*pts, strict=True), style, label=name, markersize=4)
        ax.set_xlabel(label)
        ax.set_ylabel("largest common R_min (bit/s/Hz)")
        if log_x:
            ax.set_xscale("log")
        ax.legend(fontsize="small")
    caption = (f"Feasibility frontier, {data['rows'][0]['scheme'].upper() if data['rows'] else ''}"
               f", N = {data['N']}, T = {data['T_s']:g} s: the true frontier lies between "
               f"the largest R_min a certified design reached and the smallest proved "
               f"unreachable for every trajectory."
               + ("" if not data.get("notes") else " " + "; ".join(data["notes"]) + "."))
    return _common.save_figure(fig, out / "frontier.png", caption)


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv, extra_args=_args,
                            selectable=False)


if __name__ == "__main__":
    raise SystemExit(main())
