"""Memory a run needs, checked before anything is built.

``estimate_bytes`` is an upper estimate of the peak resident memory of one run (the
optimizer's models and IPOPT's sparse factorizations grow linearly in the number of
(slot, user) pairs; the certificate's Monte-Carlo works in chunks of a fixed budget).
Calibration (``/usr/bin/time -v python -m irs_casadi.solve --no-plot --quiet
--realizations 50 N=<n>``, K = 3, 2 cores, 24 GiB): peak RSS 273 MB at N = 500 and
480 MB at N = 2000; with the reworked subproblem 2, 2.65 GB at N = 5000 (resident
memory in outer iteration 2), i.e. growth faster than linear above N = 2000. The
estimate takes 300 MB plus 200 kB per (slot, user): 3.3 GB at N = 5000.
``check_size`` refuses a scenario whose estimate exceeds the machine's physical memory,
naming N, so an impossible size fails in a second instead of after minutes of building.
"""

from __future__ import annotations

import os

from irs_casadi.system import Scenario

BASE_BYTES = 300 * 10**6
BYTES_PER_SLOT_USER = 200 * 10**3


def estimate_bytes(scenario: Scenario) -> float:
    """Upper estimate of a run's peak resident memory (bytes)."""
    return BASE_BYTES + BYTES_PER_SLOT_USER * float(scenario.N) * scenario.K


def physical_bytes() -> float:
    """Physical memory of this machine (bytes); infinity when unknown."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return float("inf")


def check_size(scenario: Scenario, *, limit_bytes: float | None = None) -> None:
    """ValueError naming N when a run of ``scenario`` cannot fit in memory.

    Parameters
    ----------
    scenario : the scenario to run.
    limit_bytes : memory available to the run (bytes); default the physical memory.
    """
    limit = physical_bytes() if limit_bytes is None else float(limit_bytes)
    need = estimate_bytes(scenario)
    if need > limit:
        n_max = max(int((limit - BASE_BYTES) / (BYTES_PER_SLOT_USER * scenario.K)), 0)
        raise ValueError(f"N: {scenario.N} slots with K = {scenario.K} users need about "
                         f"{need / 2**30:.3g} GiB, more than the {limit / 2**30:.3g} GiB of "
                         f"this machine (at most N = {n_max} fits)")
