"""Entries of Algorithm 3's history (``docs/result-format.md``): one dict per outer and
inner iteration, shared by the start (``initial_design``) and phase 2 (``alternating``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from irs_casadi.system import Scenario, flight

from .scheduling import SchedulingResult
from .trajectory import TrajectoryResult


def objective(scenario: Scenario, traj: np.ndarray, sp1: SchedulingResult) -> dict[str, float]:
    """Total, comm and flight power (W) of a design: its SP1 comm power plus the flight
    power of its positions (the objective of an outer iteration)."""
    fly = flight.average_power(scenario, traj)
    return {"total_w": sp1.comm_power_w + fly, "comm_w": sp1.comm_power_w, "fly_w": fly}


def record(history: list[dict[str, Any]], entry: dict[str, Any],
           progress: Callable[[dict[str, Any]], None] | None) -> None:
    """Append an entry to the history and report it to ``progress``."""
    history.append(entry)
    if progress:
        progress(entry)


def sp1_entry(iteration: int, sp1: SchedulingResult, t0: float) -> dict[str, Any]:
    """The entry of a subproblem-1 solve (``"sp1"``), timed from ``t0``."""
    return {
        "iteration": iteration,
        "sp1": {
            "status": sp1.status, "comm_power_w": sp1.comm_power_w,
            "relaxed_comm_power_w": getattr(sp1, "relaxed_comm_power_w", None),
            "rounding_loss_w": getattr(sp1, "rounding_loss_w", None),
            "sca_iterations": len(getattr(sp1, "history", []) or []),
            "wall_time_s": getattr(sp1, "wall_time_s", None), "message": sp1.message,
            "inner": list(getattr(sp1, "history", []) or []),
        },
        "wall_time_s": time.perf_counter() - t0,
    }


def sp2_summary(sp2: TrajectoryResult) -> dict[str, Any]:
    """The ``"sp2"`` part of an outer iteration's entry."""
    return {
        "status": sp2.status, "fly_power_w": getattr(sp2, "fly_power_w", None),
        "sca_iterations": len(getattr(sp2, "history", []) or []),
        "wall_time_s": getattr(sp2, "wall_time_s", None), "message": sp2.message,
        "inner": list(getattr(sp2, "history", []) or []),
    }
