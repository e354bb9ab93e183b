"""Subproblem 1 (Sec. IV-B, Algorithm 1): user scheduling and power allocation.

For a fixed trajectory the outage-guaranteed gains f (W/W) of every user, slot and
role are numbers; this module chooses per slot one *option* (idle, OMA user k, or the
NOMA pair [k SIC, k' non-SIC]) and the powers, minimizing the average communication
power subject to the average-rate targets (C5), the per-slot peak power (C4) and
C2 (at most one option per slot).

Pipeline of :func:`solve_scheduling` (``method="sca"``, the paper's Algorithm 1):

1. **Checks** (cheap, exact): each user alone in every slot at peak power, and a
   joint weighted time-sharing bound. A failing check returns ``status="infeasible"``
   with a message naming the binding users.
2. **Lagrangian time-sharing heuristic** (NumPy). For rate prices lambda_k every slot
   independently picks the option minimizing P - sum_k lambda_k r_k; the per-option
   minimizer is closed form, peak power included (``dual.option_response``). The
   prices maximize a smoothed dual (L-BFGS-B, temperature continuation). It gives a
   binary schedule and the dual value, a *lower bound* on the optimal average
   communication power (weak duality): ``lower_bound_w``.
3. **Exact power for a binary schedule.** Written in the per-slot rates the power of
   a slot is convex (OMA: (2^r - 1)/a; NOMA: (2^(r1+r2) - 1)/a + (2^r2 - 1)(1/b - 1/a)
   with b <= a), so the fixed-schedule problem is convex; IPOPT solves it in the rates
   (``power.PowerModel``) and returns its global optimum.
4. **SCA** (CasADi ``Opti``/IPOPT) on the paper's ``sub_1_final``: relaxed s in [0, 1]
   (C1b), C2, the big-M rows C17-C20 for p~ = s p, C3, C4, C5 with the perspective
   rates, the penalty zeta (s - s^2) upper-bounded by its tangent (``s_up``, sign
   corrected) and the non-SIC rate's subtracted concave term by its tangent
   (``r_up``). Started at the heuristic's binary allocation (feasible, so the SCA, a
   majorization-minimization, cannot end above it); one model per column structure,
   re-solved with the linearization points as parameters, warm-started.
5. **Rounding** (argmax of s per slot) and the exact power re-solve; the better of
   the rounded SCA schedule and the heuristic's is returned (``source``).
6. If the certified gap to ``lower_bound_w`` still exceeds ``gap_tol`` (happens at
   small N per user, mostly OMA-only), a local search (one-slot changes, two-slot
   swaps) improves the schedule; moves are screened exactly by weak duality and
   evaluated by the fixed-schedule dual value (``dual.fixed_value``).

A schedule that cannot meet the targets (rounding can starve a user when peak power
binds) is repaired before any IPOPT solve (``search.repair``): IPOPT is never asked to
prove infeasibility, which it does poorly.

Rates (outage-guaranteed, eqs. ``r_kn``, ``r_kn_2``) of a slot [k, k'] (k SIC):
r_k = log2(1 + p_k f_k^sic / s2), r_k' = log2(1 + p_k' g / (p_k g + s2)) with
g = min(f_k'^nsic, f_k^sic): the min enforces SIC stage I (PAPER-NOTES 5), because
the SIC user must decode the non-SIC user's message first, with its own gain. OMA:
log2(1 + p f^oma / s2).

Internally powers are in units of a reference power ``P_u`` (the heuristic's average
communication power), gains as P_u f / s2 (with the literal 1 Hz bandwidth f / s2 is
1e4..1e7 and powers are milliwatts); all reported values are SI.
``method="dual"`` skips the SCA (steps 1-3 and 6 only); so does ``method="sca"`` when
the heuristic's allocation is already certified within ``sca_gap_tol`` (default 1e-4) of
the lower bound of step 2, since the SCA could then save at most that fraction.

Modules (one concept each): ``settings`` (SchedulingSettings), ``result``
(SchedulingResult), ``problem`` (normalized gains, options table), ``proofs``
(infeasibility certificates, step 1), ``dual`` (step 2 and the fixed-schedule dual),
``search`` (repair, local search), ``power`` (step 3), ``sca`` (step 4),
``rounding`` (step 5), ``solver`` (IPOPT options and the model cache), ``solve``
(the driver). The rate formulas live in ``noma.RateModel``, the schedule decoding in
``schedule.Schedule``.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "METHODS": "settings",
    "MODEL_CACHE": "solver",
    "ROUNDING_RULES": "settings",
    "STATUSES": "settings",
    "SchedulingResult": "result",
    "SchedulingSettings": "settings",
    "allocated_rates_bps_hz": "power",
    "option_users": "problem",
    "solve_power": "solve",
    "solve_scheduling": "solve",
}
_MODULES = ("timesharing",)

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
