"""``python -m irs_casadi.verify result.json``: certify a saved result.

Prints the certificate table and exits with

- 0 if every check holds,
- 1 if a check fails,
- 2 on bad input (missing or corrupt file, wrong schema or shapes): one-line error on
  stderr, no traceback,
- 130 when interrupted (Ctrl-C) while certifying.

``--write`` stores the certificate in the result file (atomically).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from irs_casadi.evaluation import certify
from irs_casadi.result import Result

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m irs_casadi.verify",
        description="Check a saved result against every constraint of the paper's problem, "
                    "recompute its objective and Monte-Carlo its outage.")
    ap.add_argument("result", help="result.json, or a directory holding it")
    ap.add_argument("--realizations", type=int, default=1000,
                    help="Monte-Carlo realizations per served slot and user (default 1000)")
    ap.add_argument("--seed", type=int, default=0, help="Monte-Carlo seed (default 0)")
    ap.add_argument("--rel-tol", type=float, default=1e-6,
                    help="relative tolerance of the deterministic checks (default 1e-6)")
    ap.add_argument("--write", action="store_true",
                    help="store the certificate in the result file")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 a check failed, 2 bad input)."""
    args = _parser().parse_args(argv)
    if args.realizations < 1:
        print("verify: error: --realizations: must be >= 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.rel_tol >= 0:
        print("verify: error: --rel-tol: must be >= 0", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        result = Result.load(args.result)
        cert = certify(result, n_real=args.realizations, seed=args.seed, rel_tol=args.rel_tol)
    except ValueError as exc:
        print(f"verify: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("verify: interrupted, nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(cert.summary())
    if args.write:
        try:
            path = result.with_certificate(cert.to_dict()).save(
                args.result, arrays_to_npz=_uses_npz_for_all(result, args.result))
        except (OSError, ValueError) as exc:
            print(f"verify: error: cannot write certificate: {' '.join(str(exc).split())}",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"certificate written to {path}")
    return EXIT_OK if cert.ok else EXIT_FAIL


def _uses_npz_for_all(result: Result, path: str) -> bool:
    """Keep the storage layout of the file being rewritten (all arrays in the npz or not)."""
    p = Path(path)
    p = p / "result.json" if p.is_dir() else p
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc.get("trajectory_m"), dict)


if __name__ == "__main__":
    sys.exit(main())
