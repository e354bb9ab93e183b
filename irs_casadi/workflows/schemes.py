"""The proposed scheme and the baselines of Sec. V as data, run through one pipeline.

A scheme says which scenario variant it uses, which gain drives subproblem 2, which
variables are fixed and which constraints are added; it never copies the optimizer.

| name | paper | what changes |
|------|-------|--------------|
| ps   | proposed scheme | nothing |
| oma  | (a) OMA only | one user per slot (no NOMA pairs) |
| ni   | (b) no IRS | ``use_irs=False``, its own surrogate |
| cfa  | (c) constant flight altitude | z fixed at 100 m (endpoints too, docs/deviations.md) |
| pcsi | (d) perfect CSI | pure-LoS channels, no outage, analytic gain |
| st   | (e) straight trajectory | straight line at constant speed D/T', only SP1 |

Also two simple baseline design builders: :func:`round_robin_oma` (a feasible starting
design for subproblem 2 in tests and benchmarks) and :func:`exact_outage_oma_design` (a
complete design whose true outage is set exactly, to test the certificate).
"""

from __future__ import annotations

import dataclasses
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from irs_casadi import __version__
from irs_casadi.common import vocabulary
from irs_casadi.optimizer import (
    alternating,
    feasibility,
    gains,
    initial_or_straight,
    straight_trajectory,
)
from irs_casadi.results import Result
from irs_casadi.system import RateModel, Scenario, flight

from . import multistart
from .executor import check_executor

CFA_ALTITUDE_M = 100.0


@dataclass(frozen=True)
class Scheme:
    """One scheme of Sec. V: a configuration of the common pipeline."""

    name: str
    description: str
    allow_noma: bool = True
    optimize_trajectory: bool = True
    fixed_altitude_m: float | None = None
    use_irs: bool = True
    perfect_csi: bool = False
    straight: bool = False

    def scenario(self, base: Scenario) -> Scenario:
        """The scenario variant this scheme runs on."""
        changes: dict[str, Any] = {}
        if not self.use_irs:
            changes["use_irs"] = False
        if self.perfect_csi:
            changes["perfect_csi"] = True
        if self.fixed_altitude_m is not None:
            z = self.fixed_altitude_m
            if not base.tmin_m[2] <= z <= base.tmax_m[2]:
                raise ValueError(f"scheme {self.name}: flies at the constant altitude {z:g} m, "
                                 f"outside the altitude box [{base.tmin_m[2]:g}, "
                                 f"{base.tmax_m[2]:g}] m of tmin_m, tmax_m")
            changes["t0_m"] = (base.t0_m[0], base.t0_m[1], z)
            changes["tF_m"] = (base.tF_m[0], base.tF_m[1], z)
        return base.replace(**changes) if changes else base


SCHEMES: dict[str, Scheme] = {s.name: s for s in (
    Scheme(vocabulary.SCHEME_PS, "proposed scheme: NOMA, IRS, 3D trajectory"),
    Scheme(vocabulary.SCHEME_OMA, "OMA only: one user per slot", allow_noma=False),
    Scheme(vocabulary.SCHEME_NI, "no IRS", use_irs=False),
    Scheme(vocabulary.SCHEME_CFA, "constant flight altitude 100 m",
           fixed_altitude_m=CFA_ALTITUDE_M),
    Scheme(vocabulary.SCHEME_PCSI, "perfect CSI, pure LoS, no outage", perfect_csi=True),
    Scheme(vocabulary.SCHEME_ST, "straight trajectory at constant speed",
           optimize_trajectory=False, straight=True),
)}
#: the big-M formulation builds ~300 indicators per scheduled (slot, user): beyond this
#: N it does not fit the machine (docs/performance.md).
BIGM_MAX_N = 60


