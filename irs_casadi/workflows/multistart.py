"""Initial trajectories and multi-start runs of a scheme (issue 9 item 5).

A start is named by a string:

- ``"paper"``: the paper's initial trajectory (through every user, visiting order of
  the shortest tour, at 100 m; ``initial_trajectories.initial_trajectory``);
- ``"paper@Z"``: the same at altitude Z (m), e.g. ``"paper@200"``;
- ``"reverse"``: the paper's tour visited in the reverse order;
- ``"straight"``: the straight line t0 -> tF at constant speed;
- ``"tour2"``, ``"nearest"``, ``"nearest-end"``, ``"2opt"``: the paper's start through
  the users in another visiting order (the second shortest, nearest neighbour from t0,
  from tF flown backwards, 2-opt; ``initial_trajectories.tour_order``);
- a path to a saved result (``result.json`` or its folder): its trajectory, projected
  onto the flight constraints of this scenario (a warm start from a saved result).

:func:`run_starts` runs one scheme from several starts (``executor.run_calls``: the local
process pool, or Dask) and returns the best solved result; every start's outcome is recorded in
``result.solver["starts"]``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi.common import vocabulary
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.system import Scenario

from .executor import check_executor, run_calls

#: runs one start: ``runner(scenario, scheme_name, options) -> Result``
Runner = Callable[[Scenario, str, Any], Any]
#: the named starts (besides ``paper@Z`` and a saved result)
PAPER, REVERSE, STRAIGHT = "paper", "reverse", "straight"
#: starts through the users in other visiting orders (``initial_trajectories.TOURS``)
TOUR_STARTS = ("tour2", "nearest-end", "nearest", "2opt")
#: the most starts a run may draw (``default_starts``)
MAX_STARTS = 10


def default_starts(k: int, first: Any = None) -> list[Any]:
    """The first k of [first or "paper", "straight", "paper@200", "reverse", "paper@150",
    "paper@300", "tour2", "nearest-end", "nearest", "2opt"] (distinct; ``first`` may be
    a ``Result``; k <= ``MAX_STARTS``)."""
    order = [PAPER if first is None else first, PAPER, STRAIGHT, "paper@200", REVERSE,
             "paper@150", "paper@300", *TOUR_STARTS]
    out: list[Any] = []
    for s in order:
        if not any(s is o or (isinstance(s, str) and s == o) for o in out):
            out.append(s)
    if not 1 <= k <= min(len(out), MAX_STARTS):
        raise ValueError(f"starts: must lie in 1..{min(len(out), MAX_STARTS)}, got {k}")
    return out[:k]


def _is_result(start: Any) -> bool:
    from irs_casadi.results import Result

    return isinstance(start, Result)


def start_label(start: Any) -> str:
    """A start as text: its name, the saved result's path, or "Result" for an object."""
    return "Result" if _is_result(start) else str(start)


