"""Subproblem 2 (Sec. IV-C, Algorithm 2): 3D trajectory for a fixed schedule and power.

Modules: ``settings`` (TrajectorySettings, TrajectoryResult), ``terms`` (which gains
and rates enter, their true values), ``majorizer`` (flight power model),
``formulations`` (the models of u: affine and big-M, one interface), ``rates``
(rate lower bounds, AD tangents of ``noma.RateModel``), ``model`` (the Opti),
``sca`` (the SCA loop, ``solve_trajectory``); the flight constraints C9-C14 are
built by ``irs_casadi.flight_constraints``.

Problem (schedule s and powers p fixed; the communication power is a constant here):

    minimize   (1/(N-1)) sum_{n<N} P_fly(v[n]),   v[n] = (t[n+1] - t[n]) / tau
    subject to t[1] = t0, t[N] = tF (C10, C11), tmin <= t[n] <= tmax (C12),
               ||v[n+1] - v[n]|| <= amax tau (C13), ||v[n]|| <= vmax (C14),
               (1/N) sum_n r_k[n] >= R_min,k for every user k (C5),

with the outage-guaranteed rates at the fixed powers and u = 1/f at the new position:
SIC / OMA user k: r = log2(1 + p_k / (u_k s2)); non-SIC user k' of slot [k, k']:
r = log2(1 + p_k' / (p_k + u s2)), u = max(u_k'^nsic, u_k^sic) (own decoding and
SIC stage I, PAPER-NOTES 5). Only the velocities that move the UAV between positions
count (PAPER-NOTES 8), so the vertical term nets to G (z_F - z_0) / ((N-1) tau).

SCA (Algorithm 2). At the current trajectory t_j each rate is replaced by its tangent
in u at the true u_j (``data_rate_lower_bound``, a global lower bound because the
rate is convex in u), and u by a model of the gain source:

- ``formulation="affine"`` (default): u(t) ~ u_j + du/dt_j (t - t_j)
  + 0.5 kappa_j |t - t_j|^2 from the provider's value and gradient (for a ReLU
  surrogate: its local affine map, exact inside the activation region) plus a secant
  curvature kappa_j >= 0 (``curvature``; u = 1/f bends upward, so a purely affine
  model overestimates the rates), inside the trust region |t - t_j|_inf <= Delta.
- ``formulation="bigm"``: the paper's big-M model of the ReLU network (C23, C26-C33)
  with relaxed indicators and the SCA-linearized penalties C24a/C25a
  (``indicator_upper_bound``) of weight ``bigm_rho``; big-M constants from interval
  arithmetic over the flight box with the user fixed (PAPER-NOTES 10); neurons that
  the bounds prove always on or off get no indicator. Small N only.

With ``optimize_power`` either formulation also optimizes the powers of the fixed
schedule (C3, C4, concave rate bounds in (t, p), ``rates``).

Both give convex models: the rate tangents are linear and decreasing in u, the model
of u is convex in t, the non-smooth max of the non-SIC user is an epigraph variable,
and the flight power is the convex majorizer B(|v_h|) + I(nu) with
nu <= d_j . v_h, nu >= delta (``flight_majorize``): blade and parasite power B at the
(smoothed) horizontal speed, the decreasing convex induced term I at the projection of
v_h on the current direction d_j (tight at t_j); this is the paper's slack nu with
C21 linearized (``velocity_lower_bound``), for either ``scenario.flight_model``. The
velocities are variables tied to the positions by C9 (linear equalities), which keeps
the stiff C13 rows well conditioned. Each model is one Opti (built once per call, MX
matrix expressions over all slots, parameters changed with ``set_value``) solved by
IPOPT (MUMPS). Candidates are accepted on the TRUE provider values (network forward
pass or exact gain) and the exact flight power, with backtracking along
t_j + alpha (t - t_j) (the flight constraints are convex, so the segment stays
flyable); the trust radius shrinks after a rejection and grows after a good step.

C5 at the input. If the input trajectory violates C5 at the provider's values (e.g. a
surrogate that differs slightly from the exact gains the powers were designed on),
C5 is made elastic: a per-user shortfall s_k >= 0 enters the objective with weight
``rate_penalty_w`` (W per bit/s/Hz), and a step is accepted when it reduces the total
shortfall (or keeps it and lowers the power). Once the shortfall is zero, C5 is hard
and only feasible, power-reducing steps are accepted, so the returned trajectory is
never worse in flight power than the input unless restoring C5 required it. A
shortfall left at the end gives status "infeasible".
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "FORMULATIONS": "settings",
    "FORMULATION_CLASSES": "formulations",
    "STATUSES": "settings",
    "AffineGainModel": "formulations",
    "BigMGainModel": "formulations",
    "GainModel": "formulations",
    "TrajectoryResult": "settings",
    "TrajectorySettings": "settings",
    "solve_trajectory": "sca",
}

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES)
