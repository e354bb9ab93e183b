"""Benchmark of subproblem 2 (``irs_casadi.trajectory.solve_trajectory``).

Prints one table row per run: wall time, SCA iterations, IPOPT iterations, flight
power in/out and the physical lower bound, on a fixed feasible schedule and power:

- ``affine`` at N = 250/500/1000/2000 (K = 3, Table II users, exact gains), two cases:
  ``binding`` (bandwidth 1 MHz, OMA round robin with powers giving 1.02 R_min on the
  input trajectory, so C5 binds and the trajectory must stay near the users) and
  ``literal`` (Table II read literally, 1 Hz, powers giving 1.2 R_min on the straight
  line: C5 is loose);
- ``surr-bind``: the binding case with the shipped surrogates (powers designed on the
  exact gains, so C5 may first need restoring at the surrogate's values), N = 500/1000;
- ``bigm`` at N = 10/20 (K = 3, NOMA [0, 1] slots alternating with OMA slots of user
  2) with the shipped 6-200-100-1 networks (or, without them, a network with random
  features and an output layer fitted to the exact 1/f), against ``affine`` on the
  same networks; ``/tr`` rows use big-M bounds over the trust region.

The input trajectory is a smooth flyable curve t0 -> tF bulging 100 m sideways towards
the IRS-side users and 30 m down (a stand-in for the lead's projected initial path).

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_trajectory.py`` (about 3-4 minutes on
2 cores); ``--quick`` runs N = 250/500 and bigm N = 10 only. ``--alternating`` instead
runs Algorithm 3 end to end (``schemes.run_scheme``, scheme "ps", shipped surrogates)
with subproblem 2's powers fixed (the paper) and optimized (``optimize_power``).

``--formulations [--sizes 10 20 40 60] [--box-max-n 10]`` compares the formulations like
for like: the shipped networks (K = 3, Table II users), the NOMA schedule above with the
minimal powers on the input trajectory (margin 1.0), the same start, each formulation
with the powers fixed and optimized (``optimize_power``); objective = flight plus
communication power. ``bigm/tr`` uses big-M bounds over the trust region (rebuilt every
iteration), ``bigm`` over the flight box (only up to ``--box-max-n``: N = 10 took
1.5-3 minutes per run on 2 busy cores).

``--default-run [--n 500] [--variants base,warm_start,expand]`` replays the first
subproblem-2 call of the default run (scheme "ps", shipped surrogates, joint SP2 power;
its inputs are captured by running Algorithm 3 up to that call) with each variant of
``TrajectorySettings`` and prints CPU time (the machine is shared: wall time is not
comparable between runs), wall time, IPOPT iterations per SCA step and the flight power.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np
from _cli import parser, positive_int
from scipy.optimize import nnls

from irs_casadi.optimizer import alternating as alt
from irs_casadi.optimizer import gains
from irs_casadi.optimizer.trajectory.sca import solve_trajectory
from irs_casadi.optimizer.trajectory.settings import TrajectorySettings
from irs_casadi.surrogate.network import ReluNetwork, stack_inputs
from irs_casadi.system import flight
from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows import schemes
from irs_casadi.workflows.schemes import round_robin_oma

USERS2 = ((300.0, 150.0, 0.0), (50.0, 400.0, 0.0))


def bumped(sc: Scenario, amp_xy_m: float = 100.0, amp_z_m: float = -30.0) -> np.ndarray:
    """Flyable curve t0 -> tF with a half-sine bulge (N, 3) (m)."""
    s = np.linspace(0.0, 1.0, sc.N)[:, None]
    t0, tf = np.asarray(sc.t0_m), np.asarray(sc.tF_m)
    d = tf - t0
    perp = np.array([-d[1], d[0], 0.0]) / np.hypot(d[0], d[1])
    b = np.sin(np.pi * s)
    return t0 + s * d + amp_xy_m * b * perp + amp_z_m * b * np.array([0.0, 0.0, 1.0])


def round_robin(sc: Scenario, traj: np.ndarray, prov, margin: float):
    """OMA round robin with powers that give every user margin * R_min on ``traj``."""
    return round_robin_oma(sc, prov.gain_table(traj)["oma"], margin)

def noma_schedule(sc: Scenario, traj: np.ndarray, prov, margin: float):
    """NOMA slots [0, 1] alternating with OMA slots of user K-1 (K = 2 or 3); powers give
    every user margin * R_min on ``traj`` (the non-SIC rate uses min(f_nsic, f_sic))."""
    n, k = sc.N, sc.K
    sched = np.zeros((n, 2), dtype=int)
    sched[0::2] = [0, 1]
    sched[1::2] = [k - 1, k - 1]
    a, b = np.arange(0, n, 2), np.arange(1, n, 2)
    ln2 = np.log(2.0)
    p = np.zeros((n, k))
    f_sic = prov.gain(traj[a], np.zeros(len(a), int), "sic")
    g = np.minimum(f_sic, prov.gain(traj[a], np.ones(len(a), int), "nsic"))
    p[a, 0] = np.expm1(margin * sc.rmin[0] * n / len(a) * ln2) * sc.noise_w / f_sic
    r1_noma = margin * sc.rmin[1] * n / len(a) if k == 3 else 1.0
    p[a, 1] = np.expm1(r1_noma * ln2) * (p[a, 0] + sc.noise_w / g)
    r_last = (margin * sc.rmin[k - 1] * n - (0.0 if k == 3 else len(a))) / len(b)
    f_oma = prov.gain(traj[b], np.full(len(b), k - 1), "oma")
    p[b, k - 1] = np.expm1(r_last * ln2) * sc.noise_w / f_oma
    return sched, p


def fitted_network(sc: Scenario, rng: np.random.Generator, sizes=(200, 100),
                   n: int = 4000) -> ReluNetwork:
    """6-h1-h2-1 ReLU network: random features, NNLS output layer on clipped exact 1/f."""
    t = sc.tmin + (sc.tmax - sc.tmin) * rng.random((n, 3))
    users = rng.integers(0, sc.K, n)
    y = gains.ExactGains(sc).inv_gain(t, users, "sic")
    q = stack_inputs(t, sc.users[users])
    mu, sd = q.mean(0), q.std(0)
    sd[sd == 0] = 1.0
    h = (q - mu) / sd
    ws, bs, n_in = [], [], 6
    for m in sizes:
        ws.append(rng.standard_normal((m, n_in)) * np.sqrt(2.0 / n_in))
        bs.append(0.3 * rng.standard_normal(m))
        h = np.maximum(h @ ws[-1].T + bs[-1], 0.0)
        n_in = m
    yref = float(np.median(y))
    coef, _ = nnls(np.hstack([h, np.ones((n, 1))]), np.clip(y / yref, 0.2, 5.0))
    ws.append(coef[None, :-1])
    bs.append(np.array([max(coef[-1], 0.05)]))
    return ReluNetwork(tuple(ws), tuple(bs)).with_affine_io(mu, sd, 0.0, yref)


def run(label: str, sc: Scenario, sched, p, prov, init, settings: TrajectorySettings) -> dict:
    t0 = time.perf_counter()
    res = solve_trajectory(sc, sched, p, prov, init, settings)
    wall = time.perf_counter() - t0
    row = {"case": label, "form": settings.formulation, "N": sc.N, "K": sc.K,
           "sca": res.sca_iterations,
           "ipopt": sum(max(h["ipopt_iterations"], 0) for h in res.history),
           "wall_s": wall, "fly_in_w": res.init_fly_power_w, "fly_out_w": res.fly_power_w,
           "lb_w": flight.lower_bound_w(sc), "status": res.status}
    if res.bigm:
        row["extra"] = (f"rho={res.bigm['rho']:g} ind={res.bigm['n_indicators']} "
                        f"binary={res.bigm['indicators_binary']} "
                        f"relerr={res.bigm['max_model_rel_error']:.1e}")
    return row


def alternating_table() -> None:
    """Algorithm 3 end to end with ``optimize_power`` off (the paper's subproblem 2) and on."""
    from irs_casadi.optimizer import alternating
    from irs_casadi.workflows import schemes

    cases = [("1 Hz, R=3", Scenario(N=500)),
             ("1 MHz, R=0.03", Scenario(N=500, bandwidth_hz=1e6, rmin_bps_hz=0.03)),
             ("T=100, 1 MHz", Scenario(N=1000, T_s=100.0, bandwidth_hz=1e6, rmin_bps_hz=0.03))]
    head = (f"{'case':<14} {'N':>5} {'SP2 powers':<10} {'outer':>5} {'wall s':>7} "
            f"{'total W':>9} {'fly W':>9} {'comm W':>9} {'fly bound W':>11}  status")
    print(head)
    print("-" * len(head))
    for label, sc in cases:
        for joint in (False, True):
            alt = alternating.AlternatingSettings(
                trajectory=TrajectorySettings(optimize_power=joint))
            t0 = time.perf_counter()
            out = schemes.run_scheme(sc, "ps", schemes.RunOptions(alternating=alt))
            wall = time.perf_counter() - t0
            fly = flight.average_power(sc, out.trajectory_m)
            comm = float(np.sum(out.power_w)) / sc.N
            outer = sum(1 for h in out.history if h.get("iteration", 0) >= 1)
            print(f"{label:<14} {sc.N:>5} {'optimized' if joint else 'fixed':<10} "
                  f"{outer:>5} {wall:>7.1f} {fly + comm:>9.3f} {fly:>9.3f} "
                  f"{comm:>9.4f} {flight.lower_bound_w(sc):>11.3f}  "
                  f"{out.solver.get('status')}")


def formulations_table(sizes: tuple[int, ...], box_max_n: int) -> None:
    """Affine vs big-M, fixed vs optimized powers, same networks, schedule and start."""
    shipped = gains.SurrogateGains.from_models(Scenario(N=10))
    nets = {r: shipped.network(r) for r in ("sic", "nsic", "oma")}
    head = (f"{'form':<8} {'powers':<9} {'N':>3} {'SCA':>4} {'IPOPT':>6} {'wall s':>8} "
            f"{'objective W':>12} {'fly W':>10} {'comm W':>9} {'fly in W':>9}  status")
    print(head)
    print("-" * len(head), flush=True)
    for n in sizes:
        sc = Scenario(N=n)
        prov = gains.SurrogateGains(sc, nets)
        init = bumped(sc)
        sched, p = noma_schedule(sc, init, prov, 1.0)
        variants = [("affine", {}), ("bigm/tr", {"formulation": "bigm", "bigm_bounds": "trust"})]
        if n <= box_max_n:
            variants.append(("bigm", {"formulation": "bigm"}))
        for label, kw in variants:
            for joint in (False, True):
                st = TrajectorySettings(optimize_power=joint, **kw)
                t0 = time.perf_counter()
                res = solve_trajectory(sc, sched, p, prov, init, st)
                wall = time.perf_counter() - t0
                ipo = sum(max(h["ipopt_iterations"], 0) for h in res.history)
                extra = ""
                if res.bigm:
                    extra = (f" ind={res.bigm['n_indicators']} "
                             f"binary={res.bigm['indicators_binary']} "
                             f"relerr={res.bigm['max_model_rel_error']:.1e}")
                print(f"{label:<8} {'optimized' if joint else 'fixed':<9} {n:>3} "
                      f"{res.sca_iterations:>4} {ipo:>6} {wall:>8.1f} "
                      f"{res.fly_power_w + res.comm_power_w:>12.5f} {res.fly_power_w:>10.5f} "
                      f"{res.comm_power_w:>9.6f} {res.init_fly_power_w:>9.3f}  "
                      f"{res.status}{extra}", flush=True)


class _CapturedError(Exception):
    """Raised by the capture hook to stop Algorithm 3 at its first SP2 call."""


def first_sp2_call(sc: Scenario) -> tuple[tuple, TrajectorySettings]:
    """Inputs (scenario, schedule, power, provider, trajectory) and settings of the first
    subproblem-2 call of the default run on ``sc``."""
    seen: list = []

    def hook(*args, **_kw):
        seen.append(args)
        raise _CapturedError

    orig, alt.solve_trajectory = alt.solve_trajectory, hook
    try:
        schemes.run_scheme(sc, "ps", schemes.RunOptions())
    except _CapturedError:
        pass
    finally:
        alt.solve_trajectory = orig
    if not seen:
        raise RuntimeError("the default run made no subproblem-2 call")
    return tuple(seen[0][:5]), seen[0][5]


def default_run_table(n: int, variants: list[str]) -> None:
    """Replay the default run's first SP2 call with settings variants (CPU time)."""
    args, base = first_sp2_call(Scenario(N=n, T_s=50.0))
    print(f"N = {n}; base settings: expand={base.expand}, warm_start={base.warm_start}, "
          f"optimize_power={base.optimize_power}")
    print("| variant | CPU [s] | wall [s] | SCA it | IPOPT it per SCA step | fly out [W] |")
    print("|---|---|---|---|---|---|")
    for v in variants:
        st = base if v == "base" else dataclasses.replace(base, **{v: True})
        c0, w0 = time.process_time(), time.perf_counter()
        res = solve_trajectory(*args, st)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        its = [h["ipopt_iterations"] for h in res.history]
        print(f"| {v} | {cpu:.2f} | {wall:.1f} | {len(its)} | {its} | "
              f"{res.fly_power_w:.7f} |", flush=True)


def main() -> None:
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 250/500 and bigm N = 10 only")
    ap.add_argument("--alternating", action="store_true",
                    help="only: Algorithm 3 (schemes.run_scheme, 'ps', surrogate gains) with "
                         "fixed-power and joint-power subproblem 2")
    ap.add_argument("--formulations", action="store_true",
                    help="only: affine vs big-M with fixed and optimized powers")
    ap.add_argument("--sizes", type=positive_int, nargs="+", default=[10, 20, 40, 60],
                    help="N of --formulations")
    ap.add_argument("--box-max-n", type=positive_int, default=10,
                    help="largest N of the big-M rows with box bounds (--formulations)")
    ap.add_argument("--default-run", action="store_true",
                    help="only: replay the default run's first SP2 call with --variants")
    ap.add_argument("--n", type=positive_int, default=500, help="N of --default-run (T = 50 s)")
    ap.add_argument("--variants", default="base,warm_start,expand",
                    help="comma-separated: base and boolean TrajectorySettings fields")
    args = ap.parse_args()
    if args.default_run:
        default_run_table(args.n, args.variants.split(","))
        return
    if args.formulations:
        formulations_table(tuple(args.sizes), args.box_max_n)
        return
    if args.alternating:
        alternating_table()
        return
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: set OMP_NUM_THREADS=1 for representative timings")
    sizes = (250, 500) if args.quick else (250, 500, 1000, 2000)
    bigm_sizes = (10,) if args.quick else (10, 20)
    rows = []
    for n in sizes:
        sc = Scenario(N=n, bandwidth_hz=1e6)
        prov = gains.ExactGains(sc)
        init = bumped(sc)
        sched, p = round_robin(sc, init, prov, 1.02)
        rows.append(run("binding", sc, sched, p, prov, init, TrajectorySettings()))
        sc = Scenario(N=n)
        prov = gains.ExactGains(sc)
        init = bumped(sc)
        sched, p = round_robin(sc, bumped(sc, 0.0, 0.0), prov, 1.2)
        rows.append(run("literal", sc, sched, p, prov, init, TrajectorySettings()))
    try:
        shipped = gains.SurrogateGains.from_models(Scenario(N=10))
    except (FileNotFoundError, ValueError, ImportError) as exc:
        print(f"note: no shipped surrogate ({exc}); using a fitted 6-200-100-1 network")
        shipped = None
    for n in () if shipped is None else ((500,) if args.quick else (500, 1000)):
        sc = Scenario(N=n, bandwidth_hz=1e6)
        prov = gains.SurrogateGains.from_models(sc)
        init = bumped(sc)
        sched, p = round_robin(sc, init, gains.ExactGains(sc), 1.02)
        rows.append(run("surr-bind", sc, sched, p, prov, init, TrajectorySettings()))
    if shipped is None:
        sc0 = Scenario(N=10, users_m=USERS2)
        net = fitted_network(sc0, np.random.default_rng(0))
        nets = {"sic": net, "nsic": net, "oma": net}
        users, label = USERS2, "fit200x100"
    else:
        nets = {r: shipped.network(r) for r in ("sic", "nsic", "oma")}
        users, label = Scenario().users_m, "shipped"
    for n in bigm_sizes:
        sc = Scenario(N=n, users_m=users, bandwidth_hz=1e6)
        prov = gains.SurrogateGains(sc, nets)
        init = bumped(sc)
        sched, p = noma_schedule(sc, init, prov, 1.02)
        rows.append(run(label, sc, sched, p, prov, init, TrajectorySettings()))
        rows.append(run(label, sc, sched, p, prov, init, TrajectorySettings(formulation="bigm")))
        rows.append(run(label + "/tr", sc, sched, p, prov, init,
                        TrajectorySettings(formulation="bigm", bigm_bounds="trust")))
    head = (f"{'case':<11} {'form':<6} {'N':>5} {'K':>2} {'SCA':>4} {'IPOPT':>6} "
            f"{'wall s':>7} {'fly in W':>9} {'fly out W':>9} {'bound W':>8}  status")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['case']:<11} {r['form']:<6} {r['N']:>5} {r['K']:>2} {r['sca']:>4} "
              f"{r['ipopt']:>6} {r['wall_s']:>7.2f} {r['fly_in_w']:>9.3f} {r['fly_out_w']:>9.3f} "
              f"{r['lb_w']:>8.3f}  {r['status']} {r.get('extra', '')}")


if __name__ == "__main__":
    main()
