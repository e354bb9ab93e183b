"""Side-by-side key numbers of every paper claim in both regimes (issue 11 item 4).

``python -m studies.report [--results DIR] [--quick] [--out FILE]`` reads the committed
data of every figure study, ``studies/results/<name>/data.json`` (Table II, preset
``paper``) and ``studies/results/<name>-calibrated/data.json`` (preset
``paper_calibrated``), and prints Markdown tables with the numbers each claim of the
paper is judged on, the two regimes side by side. It solves nothing: every number is
read (or, for trajectory statistics, computed) from the stored data, so the tables of
``docs/reproduction.md`` can be regenerated and checked against the data.

The verdicts themselves are written in ``docs/reproduction.md``; where a claim is a crisp
test of the data (a status, an order, a sign), the table states whether it holds in each
regime.

Units: powers in W (``_w``) unless a column says mW; speeds in m/s; lengths in m.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi.common import ArgumentParser
from irs_casadi.common.storage import atomic_write, check_output_folder, check_replaceable
from irs_casadi.system import flight
from irs_casadi.system.scenario import Scenario
from studies import rerun

RESULTS_DIR = rerun.RESULTS_DIR
#: regime label -> folder suffix (``studies.rerun.REGIMES`` under readable names)
REGIMES: dict[str, str] = {"Table II": rerun.REGIMES["paper"],
                           "calibrated": rerun.REGIMES["paper_calibrated"]}
SCHEMES = ("ps", "oma", "ni", "cfa", "pcsi", "st")


# ----------------------------------------------------------------------------- reading


def load(results: Path, name: str, suffix: str, quick: bool) -> dict[str, Any] | None:
    """A study's data.json in one regime, or None when it is missing."""
    path = results / f"{name}{suffix}{'-quick' if quick else ''}" / "data.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def runs_of(data: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The run summaries of a study (``studies.rerun.run_summaries``; none when the data
    are missing)."""
    return rerun.run_summaries(data) if data else []


def solved(run: dict[str, Any] | None) -> bool:
    """True when the run solved and its total power is a number."""
    return bool(run) and run.get("status") == "solved" and run.get("total_w") is not None


def find(runs: Sequence[dict[str, Any]], **tags: Any) -> dict[str, Any] | None:
    """The first run whose fields or tags match ``tags`` (floats compared to 1e-9)."""
    def match(r: dict[str, Any]) -> bool:
        for k, v in tags.items():
            have = r.get(k, (r.get("tags") or {}).get(k))
            if isinstance(v, float) and isinstance(have, (int, float)):
                if not math.isclose(float(have), v, rel_tol=1e-9, abs_tol=1e-9):
                    return False
            elif have != v:
                return False
        return True
    return next((r for r in runs if match(r)), None)


# ------------------------------------------------------------------------- statistics


def trajectory_stats(run: dict[str, Any]) -> dict[str, float] | None:
    """Horizontal speed (mean and max over slots, m/s), horizontal path (m) and the
    altitude min / median / max (m) of a run with stored arrays."""
    arrays = run.get("arrays") or {}
    if "trajectory_m" not in arrays:
        return None
    scen = Scenario.from_dict(arrays["scenario"])
    q = np.asarray(arrays["trajectory_m"], dtype=float)                     # (N, 3) m
    v_mps = np.linalg.norm(flight.segment_velocities_mps(scen, q)[:, :2], axis=1)  # (N - 1,)
    return {"v_mean_mps": float(v_mps.mean()), "v_max_mps": float(v_mps.max()),
            "path_m": float(v_mps.sum() * scen.tau_s),
            "z_min_m": float(q[:, 2].min()), "z_med_m": float(np.median(q[:, 2])),
            "z_max_m": float(q[:, 2].max())}


def noma_stats(run: dict[str, Any]) -> dict[str, Any] | None:
    """NOMA slots, the most used pair, and how often the non-SIC user gets more power
    than the SIC user (of a run with stored schedule and powers)."""
    arrays = run.get("arrays") or {}
    if "schedule" not in arrays or "power_w" not in arrays:
        return None
    sched = np.asarray(arrays["schedule"], dtype=int)              # (N, 2)
    power_w = np.asarray(arrays["power_w"], dtype=float)           # (N, K) W
    noma = (sched[:, 0] >= 0) & (sched[:, 0] != sched[:, 1])
    idx = np.flatnonzero(noma)
    if idx.size == 0:
        return {"noma_slots": 0, "slots": len(sched), "weak_more": float("nan"),
                "top_pair": None}
    p_sic = power_w[idx, sched[idx, 0]]
    p_nsic = power_w[idx, sched[idx, 1]]
    pairs, counts = np.unique(np.sort(sched[idx], axis=1), axis=0, return_counts=True)
    top = pairs[int(np.argmax(counts))]
    return {"noma_slots": int(idx.size), "slots": len(sched),
            "weak_more": float(np.mean(p_nsic > p_sic)),
            "top_pair": (int(top[0]), int(top[1]), int(counts.max()))}


# ------------------------------------------------------------------------- formatting


def fmt(v: Any, spec: str = ".4f") -> str:
    """A number, or "-" when missing."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def power_cell(run: dict[str, Any] | None, comm_mw: bool = False) -> str:
    """``total`` (W), or ``total / comm`` with comm in mW, or the run's status."""
    if run is None:
        return "-"
    if not solved(run):
        return str(run.get("status", "?")).replace("_", " ")
    cell = fmt(run["total_w"])
    if comm_mw:
        cell += f" / {1e3 * run['comm_w']:.4g}"
    if run.get("certified") is False:
        cell += " (not certified)"
    return cell


