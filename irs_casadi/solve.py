"""``python -m irs_casadi.solve``: solve a scheme on a scenario, certify and save it.

Exit status: 0 solved and certified; 3 infeasible (a proof, e.g. the start-to-end
distance against vmax and T, checked before any solve); 4 solver failure or certificate
failed; 5 no feasible design found (the best rate margin reached is named; not a proof
of infeasibility; the feasibility bracket of R_min is printed and saved with the
uncertified result, ``--bracket-budget``); 2 bad input (every option and the output
folder are checked before any heavy work); 130 interrupted by Ctrl-C or SIGTERM (nothing written).

The output folder receives ``result.npz`` (if any), ``trajectory.png`` and, last,
``result.json``: its presence marks a complete result.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from irs_casadi.common import (
    ArgumentParser,
    ExitStatus,
    InfeasibleError,
    check_output_folder,
    closed_stdout,
    vocabulary,
)
from irs_casadi.workflows import options, with_prefix

DEFAULTS = options.DEFAULTS
check_budget = options.check_budget

#: the flag of each run option (``workflows.options``): a bad value names the flag
FLAGS = {"formulation": "--formulation", "gain": "--gain", "sp2_power": "--sp2-power",
         "max_iter": "--max-iter", "rel_tol": "--rel-tol", "time_budget_s": "--time-budget",
         "models_dir": "--models", "save_phases": "--phases", "init": "--init",
         "starts": "--starts", "dask": "--dask", "realizations": "--realizations",
         "seed": "--seed"}


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """The flags naming the scenario and the scheme (``solve``, ``frontier``)."""
    p.add_argument("--config", type=Path, help="scenario TOML file (default: the paper's)")
    p.add_argument("--preset", help="named scenario preset (paper, paper_t100, k10, ni, "
                                    "paper_calibrated)")
    p.add_argument("--scheme", default=vocabulary.SCHEME_PS,
                   help=" | ".join(vocabulary.SCHEMES))


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = ArgumentParser(prog="python -m irs_casadi.solve",
                   description="Joint scheduling, power, 3D trajectory and IRS phase design "
                               "(paper's Algorithm 3) with certificate.")
    add_scenario_arguments(p)
    p.add_argument("--formulation", default=DEFAULTS["formulation"],
                   help="affine (default) | bigm")
    p.add_argument("--gain", default=DEFAULTS["gain"], help="surrogate (default) | exact")
    p.add_argument("--sp2-power", default=DEFAULTS["sp2_power"],
                   help="joint (default: SP2 also re-optimizes the powers of the fixed "
                        "schedule) | fixed (the paper's SP2)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default out/<scheme>)")
    p.add_argument("--max-iter", type=int, default=DEFAULTS["max_iter"],
                   help="outer iterations (I_3,max)")
    p.add_argument("--rel-tol", type=float, default=DEFAULTS["rel_tol"],
                   help="outer relative-change tolerance")
    p.add_argument("--time-budget", type=float, default=None, help="outer wall-time budget (s)")
    p.add_argument("--realizations", type=int, default=DEFAULTS["realizations"],
                   help="Monte-Carlo realizations per slot for the certificate")
    p.add_argument("--seed", type=int, default=DEFAULTS["seed"],
                   help="extra seed of the certificate's Monte-Carlo (>= 0), mixed with a "
                        "hash of the result's content")
    p.add_argument("--models", default=None, help="folder of trained surrogates (default models/)")
    p.add_argument("--allow-model-mismatch", action="store_true",
                   help="use a surrogate trained for another scenario hash")
    p.add_argument("--phases", action="store_true", help="also save the IRS phases (npz)")
    p.add_argument("--no-plot", action="store_true", help="do not write trajectory.png")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--init", default=None, metavar="START",
                   help="start trajectory: paper (the scheme's default), paper@Z (altitude Z "
                        "m), reverse, straight, a tour in another visiting order (tour2, "
                        "nearest, nearest-end, 2opt), or a saved result.json / folder "
                        "(warm start)")
    p.add_argument("--starts", type=int, default=DEFAULTS["starts"],
                   help="run this many starts (1..10: --init or paper, straight, paper@200, "
                        "reverse, paper@150, paper@300, tour2, nearest-end, nearest, 2opt) "
                        "in parallel, keep the best")
    p.add_argument("--dask", default=None, metavar="ADDRESS|local",
                   help="run the starts on Dask (a scheduler address or local)")
    p.add_argument("--bracket-budget", type=float, default=options.DEFAULTS["bracket_budget_s"],
                   metavar="S",
                   help="on exit 5, compute the feasibility bracket of R_min within S "
                        "seconds (default 180; 0: off), saved in result.json")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                   help="scenario overrides, e.g. N=200 rmin_bps_hz=2 users_m=[[300,150,0]]")
    p.epilog = ("exit status: 0 solved and certified; 2 bad input (checked before solving); "
                "3 infeasible (the proof or binding constraint is named); 4 solver failure or "
                "certificate failed; 5 no feasible design found (not a proof); "
                "130 interrupted (Ctrl-C or SIGTERM; nothing written)")
    return p


def _scenario(args: argparse.Namespace) -> Any:
    from irs_casadi.system import scenario as sc

    if args.config is not None and args.preset is not None:
        raise ValueError("--config and --preset: give one of them")
    if args.config is not None:
        base = sc.Scenario.from_toml(args.config)
    elif args.preset is not None:
        base = sc.preset(args.preset)
    else:
        base = sc.Scenario()
    check_overrides(args.overrides)
    return base.with_overrides(args.overrides)


def check_overrides(overrides: list[str]) -> None:
    """ValueError naming a key given twice (``N=40 N=50``: which one was meant?)."""
    seen: dict[str, str] = {}
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if "=" in item and key in seen:
            raise ValueError(f"{key}: given twice ({seen[key]} and {item}); give it once")
        seen[key] = item


def _fmt_progress(entry: dict[str, Any], t0: float) -> str:
    obj = entry.get("objective") or {}
    it = entry.get("iteration")
    stage = entry.get("stage")
    if stage == "phase 1":
        return (f"[{time.perf_counter() - t0:7.1f} s] phase 1 step "
                f"{entry.get('phase1_iteration')}: binary rate margin "
                f"{entry.get('binary_margin_bps_hz', float('nan')):.4g} bit/s/Hz")
    if stage == "start":
        return (f"[{time.perf_counter() - t0:7.1f} s] start {entry['index']}/"
                f"{entry['starts']} ({entry['start']}): {entry['status']}, total "
                f"{entry['total_w']:.6f} W in {entry['wall_time_s']:.1f} s")
    if stage == "best start":
        return (f"[{time.perf_counter() - t0:7.1f} s] best start: {entry['start']} "
                f"(total {entry['total_w']:.6f} W)")
    if stage in ("direct start", "phase 1 result"):
        it = f"0 ({stage})"
    if "rejection" in entry:
        r = entry["rejection"]
        return (f"[{time.perf_counter() - t0:7.1f} s] iter {it}: rejected ({r['cause']}); "
                f"retry with rate margin {r['retry_rate_margin_bps_hz']:.3g} bit/s/Hz, trust "
                f"radius {r['retry_trust_radius_m']:.3g} m")
    if entry.get("sp2_gain") == vocabulary.GAIN_EXACT and obj:
        it = f"{it} (exact-gain polish)"
    if not obj:
        return f"[{time.perf_counter() - t0:7.1f} s] iter {it}: not accepted"
    flag = "" if entry.get("accepted", True) else "  (rejected)"
    it = f"{it:2d}" if isinstance(it, int) else it
    return (f"[{time.perf_counter() - t0:7.1f} s] iter {it}: total {obj['total_w']:.6f} W  "
            f"comm {obj['comm_w']:.6g} W  fly {obj['fly_w']:.6f} W{flag}")


@closed_stdout.tolerates_closed_stdout
def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_intermixed_args(argv)   # KEY=VALUE overrides on both sides of a flag
    from irs_casadi.common import interrupt

    return interrupt.run_interruptible(lambda: _run(args))


def _run_options(args: argparse.Namespace) -> Any:
    """``schemes.RunOptions`` of the flags (``workflows.options``); ValueError naming the
    flag of a bad value."""
    try:
        options.check_option("realizations", args.realizations)
        options.check_option("seed", args.seed)
        options.check_for_scheme(args.scheme, args.init, args.starts)
        return options.run_options(
            formulation=args.formulation, gain=args.gain, sp2_power=args.sp2_power,
            max_iter=args.max_iter, rel_tol=args.rel_tol, time_budget_s=args.time_budget,
            models_dir=args.models, allow_model_mismatch=args.allow_model_mismatch,
            save_phases=args.phases, init=args.init, starts=args.starts, dask=args.dask)
    except ValueError as exc:
        raise _flagged(exc) from None


def _flagged(exc: ValueError) -> ValueError:
    """The error with the option's name replaced by its flag (``dask: ...`` ->
    ``--dask: ...``)."""
    name, sep, rest = str(exc).partition(":")
    return ValueError(f"{FLAGS[name]}:{rest}") if sep and name in FLAGS else exc


def _run(args: argparse.Namespace) -> int:
    from irs_casadi.optimizer import feasibility
    from irs_casadi.workflows import resources, schemes

    t0 = time.perf_counter()
    out = args.out if args.out is not None else Path("out") / args.scheme
    try:
        scenario = _scenario(args)
        options = _run_options(args)
        scheme = schemes.get_scheme(args.scheme)
        resources.check_size(scheme.scenario(scenario))
        check_output_folder(out, "--out", "result.json")
        check_budget("--bracket-budget", args.bracket_budget)
    except ValueError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    proof = feasibility.flight_geometry_proof(scheme.scenario(scenario))
    if proof is not None:
        print(f"infeasible: {proof}", file=sys.stderr)
        return ExitStatus.INFEASIBLE

    from irs_casadi.workflows import out_lock

    try:
        with out_lock.hold(out):   # two solves never write one folder
            return _solve_locked(args, scenario, options, out, t0)
    except out_lock.FolderInUseError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return ExitStatus.BAD_INPUT


def _solve_locked(args: argparse.Namespace, scenario: Any, options: Any, out: Path,
                  t0: float) -> int:
    """Solve, certify and write, the output folder locked (``_run``)."""
    from irs_casadi.workflows import schemes

    if not args.quiet:
        print(f"scheme {args.scheme}, formulation {args.formulation}, gain {args.gain}, "
              f"SP2 power {args.sp2_power}: "
              f"K = {scenario.K}, N = {scenario.N}, T = {scenario.T_s:g} s", flush=True)

    def progress(entry: dict[str, Any]) -> None:
        if not args.quiet:
            print(_fmt_progress(entry, t0), flush=True)

    try:
        result = schemes.run_scheme(scenario, args.scheme, options, progress)
    except InfeasibleError as exc:
        print(f"infeasible: {exc}", file=sys.stderr)
        return ExitStatus.INFEASIBLE
    except ValueError as exc:  # e.g. no surrogate for this scenario, no Dask scheduler
        print(f"error: {_one_line(_flagged(exc))}", file=sys.stderr)
        return ExitStatus.BAD_INPUT
    except RuntimeError as exc:  # e.g. the initial-trajectory projection failed
        print(f"solver failure: {exc}", file=sys.stderr)
        return ExitStatus.FAILURE
    if args.bracket_budget and result.solver.get("status") == vocabulary.NO_FEASIBLE_DESIGN:
        result = _bracket_and_write(args, scenario, result, out)
    status = _unsolved_status(result)
    if status is not None:
        return status
    return _certify_and_write(args, result, out, t0)


def _unsolved_status(result: Any) -> ExitStatus | None:
    """The exit status of a run that is not solved (its message printed), else None."""
    status = result.solver.get("status")
    if status == vocabulary.INFEASIBLE:
        print(f"infeasible: {result.solver.get('message')}", file=sys.stderr)
        return ExitStatus.INFEASIBLE
    if status == vocabulary.NO_FEASIBLE_DESIGN:
        print(with_prefix("no feasible design found", str(result.solver.get("message"))),
              file=sys.stderr)
        if result.solver.get("feasibility_bracket"):
            print(result.solver["feasibility_bracket"]["message"], file=sys.stderr)
        return ExitStatus.NO_DESIGN
    if status != vocabulary.SOLVED:
        print(f"solver failure: {result.solver.get('message')}", file=sys.stderr)
        return ExitStatus.FAILURE
    return None


def _bracket_and_write(args: argparse.Namespace, scenario: Any, result: Any,
                       out: Path) -> Any:
    """Exit 5: the feasibility bracket (``--bracket-budget``), saved with the result, then
    the continuation in R_min from its certified design; returns the certified design
    at the full targets the continuation reached (solved: certified and written by the
    caller), else the failed run's result."""
    from irs_casadi.workflows import continuation

    if not args.quiet:
        print(f"no design: computing the feasibility bracket (<= {args.bracket_budget:g} s)",
              flush=True)
    final = continuation.bracket_and_continue(
        result, scenario, args.scheme, args.bracket_budget, realizations=args.realizations,
        seed=args.seed, formulation=args.formulation, gain=args.gain,
        sp2_power=args.sp2_power, max_iter=args.max_iter, models_dir=args.models,
        allow_model_mismatch=args.allow_model_mismatch, starts=args.starts, dask=args.dask)
    if final is not result:
        cont = final.solver["continuation"]
        print(f"continuation in R_min from scale {cont['from_scale']:.4g} reached the full "
              f"targets ({len(cont['steps'])} steps, {cont['wall_time_s']:.0f} s)", flush=True)
        return final
    _write_outputs(result, out, plot=False)
    return result


