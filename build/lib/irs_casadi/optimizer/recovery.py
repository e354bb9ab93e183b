"""Recovery from rejected steps and the exact-gain polish of Algorithm 3's phase 2.

Where communication binds, a rejected outer step does not end phase 2 (issue 9):

- a step whose trajectory has no binary design on the exact gains is retried with a
  rate margin for subproblem 2: one slot's rate (``restoration.slot_rate_bps_hz``),
  doubled up to K slots' (``restoration.rounding_cover_bps_hz``); the margin stays for
  the later steps (near the edge it keeps binding);
- any other rejection is retried with the trust radius times ``recovery_shrink``;
- the loop stops after ``max_rejections`` rejections in a row, when the trust region
  collapses, or when a (retried) step still does not decrease the objective.

After phase 2 on a surrogate, where comm power is a visible share of the total, the
*exact-gain polish* runs a few more iterations with subproblem 2 on the exact gains
(:func:`polish_applies`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario

from . import gains, restoration

if TYPE_CHECKING:
    from .alternating import AlternatingSettings


@dataclass
class Recovery:
    """The retry settings of phase 2 and its rejection counters.

    Attributes
    ----------
    base_radius_m : the trust radius of subproblem 2 after an accepted step (m).
    radius_m : the trust radius of the next step (m).
    margin_bps_hz : the rate margin of subproblem 2 (bit/s/Hz; kept after acceptance).
    rejections : rejections in a row; ``worse``: of them, steps without a decrease.
    first_failure : (outer iteration, message) of the first subproblem-2 failure of the
        current run of rejections, None if none.
    """

    base_radius_m: float
    radius_m: float = field(init=False)
    margin_bps_hz: float = 0.0
    rejections: int = 0
    worse: int = 0
    first_failure: tuple[int, str] | None = None

    def __post_init__(self) -> None:
        self.radius_m = self.base_radius_m

    def retry_entry(self) -> dict[str, float] | None:
        """The history's ``"recovery"`` entry of the next step (None: no retry settings)."""
        if self.margin_bps_hz > 0 or self.radius_m != self.base_radius_m:
            return {"rate_margin_bps_hz": self.margin_bps_hz, "trust_radius_m": self.radius_m}
        return None

    def accept(self) -> None:
        """An accepted step: the trust radius and the counters reset, the margin stays."""
        self.radius_m, self.rejections, self.worse = self.base_radius_m, 0, 0
        self.first_failure = None

    def sp2_failed(self, it: int, message: str) -> None:
        """Subproblem 2 failed at outer iteration ``it`` (the first failure is kept)."""
        self.first_failure = self.first_failure or (it, message)

    def reject(self, scenario: Scenario, cause: str, gain_table: Any,
               shrink: float) -> dict[str, Any]:
        """Count a rejection and set the retry; returns the history's ``"rejection"``.

        Parameters
        ----------
        cause : why the step was rejected (``"subproblem 1 ..."``, ``"subproblem 2 ..."``
            or ``"no decrease in the outer objective"``).
        gain_table : callable () -> exact gains at the current trajectory (called only
            for a step without a binary design).
        shrink : factor of the trust radius for the other rejections.
        """
        self.rejections += 1
        if no_design(cause):    # one slot's rate first, doubled up to K slots' (the cover)
            g = gain_table()
            cover = restoration.rounding_cover_bps_hz(scenario, g)
            self.margin_bps_hz = min(max(2.0 * self.margin_bps_hz,
                                         restoration.slot_rate_bps_hz(scenario, g)), cover)
        else:
            self.radius_m *= shrink
            self.worse += cause.startswith("no decrease")
        return {"cause": cause, "retry_rate_margin_bps_hz": self.margin_bps_hz,
                "retry_trust_radius_m": self.radius_m}

    def stop_reason(self, cause: str, settings: AlternatingSettings, max_worse: int) -> str:
        """Why phase 2 stops after this rejection ("" to retry)."""
        if self.worse > max_worse:    # (retries) did not decrease: a local minimum
            return cause + (" (after a retry with a smaller trust region)" if max_worse else "")
        if not settings.recovery or self.rejections > settings.max_rejections:
            return cause if not settings.recovery else \
                f"{cause} ({self.rejections} rejections in a row)"
        if self.radius_m < settings.trajectory.trust_radius_min_m:
            return f"{cause}; the trust region collapsed ({self.radius_m:.3g} m)"
        return ""

    def failure_warning(self, it: int, sp2_status: str, sp2_message: str,
                        initial_only: bool) -> str:
        """The warning of a phase 2 that stopped on a subproblem-2 failure: the best
        accepted iterate (at worst iteration 0, ``initial_only``) is returned."""
        which = ("the initial design (iteration 0, subproblem 1 on the initial "
                 "trajectory)" if initial_only else "the best accepted iterate")
        it0, msg0 = self.first_failure or (it, sp2_message)
        return (f"subproblem 2 {sp2_status} at outer iteration {it0}: {msg0}; {which} is "
                f"returned ({self.rejections} rejections in a row, each retried with a "
                f"smaller trust region)")


def no_design(cause: str) -> bool:
    """True for a rejection because subproblem 1 found no design on the new trajectory."""
    return cause.startswith("subproblem 1") and vocab.SOLVER_FAILURE not in cause


def polish_applies(sp2_provider: gains.GainProvider, settings: AlternatingSettings,
                   objective_w: dict[str, float], stop_reason: str) -> bool:
    """True when the exact-gain polish follows phase 2: on a surrogate, not stopped by the
    time budget, with comm power at least ``polish_comm_share`` of the total."""
    if not settings.polish or settings.polish_iterations == 0:
        return False
    if not isinstance(sp2_provider, gains.SurrogateGains) or stop_reason.startswith("time"):
        return False
    return objective_w["comm_w"] >= settings.polish_comm_share * objective_w["total_w"]

