"""The optimizer (Sec. IV): gain providers, IPOPT helper, flight constraints,
subproblem 1 (``scheduling``), subproblem 2 (``trajectory``), Algorithm 3
(``alternating``) with its stopping rules, starts and recovery, the direct NLP, phase 1
and the proofs of infeasibility.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "AlternatingOutcome": "alternating",
    "AlternatingSettings": "alternating",
    "AnyOf": "stopping",
    "DirectSettings": "direct",
    "ExactGains": "gains",
    "GainProvider": "gains",
    "IpoptSettings": "ipopt",
    "MaxIterations": "stopping",
    "PerfectCsiGains": "gains",
    "RelativeChange": "stopping",
    "RestorationSettings": "restoration",
    "StoppingRule": "stopping",
    "SurrogateGains": "gains",
    "TimeBudget": "stopping",
    "alternate": "alternating",
    "default_stopping": "stopping",
    "initial_or_straight": "initial_trajectories",
    "initial_trajectory": "initial_trajectories",
    "polyline_trajectory": "initial_trajectories",
    "project_flight_constraints": "initial_trajectories",
    "relative_tol": "stopping",
    "straight_trajectory": "initial_trajectories",
    "visiting_order": "initial_trajectories",
}
_MODULES = ("alternating", "cell_gains", "direct", "feasibility", "flight_constraints",
            "gains", "initial_trajectories", "ipopt", "motion_bound", "restoration",
            "scheduling", "stopping", "trajectory")

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
