"""The optimizer (Sec. IV): gain providers, IPOPT helper, flight constraints,
subproblem 1 (``scheduling``), subproblem 2 (``trajectory``), Algorithm 3
(``alternating``) with its stopping rules, starts and recovery, the direct NLP, phase 1
and the proofs of infeasibility.

``initial_trajectory`` is the module of the starts (its function of the same name is
``initial_trajectory.initial_trajectory``: a submodule import binds the package
attribute, so the surface cannot give the function that name).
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
    "polyline_trajectory": "initial_trajectory",
    "project_flight_constraints": "initial_trajectory",
    "relative_tol": "stopping",
    "straight_trajectory": "initial_trajectory",
    "visiting_order": "initial_trajectory",
}
_MODULES = ("alternating", "direct", "feasibility", "flight_constraints", "gains",
            "initial_trajectory", "ipopt", "restoration", "scheduling", "stopping",
            "trajectory")

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
