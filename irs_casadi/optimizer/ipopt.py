"""One home for IPOPT: settings, options, return statuses, a solve with the interrupt check,
and an explicit cache of built Opti models.

- ``IpoptSettings`` holds the IPOPT fields every optimizer settings class shares
  (``SchedulingSettings``, ``TrajectorySettings`` and ``DirectSettings`` extend it);
  ``PROJECTION_SETTINGS`` are those of the projection onto the flight constraints.
- ``ipopt_options`` builds the IPOPT option dict (the warm-start set of CASADI-NOTES
  when ``warm``); ``use_ipopt`` attaches IPOPT to an Opti with the CasADi plugin options
  every model here uses.
- ``solve_opti`` solves an Opti, never raises for a solver failure, reports the status,
  iteration count and wall time, and calls ``interrupt.check()`` after the solve (a
  Ctrl-C that IPOPT swallowed surfaces as KeyboardInterrupt, not as a failure).
- ``sign_corrected_hessian`` builds the Hessian of the Lagrangian with every one-sided
  inequality's multiplier given its dual-feasible sign (|y_i| for an upper bound,
  -|y_i| for a lower one), for ``use_ipopt``'s ``hess_lag`` (a search-direction change,
  not a tolerance: at every KKT point it is the exact Hessian).
- ``ModelCache`` is a small LRU of built models keyed on the problem structure. It
  holds models only: no warm-start state is carried between calls by the cache; a
  caller that re-uses a model for an unrelated problem resets its initial values and
  duals itself.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from irs_casadi.common import interrupt, native_output, validation

#: IPOPT return statuses counted as solved.
OK_STATUSES: frozenset[str] = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})

#: Warm-start options (CASADI-NOTES: one re-solve went from 157 to 16 iterations).
#: ``warm_start_same_structure`` is left out on purpose (casadi issue 3666).
WARM_START_OPTIONS: Mapping[str, Any] = {
    "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
    "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-6}


#: MUMPS workspace: MUMPS's own default of 20 % over its estimate instead of IPOPT's
#: 1000 % (``mumps_mem_percent``). Not a tolerance: the factorizations and every
#: iterate are the same; IPOPT doubles the workspace and refactorizes if MUMPS runs
#: short. The 1000 % workspace cost system time (page faults) that grows with N
#: (docs/performance.md, issue 19).
MUMPS_OPTIONS: Mapping[str, Any] = {"mumps_mem_percent": 20}


def ipopt_options(*, max_iter: int, tol: float, print_level: int = 0,
                  linear_solver: str = "mumps", hsllib: str | None = None,
                  warm: bool = False, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """IPOPT options (the ``ipopt.*`` dict of ``Opti.solver``).

    Parameters
    ----------
    max_iter, tol : IPOPT ``max_iter`` and ``tol``.
    print_level : IPOPT ``print_level`` (0 silent); the banner is always suppressed.
    linear_solver : "mumps" (shipped), or an HSL solver ("ma27", "ma57") with ``hsllib``.
    hsllib : path of a user's HSL library, optional.
    warm : add ``WARM_START_OPTIONS``.
    extra : further options, applied last (they override the ones above).

    Raises
    ------
    ValueError naming the argument when ``max_iter`` < 1, ``tol`` <= 0 or
    ``print_level`` is outside 0..12.
    """
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter: must be an integer >= 1, got {max_iter!r}")
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not tol > 0:
        raise ValueError(f"tol: must be a number > 0, got {tol!r}")
    if isinstance(print_level, bool) or print_level not in range(13):
        raise ValueError(f"print_level: must be an integer in 0..12, got {print_level!r}")
    opts: dict[str, Any] = {"print_level": int(print_level), "sb": "yes",
                            "max_iter": int(max_iter), "tol": float(tol),
                            "linear_solver": linear_solver}
    if linear_solver == "mumps":
        opts.update(MUMPS_OPTIONS)
    if hsllib:
        opts["hsllib"] = hsllib
    if warm:
        opts.update(WARM_START_OPTIONS)
    if extra:
        opts.update(dict(extra))
    return opts


@dataclass(frozen=True)
class IpoptSettings:
    """IPOPT settings shared by the optimizer's settings classes (validated).

    A settings class extends it and may change the defaults of ``ipopt_max_iter`` and
    ``ipopt_tol``; errors start with the field name.

    Attributes
    ----------
    ipopt_max_iter : IPOPT ``max_iter`` (integer >= 1).
    ipopt_tol : IPOPT ``tol`` (> 0).
    linear_solver : IPOPT linear solver ("mumps"; "ma27"/"ma57" need ``hsllib``).
    hsllib : path of a user's HSL library, optional.
    """

    ipopt_max_iter: int = 500
    ipopt_tol: float = 1e-6
    linear_solver: str = "mumps"
    hsllib: str | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "ipopt_max_iter", validation.integer("ipopt_max_iter", self.ipopt_max_iter))
        set_(self, "ipopt_tol", validation.positive("ipopt_tol", self.ipopt_tol))
        if not isinstance(self.linear_solver, str) or not self.linear_solver:
            raise ValueError(f"linear_solver: expected a solver name, got {self.linear_solver!r}")
        if self.hsllib is not None and not isinstance(self.hsllib, str):
            raise ValueError(f"hsllib: expected None or a path, got {self.hsllib!r}")

    def options(self, *, print_level: int = 0, warm: bool = False,
                extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The IPOPT option dict of these settings (:func:`ipopt_options`)."""
        return ipopt_options(max_iter=self.ipopt_max_iter, tol=self.ipopt_tol,
                             print_level=print_level, linear_solver=self.linear_solver,
                             hsllib=self.hsllib, warm=warm, extra=extra)