def get_scheme(name: str) -> Scheme:
    """Look a scheme up by name; ValueError naming the known ones otherwise."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise ValueError(f"scheme: unknown scheme {name!r} (known: {', '.join(SCHEMES)})") from None


@dataclass(frozen=True)
class RunOptions:
    """What a run of a scheme needs besides the scenario."""

    formulation: str = vocabulary.FORMULATION_AFFINE
    gain: str = vocabulary.GAIN_SURROGATE
    models_dir: str | None = None
    allow_model_mismatch: bool = False
    alternating: alternating.AlternatingSettings = dataclasses.field(
        default_factory=alternating.AlternatingSettings)
    save_phases: bool = False
    sp2_power: str = vocabulary.SP2_POWER_JOINT
    #: start trajectory (``multistart.start_trajectory``): None (the scheme's own: the
    #: paper's, or the straight line for ST), "paper", "paper@Z", "reverse", "straight",
    #: or a saved result (its path, or a ``Result``) to warm-start from
    init: Any = None
    #: number of starts (``multistart.default_starts``), run by ``executor``
    starts: int = 1
    executor: str = vocabulary.EXECUTOR_PROCESS
    dask_address: str | None = None

    def __post_init__(self) -> None:
        top = multistart.MAX_STARTS
        if isinstance(self.starts, bool) or not isinstance(self.starts, int) \
                or not 1 <= self.starts <= top:
            raise ValueError(f"starts: must be an integer in 1..{top}, got {self.starts!r}")
        check_executor(self.executor)
        if self.init is not None:
            multistart.check_start(self.init)
        if self.sp2_power not in vocabulary.SP2_POWER_MODES:
            raise ValueError(f"sp2_power: must be one of {vocabulary.SP2_POWER_MODES}, "
                             f"got {self.sp2_power!r}")
        if self.formulation not in vocabulary.FORMULATIONS:
            raise ValueError(f"formulation: must be one of {vocabulary.FORMULATIONS}, "
                             f"got {self.formulation!r}")
        if self.gain not in vocabulary.GAIN_SOURCES:
            raise ValueError(f"gain: must be one of {vocabulary.GAIN_SOURCES}, got {self.gain!r}")


def fixed_trajectory(scheme: Scheme, scenario: Scenario) -> np.ndarray | None:
    """The one trajectory (N, 3) m a scheme flies that does not optimize it (st: the
    straight line at constant speed), else None. ``scenario``: the scheme's own
    (:meth:`Scheme.scenario`)."""
    return straight_trajectory(scenario) if scheme.straight else None


def sp1_gains(scenario: Scenario) -> Any:
    """The gain provider of subproblem 1 (the exact outage-guaranteed gains; pure LoS
    under perfect CSI)."""
    return gains.ExactGains(scenario)


def sp2_provider(scheme: Scheme, scenario: Scenario, options: RunOptions) -> Any:
    """The gain provider that drives subproblem 2 for a scheme."""
    if scheme.perfect_csi:
        return gains.PerfectCsiGains(scenario)
    if options.gain == vocabulary.GAIN_EXACT:
        return gains.ExactGains(scenario)
    return gains.SurrogateGains.from_models(scenario, models_dir=options.models_dir,
                                            allow_mismatch=options.allow_model_mismatch)


def run_scheme(base: Scenario, scheme_name: str = vocabulary.SCHEME_PS,
               options: RunOptions | None = None,
               progress: Callable[[dict[str, Any]], None] | None = None) -> Result:
    """Solve one scheme on a scenario and return its Result (not yet certified).

    Raises ValueError for bad input (unknown scheme, missing surrogate model, big-M
    without a network for subproblem 2) and ``feasibility.InfeasibleError`` when the
    flight geometry is impossible for every trajectory (nothing is solved; the straight
    baseline would break the speed limit).
    """
    options = options or RunOptions()
    scheme = get_scheme(scheme_name)
    scenario = scheme.scenario(base)
    feasibility.check(scenario)   # impossible flight geometry: InfeasibleError, no solve
    if options.formulation == vocabulary.FORMULATION_BIGM and scenario.N > BIGM_MAX_N:
        raise ValueError(f"formulation: bigm builds ~300 indicators per scheduled slot and "
                         f"is limited to N <= {BIGM_MAX_N} (got N = {scenario.N})")
    if options.formulation == vocabulary.FORMULATION_BIGM and scheme.optimize_trajectory \
            and (scheme.perfect_csi or options.gain == vocabulary.GAIN_EXACT):
        source = scheme.name if scheme.perfect_csi else f"gain {options.gain!r}"
        raise ValueError(f"formulation: bigm models the surrogate's ReLU networks; "
                         f"{source} has none (use formulation 'affine')")
    t0 = time.perf_counter()
    sched_settings = dataclasses.replace(options.alternating.scheduling,
                                         allow_noma=scheme.allow_noma)
    # both formulations re-optimize the powers
    joint = options.sp2_power == vocabulary.SP2_POWER_JOINT
    traj_settings = dataclasses.replace(options.alternating.trajectory,
                                        formulation=options.formulation,
                                        fixed_altitude_m=scheme.fixed_altitude_m,
                                        optimize_power=joint)
    if options.formulation == vocabulary.FORMULATION_BIGM:
        traj_settings = dataclasses.replace(traj_settings, bigm_bounds="trust")
    alt_settings = dataclasses.replace(options.alternating, scheduling=sched_settings,
                                       trajectory=traj_settings,
                                       optimize_trajectory=scheme.optimize_trajectory)
    provider = None
    if scheme.optimize_trajectory:
        provider = sp2_provider(scheme, scenario, options)
    if options.starts > 1 and scheme.optimize_trajectory:
        return multistart.run_starts(base, scheme_name, options,
                                     multistart.default_starts(options.starts, options.init),
                                     run_scheme, options.executor, options.dask_address,
                                     progress)
    note = None
    if options.init is not None and scheme.optimize_trajectory:
        init = multistart.start_trajectory(scenario, options.init, scheme.fixed_altitude_m)
    elif scheme.straight:
        init = fixed_trajectory(scheme, scenario)
    else:
        init, note = initial_or_straight(scenario, fixed_altitude_m=scheme.fixed_altitude_m)
    outcome = alternating.alternate(scenario, provider, sp1_gains(scenario), init,
                                    alt_settings, progress)
    if note:
        outcome.warnings.append(note)
    return build_result(scheme, scenario, options, outcome, time.perf_counter() - t0)


def build_result(scheme: Scheme, scenario: Scenario, options: RunOptions,
                 outcome: alternating.AlternatingOutcome, wall_time_s: float) -> Result:
    """Assemble the Result of a run (SI arrays, history, solver metadata)."""
    import casadi as ca
    import scipy

    from irs_casadi.system import phase

    traj = outcome.trajectory_m
    v = flight.segment_velocities_mps(scenario, traj)
    velocity = np.vstack([v, v[-1:]])
    sp1 = outcome.scheduling
    phases = None
    if options.save_phases:
        phases = phase.schedule_phases_rad(scenario, traj, sp1.schedule)
    return Result(
        scheme=scheme.name,
        scenario=scenario.to_dict(),
        objective=dict(outcome.objective_w),
        trajectory_m=traj,
        velocity_mps=velocity,
        schedule=np.asarray(sp1.schedule, dtype=int),
        power_w=np.asarray(sp1.power_w, dtype=float),
        rate_bps_hz=np.asarray(sp1.rate_bps_hz, dtype=float),
        phases_rad=phases,
        history=outcome.history,
        solver={
            "status": outcome.status, "message": outcome.message,
            "stop_reason": outcome.stop_reason, "wall_time_s": wall_time_s,
            "warnings": list(outcome.warnings),
            "versions": {"irs_casadi": __version__, "casadi": ca.__version__,
                         "numpy": np.__version__, "scipy": scipy.__version__,
                         "python": platform.python_version()},
            "lower_bound_fly_w": flight.lower_bound_w(scenario),
        },
        settings={
            "scheme": scheme.name, "scheme_description": scheme.description,
            "formulation": options.formulation if scheme.optimize_trajectory else None,
            "sp2_power": options.sp2_power,
            "gain": (vocabulary.ROLE_PCSI if scheme.perfect_csi else options.gain)
            if scheme.optimize_trajectory else None,
            "sp1_gain": vocabulary.ROLE_PCSI if scheme.perfect_csi else vocabulary.GAIN_EXACT,
            "alternating": _settings_dict(options.alternating),
            "start": multistart.start_record(options.init) if scheme.optimize_trajectory
            else {"name": multistart.STRAIGHT},
        },
    )


def _settings_dict(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _settings_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_settings_dict(x) for x in obj]
    if isinstance(obj, dict):
        return {str(k): _settings_dict(v) for k, v in obj.items()}
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return repr(obj)


def round_robin_oma(scenario: Scenario, gain_oma: np.ndarray,
                    margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A simple feasible design: OMA round robin (slot n serves user n mod K) with the
    powers that give every user ``margin * R_min`` on average at the given gains.

    Parameters
    ----------
    gain_oma : array (N, K), outage-guaranteed OMA gains f (W/W) at a trajectory.
    margin : rate margin factor (>= 1 for a design that meets C5 with slack).

    Returns
    -------
    (schedule (N, 2) int, power_w (N, K)). Peak power (C4) is not enforced.
    """
    g = np.asarray(gain_oma, dtype=float)
    n, k = scenario.N, scenario.K
    users = np.arange(n) % k
    slots = np.bincount(users, minlength=k)
    r = margin * scenario.rmin[users] * n / slots[users]
    f = g[np.arange(n), users]
    p = np.zeros((n, k))
    p[np.arange(n), users] = RateModel(scenario.noise_w).min_power_w(r, 0.0, f, f)[0]
    return np.stack([users, users], axis=1), p


