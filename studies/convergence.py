"""Convergence of Algorithm 3 (captions of Figs. ``convergence`` and ``converge_diff_k``).

Average total power against the outer iteration: PS at T = 50 s and 100 s with two IRS
sizes, NI, CFA and PCSI (R_min = 3); and PS for K = 1..10 (the paper's user list).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irs_casadi.figures import plotting
from irs_casadi.system import paper_users_k
from irs_casadi.workflows import sweeps
from studies import _common

NAME = "convergence"


def _setups(quick: bool) -> list[tuple[str, dict[str, Any], str]]:
    n50, n100 = (40, 80) if quick else (500, 1000)
    small_irs = {"irs_elements": [5, 10]}
    rows = [("PS, T=50 s, M=100", {"N": n50}, "ps"),
            ("PS, T=100 s, M=100", {"T_s": 100.0, "N": n100}, "ps"),
            ("PS, T=50 s, M=50", {"N": n50, **small_irs}, "ps"),
            ("NI, T=50 s", {"N": n50}, "ni"),
            ("CFA, T=50 s", {"N": n50}, "cfa"),
            ("PCSI, T=50 s", {"N": n50}, "pcsi")]
    if not quick:
        rows.insert(3, ("PS, T=100 s, M=50", {"T_s": 100.0, "N": n100, **small_irs}, "ps"))
    return rows


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Run the setups and collect their outer-iteration histories."""
    specs = []
    for label, ov, scheme in _setups(args.quick):
        specs.append(sweeps.RunSpec(scenario=ov, scheme=scheme,
                                    options={"gain": _common.gain_for(ov)},
                                    tags={"label": label, "study": "schemes"}))
    ks = range(1, 4) if args.quick else range(1, 11)
    n = 40 if args.quick else 500
    for k in ks:
        ov = {"N": n, "users_m": [list(u) for u in paper_users_k(k)]}
        specs.append(sweeps.RunSpec(scenario=ov, scheme="ps", options={"gain": "surrogate"},
                                    tags={"label": f"K={k}", "study": "users"}))
    runs = []
    for rec in _common.run(specs, args):
        res = _common.result_of(rec)
        runs.append({**_common.run_summary(rec), "label": rec.tags["label"],
                     "history": _common.compact_history(res.history) if res is not None
                     else []})
    return {"study": NAME, "quick": bool(args.quick), "runs": runs,
            "notes": _common.failure_notes(runs, label_key="label", x_key=None)}


def _excess(history: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The history with total_w replaced by its (positive) excess over the final
    accepted value; the final point itself (excess 0) is left out."""
    acc = [h for h in history if h.get("accepted") is not False]
    final = acc[-1]["objective"]["total_w"] if acc else 0.0
    return [{**h, "objective": {"total_w": h["objective"]["total_w"] - final}}
            for h in history if h["objective"]["total_w"] - final > 0]   # log scale


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Two PNGs: schemes (Fig. convergence) and K = 1..10 (Fig. converge_diff_k); each
    with the total power (left) and its excess over the final value, log scale (right)."""
    from matplotlib.ticker import MaxNLocator

    paths = []
    for study, fname, title in (("schemes", "convergence.png", "PS and baselines"),
                                ("users", "converge_diff_k.png", "PS, different K")):
        runs = [r for r in data["runs"] if r["tags"].get("study") == study and r["history"]]
        fig, (ax, ax_ex) = _common.figure(ncols=2, size=(1.0, 0.8))
        if runs:
            plotting.plot_convergence({r["label"]: r["history"] for r in runs}, ax)
            plotting.plot_convergence({r["label"]: _excess(r["history"]) for r in runs},
                                      ax_ex)
            ax_ex.set_yscale("log")
        ax.set_title(f"convergence: {title}")
        ax.set_ylabel("average total power (W)")
        ax_ex.set_title("excess over the final value")
        ax_ex.set_ylabel("total power - final (W)")
        for a in (ax, ax_ex):
            a.xaxis.set_major_locator(MaxNLocator(integer=True))
        if ax_ex.get_legend():
            ax_ex.get_legend().remove()
        notes = _common.failure_notes([r for r in data["runs"]
                                       if r["tags"].get("study") == study],
                                      label_key="label", x_key=None)
        caption = (f"Convergence of Algorithm 3 ({title}): average total power against the "
                   "outer iteration (left) and its excess over the final value, log scale "
                   "(right); black crosses: rejected iterates.")
        if notes:
            caption += " " + ". ".join(notes) + "."
        paths += _common.save_figure(fig, out / fname, caption)
    return paths


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
