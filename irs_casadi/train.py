"""The command line that trains (or checks) the outage-guaranteed gain surrogates.

Usage::

    python -m irs_casadi.train --role sic [--samples 200000] [--epochs 150] [--seed 0]
        [--hidden 200,100] [--out models] [--no-irs] [--config FILE.toml] [KEY=VALUE ...]
    python -m irs_casadi.train --role all ...        # every role the scenario needs
    python -m irs_casadi.train --check models/<hash>/sic.npz [--samples N] [--seed S]

The training itself (data, the PyTorch fit, the artefact) is ``surrogate.training``;
importing this module imports torch (``irs-casadi train`` says which extra is missing).
Exit statuses: ``ExitStatus.OK``; ``RUN_FAILED`` when ``--check`` finds a model outside
its claims; ``BAD_INPUT`` (one line on stderr).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from irs_casadi.common import ArgumentParser, ExitStatus, closed_stdout
from irs_casadi.common import vocabulary as vocab
from irs_casadi.surrogate import (
    DTYPES,
    NETWORK_ROLES,
    TrainSettings,
    check,
    load,
    output_path,
    roles_to_train,
    train_role,
    unfit_reason,
)
from irs_casadi.system import Scenario


def _parser() -> argparse.ArgumentParser:
    d = TrainSettings()
    p = ArgumentParser(prog="python -m irs_casadi.train",
                                description="Train (or --check) outage-guaranteed gain surrogates.")
    p.add_argument("--role", default=vocab.ROLE_SIC, help="sic | nsic | oma | all (default sic)")
    p.add_argument("--samples", type=int, default=None,
                   help=f"labelled samples (default {d.samples}; with --check 100000)")
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--nmse-weight", type=float, default=d.nmse_weight)
    p.add_argument("--patience", type=int, default=d.patience)
    p.add_argument("--dtype", default=d.dtype, choices=DTYPES)
    p.add_argument("--seed", type=int, default=None, help="default 0 (training)")
    p.add_argument("--hidden", default=",".join(map(str, d.hidden)),
                   help="ReLU widths, comma separated (default 200,100)")
    p.add_argument("--out", default=None,
                   help="models root or an explicit .npz path (default: $IRS_CASADI_MODELS, "
                        "else the user folder, e.g. ~/.local/share/irs-casadi/models; never "
                        "inside the installed package)")
    p.add_argument("--no-irs", action="store_true", help="the scenario without the IRS")
    p.add_argument("--config", default=None, help="scenario TOML file")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--check", default=None, metavar="MODEL.npz",
                   help="re-measure a trained model on fresh samples")
    p.add_argument("overrides", nargs="*", help="scenario overrides KEY=VALUE")
    return p


@closed_stdout.tolerates_closed_stdout
def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status (``ExitStatus``: OK, RUN_FAILED when a
    checked model misses its claims, BAD_INPUT)."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    try:
        args = parser.parse_args(args_list)
    except SystemExit as exc:  # argparse already printed a one-line usage error
        return ExitStatus.OK if exc.code == 0 else ExitStatus.BAD_INPUT
    try:
        if args.samples is not None and args.samples < 10:   # 0 is not "the default"
            raise ValueError(f"--samples: must be >= 10, got {args.samples}")
        if args.seed is not None and args.seed < 0:
            raise ValueError(f"--seed: must be >= 0, got {args.seed}")
        if args.check:
            ok = check(args.check, samples=100_000 if args.samples is None else args.samples,
                       seed=args.seed)
            return ExitStatus.OK if ok else ExitStatus.RUN_FAILED
        scenario = Scenario.from_toml(args.config) if args.config else Scenario()
        if args.no_irs:
            scenario = scenario.replace(use_irs=False)
        if args.overrides:
            scenario = scenario.with_overrides(args.overrides)
        try:
            hidden = tuple(int(h) for h in args.hidden.split(","))
        except ValueError:
            raise ValueError(
                f"hidden: expected comma-separated integers, got {args.hidden!r}") from None
        samples = TrainSettings().samples if args.samples is None else args.samples
        settings = TrainSettings(hidden=hidden, samples=samples,
                                 epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                                 nmse_weight=args.nmse_weight, patience=args.patience,
                                 seed=0 if args.seed is None else args.seed, dtype=args.dtype)
        roles = roles_to_train(scenario) if args.role == "all" else (args.role,)
        for r in roles:
            if r not in NETWORK_ROLES:
                raise ValueError(f"role: must be one of {(*NETWORK_ROLES, 'all')}, got {r!r}")
        if len(roles) > 1 and args.out and str(args.out).endswith(".npz"):
            raise ValueError("out: an explicit .npz path takes a single role, not --role all")
        for r in roles:       # every destination is checked before any training
            output_path(scenario, r, args.out)
        command = "python -m irs_casadi.train " + shlex.join(args_list)
        for r in roles:
            npz, meta = train_role(scenario, r, settings, out=args.out,
                                   progress=not args.quiet, command=command)
            print(f"{npz}: role {r} serves {','.join(meta['serves'])} test NMSE "
                  f"{meta['test_nmse']:.3e} max rel err {meta['max_rel_err']:.3f} "
                  f"train {meta['training_wall_s']:.1f}s")
            _warn_if_refused(npz)
    except ValueError as exc:
        msg = str(exc).splitlines()[0]
        print(f"error: {'--' + msg if msg.startswith('out:') else msg}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    return ExitStatus.OK


def _warn_if_refused(npz: Path) -> None:
    """Say so when the solver would refuse the model just written (``unfit_reason``)."""
    why = unfit_reason(load(npz))
    if why:
        print(f"warning: {npz}: the solver will refuse this model: {why}")


if __name__ == "__main__":
    sys.exit(main())
