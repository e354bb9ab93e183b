"""Average total power against the minimum rate R_min = 0.5..5 bit/s/Hz (caption of Fig.
``R_min``): PS and the baselines; infeasible points (e.g. ST at high R_min) are
reported as such and not drawn.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from studies import _common

NAME = "rmin"


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Sweep R_min for every scheme."""
    if args.quick:
        xs, schemes, setup = [1.0, 3.0, 5.0], ("ps", "st"), {"N": 40}
    else:
        xs = [float(x) for x in np.arange(0.5, 5.01, 0.5)]
        schemes, setup = ("ps", "oma", "ni", "cfa", "pcsi", "st"), {"N": 500}
    data = _common.power_vs_x(args, "rmin_bps_hz", xs, lambda r: {"rmin_bps_hz": r},
                              schemes, [("", setup)])
    return {"study": NAME, "quick": bool(args.quick), **data}


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Power against R_min."""
    return _common.draw_power_vs_x(data, out, "rmin.png", "R_min (bit/s/Hz)")


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
