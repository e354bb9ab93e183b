"""Which network serves which role (Sec. IV-A): the roles that have a network, the
roles whose labels coincide (one network serves them all) and the minimal set to train.
"""

from __future__ import annotations

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario

#: Roles that have a network (``"pcsi"`` is analytic).
NETWORK_ROLES = (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA)


def serves(scenario: Scenario, role: str) -> tuple[str, ...]:
    """Roles whose labels are identical to those of ``role`` in this scenario.

    "sic" and "oma" share the distribution (IRS aligned to the user) and differ only in
    the outage level; without the IRS all three roles share it. Roles with the same
    distribution and the same eps have identical labels, so one network serves them.

    Returns
    -------
    tuple of roles in ``NETWORK_ROLES`` order, always containing ``role``.
    """
    check_role(role)

    def family(r: str) -> str:
        if not scenario.use_irs:
            return "direct"
        return vocab.ROLE_NSIC if r == vocab.ROLE_NSIC else "aligned"

    return tuple(r for r in NETWORK_ROLES
                 if family(r) == family(role) and scenario.eps(r) == scenario.eps(role))


def roles_to_train(scenario: Scenario) -> tuple[str, ...]:
    """The minimal list of roles whose networks serve every role of ``NETWORK_ROLES``."""
    out: list[str] = []
    covered: set[str] = set()
    for r in NETWORK_ROLES:
        if r not in covered:
            out.append(r)
            covered.update(serves(scenario, r))
    return tuple(out)


def check_role(role: str) -> None:
    """``ValueError("role: ...")`` unless ``role`` has a network."""
    if role not in NETWORK_ROLES:
        raise ValueError(f"role: must be one of {NETWORK_ROLES} (pcsi is analytic), got {role!r}")
