"""Human-readable summaries of a ``Result``: one line, a text block, an HTML table.

These back ``Result.__repr__``, ``Result.summary()`` and ``Result._repr_html_`` (the
notebook display). They read only the Result's fields (no solver, no Monte-Carlo):
objective, flight lower bound, solver status and stop reason, certificate verdict.
"""

from __future__ import annotations

import html
import math
from typing import TYPE_CHECKING, Any

from irs_casadi.common import vocabulary

if TYPE_CHECKING:
    from .result import Result


def _num(v: Any, fmt: str = ".6f") -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "-"
    return format(x, fmt) if math.isfinite(x) else "nan"


def certificate_verdict(result: Result) -> str:
    """"OK", "FAILED (names of the failed checks)" or "not certified"."""
    cert = result.certificate
    if not cert:
        return "not certified"
    if cert.get("ok"):
        return "OK"
    failed = [str(f) for f in cert.get("failed") or []]
    return "FAILED" + (f" ({', '.join(failed)})" if failed else "")


def outer_iterations(result: Result) -> int | None:
    """Largest outer ``iteration`` number in the history (0 = SP1 on the initial path)."""
    its = [h.get("iteration") for h in result.history if h.get("level", "outer") == "outer"]
    its = [i for i in its if isinstance(i, int) and not isinstance(i, bool)]
    return max(its) if its else None


def short_repr(result: Result) -> str:
    """One line: scheme, K, N, total power, solver status, certificate verdict."""
    status = result.solver.get("status", "?")
    verdict = certificate_verdict(result).split(" (")[0]
    return (f"Result(scheme={result.scheme!r}, K={result.K}, N={result.N}, "
            f"total_w={_num(result.objective.get('total_w'))}, status={status!r}, "
            f"certificate={verdict!r})")


def _rows(result: Result) -> list[tuple[str, str]]:
    scen = result.scenario
    obj = result.objective
    solver = result.solver
    rows = [("scheme", str(result.scheme)
             + (f": {result.settings['scheme_description']}"
                if result.settings.get("scheme_description") else "")),
            ("scenario", f"K = {result.K} users, N = {result.N} slots, "
                         f"T = {_num(scen.get('T_s'), 'g')} s"),
            ("total power", f"{_num(obj.get('total_w'))} W"),
            ("communication power", f"{_num(obj.get('comm_w'), '.6g')} W"),
            ("flight power", f"{_num(obj.get('fly_w'))} W")]
    if "lower_bound_fly_w" in solver:
        rows.append(("flight lower bound", f"{_num(solver['lower_bound_fly_w'], '.4f')} W"))
    stop = solver.get("stop_reason")
    status = str(solver.get("status", "?")) + (f"; stop: {stop}" if stop else "")
    its = outer_iterations(result)
    if its is not None:
        status += f"; {its} outer iterations"
    if solver.get("wall_time_s") is not None:
        status += f"; {_num(solver['wall_time_s'], '.1f')} s"
    rows.append(("solver", status))
    if solver.get("status") not in (None, vocabulary.SOLVED) and solver.get("message"):
        rows.append(("solver message", str(solver["message"])))
    for w in solver.get("warnings") or []:
        rows.append(("warning", str(w)))
    bracket = solver.get("feasibility_bracket")
    if isinstance(bracket, dict) and bracket.get("message"):
        rows.append(("feasibility bracket", str(bracket["message"])))
    cert = result.certificate
    verdict = certificate_verdict(result)
    if cert:
        checks = cert.get("checks") or []
        verdict += (f" ({len(checks)} checks, n_real = {cert.get('n_real')}, "
                    f"seed = {cert.get('seed')})")
    rows.append(("certificate", verdict))
    return rows


def summary_text(result: Result) -> str:
    """A few aligned ``name: value`` lines (see ``Result.summary``)."""
    rows = _rows(result)
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}} : {v}" for k, v in rows)


def summary_html(result: Result) -> str:
    """An HTML table of the same lines; the certificate verdict is coloured."""
    colour = {"OK": "#1a7f37", "FAILED": "#cf222e"}.get(
        certificate_verdict(result).split(" (")[0], "#6e7781")
    cells = []
    for k, v in _rows(result):
        style = f' style="color:{colour};font-weight:bold"' if k == "certificate" else ""
        cells.append(f"<tr><th style=\"text-align:left\">{html.escape(k)}</th>"
                     f"<td style=\"text-align:left\"{style}>{html.escape(v)}</td></tr>")
    return ("<table class=\"irs-casadi-result\">"
            f"<caption style=\"text-align:left\">{html.escape(short_repr(result))}</caption>"
            + "".join(cells) + "</table>")
