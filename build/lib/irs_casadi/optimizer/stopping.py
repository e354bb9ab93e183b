"""Stopping rules of Algorithm 3 (the outer loop): composable with ``|``.

``RelativeChange(1e-3) | MaxIterations(10) | TimeBudget(60)`` stops at the first rule
that fires and names it. A rule sees the list of accepted objectives (W; entry 0 is the
initial design) and the elapsed wall time (s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from irs_casadi.common import validation


class StoppingRule:
    """A termination criterion over the list of accepted objectives (W)."""

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        """Return a short reason string when the loop should stop, else None."""
        raise NotImplementedError

    def __or__(self, other: StoppingRule) -> AnyOf:
        return AnyOf((self, other))


@dataclass(frozen=True)
class AnyOf(StoppingRule):
    """Stop when any of the rules fires."""

    rules: tuple[StoppingRule, ...]

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        for rule in self.rules:
            r = rule.reason(objectives_w, elapsed_s)
            if r is not None:
                return r
        return None

    def __or__(self, other: StoppingRule) -> AnyOf:
        return AnyOf((*self.rules, other))


@dataclass(frozen=True)
class RelativeChange(StoppingRule):
    """|P^j - P^(j-1)| / P^j <= tol (epsilon_3 of Algorithm 3)."""

    tol: float = 1e-4

    def __post_init__(self) -> None:
        validation.positive("tol", self.tol)

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        if len(objectives_w) >= 2:
            a, b = objectives_w[-2], objectives_w[-1]
            if abs(a - b) <= self.tol * abs(b):
                return f"relative change {abs(a - b) / abs(b):.2e} <= {self.tol:g}"
        return None


@dataclass(frozen=True)
class MaxIterations(StoppingRule):
    """At most ``n`` outer iterations (I_3,max)."""

    n: int = 10

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", validation.integer("n", self.n))

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        done = len(objectives_w) - 1    # objectives_w[0] is the initial design (iteration 0)
        return f"max iterations {self.n}" if done >= self.n else None


@dataclass(frozen=True)
class TimeBudget(StoppingRule):
    """Stop starting new iterations after ``seconds`` of wall time."""

    seconds: float = 600.0

    def __post_init__(self) -> None:
        validation.positive("seconds", self.seconds)

    def reason(self, objectives_w: Sequence[float], elapsed_s: float) -> str | None:
        if elapsed_s >= self.seconds:
            return f"time budget {self.seconds:g} s"
        return None


def default_stopping() -> StoppingRule:
    """The paper's setting: I_3,max = 10 and a small relative change."""
    return RelativeChange(1e-4) | MaxIterations(10)


def relative_tol(rule: StoppingRule) -> float:
    """The tolerance of the rule's ``RelativeChange`` (the default one's if it has none)."""
    rules = rule.rules if isinstance(rule, AnyOf) else (rule,)
    for r in rules:
        if isinstance(r, RelativeChange):
            return r.tol
    return RelativeChange().tol
