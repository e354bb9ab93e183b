"""Run options: the flat options of the API, the command lines, sweeps and regression,
checked and turned into a run's settings (``schemes.RunOptions``, the stopping rule of
Algorithm 3 included) in one place. Importing it is light (``DEFAULTS`` serves the
command lines' parsers); the optimizer is imported when settings are built.

Every caller names an option as ``optimize`` does (``max_iter``, ``time_budget_s``,
...); a bad value is a ``ValueError("<name>: ...")`` (the command lines put their flag
or ``options.`` in front of the name).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from irs_casadi.common import validation, vocabulary

if TYPE_CHECKING:
    from irs_casadi.optimizer import alternating

    from . import schemes

#: every flat option and its default (``optimize``'s keywords, ``python -m
#: irs_casadi.solve``'s flags, a sweep's ``[options]``)
DEFAULTS: dict[str, Any] = {
    "formulation": vocabulary.FORMULATION_AFFINE, "gain": vocabulary.GAIN_SURROGATE,
    "sp2_power": vocabulary.SP2_POWER_JOINT, "max_iter": 10, "rel_tol": 1e-4,
    "time_budget_s": None, "models_dir": None, "allow_model_mismatch": False,
    "save_phases": False, "init": None, "starts": 1, "dask": None,
    "realizations": 1000, "seed": 0, "certify": True, "bracket_budget_s": 180.0,
}
#: the options of the run itself (``run_options``); the others set up its certificate
#: and, for a run that ends with no design, its feasibility bracket and continuation in
#: R_min (``bracket_budget_s`` seconds each, 0: off)
RUN_OPTIONS = ("formulation", "gain", "sp2_power", "max_iter", "rel_tol", "time_budget_s",
               "models_dir", "allow_model_mismatch", "save_phases", "init", "starts", "dask")


def check_option(name: str, value: Any) -> None:
    """ValueError ``"<name>: ..."`` when ``value`` is not a valid value of option ``name``.

    The choices (formulation, gain, sp2_power, init, starts) are checked by
    ``schemes.RunOptions`` (``run_options``).
    """
    if name not in DEFAULTS:
        raise ValueError(f"{name}: unknown option")
    if name in ("max_iter", "realizations"):
        validation.integer(name, value, 1)
    elif name == "seed":
        validation.integer(name, value, 0)
    elif name == "rel_tol" or (name == "time_budget_s" and value is not None):
        validation.positive(name, value)
    elif name == "bracket_budget_s":
        check_budget(name, value)
    elif name in ("allow_model_mismatch", "save_phases", "certify"):
        validation.flag(name, value)
    elif name == "models_dir" and value is not None:
        if not isinstance(value, (str, os.PathLike)):
            raise ValueError(f"{name}: expected a folder path, got {value!r}")
        if not Path(value).is_dir():
            raise ValueError(f"{name}: folder {os.fspath(value)!r} not found")
    elif name == "init" and value is not None and not isinstance(value, (str, os.PathLike)):
        from irs_casadi.results import Result

        if not isinstance(value, Result):
            raise ValueError(f"{name}: expected a start name, a saved result's path or a "
                             f"Result, got {value!r}")
    elif name == "dask" and value is not None and not isinstance(value, str):
        raise ValueError(f"{name}: expected a scheduler address or 'local', got {value!r}")


def check_budget(name: str, value: Any) -> None:
    """ValueError naming ``name`` unless ``value`` is 0 (off) or a finite number > 0."""
    if not (validation.is_number(value) and (value == 0 or 0 < value < float("inf"))):
        raise ValueError(f"{name}: must be 0 (off) or a finite number of seconds > 0, "
                         f"got {value!r}")


def resolve(options: Mapping[str, Any]) -> dict[str, Any]:
    """``DEFAULTS`` updated with ``options``, every value checked (``check_option``).

    The run options are also checked together (``run_options``), so a bad choice or a
    start that is not one is refused here.
    """
    out = {**DEFAULTS, **dict(options)}
    for name, value in out.items():
        check_option(name, value)
    run_options(**{k: out[k] for k in RUN_OPTIONS})
    return out


def stopping_rule(max_iter: int, rel_tol: float,
                  time_budget_s: float | None = None) -> alternating.StoppingRule:
    """The outer stopping rule: relative change ``rel_tol`` or ``max_iter`` iterations,
    or the wall-time budget ``time_budget_s`` (s) when given."""
    from irs_casadi.optimizer import MaxIterations, RelativeChange, StoppingRule, TimeBudget

    stopping: StoppingRule = RelativeChange(rel_tol) | MaxIterations(max_iter)
    if time_budget_s is not None:
        stopping = stopping | TimeBudget(time_budget_s)
    return stopping


def run_options(*, formulation: str = DEFAULTS["formulation"],
                gain: str = DEFAULTS["gain"], sp2_power: str = DEFAULTS["sp2_power"],
                max_iter: int = DEFAULTS["max_iter"], rel_tol: float = DEFAULTS["rel_tol"],
                time_budget_s: float | None = None,
                models_dir: str | os.PathLike[str] | None = None,
                allow_model_mismatch: bool = False, save_phases: bool = False,
                init: str | os.PathLike[str] | Any = None, starts: int = DEFAULTS["starts"],
                dask: str | None = None, ipopt_tol_factor: float = 1.0
                ) -> schemes.RunOptions:
    """``schemes.RunOptions`` from the flat options (the CLI's, the API's and the sweep's
    names), each checked first.

    Parameters
    ----------
    formulation : "affine" (default) or "bigm" (small N only).
    gain : gain source of subproblem 2, "surrogate" (default) or "exact".
    sp2_power : "joint" (SP2 also re-optimizes the powers, default) or "fixed" (the paper).
    max_iter : outer iterations of Algorithm 3 (I_3,max), >= 1.
    rel_tol : outer relative-change tolerance, > 0.
    time_budget_s : outer wall-time budget (s), None for none.
    models_dir : folder of trained surrogates (default: the shipped ones).
    allow_model_mismatch : use a surrogate trained for another scenario hash.
    save_phases : keep the IRS phases (N, M) rad in the Result.
    init : start trajectory: "paper", "paper@Z" (Z in m), "reverse", "straight", or a
        saved ``result.json`` (or its folder) or a ``Result`` to warm-start from; None for
        the scheme's own (CLI ``--init``).
    starts : number of starts (1..10) run in parallel, best certified design kept
        (CLI ``--starts``).
    dask : run the starts on Dask: a scheduler address or "local" (CLI ``--dask``);
        None for the process pool. Needs starts > 1 (one start runs in this process).
    ipopt_tol_factor : scales the IPOPT tolerance of both subproblems (1: as they are;
        the regression's ``--spread`` uses 0.1).

    Raises
    ------
    ValueError naming the option for a bad value.
    """
    from irs_casadi.optimizer import alternating

    from . import schemes

    flat = {"max_iter": max_iter, "rel_tol": rel_tol, "time_budget_s": time_budget_s,
            "models_dir": models_dir, "allow_model_mismatch": allow_model_mismatch,
            "save_phases": save_phases, "init": init, "dask": dask}
    for name, value in flat.items():
        check_option(name, value)
    settings = alternating.AlternatingSettings(
        stopping=stopping_rule(max_iter, rel_tol, time_budget_s))
    if time_budget_s is not None:     # the branch-and-bound proof keeps within the budget
        settings = dataclasses.replace(
            settings, branch_proof_s=min(settings.branch_proof_s, float(time_budget_s)))
    if ipopt_tol_factor != 1.0:
        settings = dataclasses.replace(
            settings,
            scheduling=dataclasses.replace(
                settings.scheduling,
                ipopt_tol=settings.scheduling.ipopt_tol * ipopt_tol_factor),
            trajectory=dataclasses.replace(
                settings.trajectory,
                ipopt_tol=settings.trajectory.ipopt_tol * ipopt_tol_factor))
    if dask is not None and starts == 1:
        raise ValueError(f"dask: runs the starts of a multistart on Dask ({dask!r}); with "
                         f"starts = 1 there is nothing to run there (give starts > 1 or "
                         f"drop dask)")
    executor = vocabulary.EXECUTOR_PROCESS if dask is None else vocabulary.EXECUTOR_DASK
    if init is not None and not isinstance(init, (str, os.PathLike)):
        start: Any = init   # a Result (``check_option``)
    else:
        start = None if init is None else os.fspath(init)
    return schemes.RunOptions(
        formulation=formulation, gain=gain, sp2_power=sp2_power,
        models_dir=None if models_dir is None else os.fspath(models_dir),
        allow_model_mismatch=allow_model_mismatch, save_phases=save_phases,
        alternating=settings, init=start,
        starts=starts, executor=executor, dask_address=dask)


def check_for_scheme(scheme_name: str, init: Any, starts: int) -> None:
    """ValueError naming ``init`` or ``starts`` when the scheme has no start to set: a
    scheme with a fixed trajectory (ST flies the straight line) would ignore them."""
    from . import schemes

    if schemes.get_scheme(scheme_name).optimize_trajectory:
        return
    if init is not None:
        raise ValueError(f"init: the {scheme_name} scheme flies a fixed trajectory and has "
                         f"no start to set; drop init")
    if starts != 1:
        raise ValueError(f"starts: the {scheme_name} scheme flies a fixed trajectory; it has "
                         f"one start only, got {starts}")
