"""Gain providers: what the optimizer sees of the outage-guaranteed effective gains.

A provider answers, for UAV positions and user indices in a role ("sic", "nsic",
"oma"; "pcsi" where meaningful):

- ``gain(t_m, users, role)``: the gain f (W/W), shape (B,);
- ``inv_gain(t_m, users, role)``: u = 1/f (W/W)^-1, shape (B,);
- ``inv_gain_affine(t_m, users, role)``: u and its gradient du/dt (per metre), the
  first-order model subproblem 2 linearizes around;
- ``network(role)``: the ReLU network behind a role (big-M formulation), or None;
- ``gain_table(trajectory_m)``: {"sic", "nsic", "oma"} -> (N, K) gains for every
  user and slot (the input of subproblem 1).

Implementations:

- ``ExactGains``: ``outage.guaranteed_gain`` (ncx2 inverse); gradient from
  ``outage.guaranteed_gain_and_grad`` (step ``step_m``). The "--gain exact" mode.
- ``SurrogateGains``: a trained ReLU network per role mapping q = [t; l_k] (m) to
  u = 1/f (SI). The gradient is the network's local affine map, exact inside the
  activation region of the point.
- ``PerfectCsiGains``: the pure-LoS gain of baseline PCSI (``outage.perfect_csi_gain``),
  gradient by central differences of that analytic function.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.common import vocabulary as vocab
from irs_casadi.surrogate import ReluNetwork, stack_inputs
from irs_casadi.system import Scenario, outage

#: Roles of subproblem 1's gain table.
TABLE_ROLES = (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA)
#: Roles a provider may be asked for.
ROLES = (vocab.ROLE_SIC, vocab.ROLE_NSIC, vocab.ROLE_OMA, vocab.ROLE_PCSI)


@runtime_checkable
class GainProvider(Protocol):
    """What subproblems 1 and 2 need from a gain model (see the module docstring)."""

    name: str
    scenario: Scenario

    def gain(self, t_m: ArrayLike, users: ArrayLike, role: str) -> np.ndarray:
        """Gain f (W/W) at UAV positions t_m (B, 3) (m) for users (B,) (0-based); (B,)."""
        ...

    def inv_gain(self, t_m: ArrayLike, users: ArrayLike, role: str) -> np.ndarray:
        """u = 1/f at UAV positions t_m (B, 3) (m) for users (B,); (B,)."""
        ...

    def inv_gain_affine(self, t_m: ArrayLike, users: ArrayLike,
                        role: str) -> tuple[np.ndarray, np.ndarray]:
        """(u (B,), du_dt (B, 3) per metre) at UAV positions t_m (B, 3) for users (B,)."""
        ...

    def network(self, role: str) -> ReluNetwork | None:
        """The ReLU network of a role (input q = [t; l_k] in m, output u), or None."""
        ...

    def gain_table(self, trajectory_m: ArrayLike) -> dict[str, np.ndarray]:
        """{"sic", "nsic", "oma"} -> (N, K) gains along a trajectory (N, 3) (m)."""
        ...


# ---------------------------------------------------------------------- helpers
def _check_role(role: str, allowed: tuple[str, ...] = ROLES) -> None:
    if role not in allowed:
        raise ValueError(f"role: must be one of {allowed}, got {role!r}")


def _positions(t_m: ArrayLike) -> np.ndarray:
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    if t.ndim != 2 or t.shape[1] != 3:
        raise ValueError(f"t_m: expected shape (B, 3), got {np.shape(t_m)}")
    return t


def _user_indices(scenario: Scenario, users: ArrayLike, batch: int) -> np.ndarray:
    u = np.asarray(users)
    if u.dtype.kind not in "iu":
        if u.dtype.kind == "f" and np.all(np.isfinite(u)) and np.all(u == np.round(u)):
            u = u.astype(int)
        else:
            raise ValueError(f"users: expected integer user indices, got dtype {u.dtype}")
    u = np.broadcast_to(u.astype(int).reshape(-1) if u.ndim else u.astype(int), (batch,))
    if np.any(u < 0) or np.any(u >= scenario.K):
        raise ValueError(f"users: indices must lie in 0..{scenario.K - 1}")
    return np.ascontiguousarray(u)


def _central_difference(fun: Callable[[np.ndarray], np.ndarray], t: np.ndarray,
                        step_m: float) -> np.ndarray:
    """Gradient (B, 3) of a row-wise function of positions t (B, 3) by central differences."""
    b = t.shape[0]
    shifts = np.concatenate([step_m * np.eye(3), -step_m * np.eye(3)])
    pts = (t[None, :, :] + shifts[:, None, :]).reshape(-1, 3)
    vals = fun(pts).reshape(6, b)
    return (vals[:3] - vals[3:]).T / (2.0 * step_m)


class _TableMixin:
    """``gain_table`` from ``gain`` (all users, all roles)."""

    scenario: Scenario

    def gain(self, t_m: ArrayLike, users: ArrayLike, role: str) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _same_as_sic(self, role: str) -> bool:
        return False

    def gain_table(self, trajectory_m: ArrayLike) -> dict[str, np.ndarray]:
        """Gains of every user in every role along a trajectory.

        Parameters
        ----------
        trajectory_m : array (N, 3), UAV positions (m).

        Returns
        -------
        dict "sic", "nsic", "oma" -> array (N, K) of gains f (W/W).
        """
        t = _positions(trajectory_m)
        n, k = t.shape[0], self.scenario.K
        tt = np.repeat(t, k, axis=0)
        uu = np.tile(np.arange(k), n)
        out: dict[str, np.ndarray] = {}
        for role in TABLE_ROLES:
            if role == vocab.ROLE_OMA and self._same_as_sic(vocab.ROLE_OMA):
                out[role] = out[vocab.ROLE_SIC].copy()
                continue
            out[role] = self.gain(tt, uu, role).reshape(n, k)
        return out


class _AnalyticGains(_TableMixin):
    """A provider whose gain is a closed form of positions (no network): the part the
    exact and the perfect-CSI providers share.

    Subclasses define ``_gain_at(t (B, 3) m, user_m (B, 3) m, role) -> (B,)`` W/W.
    """

    def __init__(self, scenario: Scenario, step_m: float) -> None:
        if not (np.isfinite(step_m) and step_m > 0):
            raise ValueError(f"step_m: must be > 0, got {step_m!r}")
        self.scenario = scenario
        self.step_m = float(step_m)

    def _gain_at(self, t: np.ndarray, user_m: np.ndarray, role: str) -> np.ndarray:
        raise NotImplementedError  # pragma: no cover

    def _inputs(self, t_m: ArrayLike, users: ArrayLike,
                role: str) -> tuple[np.ndarray, np.ndarray]:
        """Checked positions t (B, 3) m and the users' positions (B, 3) m."""
        _check_role(role)
        t = _positions(t_m)
        idx = _user_indices(self.scenario, users, t.shape[0])
        return t, self.scenario.users[idx]

    def gain(self, t_m: ArrayLike, users: ArrayLike, role: str) -> np.ndarray:
        """Gain f (W/W), shape (B,), at positions t_m (B, 3) (m) for users (B,)."""
        t, um = self._inputs(t_m, users, role)
        return self._gain_at(t, um, role)

    def inv_gain(self, t_m: ArrayLike, users: ArrayLike, role: str) -> np.ndarray:
        """u = 1/f, shape (B,)."""
        return 1.0 / self.gain(t_m, users, role)

    def network(self, role: str) -> ReluNetwork | None:
        """No network behind a closed-form gain."""
        _check_role(role)
        return None