def exact_outage_oma_design(scenario: Scenario, outage_prob: float) -> Result:
    """OMA round robin on the straight line t0 -> tF whose every entry has outage
    exactly ``outage_prob``.

    Each user's average rate is exactly R_min, and every entry's power is
    p = sigma^2 (2^r - 1) / f with f the ``outage_prob``-quantile of |h|^2 at the
    Theorem-1 phases (``outage.guaranteed_gain`` at eps_oma = ``outage_prob``), so the
    design is feasible when ``outage_prob <= eps_oma`` and over its outage budget
    otherwise. Peak power (C4) is not enforced.

    Parameters
    ----------
    scenario : the scenario the design claims to solve (its eps is kept).
    outage_prob : true outage probability of every served entry, in (0, 1).

    Returns
    -------
    Result with trajectory (N, 3) m, schedule (N, 2), power_w (N, K) W and
    rate_bps_hz (N, K) bit/s/Hz, scheme ``"oma"``, no certificate.
    """
    from irs_casadi.certificate import evaluation
    from irs_casadi.system import outage

    traj = straight_trajectory(scenario)
    n, k = scenario.N, scenario.K
    users = np.arange(n) % k
    f = outage.guaranteed_gain(scenario.replace(eps_oma=outage_prob), traj,
                               scenario.users[users], vocabulary.ROLE_OMA)
    table = np.zeros((n, k))
    table[np.arange(n), users] = f
    schedule, power = round_robin_oma(scenario, table)
    rate = np.zeros((n, k))
    rate[np.arange(n), users] = RateModel(scenario.noise_w).direct_bps_hz(
        power[np.arange(n), users], f)
    return Result.from_arrays(vocabulary.SCHEME_OMA, scenario, traj, schedule, power, rate,
                              evaluation.objective_w(scenario, traj, power))
