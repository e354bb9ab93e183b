"""The one-call Python API: ``optimize(scenario, scheme="ps", **options) -> Result``.

``optimize`` runs the same pipeline as ``python -m irs_casadi.solve`` (the scheme's
Algorithm 3 through ``schemes.run_scheme``) and certifies the outcome with
``evaluation.certify``: the returned ``Result`` carries its certificate. A run that
does not end in a certified design raises (``InfeasibleError``, ``SolverFailureError``,
``CertificateError``, all ``OptimizationError`` with the uncertified or failed
``Result`` attached), unless ``strict=False``, which returns that Result as it is.

>>> import irs_casadi as ic
>>> r = ic.optimize(ic.Scenario(N=100))            # doctest: +SKIP
>>> print(r.summary())                              # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from irs_casadi.results import Result
from irs_casadi.system import Scenario, preset


class OptimizationError(RuntimeError):
    """A run that did not end in a certified design; ``result`` holds what it produced
    (None when the run stopped before producing one, e.g. a flight-geometry proof of
    infeasibility)."""

    def __init__(self, message: str, result: Result | None = None) -> None:
        super().__init__(message)
        self.result = result


class InfeasibleError(OptimizationError):
    """The problem is infeasible (the message names the binding constraint)."""


class SolverFailureError(OptimizationError):
    """IPOPT (or the outer loop) failed before reaching a design."""


class CertificateError(OptimizationError):
    """The design was found but the independent certificate rejects it."""


def run_options(*, formulation: str = "affine", gain: str = "surrogate",
                sp2_power: str = "joint", max_iter: int = 10, rel_tol: float = 1e-4,
                time_budget_s: float | None = None, models_dir: str | os.PathLike[str] | None
                = None, allow_model_mismatch: bool = False, save_phases: bool = False,
                init: str | os.PathLike[str] | None = None, starts: int = 1,
                dask: str | None = None) -> Any:
    """``schemes.RunOptions`` from the flat options of ``optimize`` (the CLI's and the
    sweep's names).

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
        saved ``result.json`` (or its folder) to warm-start from; None for the scheme's
        own (CLI ``--init``).
    starts : number of starts (1..6) run in parallel, best certified design kept
        (CLI ``--starts``).
    dask : run the starts on Dask: a scheduler address or "local" (CLI ``--dask``);
        None for the process pool.

    Raises
    ------
    ValueError naming the option for a bad value.
    """
    from irs_casadi.optimizer import alternating

    from . import schemes

    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter: must be an integer >= 1, got {max_iter!r}")
    if time_budget_s is not None and not time_budget_s > 0:
        raise ValueError(f"time_budget_s: must be > 0 or None, got {time_budget_s!r}")
    try:
        stopping = alternating.RelativeChange(rel_tol) | alternating.MaxIterations(max_iter)
    except ValueError as exc:
        raise ValueError(f"rel_tol: must be > 0, got {rel_tol!r}") from exc
    if time_budget_s is not None:
        stopping = stopping | alternating.TimeBudget(time_budget_s)
    return schemes.RunOptions(
        formulation=formulation, gain=gain, sp2_power=sp2_power,
        models_dir=None if models_dir is None else os.fspath(models_dir),
        allow_model_mismatch=allow_model_mismatch, save_phases=save_phases,
        alternating=alternating.AlternatingSettings(stopping=stopping),
        init=None if init is None else os.fspath(init), starts=starts,
        executor="process" if dask is None else "dask", dask_address=dask)


def optimize(scenario: Scenario | str | None = None, scheme: str = "ps", *,
             formulation: str = "affine", gain: str = "surrogate", sp2_power: str = "joint",
             max_iter: int = 10, rel_tol: float = 1e-4, time_budget_s: float | None = None,
             models_dir: str | os.PathLike[str] | None = None,
             allow_model_mismatch: bool = False, save_phases: bool = False,
             init: str | os.PathLike[str] | None = None, starts: int = 1,
             dask: str | None = None, realizations: int = 1000, seed: int = 0,
             progress: Callable[[dict[str, Any]], None] | None = None,
             strict: bool = True) -> Result:
    """Solve a scheme on a scenario and certify it: one call from Scenario to Result.

    Parameters
    ----------
    scenario : a ``Scenario``, a preset name ("paper", "paper_t100", "k10", "ni"), or
        None for the paper's default (Table II: K = 3, T = 50 s, N = 500).
    scheme : "ps" (proposed), "oma", "ni", "cfa", "pcsi" or "st" (Sec. V).
    formulation, gain, sp2_power, max_iter, rel_tol, time_budget_s : see ``run_options``.
    models_dir, allow_model_mismatch, save_phases, init, starts, dask : see
        ``run_options`` (these are the options of ``python -m irs_casadi.solve``).
    realizations : Monte-Carlo realizations per served (slot, user) of the certificate.
    seed : seed of the certificate's Monte-Carlo.
    progress : called with each outer-iteration history entry (dict), e.g. ``print``.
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
    ValueError : bad input (unknown scheme or option value, no surrogate for the
        scenario), before any solve.
    InfeasibleError, SolverFailureError, CertificateError : with ``strict=True``; also with
        ``strict=False`` when no Result exists (infeasibility proved before solving,
        a failed initial-trajectory projection).
    KeyboardInterrupt : Ctrl-C, also inside IPOPT.
    """
    from irs_casadi.certificate import evaluation
    from irs_casadi.common import interrupt
    from irs_casadi.optimizer import feasibility

    from . import schemes

    if scenario is None:
        scenario = Scenario()
    elif isinstance(scenario, str):
        scenario = preset(scenario)
    elif not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, a preset name or None, got "
                         f"{type(scenario).__name__}")
    schemes.get_scheme(scheme)
    if isinstance(realizations, bool) or not isinstance(realizations, int) or realizations < 1:
        raise ValueError(f"realizations: must be an integer >= 1, got {realizations!r}")
    options = run_options(formulation=formulation, gain=gain, sp2_power=sp2_power,
                          max_iter=max_iter, rel_tol=rel_tol, time_budget_s=time_budget_s,
                          models_dir=models_dir, allow_model_mismatch=allow_model_mismatch,
                          save_phases=save_phases, init=init, starts=starts, dask=dask)
    with interrupt.catching_sigint():
        try:
            result = schemes.run_scheme(scenario, scheme, options, progress)
        except feasibility.InfeasibleError as exc:   # proved before any solve
            raise InfeasibleError(f"infeasible: {exc}") from exc
        except ValueError:
            raise
        except RuntimeError as exc:   # e.g. the initial-trajectory projection failed
            interrupt.check()
            raise SolverFailureError(f"solver failure: {exc}") from exc
        interrupt.check()
        status = result.solver.get("status")
        if status == "solved":
            cert = evaluation.certify(result, n_real=realizations, seed=seed)
            result.certificate = cert.to_dict()
    if not strict:
        return result
    message = str(result.solver.get("message") or "")
    if status == "infeasible":
        raise InfeasibleError(f"infeasible: {message}", result)
    if status != "solved":
        raise SolverFailureError(f"solver failure ({status}): {message}", result)
    if not cert.ok:
        raise CertificateError(f"certificate failed: {', '.join(cert.failed)}", result)
    return result
