"""The project's vocabulary: every status, role, scheme, formulation, executor and schema
name, written once. Modules compare against these names, never against literals of
their own.
"""

from __future__ import annotations

# outcomes of a run (Result.solver["status"], AlternatingOutcome.status, sweep records)
SOLVED = "solved"
INFEASIBLE = "infeasible"
NO_FEASIBLE_DESIGN = "no_feasible_design"
SOLVER_FAILURE = "solver_failure"
#: subproblem 1: the relaxation meets the targets, its binary rounding does not
ROUNDING_FAILED = "rounding_failed"
#: a sweep run that raised (bad input found late, a crash): its reason is printed
ERROR = "error"
RUN_STATUSES = (SOLVED, INFEASIBLE, NO_FEASIBLE_DESIGN, SOLVER_FAILURE)

# roles of a served user in a slot (which gain and outage level apply)
ROLE_OMA = "oma"
ROLE_SIC = "sic"
ROLE_NSIC = "nsic"
#: perfect CSI: pure LoS, aligned (analytic, no network)
ROLE_PCSI = "pcsi"
#: the roles a schedule assigns, in the order of ``Schedule`` role codes 0, 1, 2
SCHEDULE_ROLES = (ROLE_OMA, ROLE_SIC, ROLE_NSIC)
ROLES = (*SCHEDULE_ROLES, ROLE_PCSI)

# schemes of Sec. V
SCHEMES = ("ps", "oma", "ni", "cfa", "pcsi", "st")

# subproblem 2
FORMULATIONS = ("affine", "bigm")
GAIN_SOURCES = ("surrogate", "exact")
SP2_POWER_MODES = ("joint", "fixed")

# where independent runs (starts, sweep points) execute
EXECUTORS = ("process", "serial", "dask")

# schema names of the files the project writes
RESULT_SCHEMA = "irs-casadi/result/v1"
CERTIFICATE_SCHEMA = "irs-casadi/certificate/v1"
REFERENCE_SCHEMA = "irs-casadi/reference/v1"