#: IPOPT settings of the least-squares projection onto the flight constraints C9-C14
#: (``initial_trajectories.project_flight_constraints``).
PROJECTION_SETTINGS = IpoptSettings(ipopt_max_iter=3000, ipopt_tol=1e-9)


def sign_corrected_hessian(opti: ca.Opti) -> ca.Function:
    """Hessian of the Lagrangian of ``opti``'s NLP with sign-corrected multipliers.

    IPOPT keeps the multiplier y_i of a general constraint free during the iterations;
    on a convex model a row g_i <= ub with y_i < 0 (or g_i >= lb with y_i > 0) adds
    negative curvature, and IPOPT then regularizes the Newton matrix for many
    iterations (the first SP2 solve of the default run: 121 IPOPT iterations, most of
    them regularized; docs/performance.md). This Hessian takes |y_i| for rows with only
    an upper bound and -|y_i| for rows with only a lower bound (CasADi's sign
    convention: y_i >= 0 at an active upper bound); rows with two bounds and equalities
    keep y_i. At every KKT point the multipliers have those signs already, so it equals
    the exact Hessian there: the KKT conditions, tolerances and stopping tests are
    IPOPT's own; only the path changes. (Clipping the wrong-signed multipliers to 0
    instead removes curvature that nothing else supplies near the solution: measured at
    N = 4000, an SP2 solve then took 170 iterations instead of 56.)

    For the NLP that ``use_ipopt`` attaches (``detect_simple_bounds`` on): its rows are
    the ones ``casadi.detect_simple_bounds`` keeps as general constraints. Build it
    after the last constraint is added; bounds are classified by their values at
    parameters 0 (an infinite bound is a constant).

    Returns
    -------
    casadi.Function (x, p, lam_f, lam_g) -> upper triangle of the Hessian, the
    ``hess_lag`` plugin option of IPOPT.
    """
    x, p, g = opti.x, opti.p, opti.g
    keep, *_ = ca.detect_simple_bounds(x, p, g, opti.lbg, opti.ubg)
    keep = [int(i) for i in keep]
    bounds = ca.Function("bounds", [p], [opti.lbg, opti.ubg])
    lb, ub = (np.asarray(ca.DM(b), dtype=float).reshape(-1)[keep]
              for b in bounds(np.zeros(p.numel())))
    upper = np.isfinite(ub) & ~np.isfinite(lb)
    lower = np.isfinite(lb) & ~np.isfinite(ub)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", len(keep))
    lam = (ca.DM(upper.astype(float)) * ca.fabs(lam_g)
           - ca.DM(lower.astype(float)) * ca.fabs(lam_g)
           + ca.DM((~upper & ~lower).astype(float)) * lam_g)
    lagrangian = lam_f * opti.f
    if keep:
        lagrangian = lagrangian + ca.dot(lam, g[keep])
    hess = ca.triu(ca.hessian(lagrangian, x)[0])
    return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


