"""``python -m irs_casadi.verify result.json``: certify a saved result.

Prints the certificate table and exits with the same statuses as ``solve``:

- 0 if every check holds,
- 4 if a check fails (the certificate failed; as ``solve``),
- 2 on bad input (missing or corrupt file, wrong schema or shapes, an npz reference
  outside the result's folder, a bad option): one-line error on stderr, no traceback,
- 130 when interrupted (Ctrl-C or SIGTERM) while certifying.

By default the result is checked against the scenario stored in it. ``--scenario
FILE.toml`` or ``--preset NAME`` checks it against the scenario it claims to solve
instead: every check uses that scenario, and a stored scenario that differs from it
fails the check "scenario = claimed" (naming the fields; exit 4), also when its N or K
differ so that no other check applies. For the baselines that change
the scenario (ni: no IRS, pcsi: perfect CSI, cfa: endpoints at 100 m) pass the
variant's scenario.

``--write`` stores the certificate in the result file (atomically).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from irs_casadi.certificate import Certificate, Check, certify
from irs_casadi.common import ArgumentParser, ExitStatus, closed_stdout, interrupt, vocabulary
from irs_casadi.results import Result
from irs_casadi.system import Scenario, preset

SCENARIO_CHECK = "scenario = claimed"


def _parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog="python -m irs_casadi.verify",
        description="Check a saved result against every constraint of the paper's problem, "
                    "recompute its objective and test its outage by Monte-Carlo.",
        epilog="exit status: 0 every check holds; 4 a check failed (as solve); 2 bad input; "
               "130 interrupted")
    ap.add_argument("result", help="result.json, or a directory holding it")
    ap.add_argument("--scenario", type=Path, default=None, metavar="FILE.toml",
                    help="check against this scenario (the one the result claims to solve) "
                         "instead of the stored one")
    ap.add_argument("--preset", default=None,
                    help="check against a named scenario preset (paper, paper_t100, k10, ni, "
                         "paper_calibrated)")
    ap.add_argument("--realizations", type=int, default=1000,
                    help="Monte-Carlo realizations per served slot and user (default 1000)")
    ap.add_argument("--seed", type=int, default=0,
                    help="extra Monte-Carlo seed (>= 0), mixed with a hash of the result's "
                         "content (default 0)")
    ap.add_argument("--sampler", choices=vocabulary.SAMPLERS, default=vocabulary.SAMPLER_AGGREGATE,
                    help="Monte-Carlo channel sampler: aggregate (default) | elements")
    ap.add_argument("--rel-tol", type=float, default=1e-6,
                    help="relative tolerance of the deterministic checks (default 1e-6)")
    ap.add_argument("--write", action="store_true",
                    help="store the certificate in the result file")
    return ap


def _claimed(args: argparse.Namespace) -> Scenario | None:
    if args.scenario is not None and args.preset is not None:
        raise ValueError("--scenario and --preset: give one of them")
    if args.scenario is not None:
        return Scenario.from_toml(args.scenario)
    if args.preset is not None:
        return preset(args.preset)
    return None


def scenario_differences(stored: dict[str, Any], claimed: Scenario) -> list[str]:
    """Names of the scenario fields (``uav.x`` for UAV fields) whose values differ."""
    want = claimed.to_dict()
    diff = [k for k in want if k != "uav" and stored.get(k) != want[k]]
    diff += [f"uav.{k}" for k in want["uav"] if stored.get("uav", {}).get(k) != want["uav"][k]]
    return diff


def certify_against(result: Result, claimed: Scenario | None, **kwargs: Any) -> Certificate:
    """Certify ``result``; with ``claimed``, against that scenario (see module doc)."""
    if claimed is None:
        return certify(result, **kwargs)
    diff = scenario_differences(result.scenario, claimed)
    detail = ("stored scenario differs in " + ", ".join(diff)) if diff else ""
    check = Check(SCENARIO_CHECK, float(len(diff)), 0.0, float(len(diff)),
                  float(len(diff)), not diff, "fields", detail)
    try:
        as_claimed = result.replace(scenario=claimed.to_dict())
    except ValueError as exc:   # e.g. N or K differ: the arrays do not fit, nothing to check
        fit = dataclasses.replace(check, detail=f"{detail}; the result's arrays do not fit "
                                                f"the claimed scenario ({exc})")
        return Certificate(checks=(fit,), objective_recomputed={}, outage=None,
                           analytic_outage=None, n_real=int(kwargs.get("n_real", 0)),
                           seed=int(kwargs.get("seed", 0)),
                           rel_tol=float(kwargs.get("rel_tol", 0.0)), wall_time_s=0.0)
    cert = certify(as_claimed, **kwargs)
    return dataclasses.replace(cert, checks=(check, *cert.checks))


@closed_stdout.tolerates_closed_stdout
def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 4 a check failed, 2 bad input)."""
    args = _parser().parse_args(argv)
    if args.realizations < 1:
        print("verify: error: --realizations: must be >= 1", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    if not args.rel_tol >= 0:
        print("verify: error: --rel-tol: must be >= 0", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    if args.seed < 0:
        print(f"verify: error: --seed: must be >= 0, got {args.seed}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    try:
        with interrupt.catching_sigint():
            claimed = _claimed(args)
            result = Result.load(args.result)
            cert = certify_against(result, claimed, n_real=args.realizations, seed=args.seed,
                                   rel_tol=args.rel_tol, sampler=args.sampler)
    except ValueError as exc:
        print(f"verify: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    except KeyboardInterrupt:
        print("verify: interrupted, nothing written", file=sys.stderr)
        return ExitStatus.INTERRUPTED
    print(cert.summary())
    if args.write:
        try:
            path = result.with_certificate(cert.to_dict()).save(
                args.result, arrays_to_npz=_uses_npz_for_all(result, args.result))
        except (OSError, ValueError) as exc:
            print(f"verify: error: cannot write certificate: {' '.join(str(exc).split())}",
                  file=sys.stderr)
            return ExitStatus.BAD_INPUT
        print(f"certificate written to {path}")
    return ExitStatus.OK if cert.ok else ExitStatus.FAILURE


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