def table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def holds(flag: bool | None) -> str:
    """"holds" / "does not hold" / "-" (no data)."""
    return "-" if flag is None else ("holds" if flag else "does not hold")


# --------------------------------------------------------------------------- sections


Loader = Callable[[str, str], dict[str, Any] | None]


def section_convergence(get: Loader) -> str:
    """Outer iterations and final total per setup (Figs. convergence, converge_diff_k)."""
    labels: list[str] = []
    by: dict[str, dict[str, dict[str, Any]]] = {}
    for reg, suf in REGIMES.items():
        for r in runs_of(get("convergence", suf)):
            lab = r.get("label") or (r.get("tags") or {}).get("label")
            labels += [lab] if lab not in labels else []
            by.setdefault(lab, {})[reg] = r
    rows = []
    for lab in labels:
        row = [lab]
        for reg in REGIMES:
            r = by[lab].get(reg)
            row += [fmt(r.get("iterations"), "d") if solved(r) else "-", power_cell(r)]
        rows.append(row)
    head = ["setup"] + [f"{h} ({reg})" for reg in REGIMES for h in ("iterations", "total W")]
    return "## Convergence (Figs. convergence, converge_diff_k)\n\n" + table(head, rows)


def section_trajectories(get: Loader) -> str:
    """Per T and scheme: total / comm power, speeds, path, altitude."""
    rows = []
    facts: dict[str, dict[str, Any]] = {reg: {} for reg in REGIMES}
    for reg, suf in REGIMES.items():
        for r in runs_of(get("trajectories", suf)):
            t_s = (r.get("tags") or {}).get("T_s")
            st = trajectory_stats(r) if solved(r) else None
            facts[reg][(t_s, r["scheme"])] = st
            rows.append([reg, fmt(t_s, "g"), r["scheme"].upper(), power_cell(r, comm_mw=True),
                         *(fmt(st[k], f) if st else "-" for k, f in
                           (("v_mean_mps", ".2f"), ("v_max_mps", ".2f"), ("path_m", ".0f"),
                            ("z_min_m", ".0f"), ("z_med_m", ".0f"), ("z_max_m", ".0f")))])
    head = ["regime", "T (s)", "scheme", "total W / comm mW", "mean v (m/s)", "max v (m/s)",
            "path (m)", "z min (m)", "z median (m)", "z max (m)"]
    checks = []
    for reg in REGIMES:
        f = facts[reg]
        ps, oma = f.get((50.0, "ps")), f.get((50.0, "oma"))
        ni = f.get((50.0, "ni"))
        checks.append([reg,
                       holds(None if not (ps and oma) else ps["z_med_m"] > oma["z_med_m"]),
                       fmt(ni["v_max_mps"], ".1f") if ni else "-",
                       fmt(ni["path_m"], ".0f") if ni else "-"])
    return ("## Trajectories (Figs. vertical_view_trajectory, height, 3D_view)\n\n"
            + table(head, rows) + "\n\n"
            + table(["regime", "NOMA (PS) median altitude above OMA's, T = 50 s",
                     "NI max speed, T = 50 s (m/s)", "NI path, T = 50 s (m)"], checks))


