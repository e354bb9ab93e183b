"""Where communication binds (issue 9): the CLI on the binding cases, with times.

Runs ``python -m irs_casadi.solve`` for each case and column and prints one table row
per case: the certified total power (W), the exit status and the wall time of the
default command, of ``--gain exact``, of the straight-line start (``--init straight``)
and of three starts in parallel (``--starts 3``: paper, straight, paper@200), plus the
default scenario as a guard (121.567 W).

    python benchmarks/bench_binding.py                       # every case, default column
    python benchmarks/bench_binding.py --columns default exact --cases oma1k ps1k

Machine and numbers: docs/performance.md ("Where communication binds").
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _cli import parser, positive_int

USERS7 = "[[300,150,0],[50,400,0],[100,450,0],[200,100,0],[150,350,0],[400,400,0],[100,250,0]]"

#: name -> (CLI arguments, target (W) of issue 9 or None)
CASES: dict[str, tuple[list[str], float | None]] = {
    "oma1k": (["--scheme", "oma", "bandwidth_hz=1000"], 132.9),
    "ps1k": (["bandwidth_hz=1000"], 131.6),
    "oma7": (["--scheme", "oma", f"users_m={USERS7}"], 134.6),
    "n60": (["N=60", "T_s=200", "rmin_bps_hz=7"], None),
    "default": ([], None),
}
COLUMNS: dict[str, list[str]] = {
    "default": [],
    "exact": ["--gain", "exact"],
    "straight": ["--init", "straight"],
    "multistart": ["--starts", "3"],
}


def run_case(args: list[str], realizations: int) -> tuple[int, float | None, float]:
    """(exit status, certified total W or None, wall time s) of one CLI run."""
    with tempfile.TemporaryDirectory(prefix="bench-binding-") as out:
        cmd = [sys.executable, "-m", "irs_casadi.solve", "--quiet", "--no-plot",
               "--realizations", str(realizations), "--out", out, *args]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True,
                              env={**os.environ, "OMP_NUM_THREADS": "1"}, check=False)
        wall = time.perf_counter() - t0
        total = None
        res = Path(out) / "result.json"
        if proc.returncode == 0 and res.exists():
            total = float(json.loads(res.read_text())["objective"]["total_w"])
        elif proc.returncode not in (0, 3):
            sys.stderr.write(proc.stderr[-500:])
        return proc.returncode, total, wall


def main(argv: list[str] | None = None) -> int:
    """Print the table; exit status 0."""
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    p.add_argument("--columns", nargs="+", default=["default"], choices=list(COLUMNS))
    p.add_argument("--realizations", type=positive_int, default=1000,
                   help="Monte-Carlo realizations of the certificate (as the CLI default)")
    a = p.parse_args(argv)
    head = "| case | target (W) | " + " | ".join(
        f"{c}: W / exit / s" for c in a.columns) + " |"
    print(head)
    print("|" + "---|" * (2 + len(a.columns)))
    for name in a.cases:
        args, target = CASES[name]
        cells = []
        for col in a.columns:
            rc, total, wall = run_case([*COLUMNS[col], *args], a.realizations)
            w = f"{total:.3f}" if total is not None else "-"
            cells.append(f"{w} / {rc} / {wall:.1f}")
        tgt = f"<= {target}" if target is not None else ("121.567" if name == "default"
                                                         else "certified")
        print(f"| {name} | {tgt} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
