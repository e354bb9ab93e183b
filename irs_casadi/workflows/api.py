"""The one-call Python API: ``optimize(scenario, scheme="ps", **options) -> Result``.

``optimize`` runs the same pipeline as ``python -m irs_casadi.solve`` (the scheme's
Algorithm 3 through ``schemes.run_scheme``) and certifies the outcome with
``evaluation.certify``: the returned ``Result`` carries its certificate. A run that
does not end in a certified design raises an ``OptimizationError``
(``common.errors``: ``InfeasibleError``, ``NoFeasibleDesignError``,
``SolverFailureError``, ``CertificateError``) with the uncertified or failed ``Result``
attached, unless ``strict=False``, which returns that Result as it is.

>>> import irs_casadi as ic
>>> r = ic.optimize(ic.Scenario(N=100))            # doctest: +SKIP
>>> print(r.summary())                              # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from irs_casadi.common import (
    CertificateError,
    ExitStatus,
    InfeasibleError,
    NoFeasibleDesignError,
    OptimizationError,
    SolverFailureError,
    validation,
    vocabulary,
)
from irs_casadi.results import Result
from irs_casadi.system import Scenario, preset

from .options import DEFAULTS, check_for_scheme, check_option, run_options

#: ``optimize`` and what it raises (the errors of ``common.errors``; ``ExitStatus``
#: maps each to the command lines' exit status)
__all__ = ["CertificateError", "ExitStatus", "InfeasibleError", "NoFeasibleDesignError",
           "OptimizationError", "SolverFailureError", "optimize"]


def _as_scenario(scenario: Scenario | str | None) -> Scenario:
    """A Scenario from a Scenario, a preset name or None (Table II)."""
    if scenario is None:
        return Scenario()
    if isinstance(scenario, str):
        return preset(scenario)
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, a preset name or None, got "
                         f"{type(scenario).__name__}")
    return scenario


def optimize(scenario: Scenario | str | None = None, scheme: str = vocabulary.SCHEME_PS, *,
             formulation: str = DEFAULTS["formulation"], gain: str = DEFAULTS["gain"],
             sp2_power: str = DEFAULTS["sp2_power"], max_iter: int = DEFAULTS["max_iter"],
             rel_tol: float = DEFAULTS["rel_tol"], time_budget_s: float | None = None,
             models_dir: str | os.PathLike[str] | None = None,
             allow_model_mismatch: bool = False, save_phases: bool = False,
             init: str | os.PathLike[str] | Result | None = None,
             starts: int = DEFAULTS["starts"],
             dask: str | None = None, realizations: int = DEFAULTS["realizations"],
             seed: int = DEFAULTS["seed"],
             progress: Callable[[dict[str, Any]], None] | None = None,
             strict: bool = True,
             bracket_budget_s: float = DEFAULTS["bracket_budget_s"]) -> Result:
    """Solve a scheme on a scenario and certify it: one call from Scenario to Result.

    Parameters
    ----------
    scenario : a ``Scenario``, a preset name ("paper", "paper_t100", "k10", "ni"), or
        None for the paper's default (Table II: K = 3, T = 50 s, N = 500).
    scheme : "ps" (proposed), "oma", "ni", "cfa", "pcsi" or "st" (Sec. V).
    formulation, gain, sp2_power, max_iter, rel_tol, time_budget_s : see
        ``options.run_options``.
    models_dir, allow_model_mismatch, save_phases, init, starts, dask : see
        ``options.run_options`` (these are the options of ``python -m irs_casadi.solve``;
        ``init`` may also be a ``Result``, e.g. of an earlier ``optimize``).
    realizations : Monte-Carlo realizations per served (slot, user) of the certificate.
    seed : seed of the certificate's Monte-Carlo.
    progress : called with each outer-iteration history entry (dict), e.g. ``print``.
    bracket_budget_s : after a run that finds no design, compute its feasibility
        bracket (``frontier.feasibility_bracket``) within this many seconds, stored in
        ``result.solver["feasibility_bracket"]`` and named in the error; 0 turns it off.
        Then a continuation in R_min from its certified design (as long again).
    strict : raise ``OptimizationError`` unless the run is solved and certified
        (default); False returns the Result whatever its status (``result.solver``
        says it; the certificate is attached whenever the run was solved).

    Returns
    -------
    Result
        With ``result.certificate`` set (``Certificate.to_dict()``) and SI arrays:
        ``trajectory_m`` (N, 3) m, ``power_w`` (N, K) W, ``rate_bps_hz`` (N, K),
        ``schedule`` (N, 2), objective {total_w, comm_w, fly_w} W.

    Raises
    ------
    ValueError : bad input (unknown scheme or option value naming the option, no surrogate
        for the scenario), before any solve.
    InfeasibleError, NoFeasibleDesignError, SolverFailureError, CertificateError : with
        ``strict=True`` (all ``OptimizationError``); also with ``strict=False`` when no
        Result exists (infeasibility proved before solving, with its ``proof``; a failed
        initial-trajectory projection).
    KeyboardInterrupt : Ctrl-C, also inside IPOPT.
    """
    from . import schemes

    scenario = _as_scenario(scenario)
    schemes.get_scheme(scheme)
    check_option("realizations", realizations)
    check_option("seed", seed)
    validation.flag("strict", strict)
    if progress is not None and not callable(progress):
        raise ValueError(f"progress: expected a callable taking a dict (e.g. print) or None, "
                         f"got {progress!r}")
    check_for_scheme(scheme, init, starts)
    check_option("bracket_budget_s", bracket_budget_s)
    options = run_options(formulation=formulation, gain=gain, sp2_power=sp2_power,
                          max_iter=max_iter, rel_tol=rel_tol, time_budget_s=time_budget_s,
                          models_dir=models_dir, allow_model_mismatch=allow_model_mismatch,
                          save_phases=save_phases, init=init, starts=starts, dask=dask)
    result = _solve_and_certify(scenario, scheme, options, progress, realizations, seed)
    from .continuation import bracket_and_continue

    result = bracket_and_continue(result, scenario, scheme, bracket_budget_s,
                                  realizations=realizations, seed=seed,
                                  formulation=formulation, gain=gain, sp2_power=sp2_power,
                                  max_iter=max_iter, models_dir=models_dir, starts=starts,
                                  allow_model_mismatch=allow_model_mismatch, dask=dask)
    if strict:
        _raise_unless_certified(result)
    return result


def _solve_and_certify(scenario: Scenario, scheme: str, options: Any,
                       progress: Callable[[dict[str, Any]], None] | None,
                       realizations: int, seed: int) -> Result:
    """Run the scheme and, when solved, attach its certificate; raise when no Result
    exists (a proof of infeasibility before solving, a failure before a design)."""
    from irs_casadi.certificate import evaluation
    from irs_casadi.common import interrupt

    from . import schemes

    with interrupt.catching_sigint():
        try:
            result = schemes.run_scheme(scenario, scheme, options, progress)
        except InfeasibleError as exc:   # proved before any solve
            raise InfeasibleError(f"infeasible: {exc}", proof=exc.proof) from exc
        except ValueError:
            raise
        except RuntimeError as exc:   # e.g. the initial-trajectory projection failed
            interrupt.check()
            raise SolverFailureError(f"solver failure: {exc}") from exc
        interrupt.check()
        if result.solver.get("status") == vocabulary.SOLVED:
            cert = evaluation.certify(result, n_real=realizations, seed=seed)
            result.certificate = cert.to_dict()
    return result


def _raise_unless_certified(result: Result) -> None:
    """The ``OptimizationError`` of a run that is not solved and certified."""
    status = result.solver.get("status")
    message = str(result.solver.get("message") or "")
    if status == vocabulary.INFEASIBLE:
        raise InfeasibleError(f"infeasible: {message}", result)
    if status == vocabulary.NO_FEASIBLE_DESIGN:
        bracket = result.solver.get("feasibility_bracket")
        if bracket:
            message += f"; {bracket['message']}"
        raise NoFeasibleDesignError(with_prefix("no feasible design found", message), result)
    if status != vocabulary.SOLVED:
        raise SolverFailureError(f"solver failure ({status}): {message}", result)
    cert = result.certificate or {}
    if not cert.get("ok"):
        failed = ", ".join(cert.get("failed", []))
        raise CertificateError(f"certificate failed: {failed}", result)


def with_prefix(prefix: str, message: str) -> str:
    """``"<prefix>: <message>"``, the prefix once (a message may already start with it)."""
    return message if message.startswith(prefix) else f"{prefix}: {message}"