def section_comm_power_rate(get: Loader) -> str:
    """NOMA usage, power to the weak user, OMA vs PS comm power (T = 100 s)."""
    rows = []
    for reg, suf in REGIMES.items():
        rs = runs_of(get("comm_power_rate", suf))
        ps, oma = find(rs, scheme="ps"), find(rs, scheme="oma")
        ns = noma_stats(ps) if solved(ps) else None
        ratio = (oma["comm_w"] / ps["comm_w"] - 1) if solved(ps) and solved(oma) else None
        rows.append([reg, power_cell(ps, True), power_cell(oma, True),
                     fmt(None if ratio is None else 100 * ratio, "+.0f"),
                     f"{ns['noma_slots']} / {ns['slots']}" if ns else "-",
                     (f"GU {ns['top_pair'][0]} + GU {ns['top_pair'][1]} "
                      f"({ns['top_pair'][2]} slots)") if ns and ns["top_pair"] else "-",
                     fmt(None if not ns else 100 * ns["weak_more"], ".0f")])
    head = ["regime", "PS total W / comm mW", "OMA total W / comm mW", "OMA comm vs PS (%)",
            "NOMA slots (PS)", "most used pair (0-based)",
            "non-SIC user more power (% of NOMA slots)"]
    return "## Communication power and rate (Fig. comm_power_rate, T = 100 s)\n\n" + table(
        head, rows)


def section_outage(get: Loader) -> str:
    """Pooled Monte-Carlo outage per GU against eps."""
    rows = []
    for reg, suf in REGIMES.items():
        for r in runs_of(get("outage", suf)):
            pooled = r.get("pooled")
            rows.append([reg, r["scheme"].upper(), fmt(r.get("eps"), "g"),
                         ", ".join(fmt(p) for p in pooled) if pooled else str(r.get("status")),
                         fmt(r.get("threshold_pooled"))
                         if not isinstance(r.get("threshold_pooled"), list)
                         else ", ".join(fmt(t) for t in r["threshold_pooled"])])
    return "## Outage (Fig. outage, T = 100 s)\n\n" + table(
        ["regime", "scheme", "eps", "pooled outage per GU", "pass threshold"], rows)


def _sweep(get: Loader, name: str, groups: Sequence[str], x_label: str,
           comm_mw: bool = True) -> tuple[str, dict[str, list[dict[str, Any]]]]:
    """A power-vs-x table: one row per x, columns group x regime."""
    data = {reg: runs_of(get(name, suf)) for reg, suf in REGIMES.items()}
    xs = sorted({float(r["x"]) for rs in data.values() for r in rs})
    head = [x_label] + [f"{g} ({reg})" for reg in REGIMES for g in groups]
    rows = []
    for x in xs:
        row = [fmt(x, "g")]
        for reg in REGIMES:
            for g in groups:
                row.append(power_cell(find(data[reg], x=x, group=g), comm_mw))
        rows.append(row)
    return table(head, rows), data


def _order_holds(data: Sequence[dict[str, Any]], low: str, high: str,
                 key: str = "total_w") -> tuple[int, int]:
    """(x values where ``low``'s ``key`` is below ``high``'s, x values with both solved)."""
    xs = sorted({float(r["x"]) for r in data})
    n_ok = n = 0
    for x in xs:
        a, b = find(data, x=x, group=low), find(data, x=x, group=high)
        if solved(a) and solved(b):
            n += 1
            n_ok += a[key] < b[key]
    return n_ok, n


