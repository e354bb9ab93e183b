"""Two users at the same position cost the same order of work as two users 1 m apart
(issue 18 item 12): interchangeable users tie in subproblem 1's dual heuristic, which
gave every tied slot to one user (repair, then thousands of local-search evaluations)."""

from __future__ import annotations

import numpy as np
import pytest

from irs_casadi.optimizer import ExactGains, initial_trajectory
from irs_casadi.optimizer.scheduling import SchedulingSettings, solve_scheduling
from irs_casadi.system import Scenario

N_SLOTS = 40
FAR_USER_M = (100.0, 450.0, 0.0)


def _scenario(offset_m: float) -> Scenario:
    """Users 0 and 1 ``offset_m`` apart along x, user 2 far away."""
    return Scenario(N=N_SLOTS, users_m=((300.0, 150.0, 0.0), (300.0 + offset_m, 150.0, 0.0),
                                        FAR_USER_M))


def _sp1_work(res) -> int:
    """IPOPT iterations of the SCA, local-search evaluations and repair moves of SP1."""
    ipopt = sum(int(h.get("ipopt_iter") or 0) for h in res.history or [])
    t = res.timings_s or {}
    return ipopt + int(t.get("local_search_evals", 0)) + int(t.get("repair_moves", 0))


def _sp1(offset_m: float):
    # the SCA always (sca_gap_tol = 0): the work of both cases is compared stage by stage;
    # by default the SCA is skipped where the heuristic is certified (users 1 m apart)
    s = _scenario(offset_m)
    return s, solve_scheduling(s, ExactGains(s).gain_table(initial_trajectory(s)),
                               SchedulingSettings(sca_gap_tol=0.0))


def test_coincident_users_cost_subproblem_1_the_work_of_users_1_m_apart():
    s_same, same = _sp1(0.0)
    _, apart = _sp1(1.0)
    assert same.status == apart.status == "solved"
    assert len(same.history) <= 2 * len(apart.history)           # SCA iterations
    assert _sp1_work(same) <= 3 * _sp1_work(apart)
    # the heuristic already shares the slots between the two coincident users
    assert same.heuristic_comm_power_w <= same.comm_power_w * (1 + SchedulingSettings().gap_tol)
    served = [np.count_nonzero(np.any(same.schedule == k, axis=1)) for k in range(s_same.K)]
    assert min(served) > 0
    assert same.comm_power_w == pytest.approx(apart.comm_power_w, rel=0.05)


def _run_work(offset_m: float) -> dict[str, int]:
    from irs_casadi.workflows import schemes

    res = schemes.run_scheme(_scenario(offset_m), "ps", schemes.RunOptions())
    outer = [h for h in res.history if h.get("iteration", 0) > 0]
    return {
        "outer": len(outer),
        "sp1_sca": sum(h["sp1"]["sca_iterations"] for h in res.history if h.get("sp1")),
        "sp2_sca": sum(h["sp2"]["sca_iterations"] for h in outer if h.get("sp2")),
        "sp1_ipopt": sum(int(i.get("ipopt_iter") or 0) for h in res.history if h.get("sp1")
                         for i in h["sp1"]["inner"]),
        "sp2_ipopt": sum(int(i.get("ipopt_iterations") or 0) for h in outer if h.get("sp2")
                         for i in h["sp2"]["inner"]),
    }


@pytest.mark.slow
def test_coincident_users_cost_the_solve_the_work_of_users_1_m_apart():
    """The README's solve (N = 40): outer, SCA and IPOPT iteration counts of the same
    order for coincident and 1 m apart users."""
    same, apart = _run_work(0.0), _run_work(1.0)
    for key in same:
        assert same[key] <= 3 * max(apart[key], 1) + 2, (key, same, apart)
