"""``python -m irs_casadi.frontier``: the feasibility bracket of a scenario (issue 20).

Prints where the scenario's R_min lies between the largest common scale of the rate
targets reached by a certified design and the smallest proved unreachable for every
trajectory (``workflows.feasibility_bracket``), e.g. "R_min = 2.5 bit/s/Hz lies between
2.43 (certified design) and 2.61 (proved unreachable for every trajectory)".

Exit status: 0 bracket computed (whatever it says); 2 bad input (before heavy work);
130 interrupted (Ctrl-C or SIGTERM; nothing written).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from irs_casadi import solve
from irs_casadi.common import (
    ArgumentParser,
    ExitStatus,
    atomic_write,
    check_replaceable,
    closed_stdout,
)
from irs_casadi.workflows import options

#: the flag of each argument of ``feasibility_bracket``: a bad value names the flag
FLAGS = {"time_budget_s": "--time-budget", "rel_tol": "--bracket-tol",
         "start_scale": "--start-scale", "realizations": "--realizations", "seed": "--seed",
         "scheme": "--scheme", "max_iter": "--max-iter", "gain": "--gain"}


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = ArgumentParser(prog="python -m irs_casadi.frontier",
                         description="Feasibility bracket: the largest common scale of the "
                                     "rate targets reached by a certified design and the "
                                     "smallest proved unreachable for every trajectory.")
    solve.add_scenario_arguments(p)
    p.add_argument("--time-budget", type=float, default=300.0,
                   help="wall-time budget of the whole bracket (s, default 300)")
    p.add_argument("--bracket-tol", type=float, default=0.01,
                   help="stop the bisection at this relative width (default 0.01)")
    p.add_argument("--start-scale", type=float, default=None,
                   help="a scale of R_min where a design was found: probed first")
    p.add_argument("--max-iter", type=int, default=options.DEFAULTS["max_iter"],
                   help="outer iterations of each probe")
    p.add_argument("--gain", default=options.DEFAULTS["gain"],
                   help="surrogate (default) | exact")
    p.add_argument("--realizations", type=int, default=options.DEFAULTS["realizations"],
                   help="Monte-Carlo realizations per slot of each probe's certificate")
    p.add_argument("--seed", type=int, default=options.DEFAULTS["seed"],
                   help="seed of the certificates")
    p.add_argument("--json", type=Path, default=None, metavar="OUT",
                   help="also write the bracket to this JSON file")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                   help="scenario overrides, e.g. N=40 bandwidth_hz=3e4 rmin_bps_hz=3")
    p.epilog = ("exit status: 0 bracket computed; 2 bad input (checked before solving); "
                "130 interrupted (Ctrl-C or SIGTERM; nothing written)")
    return p


def _is_bracket(path: Path) -> bool:
    """``path`` holds a bracket this command wrote (``--json``)."""
    doc = json.loads(path.read_text())
    return isinstance(doc, dict) and "certified_scale" in doc and "unreachable_scale" in doc


def check_json_path(path: Path) -> None:
    """ValueError naming ``--json`` when ``path`` cannot receive the bracket: a folder, a
    missing or unwritable folder, or an existing file that is not a bracket this command
    wrote (an earlier bracket is replaced, any other file is left alone)."""
    check_replaceable(path, "--json", _is_bracket, "a bracket of this command")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"--json: folder {parent} not found")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"--json: cannot write in {parent}")


def _flagged(exc: ValueError) -> ValueError:
    name, sep, rest = str(exc).partition(":")
    if sep and name in FLAGS:
        return ValueError(f"{FLAGS[name]}:{rest}")
    return exc


@closed_stdout.tolerates_closed_stdout
def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args = build_parser().parse_args(argv)
    from irs_casadi.common import interrupt

    return interrupt.run_interruptible(lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    from irs_casadi.workflows import feasibility_bracket, resources, schemes

    kwargs: dict[str, Any] = {
        "time_budget_s": args.time_budget, "rel_tol": args.bracket_tol,
        "start_scale": args.start_scale, "realizations": args.realizations,
        "seed": args.seed, "max_iter": args.max_iter, "gain": args.gain}
    try:
        scenario = solve._scenario(args)
        scheme = schemes.get_scheme(args.scheme)
        resources.check_size(scheme.scenario(scenario))
        if args.json is not None:
            check_json_path(args.json)
        bracket = feasibility_bracket(scenario, args.scheme, **kwargs)
    except ValueError as exc:
        print(f"error: {solve._one_line(_flagged(exc))}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    print(bracket.message())
    if bracket.proof:
        print(f"upper end: {bracket.proof}")
    if args.json is not None:
        doc = bracket.to_dict()
        doc = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
               for k, v in doc.items()}
        atomic_write(args.json, json.dumps(doc, indent=1, allow_nan=False))
        print(f"wrote {args.json}")
    return ExitStatus.OK


if __name__ == "__main__":
    sys.exit(main())
