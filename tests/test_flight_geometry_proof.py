"""The flight-geometry proof of infeasibility (``feasibility.flight_geometry_proof``):
it applies exactly when no trajectory can reach tF in time."""

from __future__ import annotations

import numpy as np
import pytest

from irs_casadi.certificate import evaluation
from irs_casadi.optimizer import feasibility
from irs_casadi.optimizer import initial_trajectories as initial
from irs_casadi.system.scenario import Scenario

D = float(np.hypot(500.0, 500.0))      # default |tF - t0| (m)


def test_proof_names_the_numbers():
    p = feasibility.flight_geometry_proof(Scenario(N=40, T_s=10.0))
    assert p is not None and p.name == "start-to-end distance"
    assert "707.107 m" in p.message and "292.5 m" in p.message and "30 m/s" in p.message
    assert "np." not in p.message
    with pytest.raises(feasibility.InfeasibleError, match="start-to-end distance"):
        feasibility.check(Scenario(N=40, vmax_mps=1.0))


@pytest.mark.parametrize("n", [2, 3, 40, 500])
def test_threshold_is_exactly_the_reach(n):
    # reach = (N - 1) tau vmax = vmax T (N - 1) / N
    t_min = D / 30.0 * n / (n - 1)
    assert feasibility.flight_geometry_proof(Scenario(N=n, T_s=t_min * (1 + 1e-6))) is None
    assert feasibility.flight_geometry_proof(Scenario(N=n, T_s=t_min * (1 - 1e-6))) is not None
    assert feasibility.reach_m(Scenario(N=n, T_s=t_min)) == pytest.approx(D, rel=1e-12)


@pytest.mark.parametrize("T_s", [24.2, 30.0])
def test_no_proof_means_the_straight_line_is_flyable(T_s):
    sc = Scenario(N=40, T_s=T_s)
    assert feasibility.flight_geometry_proof(sc) is None
    t = initial.straight_trajectory(sc)
    idle = np.full((sc.N, 2), -1)
    zeros = np.zeros((sc.N, sc.K))
    cert = evaluation.certify({"scenario": sc, "trajectory_m": t, "schedule": idle,
                               "power_w": zeros, "rate_bps_hz": zeros})
    for name in ("C10", "C11", "C12", "C13", "C14"):
        assert cert.check(name).passed is True, name


def test_with_a_proof_the_straight_line_breaks_the_speed_limit():
    sc = Scenario(N=40, T_s=24.0)
    assert feasibility.flight_geometry_proof(sc) is not None
    speed = np.linalg.norm(np.diff(initial.straight_trajectory(sc), axis=0), axis=1)
    assert speed.max() / sc.tau_s > sc.vmax_mps
