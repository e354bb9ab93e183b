"""Sensitivity studies the paper does not have: average power of PS (and NI, OMA)
against one parameter: ``--param irs_size | eps | duration | bandwidth | alpha_rg``.

Parameters that change the outage-guaranteed gain itself (IRS size, eps, alpha_rg)
run on exact gains (the shipped surrogate is trained for Table II); the others use
the surrogate. Each run's gain source is in the data.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from studies import _common

NAME = "sensitivity"

PARAMS: dict[str, dict[str, Any]] = {
    "irs_size": {"label": "IRS elements M_R", "full": [(2, 5), (5, 5), (5, 10), (10, 10),
                                                       (10, 20), (20, 20)],
                 "quick": [(5, 5), (10, 10)],
                 "overrides": lambda v: {"irs_elements": list(v)}, "x": lambda v: v[0] * v[1]},
    "eps": {"label": "outage level eps", "full": [0.001, 0.005, 0.01, 0.05, 0.1],
            "quick": [0.01, 0.1],
            "overrides": lambda e: {"eps_sic": e, "eps_nsic": e, "eps_oma": e}},
    "duration": {"label": "duration T (s)", "full": [30.0, 50.0, 75.0, 100.0, 150.0],
                 "quick": [40.0, 80.0],
                 "overrides": lambda t: {"T_s": t}},
    # noise power grows with the bandwidth: at T = 50 s, R_min = 3 the peak power
    # (36 dBm) stops sufficing between 1e3 and 1e4 Hz (infeasible points are kept)
    "bandwidth": {"label": "noise bandwidth (Hz)",
                  "full": [1.0, 10.0, 1e2, 3e2, 1e3, 3e3, 1e4, 1e6],
                  "quick": [1.0, 1e2],
                  "overrides": lambda b: {"bandwidth_hz": b}},
    "alpha_rg": {"label": "IRS-GU path-loss exponent", "full": [2.0, 2.4, 2.8, 3.2, 3.6],
                 "quick": [2.0, 3.6],
                 "overrides": lambda a: {"alpha_rg": a}},
}


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--param", required=True, choices=sorted(PARAMS))


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Sweep the chosen parameter for PS, OMA and NI."""
    spec = PARAMS[args.param]
    values = spec["quick" if args.quick else "full"]
    schemes = ("ps", "ni") if args.quick else ("ps", "oma", "ni")

    def overrides(v: Any) -> dict[str, Any]:
        ov = dict(spec["overrides"](v))
        t_s = ov.get("T_s", 50.0)
        ov["N"] = 40 if args.quick else round(10 * t_s)   # tau = 0.1 s (Table II)
        return ov

    data = _common.power_vs_x(args, args.param, values, overrides, schemes)
    xfun = spec.get("x", lambda v: v)
    for row in data["rows"]:
        row["x"] = xfun(row["x"])
    data["notes"] = _common.power_vs_x_notes(data)   # in terms of the plotted x
    return {"study": NAME, "param": args.param, "label": spec["label"],
            "quick": bool(args.quick), **data}


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Power against the parameter."""
    return _common.draw_power_vs_x(data, out, f"sensitivity_{data['param']}.png", data["label"],
                                   log_x=data["param"] in ("bandwidth", "eps"))


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv, extra_args=_args)


if __name__ == "__main__":
    raise SystemExit(main())