def _certify_and_write(args: argparse.Namespace, result: Any, out: Path,
                       t0: float) -> ExitStatus:
    """Certify a solved run, write it to ``out`` and print its summary."""
    from irs_casadi.certificate import evaluation

    cert = evaluation.certify(result, n_real=args.realizations, seed=args.seed)
    result.certificate = cert.to_dict()
    _write_outputs(result, out, plot=not args.no_plot)
    obj = result.objective
    print(f"objective: total {obj['total_w']:.6f} W = comm {obj['comm_w']:.6g} W + "
          f"fly {obj['fly_w']:.6f} W (flight lower bound "
          f"{result.solver['lower_bound_fly_w']:.4f} W); stop: {result.solver['stop_reason']}")
    for w in result.solver.get("warnings", []):
        print(f"warning: {w}")
    print(cert.summary())
    print(f"wrote {out}/result.json" + ("" if args.no_plot else f" and {out}/trajectory.png")
          + f" in {time.perf_counter() - t0:.1f} s")
    if not cert.ok:
        print("certificate FAILED", file=sys.stderr)
        return ExitStatus.FAILURE
    return ExitStatus.OK


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _write_outputs(result: Any, out: Path, plot: bool) -> None:
    """Write the result (+ npz) and the plot to a staging folder, then move them in:
    the npz and the plot first, ``result.json`` last (its presence marks a complete
    result). An interrupt (SIGINT/SIGTERM) removes the staging folder."""
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    try:
        json_path = result.save(stage)
        if plot:
            from irs_casadi.figures import plotting

            plotting.save_trajectory_png(result, stage / "trajectory.png")
        # an old result.json would point at the new npz: remove it before anything moves
        (out / json_path.name).unlink(missing_ok=True)
        for f in sorted(stage.iterdir(), key=lambda p: p.name == json_path.name):
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
