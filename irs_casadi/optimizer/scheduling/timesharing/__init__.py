"""Time-sharing relaxation of subproblem 1 on a fixed trajectory: margin, proof, rounding.

For fixed gains, slot n can use one *option* (OMA user k, or the NOMA pair [k SIC,
k' non-SIC]) at a power of at most P_peak. At peak power an option's achievable rates
form a convex region R_no (OMA: the interval r <= log2(1 + a); NOMA, with
a = P f_k^sic / s2 and b = P min(f_k'^nsic, f_k^sic) / s2 <= a and the SIC user's
power share x in [0, 1]: r1 = log2(1 + a x), r2 = log2((1 + b) / (1 + b x)), concave
boundary since b <= a). Letting each slot split its time over options and boundary
points gives the *time-sharing relaxation*; its largest common rate margin

    t* = max  min_k (1/N) sum_n r_k[n] - R_min,k     over time-sharing allocations

is an LP over slot shares. It is solved by column generation (:func:`relax`): HiGHS
solves the LP over the columns found so far, and the exact pricing oracle
(:func:`weighted_best_split`, closed form over the continuous region) adds each slot's
best boundary point for the LP's rate prices lambda (sum lambda = 1). Weak duality
gives the certified upper bound

    t* <= (1/N) sum_n max_o max_{r in R_no} lambda . r - lambda . R_min,

so ``bound_bps_hz < 0`` is a *proof* that no schedule, binary or time-shared, with
any powers up to the peak meets the targets on this trajectory (the message names the
weights). The LP's basic solution splits at most about K slots between different
options; :func:`round_binary` fixes the others and decides the split slots by a tiny
MILP (HiGHS) that maximizes the binary margin, with the power split inside each
option left continuous (a convex combination of boundary points of one option is
achievable in one slot). A non-negative binary margin gives a binary schedule with
powers at most the peak that meets every target; the exact minimal powers are then
the power re-solve's job (``scheduling.solve_power``). When the relaxation is
feasible but the binary margin is negative, the rounding failed: say that, not
"infeasible".

Modules: ``options`` (the per-slot options at peak power, their rate regions and
the closed-form pricing), ``relaxation`` (the column-generation LP, ``relax``, and
``smallest_refuted_scale``), ``rounding`` (the rounding MILP, ``round_binary``, ``binary_design``).

Units: gains W/W, rates bit/s/Hz, powers W; inside, powers in units of P_peak.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "Options": "options",
    "Rounded": "rounding",
    "TimeSharing": "relaxation",
    "TimeSharingSettings": "relaxation",
    "binary_design": "rounding",
    "boundary_rates": "options",
    "build_options": "options",
    "relax": "relaxation",
    "relax_options": "relaxation",
    "round_binary": "rounding",
    "smallest_refuted_scale": "relaxation",
    "weighted_best_split": "options",
}

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES)
