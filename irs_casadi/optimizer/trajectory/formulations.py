"""SP2 formulations: models of the normalized inverse gain u(t) / u_j, one interface.

Each formulation builds, inside the SP2 Opti, an expression ``u_til`` (1, E) of the
gain evaluations' u / u_j (u = 1/f, u_j its true value at the current trajectory)
that is convex in the model's variables, an expression ``u_lin`` (1, E) affine in
them with ``u_lin <= u_til`` (the joint-power rates use it inside the increasing
log), and a ``penalty`` added to the objective. The SCA loop talks to it through
``set_point`` (linearization point), ``start_iteration`` (per-iteration weights),
``read_solution`` and ``report``.

- :class:`AffineGainModel` (``"affine"``): u(t) ~ u_j + du/dt_j (t - t_j)
  + 0.5 kappa_j |t - t_j|^2 from the provider's value and gradient (for a ReLU
  surrogate: its local affine map, exact inside the activation region) plus a secant
  curvature kappa_j >= 0 (u = 1/f bends upward, so a purely affine model
  overestimates the rates).
- :class:`BigMGainModel` (``"bigm"``): the paper's big-M model of the ReLU network
  (C23, C26-C33) with relaxed indicators and the SCA-linearized penalties C24a/C25a
  (``indicator_upper_bound``) of weight rho; big-M constants from interval arithmetic
  over the flight box with the user fixed (PAPER-NOTES 10), or over each slot's trust
  region; neurons the bounds prove always on or off get no indicator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import casadi as ca
import numpy as np

from irs_casadi.common import vocabulary as vocab
from irs_casadi.surrogate import ReluNetwork, stack_inputs
from irs_casadi.system import Scenario

from .settings import FORMULATIONS, TrajectorySettings
from .terms import Terms

if TYPE_CHECKING:
    from ..gains import GainProvider

_FRACTIONAL_TOL = 1e-6    # an indicator a is fractional when min(a, 1 - a) > this


class GainModel:
    """Interface of an SP2 formulation (see the module docstring).

    Parameters
    ----------
    opti : the SP2 Opti. scenario, terms, groups : the problem (``terms``).
    provider : the gain provider. settings : TrajectorySettings.
    positions : MX (3, N), the trajectory in the model (m).
    box_m : per-evaluation (E, 3) lower and upper corners for the big-M bounds, or None.
    """

    name: ClassVar[str] = ""
    #: the SCA loop asks the provider for gradients du/dt (and curvature) every iteration
    uses_gradients: ClassVar[bool] = False

    def __init__(self, opti: ca.Opti, scenario: Scenario, terms: Terms,
                 groups: dict[str, np.ndarray], provider: GainProvider,
                 settings: TrajectorySettings, positions: ca.MX,
                 box_m: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.opti, self.scenario, self.terms, self.groups = opti, scenario, terms, groups
        self.settings = settings
        self.u_til: ca.MX = ca.MX(1, 0)
        self.u_lin: ca.MX = ca.MX(1, 0)
        self.penalty: ca.MX = ca.MX(0)

    @staticmethod
    def rebuild_box(scenario: Scenario, terms: Terms, traj: np.ndarray,
                    settings: TrajectorySettings,
                    radius_m: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Per-evaluation box of a model that must be rebuilt at each iteration, else None."""
        return None

    def set_point(self, traj: np.ndarray, u: np.ndarray, du_dt: np.ndarray | None,
                  kappa: np.ndarray | None) -> None:
        """Linearize at ``traj`` (N, 3): true u (E,), gradient (E, 3), curvature (E,)."""
        raise NotImplementedError

    def start_iteration(self, it: int, traj: np.ndarray, a_model: Any) -> float | None:
        """Set per-iteration values before a solve; returns the penalty weight or None."""
        return None

    def read_solution(self, sol: Any) -> dict[str, Any]:
        """Formulation-specific values of a solution (merged into the solve's output)."""
        return {}

    def report(self, out: dict[str, Any], rho: float | None) -> dict[str, Any] | None:
        """A summary of the solve for the result (None when there is nothing to say)."""
        return None