def start_record(start: Any) -> dict[str, Any]:
    """What a result records of its start (``settings["start"]``): the start's name; for
    a warm start also the source (the saved result's path, or "Result" for an object)
    and the SHA-256 of its content (the file's bytes, or the object's trajectory)."""
    if start is None or (isinstance(start, str) and _named(start)):
        return {"name": PAPER if start is None else start}
    if _is_result(start):
        traj = np.ascontiguousarray(np.asarray(start.trajectory_m, dtype=float))
        digest = hashlib.sha256(str(traj.shape).encode() + traj.tobytes()).hexdigest()
        return {"name": "result", "source": "Result", "trajectory_sha256": digest}
    p = Path(start)
    p = p if p.is_file() else p / "result.json"
    return {"name": "result", "source": str(p.resolve()),
            "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}


def _named(name: str) -> bool:
    return name in (PAPER, REVERSE, STRAIGHT, *TOUR_STARTS) or name.startswith("paper@")


def check_start(name: Any) -> None:
    """ValueError naming the problem if ``name`` is not a start (checked before solving;
    a saved result is read, so that a corrupt one is refused before the run starts)."""
    if _is_result(name):
        if np.asarray(name.trajectory_m).ndim != 2 or np.asarray(name.trajectory_m).shape[1] != 3:
            raise ValueError("init: the Result's trajectory_m is not an (N, 3) array")
        return
    if name in (PAPER, REVERSE, STRAIGHT, *TOUR_STARTS):
        return
    if name.startswith("paper@"):
        try:
            float(name.split("@", 1)[1])
        except ValueError:
            raise ValueError(f"init: expected paper@ALTITUDE_M, got {name!r}") from None
        return
    p = Path(name)
    if not (p.is_file() or (p / "result.json").is_file()):
        raise ValueError(f"init: {name!r} is neither paper, paper@Z, reverse, straight, "
                         f"{', '.join(TOUR_STARTS)} nor a saved result (result.json or "
                         f"its folder)")
    check_start(_saved_start(name))


def _saved_start(name: str | os.PathLike[str]) -> Any:
    """The Result saved at ``name`` (a result.json or its folder); ValueError naming
    ``init`` when it cannot be read."""
    from irs_casadi.results import load_result

    p = Path(name)
    try:
        return load_result(p if p.is_file() else p / "result.json")
    except ValueError as exc:
        raise ValueError(f"init: {exc}") from None


def start_trajectory(scenario: Scenario, name: Any,
                     fixed_altitude_m: float | None = None) -> np.ndarray:
    """The flyable (N, 3) start trajectory (m) named ``name`` (module docstring)."""
    check_start(name)
    if name == STRAIGHT:
        return initial.straight_trajectory(scenario, fixed_altitude_m)
    if name == PAPER:
        return initial.initial_trajectory(scenario, fixed_altitude_m=fixed_altitude_m)
    if isinstance(name, str) and name in TOUR_STARTS:
        return initial.initial_trajectory(scenario, fixed_altitude_m=fixed_altitude_m,
                                          order=initial.tour_order(scenario, name))
    if isinstance(name, str) and name.startswith("paper@"):
        return initial.initial_trajectory(scenario, float(name.split("@", 1)[1]),
                                              fixed_altitude_m=fixed_altitude_m)
    if name == REVERSE:
        rev = scenario.replace(t0_m=scenario.tF_m, tF_m=scenario.t0_m)
        traj = initial.initial_trajectory(rev, fixed_altitude_m=fixed_altitude_m)[::-1]
        return initial.project_flight_constraints(scenario, np.ascontiguousarray(traj),
                                                      fixed_altitude_m)
    res = name if _is_result(name) else _saved_start(name)
    traj = np.asarray(res.trajectory_m, dtype=float)
    if traj.shape != (scenario.N, 3):
        from irs_casadi.optimizer import direct

        traj = direct.resample_trajectory(traj, scenario.N)
    return initial.project_flight_constraints(scenario, traj, fixed_altitude_m)


def _run_one(runner: Runner, base: dict[str, Any], scheme_name: str, options: Any,
             start: str) -> Any:
    opts = dataclasses.replace(options, init=start, starts=1)
    return runner(Scenario.from_dict(base), scheme_name, opts)


def run_starts(base: Scenario, scheme_name: str, options: Any, starts: list[str],
               runner: Runner, executor: str = vocabulary.EXECUTOR_PROCESS,
               dask_address: str | None = None,
               progress: Callable[[dict[str, Any]], None] | None = None) -> Any:
    """Run a scheme from each start; the best solved Result, with every start's outcome.

    Parameters
    ----------
    base : the scenario (before the scheme's changes).
    options : ``schemes.RunOptions`` (its ``init`` and ``starts`` are replaced per start).
    starts : start names (:func:`check_start`).
    runner : runs one start, ``runner(scenario, scheme_name, options) -> Result``
        (``schemes.run_scheme``; a module-level function, pickled by name).
    executor : "process" (local pool, one process per start up to the CPU count),
        "serial" or "dask" (``dask_address``: "local" or a scheduler address).
    progress : called as each start finishes with ``{"stage": "start", "start", "index",
        "starts", "status", "total_w", "wall_time_s"}`` and once at the end with
        ``{"stage": "best start", "start", "total_w"}``.

    Returns
    -------
    The Result with the lowest total power among the solved ones (else the first), its
    ``solver["starts"]`` listing start, status, total power and wall time of each.
    """
    check_executor(executor)
    for s in starts:
        check_start(s)
    data = base.to_dict()
    kind = vocabulary.EXECUTOR_SERIAL if len(starts) == 1 else executor
    def row(i: int, r: Any) -> dict[str, Any]:
        return {"start": start_label(starts[i]), "status": r.solver.get("status"),
                "total_w": float(r.objective.get("total_w", float("nan"))),
                "wall_time_s": float(r.solver.get("wall_time_s", float("nan")))}

    def done(i: int, r: Any) -> None:
        if progress is not None:
            progress({"stage": "start", "index": i + 1, "starts": len(starts), **row(i, r)})

    results = run_calls(_run_one, [(runner, data, scheme_name, options, s) for s in starts],
                        kind, workers=max(1, min(len(starts), os.cpu_count() or 1)),
                        dask_workers=min(len(starts), 2), dask_address=dask_address,
                        ordered=False, on_result=done)
    table = [row(i, r) for i, r in enumerate(results)]
    solved = [i for i, r in enumerate(results) if r.solver.get("status") == vocabulary.SOLVED]
    best = min(solved, key=lambda i: results[i].objective["total_w"]) if solved else 0
    out = results[best]
    out.solver["starts"] = table
    out.solver["best_start"] = start_label(starts[best])
    if progress is not None:
        progress({"stage": "best start", "start": table[best]["start"],
                  "status": table[best]["status"], "total_w": table[best]["total_w"]})
    return out
