"""Every error a run can end in, and the exit statuses of the command lines.

One home: the optimizer raises ``InfeasibleError`` with the proof it found, the API
attaches the ``Result`` it produced, and every command line (``solve``, ``verify``,
``train``, ``sweep``, ``regression``, ``irs-casadi``) maps an outcome to a status of
``ExitStatus``.
"""

from __future__ import annotations

import argparse
import enum
from typing import Any, NoReturn


class ExitStatus(enum.IntEnum):
    """Exit statuses of the command lines (README, "Solving")."""

    #: solved and certified (verify: every check holds)
    OK = 0
    #: ``sweep``/``regression``: some run failed or a case differs from its reference
    RUN_FAILED = 1
    #: bad input (an option, a config, a model file, an output path), before heavy work
    BAD_INPUT = 2
    #: infeasible, with a proof valid for every trajectory (or the fixed one of ``st``)
    INFEASIBLE = 3
    #: solver failure, or the certificate failed
    FAILURE = 4
    #: no feasible design found and no proof of infeasibility applies (not a verdict)
    NO_DESIGN = 5
    #: interrupted by Ctrl-C or SIGTERM (nothing written)
    INTERRUPTED = 130
    #: standard output closed by its reader (e.g. ``| head``): printing stopped, as a
    #: tool stopped by SIGPIPE (files already written stay)
    OUTPUT_CLOSED = 141


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line and exit 2
    (``ExitStatus.BAD_INPUT``): "<prog>: error: <message>", without the usage block
    (``--help`` shows it)."""

    def error(self, message: str) -> NoReturn:
        self.exit(ExitStatus.BAD_INPUT, f"{self.prog}: error: {message}\n")


class OptimizationError(RuntimeError):
    """A run that did not end in a certified design.

    ``result`` holds what it produced (None when the run stopped before producing one,
    e.g. a flight-geometry proof of infeasibility).
    """

    #: the command lines' exit status for this outcome
    exit_status: ExitStatus = ExitStatus.FAILURE

    def __init__(self, message: str, result: Any = None) -> None:
        super().__init__(message)
        self.result = result


class InfeasibleError(OptimizationError):
    """Infeasible, with a proof: valid for every trajectory, or for the one fixed
    trajectory of the ``st`` scheme. ``proof`` is the proof found (None when the message
    is all there is)."""

    exit_status = ExitStatus.INFEASIBLE

    def __init__(self, message: str, result: Any = None, proof: Any = None) -> None:
        super().__init__(message, result)
        self.proof = proof


class NoFeasibleDesignError(OptimizationError):
    """The optimizer reached no feasible design and no proof of infeasibility applies
    (exit status 5; not a verdict of infeasibility)."""

    exit_status = ExitStatus.NO_DESIGN


class SolverFailureError(OptimizationError):
    """IPOPT (or the outer loop) failed before reaching a design."""


class CertificateError(OptimizationError):
    """The design was found but the independent certificate rejects it."""