# ---------------------------------------------------------------------- affine
class AffineGainModel(GainModel):
    """u~ = 1 + g~ . (t - t_j) + 0.5 kappa~ |t - t_j|^2 (normalized by u_j)."""

    name = vocab.FORMULATION_AFFINE
    uses_gradients = True

    def __init__(self, opti: ca.Opti, scenario: Scenario, terms: Terms,
                 groups: dict[str, np.ndarray], provider: GainProvider,
                 settings: TrajectorySettings, positions: ca.MX,
                 box_m: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__(opti, scenario, terms, groups, provider, settings, positions, box_m)
        n_ev = terms.n_ev
        self.g_lin = opti.parameter(3, n_ev)
        self.h_lin = opti.parameter(1, n_ev)
        self.kappa = opti.parameter(1, n_ev)
        self.t_lin = opti.parameter(3, n_ev)
        if n_ev:
            Tsel = positions[:, terms.ev_slot.tolist()]
            dT = Tsel - self.t_lin
            self.u_lin = self.h_lin + ca.sum1(self.g_lin * Tsel)
            self.u_til = self.u_lin + 0.5 * self.kappa * ca.sum1(dT * dT)

    def set_point(self, traj: np.ndarray, u: np.ndarray, du_dt: np.ndarray | None,
                  kappa: np.ndarray | None) -> None:
        if not len(u):
            return
        opti = self.opti
        g = (du_dt / u[:, None]).T                              # (3, E)
        tsel = traj[self.terms.ev_slot].T
        opti.set_value(self.g_lin, g)
        opti.set_value(self.h_lin, (1.0 - np.sum(g * tsel, axis=0))[None, :])
        opti.set_value(self.t_lin, tsel)
        kap = np.zeros(len(u)) if kappa is None else kappa / u
        opti.set_value(self.kappa, kap[None, :])


def provider_gradients(provider: GainProvider, terms: Terms, groups: dict[str, np.ndarray],
                       traj: np.ndarray, u: np.ndarray) -> np.ndarray:
    """du/dt (E, 3) from the provider's affine model at ``traj``; refreshes ``u`` (E,)
    in place with the values that came with it."""
    du_dt = np.empty((terms.n_ev, 3))
    for role, idx in groups.items():
        u_r, g_r = provider.inv_gain_affine(traj[terms.ev_slot[idx]], terms.ev_user[idx], role)
        du_dt[idx] = g_r
        u[idx] = u_r
    return du_dt


def probe_curvature(scenario: Scenario, terms: Terms, groups: dict[str, np.ndarray],
                    provider: GainProvider, traj: np.ndarray, u: np.ndarray,
                    h_m: float) -> np.ndarray:
    """Initial curvature estimate (E,) of u per m^2: the second difference
    (u(t + h r) + u(t - h r) - 2 u(t)) / h^2 along the user-to-UAV direction r, floored
    at 0 (for u ~ d^alpha the radial direction is the most curved one)."""
    t = traj[terms.ev_slot]
    r = t - scenario.users[terms.ev_user]
    r = r / np.maximum(np.linalg.norm(r, axis=1), 1e-9)[:, None]
    up = np.empty(len(u))
    dn = np.empty(len(u))
    for role, idx in groups.items():
        up[idx] = provider.inv_gain(t[idx] + h_m * r[idx], terms.ev_user[idx], role)
        dn[idx] = provider.inv_gain(t[idx] - h_m * r[idx], terms.ev_user[idx], role)
    kap = (up + dn - 2.0 * u) / (h_m * h_m)
    return np.where(np.isfinite(kap), np.maximum(kap, 0.0), 0.0)


def secant_curvature(kappa: np.ndarray, u_j: np.ndarray, du_dt: np.ndarray,
                     u_c: np.ndarray, step_m: np.ndarray) -> np.ndarray:
    """Curvature estimate (per m^2) of u along the last step: the error of the affine model
    at the candidate, 2 (u_c - u_j - g . dt) / |dt|^2, floored at 0 (kept where the
    evaluation did not move or the candidate's value is invalid).

    Parameters
    ----------
    kappa : (E,) previous estimates. u_j, u_c : (E,) values at t_j and at the candidate.
    du_dt : (E, 3) gradients at t_j. step_m : (E, 3) displacement of each evaluation (m).
    """
    d2 = np.sum(step_m * step_m, axis=1)
    err = u_c - u_j - np.sum(du_dt * step_m, axis=1)
    ok = (d2 > 1e-12) & np.isfinite(u_c) & (u_c > 0)
    out = kappa.copy()
    out[ok] = np.maximum(2.0 * err[ok] / d2[ok], 0.0)
    return out


# ---------------------------------------------------------------------- big-M
class BigMGainModel(GainModel):
    """The paper's big-M model of the ReLU network (u~ = network value / u_j).

    ``u_til`` is linear in the lifted variables (positions, post-activations,
    relaxed indicators), so ``u_lin = u_til``; with ``optimize_power`` it is a
    variable tied to the network value by an equality (sparse Hessian of the rates).
    """

    name = vocab.FORMULATION_BIGM

    def __init__(self, opti: ca.Opti, scenario: Scenario, terms: Terms,
                 groups: dict[str, np.ndarray], provider: GainProvider,
                 settings: TrajectorySettings, positions: ca.MX,
                 box_m: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__(opti, scenario, terms, groups, provider, settings, positions, box_m)
        self.parts: list[dict[str, Any]] = []
        self.rho_par = opti.parameter()
        n_all = terms.n_ev
        if box_m is None:                    # the flight box (PAPER-NOTES 10)
            lo_all = np.broadcast_to(np.asarray(scenario.tmin, dtype=float), (n_all, 3)).copy()
            hi_all = np.broadcast_to(np.asarray(scenario.tmax, dtype=float), (n_all, 3)).copy()
        else:                                # per evaluation: trust region within the box
            lo_all, hi_all = (np.array(a, dtype=float) for a in box_m)
        if settings.fixed_altitude_m is not None:
            lo_all[:, 2] = hi_all[:, 2] = settings.fixed_altitude_m
        pieces, order = [], []
        for role, idx in groups.items():
            net = provider.network(role)
            if not isinstance(net, ReluNetwork):
                raise ValueError(f"formulation: 'bigm' needs a ReLU network for role "
                                 f"{role!r}; provider {getattr(provider, 'name', provider)!r} "
                                 "has none (use formulation='affine')")
            if net.n_inputs != 6 or not net.hidden_sizes:
                raise ValueError(f"formulation: network of {role!r} must take 6 inputs and "
                                 "have at least one hidden layer")
            users_m = scenario.users[terms.ev_user[idx]]                 # (B, 3)
            lo = np.concatenate([lo_all[idx], users_m], axis=1)
            hi = np.concatenate([hi_all[idx], users_m], axis=1)
            part = self._network(net, positions[:, terms.ev_slot[idx].tolist()], users_m,
                                 net.interval_bounds(lo, hi))
            part.update({"role": role, "idx": idx, "net": net})
            pieces.append(part["u_model"] * part["inv_uj"])
            order.append(idx)
            self.parts.append(part)
        if pieces:
            u_cat = ca.horzcat(*pieces)
            perm = np.concatenate(order)
            inv = np.empty(n_all, dtype=int)
            inv[perm] = np.arange(n_all)
            self.u_til = u_cat[:, inv.tolist()]
        self.u_var = None
        if settings.optimize_power and n_all:
            # the joint rates take log(u~ + a x): with u~ linear in hundreds of network
            # variables its Hessian would be a dense block per evaluation; a variable
            # equal to u~ keeps it 2 x 2 (same model, about 10x faster per iteration)
            self.u_var = opti.variable(1, n_all)
            opti.subject_to(self.u_var == self.u_til)
            self.u_til = self.u_var
        self.u_lin = self.u_til

    def _network(self, net: ReluNetwork, Tsel: ca.MX, users_m: np.ndarray,
                 bounds: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, Any]:
        """Big-M rows of one network over B evaluations (C23, C26-C33, C24b/C25b)."""
        opti, rho = self.opti, self.rho_par
        b = users_m.shape[0]
        w1 = net.weights[0]
        const1 = (users_m @ w1[:, 3:].T + net.biases[0]).T               # (h1, B)
        z = ca.mtimes(ca.DM(w1[:, :3]), Tsel) + ca.DM(const1)
        layers = []
        x_last = None
        for li, (zl, zu) in enumerate(bounds):
            h = zl.shape[1]
            zl_t, zu_t = zl.T, zu.T                                       # (h, B)
            on = (zl_t >= 0).ravel(order="F")
            free = ((zl_t < 0) & (zu_t > 0)).ravel(order="F")
            idx_on = np.flatnonzero(on)
            idx_free = np.flatnonzero(free)
            zvec = ca.vec(z)
            xvec = ca.MX.zeros(h * b, 1)
            if idx_on.size:
                p_on = ca.DM(ca.Sparsity.triplet(h * b, idx_on.size, idx_on.tolist(),
                                                 list(range(idx_on.size))), 1.0)
                xvec = xvec + ca.mtimes(p_on, zvec[idx_on.tolist()])
            part: dict[str, Any] = {"n_free": int(idx_free.size), "shape": (h, b),
                                    "idx_free": idx_free, "on": on}
            if idx_free.size:
                nf = int(idx_free.size)
                xf = opti.variable(nf, 1)
                af = opti.variable(nf, 1)
                aj = opti.parameter(nf, 1)
                zf = zvec[idx_free.tolist()]
                lf = ca.DM(zl_t.ravel(order="F")[idx_free])
                uf = ca.DM(zu_t.ravel(order="F")[idx_free])
                opti.subject_to(opti.bounded(0, af, 1))                # C24b / C25b
                opti.subject_to(xf >= zf)                              # C26 / C30
                opti.subject_to(xf >= 0)                               # C27 / C31
                opti.subject_to(xf <= af * uf)                         # C28 / C32
                opti.subject_to(xf <= zf - (1 - af) * lf)              # C29 / C33
                p_free = ca.DM(ca.Sparsity.triplet(h * b, nf, idx_free.tolist(),
                                                   list(range(nf))), 1.0)
                xvec = xvec + ca.mtimes(p_free, xf)
                # C24a / C25a linearized at a_j (indicator_upper_bound), as a penalty
                self.penalty = self.penalty + rho * ca.sum1(af * (1 - 2 * aj) + aj * aj)
                part.update({"x": xf, "a": af, "a_j": aj})
            x = ca.reshape(xvec, h, b)
            part["z"] = z
            layers.append(part)
            if li + 1 < len(net.weights) - 1:
                z = ca.mtimes(ca.DM(net.weights[li + 1]), x) \
                    + ca.repmat(ca.DM(net.biases[li + 1]), 1, b)
            else:
                x_last = x
        u_model = ca.mtimes(ca.DM(net.weights[-1]), x_last) + float(net.biases[-1][0])
        return {"layers": layers, "u_model": u_model, "inv_uj": opti.parameter(1, b)}

    @staticmethod
    def rebuild_box(scenario: Scenario, terms: Terms, traj: np.ndarray,
                    settings: TrajectorySettings,
                    radius_m: float) -> tuple[np.ndarray, np.ndarray] | None:
        """With ``bigm_bounds="trust"``: per evaluation (E, 3) lower and upper corners of
        the trust region within the flight box (the model is rebuilt every iteration)."""
        if settings.bigm_bounds != "trust":
            return None
        t = traj[terms.ev_slot]
        lo = np.minimum(np.maximum(np.asarray(scenario.tmin), t - radius_m), t)
        hi = np.maximum(np.minimum(np.asarray(scenario.tmax), t + radius_m), t)
        return lo, hi

    def set_point(self, traj: np.ndarray, u: np.ndarray, du_dt: np.ndarray | None,
                  kappa: np.ndarray | None) -> None:
        for part in self.parts:
            self.opti.set_value(part["inv_uj"], (1.0 / u[part["idx"]])[None, :])
        if self.u_var is not None:
            self.opti.set_initial(self.u_var, np.ones((1, len(u))))

    def start_iteration(self, it: int, traj: np.ndarray, a_model: Any) -> float | None:
        """Penalty weight of iteration ``it`` (continuation from ``bigm_rho_start``), and
        the indicator linearization points: the model's last values (full column-major
        (h * B,) vectors per layer, so they survive a change of the free set), or the
        true activation pattern at ``traj``; initial values of the big-M variables."""
        st = self.settings
        rho = st.bigm_rho
        if st.bigm_rho_start is not None and self.parts:
            rho = min(st.bigm_rho, st.bigm_rho_start * st.bigm_rho_growth ** (it - 1))
        self.opti.set_value(self.rho_par, rho)
        terms, sc = self.terms, self.scenario
        for pi_, part in enumerate(self.parts):
            idx, net = part["idx"], part["net"]
            q = stack_inputs(traj[terms.ev_slot[idx]], sc.users[terms.ev_user[idx]])
            pre = net.preactivations(q)                            # list of (B, h)
            for li, lay in enumerate(part["layers"]):
                if not lay["n_free"]:
                    continue
                zf = pre[li].T.ravel(order="F")[lay["idx_free"]]
                pattern = (zf > 0).astype(float)
                aj = pattern if a_model is None else a_model[pi_][li][lay["idx_free"]]
                self.opti.set_value(lay["a_j"], aj[:, None])
                self.opti.set_initial(lay["a"], pattern[:, None])
                self.opti.set_initial(lay["x"], np.maximum(zf, 0.0)[:, None])
        return rho

    def read_solution(self, sol: Any) -> dict[str, Any]:
        """Indicators (free ones per layer, and full vectors) and the network value."""
        a_free, a_model = [], []
        for part in self.parts:
            frees, fulls = [], []
            for lay in part["layers"]:
                full = lay["on"].astype(float)
                af = None
                if lay["n_free"]:
                    af = np.atleast_1d(np.asarray(sol.value(lay["a"]), dtype=float))
                    full[lay["idx_free"]] = af
                frees.append(af)
                fulls.append(full)
            a_free.append(frees)
            a_model.append(fulls)
        u_model = [np.atleast_1d(np.asarray(sol.value(part["u_model"]), dtype=float))
                   for part in self.parts]
        return {"a_free": a_free, "a_model": a_model, "u_model": u_model}

    def report(self, out: dict[str, Any], rho: float | None) -> dict[str, Any] | None:
        """rho, indicator counts, fractionality and the model's error against the true
        forward pass at the model's solution; None without any network evaluation."""
        if not self.parts:
            return None
        a_all = [a for part in out.get("a_free", []) for a in part if a is not None]
        a_cat = np.concatenate(a_all) if a_all else np.zeros(0)
        dist = np.minimum(a_cat, 1.0 - a_cat) if a_cat.size else np.zeros(1)
        frac = float(np.mean(dist > _FRACTIONAL_TOL)) if a_cat.size else 0.0
        err, rel = 0.0, 0.0
        traj, terms, sc = out["trajectory_m"], self.terms, self.scenario
        for part, u_mod in zip(self.parts, out.get("u_model", []), strict=True):
            idx = part["idx"]
            q = stack_inputs(traj[terms.ev_slot[idx]], sc.users[terms.ev_user[idx]])
            true = part["net"].forward(q)
            diff = np.abs(u_mod.reshape(-1) - true)
            err = max(err, float(np.max(diff)))
            rel = max(rel, float(np.max(diff / np.maximum(np.abs(true), 1e-300))))
        n_fixed = sum(int(np.prod(lay["shape"])) - lay["n_free"]
                      for part in self.parts for lay in part["layers"])
        return {"rho": rho, "n_indicators": int(a_cat.size), "n_fixed_neurons": n_fixed,
                "fractional_fraction": frac, "indicators_binary": frac == 0.0,
                "max_fractionality": float(np.max(dist)),
                "max_model_error": err, "max_model_rel_error": rel}


#: formulation name -> class (the names of ``settings.FORMULATIONS``)
FORMULATION_CLASSES: dict[str, type[GainModel]] = {
    cls.name: cls for cls in (AffineGainModel, BigMGainModel)}
if tuple(FORMULATION_CLASSES) != FORMULATIONS:  # pragma: no cover - a programming error
    raise ImportError(f"formulations {tuple(FORMULATION_CLASSES)} != settings {FORMULATIONS}")