# ---------------------------------------------------------------------- exact
class ExactGains(_AnalyticGains):
    """Exact outage-guaranteed gains (``outage.guaranteed_gain``).

    Parameters
    ----------
    scenario : the scenario.
    step_m : central-difference step of the gradient (m).
    """

    name = vocab.GAIN_EXACT

    def __init__(self, scenario: Scenario, step_m: float = 1e-2) -> None:
        super().__init__(scenario, step_m)

    def _same_as_sic(self, role: str) -> bool:
        return role == vocab.ROLE_OMA and self.scenario.eps_oma == self.scenario.eps_sic

    def _gain_at(self, t: np.ndarray, user_m: np.ndarray, role: str) -> np.ndarray:
        return outage.guaranteed_gain(self.scenario, t, user_m, role)

    def inv_gain_affine(self, t_m: ArrayLike, users: ArrayLike,
                        role: str) -> tuple[np.ndarray, np.ndarray]:
        """u = 1/f (B,) and du/dt = -grad f / f^2 (B, 3) (per metre), f's gradient from
        ``outage.guaranteed_gain_and_grad`` with step ``step_m``."""
        t, um = self._inputs(t_m, users, role)
        f, grad = outage.guaranteed_gain_and_grad(self.scenario, t, um, role,
                                                  step_m=self.step_m)
        return 1.0 / f, -grad / (f * f)[:, None]


# ---------------------------------------------------------------------- perfect CSI
class PerfectCsiGains(_AnalyticGains):
    """Pure-LoS channel power gains (baseline PCSI, ``outage.perfect_csi_gain``).

    Roles "sic", "oma", "pcsi": IRS aligned to the user; "nsic" follows
    ``scenario.nsic_mean``. Gradient by central differences of the analytic gain.
    """

    name = vocab.ROLE_PCSI

    def __init__(self, scenario: Scenario, step_m: float = 1e-3) -> None:
        super().__init__(scenario, step_m)

    def _same_as_sic(self, role: str) -> bool:
        return role == vocab.ROLE_OMA

    def _gain_at(self, t: np.ndarray, user_m: np.ndarray, role: str) -> np.ndarray:
        return outage.perfect_csi_gain(self.scenario, t, user_m, role)

    def inv_gain_affine(self, t_m: ArrayLike, users: ArrayLike,
                        role: str) -> tuple[np.ndarray, np.ndarray]:
        """u = 1/f (B,) and du/dt (B, 3) (per metre) by central differences of u."""
        t, um = self._inputs(t_m, users, role)
        u = 1.0 / self._gain_at(t, um, role)
        um6 = np.tile(um, (6, 1))
        grad = _central_difference(lambda p: 1.0 / self._gain_at(p, um6, role), t,
                                   self.step_m)
        return u, grad