def use_ipopt(opti: ca.Opti, options: Mapping[str, Any], *, expand: bool = False,
              plugin: Mapping[str, Any] | None = None,
              hess_lag: ca.Function | None = None) -> None:
    """Attach IPOPT with ``options`` (from ``ipopt_options``) to ``opti``.

    Plugin options: no timing print, simple bounds detected, ``expand`` (never for a
    model that contains a network, CASADI-NOTES), ``hess_lag`` (e.g.
    :func:`sign_corrected_hessian`) as IPOPT's Hessian of the Lagrangian, then
    ``plugin`` applied last. Calling it again rebuilds the solver.
    """
    opts: dict[str, Any] = {"print_time": False, "detect_simple_bounds": True}
    if expand:
        opts["expand"] = True
    if hess_lag is not None:
        opts["hess_lag"] = hess_lag
    if plugin:
        opts.update(dict(plugin))
    opti.solver("ipopt", opts, dict(options))


@dataclass
class SolveOutcome:
    """Outcome of one IPOPT solve.

    Attributes
    ----------
    sol : the solution (``OptiSol``) when ``ok``, else None.
    last : the solution when ``ok``, else ``opti.debug`` (the last iterate, for
        diagnostics and for reading a rejected candidate); None if even that is missing.
    status : IPOPT return status ("unknown" when the solver gave none).
    iterations : IPOPT iteration count (0 when unknown).
    wall_time_s : wall time of the solve (s).
    ok : ``status`` is in ``OK_STATUSES``.
    """

    sol: Any
    last: Any
    status: str
    iterations: int
    wall_time_s: float
    ok: bool


def solve_opti(opti: ca.Opti, *, limited: bool = False) -> SolveOutcome:
    """Solve ``opti`` with its attached solver; a solver failure is a status, never hidden.

    Parameters
    ----------
    opti : an Opti with IPOPT attached (``use_ipopt``).
    limited : use ``solve_limited`` (returns at iteration or time limits instead of
        raising); other failures are caught either way.

    Returns
    -------
    SolveOutcome; ``ok`` only for a status in ``OK_STATUSES``.

    Raises
    ------
    KeyboardInterrupt when SIGINT arrived during the solve (``interrupt.check``).
    """
    t0 = time.perf_counter()
    try:
        # CasADi's own "KeyboardInterruptException" warning on a signal is not printed:
        # interrupt.check raises the interrupt itself just below
        with native_output.stderr_without():
            sol = opti.solve_limited() if limited else opti.solve()
    except RuntimeError:
        sol = None
    wall = time.perf_counter() - t0
    interrupt.check()   # a Ctrl-C inside IPOPT surfaces here, not as a solver failure
    try:
        stats = opti.stats()
    except RuntimeError:
        stats = {}
    status = str(stats.get("return_status", "unknown"))
    ok = sol is not None and status in OK_STATUSES
    last = sol
    if sol is None:
        try:
            last = opti.debug
        except RuntimeError:
            last = None
    return SolveOutcome(sol=sol if ok else None, last=last, status=status,
                        iterations=int(stats.get("iter_count", 0)), wall_time_s=wall, ok=ok)


class ModelCache:
    """Explicit LRU cache of built models (e.g. Opti models keyed on their structure).

    Holds models only. A cached model keeps whatever initial values and duals its last
    user set: a caller solving an unrelated problem sets them again before solving.

    Parameters
    ----------
    maxsize : number of models kept (>= 1).
    """

    def __init__(self, maxsize: int = 4) -> None:
        if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 1:
            raise ValueError(f"maxsize: must be an integer >= 1, got {maxsize!r}")
        self.maxsize = maxsize
        self._models: OrderedDict[Hashable, Any] = OrderedDict()
        self.builds = 0      # number of models built (for tests and benchmarks)

    def get(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """The model under ``key``, built with ``build()`` on a miss (evicting the least
        recently used model beyond ``maxsize``)."""
        if key in self._models:
            self._models.move_to_end(key)
            return self._models[key]
        model = build()
        self.builds += 1
        self._models[key] = model
        while len(self._models) > self.maxsize:
            self._models.popitem(last=False)
        return model

    def clear(self) -> None:
        """Drop every cached model."""
        self._models.clear()

    def __len__(self) -> int:
        return len(self._models)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._models
