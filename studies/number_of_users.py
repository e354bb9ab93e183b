"""Average total power against the number of users K = 1..10 (caption of Fig.
``number_of_users``): PS and the baselines, several IRS sizes and durations, R_min = 3.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from irs_casadi.system import paper_users_k
from studies import _common

NAME = "number_of_users"


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Sweep K over the paper's user list for every scheme and setup."""
    if args.quick:
        ks, schemes = [1, 2, 3], ("ps", "oma", "st")
        setups = [("T=50 s", {"N": 40})]
    else:
        ks, schemes = list(range(1, 11)), ("ps", "oma", "ni", "cfa", "pcsi", "st")
        setups = [("T=50 s, M=100", {"N": 500}),
                  ("T=100 s, M=100", {"T_s": 100.0, "N": 1000})]
    data = _common.power_vs_x(args, "K", ks,
                              lambda k: {"users_m": [list(u) for u in paper_users_k(k)]},
                              schemes, setups)
    return {"study": NAME, "quick": bool(args.quick), **data}


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """Power against K."""
    return _common.draw_power_vs_x(data, out, "number_of_users.png", "number of users K")


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv)


if __name__ == "__main__":
    raise SystemExit(main())
