"""The ``irs-casadi`` console script: ``irs-casadi {solve,verify,train,sweep,frontier} [options]``.

Each subcommand is the ``main(argv)`` of the module of the same name, with the same
options, output and exit status as its ``python -m irs_casadi.<name>`` form (which
stays the documented way to run them from a checkout):

- ``irs-casadi solve``  = ``python -m irs_casadi.solve``  (solve, certify, save)
- ``irs-casadi verify`` = ``python -m irs_casadi.verify`` (certify a saved result)
- ``irs-casadi train``  = ``python -m irs_casadi.train``  (needs the ``train`` extra)
- ``irs-casadi sweep``  = ``python -m irs_casadi.sweep``  (cached sweeps from a TOML spec)
- ``irs-casadi frontier`` = ``python -m irs_casadi.frontier`` (the feasibility bracket)

``irs-casadi SUBCOMMAND --help`` shows the options of a subcommand. A subcommand's
module is imported only when it runs, so ``irs-casadi --help`` is instant.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from irs_casadi import __version__
from irs_casadi.common import ExitStatus, closed_stdout

PROG = "irs-casadi"

#: subcommand -> (module whose ``main(argv) -> int`` runs it, one-line description)
COMMANDS: dict[str, tuple[str, str]] = {
    "solve": ("irs_casadi.solve", "solve a scheme on a scenario, certify and save it"),
    "verify": ("irs_casadi.verify", "certify a saved result.json"),
    "train": ("irs_casadi.train", "train or check a gain surrogate (needs the train extra)"),
    "sweep": ("irs_casadi.sweep", "run a cached sweep from a TOML spec"),
    "frontier": ("irs_casadi.frontier", "feasibility bracket of the rate targets"),
}


def usage() -> str:
    """The top-level help text."""
    width = max(len(c) for c in COMMANDS)
    lines = [f"usage: {PROG} [-h] [--version] {{{','.join(COMMANDS)}}} ...", "",
             "IRS-assisted UAV-NOMA resource allocation and 3D trajectory design "
             "(CasADi/IPOPT).", "", "subcommands:"]
    lines += [f"  {name:<{width}}  {desc}" for name, (_, desc) in COMMANDS.items()]
    lines += ["", f"'{PROG} SUBCOMMAND --help' shows the options of a subcommand (the same "
              "as 'python -m irs_casadi.SUBCOMMAND')."]
    return "\n".join(lines)


@closed_stdout.tolerates_closed_stdout
def main(argv: Sequence[str] | None = None) -> int:
    """Run the console script; returns the subcommand's exit status.

    Parameters
    ----------
    argv : arguments after the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int : the subcommand's exit status; 2 for a missing or unknown subcommand.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print(usage(), file=sys.stderr)
        print(f"{PROG}: error: a subcommand is required", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    head, rest = args[0], args[1:]
    if head in ("-h", "--help"):
        print(usage())
        return ExitStatus.OK
    if head == "--version":
        print(f"{PROG} {__version__}")
        return ExitStatus.OK
    if head not in COMMANDS:
        print(f"{PROG}: error: unknown subcommand {head!r} (choose from "
              f"{', '.join(COMMANDS)})", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    try:
        module = importlib.import_module(COMMANDS[head][0])
    except ModuleNotFoundError as exc:   # e.g. train without torch
        if exc.name is None or exc.name.split(".")[0] != "torch":
            raise
        print(f"{PROG} {head}: error: needs torch, which the base install does not "
              "include: pip install 'irs-casadi[train]'", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    try:
        status = module.main(rest)
    except SystemExit as exc:   # argparse's --help and usage errors
        status = exc.code
    if status is None:
        return ExitStatus.OK
    if isinstance(status, int):
        return status
    print(status, file=sys.stderr)   # SystemExit("message")
    return ExitStatus.RUN_FAILED


if __name__ == "__main__":
    sys.exit(main())