# ---------------------------------------------------------------------- surrogate
class SurrogateGains(_TableMixin):
    """Gains from trained ReLU networks, one per role.

    Parameters
    ----------
    scenario : the scenario (user positions l_k are taken from it).
    surrogates : mapping role -> object with a ``.network`` attribute (a
        ``ReluNetwork`` mapping q = [t; l_k] (B, 6) in metres to u = 1/f in SI), e.g. an
        ``irs_casadi.surrogate.Surrogate``; a bare ``ReluNetwork`` is accepted too.
        Roles "sic", "nsic", "oma"; a role without a surrogate raises ValueError when
        it is used.

    Notes
    -----
    ``gain`` is 1/u; a non-positive network output (possible far outside the training
    box) raises ValueError rather than returning a meaningless gain.
    """

    name = vocab.GAIN_SURROGATE

    def __init__(self, scenario: Scenario, surrogates: Mapping[str, Any]) -> None:
        self.scenario = scenario
        nets: dict[str, ReluNetwork] = {}
        self.surrogates: dict[str, Any] = {}
        for role, sur in surrogates.items():
            _check_role(role, TABLE_ROLES)
            net = sur if isinstance(sur, ReluNetwork) else getattr(sur, "network", None)
            if not isinstance(net, ReluNetwork):
                raise ValueError(f"surrogates: entry {role!r} has no ReluNetwork .network")
            if net.n_inputs != 6:
                raise ValueError(f"surrogates: network of {role!r} takes {net.n_inputs} "
                                 "inputs, expected 6 (q = [t; l_k])")
            nets[role] = net
            self.surrogates[role] = sur
        if not nets:
            raise ValueError("surrogates: need at least one role")
        self._nets = nets

    @classmethod
    def from_models(cls, scenario: Scenario, models_dir: str | Path | None = None,
                    allow_mismatch: bool = False) -> SurrogateGains:
        """Load the shipped surrogates for a scenario (``surrogate.load_for_scenario``).

        One artefact may serve several roles (its ``.serves``); each role is loaded
        at most once.
        """
        from irs_casadi.surrogate import artefact as surrogate_mod

        loaded: dict[str, Any] = {}
        for role in TABLE_ROLES:
            if role in loaded:
                continue
            sur = surrogate_mod.load_for_scenario(scenario, role, models_dir=models_dir,
                                                  allow_mismatch=allow_mismatch)
            loaded[role] = sur
            for other in getattr(sur, "serves", ()) or ():
                if other in TABLE_ROLES and other not in loaded:
                    loaded[other] = sur
        return cls(scenario, loaded)

    def _net(self, role: str) -> ReluNetwork:
        _check_role(role, TABLE_ROLES)
        try:
            return self._nets[role]
        except KeyError:
            raise ValueError(f"role: no surrogate network for role {role!r} "
                             f"(have {sorted(self._nets)})") from None

    def _same_as_sic(self, role: str) -> bool:
        oma = self._nets.get(vocab.ROLE_OMA)
        return oma is not None and oma is self._nets.get(vocab.ROLE_SIC)

    def _inputs(self, t_m: ArrayLike, users: ArrayLike) -> np.ndarray:
        t = _positions(t_m)
        idx = _user_indices(self.scenario, users, t.shape[0])
        return stack_inputs(t, self.scenario.users[idx])

    def network(self, role: str) -> ReluNetwork | None:
        """The network of a role (q = [t; l_k] in m -> u = 1/f in SI)."""
        return self._net(role)

    def inv_gain(self, t_m: ArrayLike, users: ArrayLike, role: str) -> np.ndarray:
        """u = network forward pass at q = [t; l_k], shape (B,)."""
        return self._net(role).forward(self._inputs(t_m, users))

    def gain(self, t_m: ArrayLike, users: ArrayLike, role: str) -> np.ndarray:
        """f = 1/u (W/W), shape (B,); raises ValueError where the network output is <= 0."""
        u = self.inv_gain(t_m, users, role)
        if np.any(u <= 0.0):
            bad = int(np.flatnonzero(u <= 0.0)[0])
            raise ValueError(f"role: surrogate {role!r} output u = {u[bad]:.3g} <= 0 at "
                             f"t = {np.atleast_2d(t_m)[bad].tolist()} (outside its range?)")
        return 1.0 / u

    def inv_gain_affine(self, t_m: ArrayLike, users: ArrayLike,
                        role: str) -> tuple[np.ndarray, np.ndarray]:
        """u (B,) and du/dt (B, 3) from the network's local affine map (exact inside the
        activation region of each point)."""
        q = self._inputs(t_m, users)
        jac, c = self._net(role).affine_map(q)
        u = np.einsum("bi,bi->b", jac, q) + c
        return u, jac[:, :3].copy()
