"""Calibration of the noise bandwidth: the B* at which the straight trajectory (ST)
can no longer meet R_min = 3.5 bit/s/Hz but still meets R_min = 3.0 (the paper: "ST
becomes infeasible for R_min >= 3.5"), by bisection in log-bandwidth.

ST flies the straight line t0 -> tF at D/T' (K = 3, T = 50 s, Table II otherwise); its
trajectory never moves, so subproblem 1 on that trajectory decides the scheme: a
bandwidth counts as "infeasible" only when ``solve_scheduling`` returns its proof (the
time-sharing bound at peak power in every slot), as "feasible" only when it returns a
verified allocation; anything else (a solver failure) narrows no bracket and is counted
in the data (``n_undecided``). The outage-guaranteed gains do not depend on the noise,
so they are computed once per reading of the paper.

Also reported: the window [B*(3.5), B*(3.0)] in which the paper's statement holds, the
maximum common rate of ST at B* (bisection on R_min) and the same for the paper's
other readings (non-SIC mean, eps = 0.001 of the outage figure's text, the M^2 scatter
variance, all three together), and whether the shipped preset ``paper_calibrated``
lies inside every window.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi.optimizer import alternating, gains, scheduling
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows import schemes
from studies import _common

NAME = "calibration"
#: the R_min the paper's statement is about: infeasible at the first, feasible at the second
RMIN_INFEASIBLE_BPS_HZ = 3.5
RMIN_FEASIBLE_BPS_HZ = 3.0
#: initial bracket of the bisection (Hz): Table II's literal 1 Hz, and far beyond
BANDWIDTH_BRACKET_HZ = (1.0, 1e5)
PRESET = "paper_calibrated"
#: what every proof message of subproblem 1 says (a schedule's own failure does not)
PROOF_MARK = "at peak power in every slot"

EPS_TEXT = {"eps_sic": 0.001, "eps_nsic": 0.001, "eps_oma": 0.001}
#: readings of the paper (PAPER-NOTES 2, 3, 12) as scenario overrides
READINGS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("Table II (defaults)", {}),
    ("non-SIC mean as in the paper", {"nsic_mean": "paper"}),
    ("eps = 0.001 (outage figure text)", EPS_TEXT),
    ("scatter variance M^2 (paper)", {"irs_variance": "m2"}),
    ("all three paper readings", {"nsic_mean": "paper", "irs_variance": "m2", **EPS_TEXT}),
)


# ---------------------------------------------------------------------- one decision
class StOracle:
    """Feasibility of ST's rate targets on its fixed trajectory, by subproblem 1.

    Parameters
    ----------
    base : scenario whose ``bandwidth_hz`` and ``rmin_bps_hz`` are varied.

    The gains of every user and role along the straight line are computed once
    (exact outage-guaranteed gains, as ``schemes.run_scheme`` gives subproblem 1);
    each call is one ``scheduling.solve_scheduling`` with the scheme's settings.
    """

    def __init__(self, base: Scenario) -> None:
        scheme = schemes.get_scheme("st")
        self.scenario = scheme.scenario(base)
        self.trajectory_m = initial.straight_trajectory(self.scenario)
        self.table = gains.ExactGains(self.scenario).gain_table(self.trajectory_m)
        settings = alternating.AlternatingSettings().scheduling
        self.settings = dataclasses.replace(settings, allow_noma=scheme.allow_noma)
        self.evaluations: list[dict[str, Any]] = []

    def __call__(self, bandwidth_hz: float, rmin_bps_hz: float) -> str:
        """"feasible" (a verified allocation), "infeasible" (the subproblem's proof at peak
        power in every slot) or "undecided" (anything else: it narrows no bracket)."""
        scen = self.scenario.replace(bandwidth_hz=float(bandwidth_hz),
                                     rmin_bps_hz=float(rmin_bps_hz))
        res = scheduling.solve_scheduling(scen, self.table, self.settings)
        verdict = "undecided"
        if res.status == "solved":
            verdict = "feasible"
        # only the proof counts: an "infeasible" of one schedule (e.g. the heuristic's
        # missing C5) says nothing about the trajectory
        elif res.status == "infeasible" and PROOF_MARK in res.message:
            verdict = "infeasible"
        self.evaluations.append({"bandwidth_hz": float(bandwidth_hz),
                                 "rmin_bps_hz": float(rmin_bps_hz), "status": res.status,
                                 "verdict": verdict, "message": res.message,
                                 "comm_w": float(res.comm_power_w)})
        return verdict


def bisect(decide: Callable[[float], str], lo: float, hi: float, rtol: float,
           log: bool) -> tuple[float, float]:
    """Shrink [lo, hi] with decide(lo) == "feasible" and decide(hi) == "infeasible" until
    hi / lo <= 1 + rtol (``log``: geometric midpoints) or hi - lo <= rtol.

    An "undecided" midpoint narrows nothing: the points at 1/4 and 3/4 of the interval
    are tried instead, and if they are undecided too the bisection stops early (the
    bracket returned is still valid, only wider than ``rtol``).

    Returns
    -------
    (lo, hi): decide(lo) == "feasible", decide(hi) == "infeasible".

    Raises ValueError when the initial bracket does not bracket.
    """
    if decide(lo) != "feasible":
        raise ValueError(f"bisection: the lower end {lo:g} is not feasible")
    if decide(hi) != "infeasible":
        raise ValueError(f"bisection: the upper end {hi:g} is not proved infeasible")

    def at(frac: float) -> float:
        return lo * (hi / lo) ** frac if log else lo + frac * (hi - lo)

    while (hi / lo - 1.0 if log else hi - lo) > rtol:
        for frac in (0.5, 0.25, 0.75):
            x = at(frac)
            verdict = decide(x)
            if verdict == "feasible":
                lo = x
                break
            if verdict == "infeasible":
                hi = x
                break
        else:
            break
    return lo, hi


def threshold_bandwidth(oracle: StOracle, rmin_bps_hz: float, rtol: float,
                        bracket_hz: tuple[float, float] = BANDWIDTH_BRACKET_HZ
                        ) -> tuple[float, float]:
    """Bracket (Hz) of the bandwidth above which ST cannot meet ``rmin_bps_hz``:
    feasible at the lower end, proved infeasible at the upper end."""
    return bisect(lambda b: oracle(b, rmin_bps_hz), bracket_hz[0], bracket_hz[1], rtol,
                  log=True)


def max_common_rate(oracle: StOracle, bandwidth_hz: float, tol: float) -> tuple[float, float]:
    """Bracket (bit/s/Hz) of the largest common R_min ST meets at ``bandwidth_hz``."""
    hi = RMIN_INFEASIBLE_BPS_HZ
    while oracle(bandwidth_hz, hi) == "feasible":
        hi *= 2.0
        if hi > 1e3:
            raise ValueError(f"max common rate: feasible beyond {hi:g} bit/s/Hz")
    return bisect(lambda r: oracle(bandwidth_hz, r), 0.0, hi, tol, log=False)


def round_up_2sig(x: float) -> float:
    """``x`` rounded up to two significant digits (a preset value inside the window)."""
    e = 10.0 ** (math.floor(math.log10(x)) - 1)
    return float(round(math.ceil(x / e - 1e-9) * e, 12))


# ---------------------------------------------------------------------- the study
def _preset_bandwidth_hz() -> float | None:
    from irs_casadi.system import scenario as sc

    try:
        return float(sc.preset(PRESET).bandwidth_hz)
    except ValueError:   # preset not (yet) defined
        return None


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Bisect B*(3.5) and B*(3.0) for every reading; common rates at B* and the preset."""
    base = _common.base_scenario(args)
    if args.quick:   # N = 50, two readings, coarse tolerances: ~15 s on an idle machine
        base = base.replace(N=50)
    rtol_b, tol_r = (2e-2, 2e-2) if args.quick else (1e-3, 1e-3)
    n_curve = 3 if args.quick else 7
    preset_hz = _preset_bandwidth_hz()
    readings = []
    for label, ov in (READINGS[::2][:2] if args.quick else READINGS):
        oracle = StOracle(base.replace(**ov))
        lo35, hi35 = threshold_bandwidth(oracle, RMIN_INFEASIBLE_BPS_HZ, rtol_b)
        lo30, hi30 = threshold_bandwidth(oracle, RMIN_FEASIBLE_BPS_HZ, rtol_b)
        entry: dict[str, Any] = {
            "label": label, "overrides": ov,
            "b35_bracket_hz": [lo35, hi35], "b30_bracket_hz": [lo30, hi30],
            "rate_at_b35_bps_hz": list(max_common_rate(oracle, hi35, tol_r))}
        if preset_hz is not None:
            entry["preset_verdicts"] = {
                str(r): oracle(preset_hz, r)
                for r in (RMIN_FEASIBLE_BPS_HZ, RMIN_INFEASIBLE_BPS_HZ)}
            entry["rate_at_preset_bps_hz"] = list(max_common_rate(oracle, preset_hz, tol_r))
        if not readings:   # the defaults: the max common rate against the bandwidth
            bs = np.geomspace(lo35 / 3.0, hi30 * 3.0, n_curve)
            entry["curve"] = [{"bandwidth_hz": float(b),
                               "rate_bps_hz": list(max_common_rate(oracle, float(b), tol_r))}
                              for b in bs]
        entry["n_solves"] = len(oracle.evaluations)
        entry["n_undecided"] = sum(e["verdict"] == "undecided" for e in oracle.evaluations)
        entry["evaluations"] = oracle.evaluations
        readings.append(entry)
    b_star = readings[0]["b35_bracket_hz"]
    data = {"study": NAME, "quick": bool(args.quick), "preset": getattr(args, "preset", None),
            "N": base.N, "T_s": base.T_s, "K": base.K,
            "rmin_infeasible_bps_hz": RMIN_INFEASIBLE_BPS_HZ,
            "rmin_feasible_bps_hz": RMIN_FEASIBLE_BPS_HZ,
            "rtol_bandwidth": rtol_b, "tol_rate_bps_hz": tol_r,
            "b_star_bracket_hz": b_star, "b_star_hz": b_star[1],
            "suggested_preset_hz": round_up_2sig(b_star[1]),
            "preset_bandwidth_hz": preset_hz, "readings": readings}
    print(report(data))
    return data