def section_rmin(get: Loader) -> str:
    """Total / comm power against R_min; ST's feasibility; scheme orders."""
    groups = ("PS", "OMA", "NI", "CFA", "PCSI", "ST")
    tab, data = _sweep(get, "rmin", groups, "R_min (bit/s/Hz)")
    checks = []
    for reg in REGIMES:
        rs = data[reg]
        st30, st35 = find(rs, x=3.0, group="ST"), find(rs, x=3.5, group="ST")
        st_claim = None if not (st30 and st35) else (
            solved(st30) and all(find(rs, x=x, group="ST") is None
                                 or find(rs, x=x, group="ST")["status"] == "infeasible"
                                 for x in sorted({float(r["x"]) for r in rs}) if x >= 3.5))
        row = [reg, holds(st_claim)]
        for low, high, key in (("PS", "OMA", "comm_w"), ("PS", "OMA", "total_w"),
                               ("PS", "NI", "total_w"), ("PS", "CFA", "total_w"),
                               ("PCSI", "PS", "total_w")):
            ok, n = _order_holds(rs, low, high, key)
            row.append(f"{ok} of {n}")
        checks.append(row)
    head = ["regime", "ST infeasible for R_min >= 3.5, feasible at 3.0",
            "PS comm < OMA comm", "PS total < OMA", "PS total < NI", "PS total < CFA",
            "PCSI total < PS"]
    growth = []
    for reg in REGIMES:
        rs = data[reg]
        row = [reg]
        for g in groups:
            ok = sorted((float(r["x"]), r["total_w"]) for r in rs
                        if r.get("group") == g and solved(r))
            at = dict(ok)
            rise = (at[3.0] - at[0.5]) if 3.0 in at and 0.5 in at else None
            row.append(f"{fmt(rise, '.3f')} (max {fmt(ok[-1][0], 'g')})" if ok else "none")
        growth.append(row)
    return ("## Power against R_min (Fig. R_min; cells: total W / comm mW)\n\n" + tab
            + "\n\n" + table(head, checks) + "\n\n"
            + table(["regime", *(f"{g}: rise 0.5 -> 3 (W), largest R_min solved"
                                 for g in groups)], growth))


def section_users(get: Loader) -> str:
    """Total power against K for both durations; orders per K."""
    out = ["## Power against the number of users (Fig. number_of_user; cells: total W)"]
    for t_s in ("50", "100"):
        groups = [f"{s.upper()}, T={t_s} s, M=100" for s in SCHEMES]
        tab, data = _sweep(get, "number_of_users", groups, "K", comm_mw=False)
        tab = tab.replace(f", T={t_s} s, M=100", "")
        out.append(f"T = {t_s} s:\n\n{tab}")
        checks = []
        for reg in REGIMES:
            rs = data[reg]
            ps = [find(rs, x=float(k), group=groups[0]) for k in range(1, 11)]
            tot = [r["total_w"] if solved(r) else None for r in ps]
            last = max((k for k, v in enumerate(tot, 1) if v is not None), default=None)
            grows = None if last is None else all(
                b >= a - 1e-3 for a, b in itertools.pairwise(tot[:last])
                if a is not None and b is not None)
            row = [reg, f"K = 1..{last}" if last else "none", holds(grows)]
            for other in ("OMA", "NI", "CFA"):
                ok, n = _order_holds(rs, groups[0], groups[SCHEMES.index(other.lower())])
                row.append(f"{ok} of {n}")
            ok, n = _order_holds(rs, groups[SCHEMES.index("pcsi")], groups[0])
            row.append(f"{ok} of {n}")
            checks.append(row)
        out.append(table(["regime", "PS solved", "PS power grows with K", "PS < OMA",
                          "PS < NI", "PS < CFA", "PCSI < PS"], checks))
    return "\n\n".join(out)


def section_sensitivity(get: Loader) -> str:
    """Every sensitivity sweep, PS / OMA / NI, both regimes."""
    out = ["## Sensitivity (not in the paper; cells: total W / comm mW)"]
    for param, label in (("duration", "T (s)"), ("alpha_rg", "alpha_RG"),
                         ("irs_size", "M_R"), ("eps", "eps"), ("bandwidth", "B (Hz)")):
        tab, data = _sweep(get, f"sensitivity-{param}", ("PS", "OMA", "NI"), label)
        checks = []
        for reg in REGIMES:
            ok, n = _order_holds(data[reg], "PS", "NI", "comm_w")
            gaps = []
            for x in sorted({float(r["x"]) for r in data[reg]}):
                a, b = find(data[reg], x=x, group="PS"), find(data[reg], x=x, group="NI")
                if solved(a) and solved(b) and b["comm_w"] > 0:
                    gaps.append(f"{fmt(x, 'g')}: {100 * (a['comm_w'] / b['comm_w'] - 1):+.1f}")
            checks.append([reg, f"{ok} of {n}", "; ".join(gaps) or "-"])
        out.append(f"`--param {param}`:\n\n{tab}\n\n"
                   + table(["regime", "PS comm < NI comm", "PS comm vs NI (%) per x"], checks))
    return "\n\n".join(out)


