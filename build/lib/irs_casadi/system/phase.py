"""Theorem 1: the closed-form IRS phase policy (paper eq. ``phase_shift``).

In a slot where GU k is the SIC (or OMA) user, every element is rotated so that the
cascaded LoS path adds coherently to the direct LoS path of GU k:

    phi_m = 2 pi Delta/lambda [(m_x-1)(u_x^RG - u_x^RA) + (m_y-1)(u_y^RG - u_y^RA)]
            + 2 pi/lambda (d^AR + d_k^RG - d_k^AG)     (mod 2 pi).

This maximizes |E[h_k]| over all phase vectors (proved numerically in the tests).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import channel, geometry
from .scenario import Scenario


def theorem1_phases_rad(scenario: Scenario, t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """IRS phases aligning the reflected LoS with the direct LoS of ``user_m``.

    Parameters
    ----------
    t_m : array (B, 3) or (3,), UAV positions (m).
    user_m : array (B, 3) or (3,), the SIC/OMA user's position (m).

    Returns
    -------
    array (B, M) of phases in [0, 2 pi) (rad).
    """
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = np.atleast_2d(np.asarray(user_m, dtype=float))
    t, u = np.broadcast_arrays(t, u)
    psi = channel.cascaded_los_phase_rad(scenario, t, u)
    direct = -2.0 * np.pi * geometry.distance_m(t, u) / scenario.wavelength_m
    return np.mod(direct[:, None] - psi, 2.0 * np.pi)


def schedule_phases_rad(scenario: Scenario, trajectory_m: ArrayLike,
                        schedule: ArrayLike) -> np.ndarray:
    """Phases of every slot implied by a schedule (aligned to the SIC/OMA user).

    Parameters
    ----------
    trajectory_m : array (N, 3).
    schedule : int array (N, 2) of [SIC-or-OMA user, non-SIC user]; -1 marks an idle slot.

    Returns
    -------
    array (N, M) (rad); idle slots get zeros.
    """
    t = np.asarray(trajectory_m, dtype=float)
    sched = np.asarray(schedule, dtype=int)
    out = np.zeros((t.shape[0], scenario.M))
    served = sched[:, 0] >= 0
    if np.any(served):
        out[served] = theorem1_phases_rad(scenario, t[served], scenario.users[sched[served, 0]])
    return out