def report(data: dict[str, Any]) -> str:
    """The printed summary (B*, bracket, common rates, robustness table)."""
    lo, hi = data["b_star_bracket_hz"]
    lines = [f"ST (straight line at D/T', K = {data['K']}, T = {data['T_s']:g} s, "
             f"N = {data['N']}): subproblem 1 on the fixed trajectory",
             f"B* = {hi:.5g} Hz: ST meets R_min = {data['rmin_infeasible_bps_hz']:g} at "
             f"{lo:.5g} Hz and is proved infeasible at {hi:.5g} Hz "
             f"(bracket [{lo:.5g}, {hi:.5g}] Hz, rtol {data['rtol_bandwidth']:g})"]
    d0 = data["readings"][0]
    r = d0["rate_at_b35_bps_hz"]
    lines.append(f"max common rate of ST at B*: {r[0]:.4f} bit/s/Hz (infeasible at {r[1]:.4f})")
    lines.append(f"suggested preset value (B* rounded up to 2 significant digits): "
                 f"{data['suggested_preset_hz']:g} Hz; shipped preset {PRESET}: "
                 + (f"{data['preset_bandwidth_hz']:g} Hz" if data["preset_bandwidth_hz"]
                    else "not defined"))
    ph = data["preset_bandwidth_hz"]
    head = (f"{'reading':34s} {'B*(3.5) bracket (Hz)':>22s} {'B*(3.0) bracket (Hz)':>22s} "
            f"{'rate at B*(3.5)':>16s}")
    if ph:
        head += f" {'rate at preset':>15s}  at preset: 3.0 / 3.5"
    head += "  undecided"
    lines += ["", head]
    for e in data["readings"]:
        b35, b30 = e["b35_bracket_hz"], e["b30_bracket_hz"]
        row = (f"{e['label']:34s} {b35[0]:10.5g}-{b35[1]:<11.5g} {b30[0]:10.5g}-{b30[1]:<11.5g} "
               f"{e['rate_at_b35_bps_hz'][0]:16.4f}")
        if ph and "preset_verdicts" in e:
            v = e["preset_verdicts"]
            row += (f" {e['rate_at_preset_bps_hz'][0]:15.4f}  "
                    f"{v[str(data['rmin_feasible_bps_hz'])]} / "
                    f"{v[str(data['rmin_infeasible_bps_hz'])]}")
        row += f"  {e.get('n_undecided', 0)} of {e.get('n_solves', 0)} solves"
        lines.append(row)
    return "\n".join(lines)


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Max common rate of ST against the bandwidth, and every reading's window."""
    fig, (ax, ax_w) = _common.figure(ncols=2, size=(5.5, 4.0))
    d0 = data["readings"][0]
    r35, r30 = data["rmin_infeasible_bps_hz"], data["rmin_feasible_bps_hz"]
    pts = sorted([(c["bandwidth_hz"], c["rate_bps_hz"][0]) for c in d0.get("curve", [])]
                 + [(d0["b35_bracket_hz"][0], r35), (d0["b30_bracket_hz"][0], r30)])
    ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color="tab:brown",
            label="ST, max common rate")
    for r, style in ((r35, "--"), (r30, ":")):
        ax.axhline(r, color="0.4", ls=style, lw=1, label=f"R_min = {r:g}")
    ax.axvline(data["b_star_hz"], color="tab:red", lw=1, label=f"B* = {data['b_star_hz']:.4g} Hz")
    if data.get("preset_bandwidth_hz"):
        ax.axvline(data["preset_bandwidth_hz"], color="tab:blue", lw=1, ls="--",
                   label=f"preset {data['preset_bandwidth_hz']:g} Hz")
    ax.set_xscale("log")
    ax.set_xlabel("noise bandwidth (Hz)")
    ax.set_ylabel("max common rate of ST (bit/s/Hz)")
    ax.set_title(f"ST on its straight line (N = {data['N']})")
    ax.legend(fontsize=7)
    labels = [e["label"] for e in data["readings"]]
    for i, e in enumerate(data["readings"]):
        lo, hi = e["b35_bracket_hz"][1], e["b30_bracket_hz"][0]
        ax_w.plot([lo, hi], [i, i], lw=6, ls="-", marker="", color="tab:green",
                  solid_capstyle="butt")
    if data.get("preset_bandwidth_hz"):
        ax_w.axvline(data["preset_bandwidth_hz"], color="tab:blue", lw=1, ls="--")
    ax_w.axvline(data["b_star_hz"], color="tab:red", lw=1)
    ax_w.set_yticks(range(len(labels)))
    ax_w.set_yticklabels(labels, fontsize=7)
    ax_w.invert_yaxis()
    ax_w.set_xscale("log")
    ax_w.set_xlabel("noise bandwidth (Hz)")
    ax_w.set_title("infeasible at 3.5, feasible at 3.0")
    lo, hi = data["b_star_bracket_hz"]
    caption = (f"Left: largest common rate R_min that ST (straight line at D/T', K = "
               f"{data['K']}, T = {data['T_s']:g} s, N = {data['N']}) meets, against the noise "
               f"bandwidth (subproblem 1 on the fixed trajectory, bisection); B* = {hi:.5g} Hz "
               f"(bracket {lo:.5g}-{hi:.5g} Hz) is where R_min = "
               f"{data['rmin_infeasible_bps_hz']:g} becomes provably infeasible. Right: for "
               f"each reading of the paper, the bandwidths at which ST is infeasible at "
               f"{data['rmin_infeasible_bps_hz']:g} and feasible at "
               f"{data['rmin_feasible_bps_hz']:g}")
    if data.get("preset_bandwidth_hz"):
        caption += f"; dashed: the preset {PRESET} ({data['preset_bandwidth_hz']:g} Hz)"
    return _common.save_figure(fig, out / "calibration.png", caption + ".")


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv,
                            selectable=False)


if __name__ == "__main__":
    raise SystemExit(main())
