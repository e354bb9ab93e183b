"""``python -m irs_casadi.regression``: check (default) or rewrite the stored
regression references, or measure their spread.

The library (cases, comparison, tolerances, spread) is ``workflows.regression``.
Regenerate the references after an intended change with
``python -m irs_casadi.regression --write tests/reference`` (the default cases), and
check them with ``python -m irs_casadi.regression tests/reference``. Exit status: 0
every case matches; 1 some case drifted; 2 bad input (an unknown case, a reference that
cannot be read, a folder that is not one), checked before the first solve.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from irs_casadi.common import ArgumentParser, ExitStatus, atomic_write, closed_stdout
from irs_casadi.workflows import regression


@closed_stdout.tolerates_closed_stdout
def main(argv: list[str] | None = None) -> int:
    """Check (default) or rewrite (--write) the stored references; --spread measures
    the reproducibility of each case and --retolerance stores the tolerances it implies."""
    p = ArgumentParser(prog="python -m irs_casadi.regression")
    p.add_argument("folder", type=Path, nargs="?", default=Path("tests/reference"))
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="regenerate the references")
    mode.add_argument("--spread", action="store_true",
                      help="re-solve each case under small perturbations; print the spread")
    mode.add_argument("--retolerance", action="store_true",
                      help="as --spread, then store the implied tolerances (values kept)")
    p.add_argument("--case", action="append", help="only these cases")
    args = p.parse_args(argv)
    names = args.case or list(regression.CASES)
    unknown = [n for n in names if n not in regression.CASES]
    if unknown:
        print(f"error: case: unknown case {unknown[0]!r} (known: {', '.join(regression.CASES)})",
              file=sys.stderr)
        return ExitStatus.BAD_INPUT
    # every input is checked before the first solve: the references read, or the folder
    # they go to usable
    refs: dict[str, dict] = {}
    try:
        if args.write:
            if args.folder.exists() and not args.folder.is_dir():
                raise ValueError(f"folder: {args.folder} is not a folder")
            args.folder.mkdir(parents=True, exist_ok=True)
        else:
            refs = {n: regression.load_reference(args.folder / f"{n}.json") for n in names}
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    bad = 0
    for name in names:
        path = args.folder / f"{name}.json"
        if args.spread or args.retolerance:
            ref = refs[name]
            dev, lines = regression.spread(ref)
            tols = regression.measured_tolerances(ref, dev)
            print(name)
            print("\n".join(lines))
            for key, d in dev.items():
                txt = np.array2string(np.asarray(d), formatter={"float_kind": "{:.3g}".format})
                print(f"  {key:26s} spread {txt} -> {tols[key]}")
            if args.retolerance:
                for key, tol in tols.items():
                    entry = ref["entries"][key]
                    for k in ("rtol", "atol", "min", "max"):
                        entry.pop(k, None)
                    entry.update(tol)
                atomic_write(path, json.dumps(ref, indent=1) + "\n")
                print(f"  wrote tolerances to {path}")
            continue
        result = regression.solve_case(regression.CASES[name])
        if args.write:
            ref = regression.make_reference(name, regression.CASES[name], result)
            atomic_write(path, json.dumps(ref, indent=1) + "\n")
            print(f"wrote {path}")
            continue
        fails = regression.compare(refs[name], regression.observed(result))
        bad += bool(fails)
        print(f"{name}: {'ok' if not fails else 'DRIFT'}")
        for f in fails:
            print(f"  {f}")
    return ExitStatus.RUN_FAILED if bad else ExitStatus.OK


if __name__ == "__main__":
    raise SystemExit(main())