def section_surrogate(get: Loader) -> str:
    """Surrogate errors on the comparison cuts (one network; the regimes differ in noise
    only, which the gain does not see)."""
    rows = []
    for reg, suf in REGIMES.items():
        d = get("surrogate_comparison", suf)
        if not d:
            continue
        for role, cuts in (d.get("summary") or {}).items():
            rows.append([reg, role, fmt(max(c["max_rel_err_gain"] for c in cuts.values()), ".3f"),
                         fmt(max(c["nmse_inv_gain"] for c in cuts.values()), ".2e")])
    return "## Surrogate against the exact gain (Figs. comparisons)\n\n" + table(
        ["regime", "role", "largest relative gain error over the cuts",
         "largest NMSE of 1/gain over the cuts"], rows)


def provenance_line(get: Loader, names: Sequence[str]) -> str:
    """The commits and presets the data were computed with."""
    seen: dict[tuple[str, str], list[str]] = {}
    for name in names:
        for suf in REGIMES.values():
            d = get(name, suf)
            if d is None:
                continue
            c = d.get("commit") or {}
            sha = (c.get("sha") or "unknown")[:12] + (" (dirty)" if c.get("dirty") else "")
            seen.setdefault((sha, d.get("preset") or "paper"), []).append(f"{name}{suf}")
    return "Data: " + "; ".join(f"commit {sha}, preset {preset}: {len(v)} study folders"
                                for (sha, preset), v in seen.items())


TITLE = ("# Side-by-side tables of the paper's claims\n\n"
         "Generated by `python -m studies.report --out docs/reproduction-tables.md` from the "
         "committed study data (Table II: `studies/results/<name>/`, calibrated: "
         "`studies/results/<name>-calibrated/`); do not edit by hand. The verdicts are in "
         "`docs/reproduction.md`.")
STUDY_NAMES = ("convergence", "trajectories", "comm_power_rate", "outage", "rmin",
               "number_of_users", "surrogate_comparison",
               *(f"sensitivity-{p}" for p in ("duration", "alpha_rg", "irs_size", "eps",
                                                "bandwidth")))


def report(results: Path = RESULTS_DIR, quick: bool = False) -> str:
    """The whole report as Markdown."""
    cache: dict[tuple[str, str], dict[str, Any] | None] = {}

    def get(name: str, suffix: str) -> dict[str, Any] | None:
        if (name, suffix) not in cache:
            cache[name, suffix] = load(results, name, suffix, quick)
        return cache[name, suffix]

    parts = [TITLE, provenance_line(get, STUDY_NAMES), section_convergence(get),
             section_trajectories(get), section_comm_power_rate(get), section_outage(get),
             section_rmin(get), section_users(get), section_sensitivity(get),
             section_surrogate(get)]
    return "\n\n".join(parts) + "\n"


def check_report_path(out: Path) -> None:
    """ValueError naming ``--out`` unless ``out`` can take the report: a new file in a
    folder this process can write, or an earlier report (a file that starts with the
    report's title), which is replaced; never another file, nor a folder."""
    title = TITLE.splitlines()[0]

    def is_report(path: Path) -> bool:
        with path.open(encoding="utf-8") as f:
            return f.read(len(title)) == title

    check_replaceable(out, "--out", is_report, "a report of this command")
    if not out.exists():
        check_output_folder(out.parent, "--out", "the report")


def main(argv: Sequence[str] | None = None) -> int:
    """CLI."""
    p = ArgumentParser(prog="python -m studies.report",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--results", type=Path, default=RESULTS_DIR,
                   help="folder of the study folders (default studies/results)")
    p.add_argument("--quick", action="store_true", help="read the -quick folders")
    p.add_argument("--out", type=Path, default=None, help="write here instead of stdout")
    args = p.parse_args(argv)
    if not args.results.is_dir():
        print(f"error: --results: no such folder {args.results}", file=sys.stderr)
        return 2
    try:
        if args.out is not None:
            check_report_path(args.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = report(args.results, args.quick)
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
