"""Training of the outage-guaranteed gain surrogates (the only module that imports torch).

The command line is ``python -m irs_casadi.train`` (``irs_casadi.train``); this module
is the library: the data sets of one role, the PyTorch fit, the export to the artefact
(``train_role``) and the re-measurement of a trained model (``check``).

Training (``fit``): inputs are min-max scaled to [-1, 1] over the valid input box
(a degenerate axis, the users' z = 0, keeps scale 1), the label u = 1/f is divided by
its root mean square. The loss is the mean squared *relative* error plus
``nmse_weight`` times the normalized squared error,

    L = mean(((p - y) / y)^2) + w * mean((p - y)^2) / mean(y^2),

so the network is accurate in relative terms where 1/f is small (near the users, where
the optimizer serves them) and the NMSE, dominated by the large values far away, stays
low. The output is the affine image of the last layer (no exp/log), so the network is a
plain ReLU network. Adam with mini-batches, warm-up and cosine decay of the learning
rate, early stopping on the held-out 30 % (the best held-out state is kept). The
reported metrics are measured afterwards on fresh samples (another random stream).
Deterministic for a seed: ``torch.manual_seed``, one thread, deterministic algorithms.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from irs_casadi.common import vocabulary as vocab
from irs_casadi.system import Scenario

from .artefact import load, probe_points, save
from .folders import output_path
from .metrics import NMSE_TARGET, accuracy, evaluate
from .network import ReluNetwork
from .roles import NETWORK_ROLES, serves
from .sampling import UNIFORM, SamplingSettings, generate_dataset, input_box, inv_gain_labels

DTYPES = ("float32", "float64")


@dataclass(frozen=True)
class TrainSettings:
    """Settings of one training run.

    Attributes
    ----------
    hidden : widths of the ReLU layers (paper: 200, 100).
    samples : number of labelled samples (70 % train, 30 % held out).
    epochs : maximum number of epochs.
    batch_size : mini-batch size.
    lr : peak learning rate of Adam.
    nmse_weight : weight w of the NMSE term in the loss (>= 0).
    patience : early stopping after this many epochs without held-out improvement.
    test_fraction : held-out share (paper: 0.3).
    fresh_samples : size of each fresh evaluation set (mixture and uniform).
    seed : seeds the data, the initialization and the batch order.
    dtype : torch dtype of the training ("float32" or "float64"); the artefact is float64.
    sampling : the training-data mixture.
    """

    hidden: tuple[int, ...] = (200, 100)
    samples: int = 200_000
    epochs: int = 250
    batch_size: int = 1024
    lr: float = 3e-3
    nmse_weight: float = 3.0
    patience: int = 40
    test_fraction: float = 0.3
    fresh_samples: int = 100_000
    seed: int = 0
    dtype: str = "float32"
    sampling: SamplingSettings = field(default_factory=SamplingSettings)

    def __post_init__(self) -> None:
        hid = tuple(self.hidden)
        if not hid or any(isinstance(h, bool) or int(h) != h or int(h) < 1 for h in hid):
            raise ValueError(f"hidden: expected positive integer widths, got {self.hidden!r}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in hid))
        for name, minimum in (("samples", 10), ("epochs", 1), ("batch_size", 1),
                              ("patience", 1), ("fresh_samples", 10)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
                raise ValueError(f"{name}: expected an integer >= {minimum}, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {self.seed!r}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"lr: must be > 0, got {self.lr!r}")
        if not (math.isfinite(self.nmse_weight) and self.nmse_weight >= 0):
            raise ValueError(f"nmse_weight: must be >= 0, got {self.nmse_weight!r}")
        if not 0.0 < self.test_fraction < 1.0:
            raise ValueError(f"test_fraction: must lie in (0, 1), got {self.test_fraction!r}")
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype: must be one of {DTYPES}, got {self.dtype!r}")
        if not isinstance(self.sampling, SamplingSettings):
            raise ValueError(f"sampling: expected SamplingSettings, got {self.sampling!r}")


@dataclass(frozen=True)
class FitResult:
    """A trained network in scaled coordinates plus its scaling and training history.

    Attributes
    ----------
    weights, biases : per layer, (n_l, n_{l-1}) and (n_l,) (float64).
    in_offset, in_scale : arrays (6,), x = (q - in_offset) / in_scale.
    out_offset, out_scale : u = out_scale * net(x) + out_offset.
    history : per epoch dicts (epoch, train_loss, val_loss, val_nmse (held-out NMSE on
        1/f), lr, time_s (since the start of training)).
    best_epoch : epoch of the kept state (0-based).
    holdout : accuracy on the held-out split (``surrogate.accuracy``).
    wall_s : training wall time (s), labels excluded.
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    in_offset: np.ndarray
    in_scale: np.ndarray
    out_offset: float
    out_scale: float
    history: list[dict[str, float]]
    best_epoch: int
    holdout: dict[str, float]
    wall_s: float

    def network(self) -> ReluNetwork:
        """The network with the scaling folded in (raw q in metres -> u in SI)."""
        raw = ReluNetwork(self.weights, self.biases)
        return raw.with_affine_io(self.in_offset, self.in_scale, self.out_offset, self.out_scale)


def input_scaling(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min-max scaling to [-1, 1]: (offset, scale) arrays (6,); a degenerate axis keeps scale 1."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    half = 0.5 * (hi - lo)
    return 0.5 * (hi + lo), np.where(half > 0, half, 1.0)


class _Progress:
    """Plain stderr progress line (carriage-return updates on a terminal)."""

    def __init__(self, label: str, total: int, enabled: bool) -> None:
        self.label, self.total, self.enabled = label, total, enabled
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.every = max(1, total // 20)

    def update(self, epoch: int, text: str) -> None:
        if not self.enabled:
            return
        done = epoch + 1
        width = 20
        bar = "#" * (width * done // self.total) + "-" * (width - width * done // self.total)
        line = (f"[{self.label}] [{bar}] epoch {done}/{self.total} {text} "
                f"{time.perf_counter() - self.t0:.1f}s")
        if self.tty:
            sys.stderr.write("\r" + line)
        elif done % self.every == 0 or done == self.total:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def close(self, text: str) -> None:
        if self.enabled:
            sys.stderr.write(("\n" if self.tty else "") + f"[{self.label}] {text}\n")
            sys.stderr.flush()


def _build_torch(n_in: int, hidden: Sequence[int], dtype: torch.dtype) -> torch.nn.Sequential:
    layers: list[torch.nn.Module] = []
    prev = n_in
    for h in hidden:
        layers += [torch.nn.Linear(prev, h), torch.nn.ReLU()]
        prev = h
    layers.append(torch.nn.Linear(prev, 1))
    return torch.nn.Sequential(*layers).to(dtype)


def fit(q: np.ndarray, u: np.ndarray, lo: np.ndarray, hi: np.ndarray,
        settings: TrainSettings, progress: bool = False, label: str = "fit") -> FitResult:
    """Train a ReLU network u(q) on labelled data (70/30 split, early stopping).

    Parameters
    ----------
    q : array (B, n_in), inputs (metres).
    u : array (B,), labels u = 1/f (SI, > 0).
    lo, hi : arrays (n_in,), the valid input box (sets the input scaling).
    settings : training settings (``samples`` and ``sampling`` are not used here).
    progress : write a progress line to stderr.
    label : name shown in the progress line.
    """
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    if q.ndim != 2 or u.shape != (q.shape[0],):
        raise ValueError(f"q: expected (B, n) inputs and (B,) labels, got {q.shape}, {u.shape}")
    if not np.all(np.isfinite(u) & (u > 0)):
        raise ValueError("u: labels must be positive and finite")
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(settings.seed)
    gen = torch.Generator().manual_seed(settings.seed)
    dtype = torch.float32 if settings.dtype == "float32" else torch.float64
    in_offset, in_scale = input_scaling(lo, hi)
    n_train = round((1.0 - settings.test_fraction) * q.shape[0])
    if n_train < 1 or n_train >= q.shape[0]:
        raise ValueError(f"samples: {q.shape[0]} samples give an empty train or test split")
    out_scale = float(np.sqrt(np.mean(u[:n_train] ** 2)))
    x_all = torch.tensor((q - in_offset) / in_scale, dtype=dtype)
    y_all = torch.tensor(u / out_scale, dtype=dtype)
    net = _build_torch(q.shape[1], settings.hidden, dtype)
    bar = _Progress(label, settings.epochs, progress)
    best_epoch, history, wall = _train(net, (x_all[:n_train], y_all[:n_train]),
                                       (x_all[n_train:], y_all[n_train:]), settings, gen, bar)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    weights = tuple(m.weight.detach().to(torch.float64).numpy().copy() for m in linears)
    biases = tuple(m.bias.detach().to(torch.float64).numpy().copy() for m in linears)
    result = FitResult(weights, biases, in_offset, in_scale, 0.0, out_scale, history,
                       best_epoch, {}, wall)
    holdout = accuracy(result.network().forward(q[n_train:]), u[n_train:])
    bar.close(f"best epoch {best_epoch + 1}, held-out NMSE {holdout['nmse']:.2e}, "
              f"max rel err {holdout['max_rel_err']:.3f}, {wall:.1f}s")
    return FitResult(weights, biases, in_offset, in_scale, 0.0, out_scale, history,
                     best_epoch, holdout, wall)


def _lr_schedule(opt: torch.optim.Optimizer, total: int) -> torch.optim.lr_scheduler.LambdaLR:
    """Linear warm-up over 5 % of the ``total`` steps, then cosine decay to 1 %."""
    warm = max(1, int(0.05 * total))

    def lr_factor(step: int) -> float:
        if step < warm:
            return (step + 1) / warm
        frac = (step - warm) / max(1, total - warm)
        return 0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * min(frac, 1.0)))

    return torch.optim.lr_scheduler.LambdaLR(opt, lr_factor)


def _train(net: torch.nn.Sequential, train: tuple[torch.Tensor, torch.Tensor],
           test: tuple[torch.Tensor, torch.Tensor], settings: TrainSettings,
           gen: torch.Generator, bar: _Progress) -> tuple[int, list[dict[str, float]], float]:
    """Adam on mini-batches with early stopping; ``net`` ends in its best held-out state.

    Returns
    -------
    (best epoch (0-based), per-epoch history, training wall time in s).
    """
    (x_tr, y_tr), (x_te, y_te) = train, test
    n_train = x_tr.shape[0]
    y_te_sq = float((y_te**2).mean())
    opt = torch.optim.Adam(net.parameters(), lr=settings.lr)
    bs = min(settings.batch_size, n_train)
    steps_per_epoch = max(1, n_train // bs)
    sched = _lr_schedule(opt, settings.epochs * steps_per_epoch)
    w = settings.nmse_weight

    def loss_fn(p: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return (((p - y) / y) ** 2).mean() + w * ((p - y) ** 2).mean()

    best = (math.inf, -1, [t.detach().clone() for t in net.state_dict().values()])
    history: list[dict[str, float]] = []
    t0 = time.perf_counter()
    for epoch in range(settings.epochs):
        net.train()
        perm = torch.randperm(n_train, generator=gen)
        run = 0.0
        for i in range(steps_per_epoch):
            idx = perm[i * bs:(i + 1) * bs]
            loss = loss_fn(net(x_tr[idx])[:, 0], y_tr[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            run += loss.item()
        with torch.no_grad():
            p_te = net(x_te)[:, 0]
            val = float(loss_fn(p_te, y_te))
            val_nmse = float(((p_te - y_te) ** 2).mean() / y_te_sq)
        if not math.isfinite(val):
            raise ValueError(f"lr: training diverged at epoch {epoch} (held-out loss {val})")
        history.append({"epoch": epoch, "train_loss": run / steps_per_epoch, "val_loss": val,
                        "val_nmse": val_nmse, "lr": float(sched.get_last_lr()[0]),
                        "time_s": time.perf_counter() - t0})
        if val < best[0]:
            best = (val, epoch, [t.detach().clone() for t in net.state_dict().values()])
        bar.update(epoch, f"loss {run / steps_per_epoch:.3e} held-out {val:.3e} "
                          f"(best {best[0]:.3e} @ {best[1] + 1})")
        if epoch - best[1] >= settings.patience:
            break
    wall = time.perf_counter() - t0
    net.load_state_dict(dict(zip(net.state_dict().keys(), best[2], strict=True)))
    return best[1], history, wall


# ---------------------------------------------------------------------- one role
def train_role(scenario: Scenario, role: str, settings: TrainSettings,
               out: str | Path | None = None, progress: bool = False,
               command: str | None = None) -> tuple[Path, dict[str, Any]]:
    """Generate data, train, measure on fresh samples and write the artefact.

    Parameters
    ----------
    out : models root (the file goes to ``<out>/<label_hash>/<role>.npz``) or an explicit
        ``.npz`` path; default ``$IRS_CASADI_MODELS``, else ``folders.user_models_dir()``
        (never the shipped models: ``folders.output_path`` refuses a protected place).
    command : the command line recorded in the sidecar.

    Returns
    -------
    (path of the npz, sidecar dict).
    """
    if role not in NETWORK_ROLES:
        raise ValueError(f"role: must be one of {NETWORK_ROLES}, got {role!r}")
    output_path(scenario, role, out)      # a protected place is refused before any work
    seq = np.random.SeedSequence(settings.seed)
    rng_train, rng_fresh, rng_uniform = (np.random.default_rng(s) for s in seq.spawn(3))
    t0 = time.perf_counter()
    q, u = generate_dataset(scenario, role, settings.samples, rng_train, settings.sampling)
    label_s = time.perf_counter() - t0
    lo, hi = input_box(scenario)
    res = fit(q, u, lo, hi, settings, progress=progress, label=role)
    net = res.network()
    fresh = evaluate(scenario, role, net, settings.fresh_samples, rng_fresh, settings.sampling)
    fresh_uniform = evaluate(scenario, role, net, settings.fresh_samples, rng_uniform,
                             UNIFORM)
    probe_q = probe_points(scenario)
    probe_u = inv_gain_labels(scenario, probe_q[:, :3], probe_q[:, 3:], role)
    served = serves(scenario, role)
    meta: dict[str, Any] = {
        "role": role,
        "serves": list(served),
        "note": _serves_note(scenario, role, served),
        "eps": scenario.eps(role),
        "label_hash": scenario.label_hash(),
        "label_params": scenario.label_params(),
        "input_lo": lo.tolist(),
        "input_hi": hi.tolist(),
        "inv_gain_floor": 0.5 * float(u.min()),
        "label_range": [float(u.min()), float(u.max())],
        "samples": settings.samples,
        "seed": settings.seed,
        "settings": {"hidden": list(settings.hidden), "epochs": settings.epochs,
                     "batch_size": settings.batch_size, "lr": settings.lr,
                     "nmse_weight": settings.nmse_weight, "patience": settings.patience,
                     "test_fraction": settings.test_fraction, "dtype": settings.dtype,
                     "fresh_samples": settings.fresh_samples},
        "sampling": settings.sampling.to_dict(),
        "loss": "mean(((p-y)/y)^2) + nmse_weight * mean((p-y)^2)/mean(y^2)",
        "best_epoch": res.best_epoch + 1,
        "epochs_run": len(res.history),
        "metrics": {"nmse_target": NMSE_TARGET, "holdout": res.holdout,
                    "fresh": fresh, "fresh_uniform": fresh_uniform},
        "test_nmse": max(fresh["nmse"], fresh_uniform["nmse"]),
        "max_rel_err": max(fresh["max_rel_err"], fresh_uniform["max_rel_err"]),
        "training_wall_s": round(res.wall_s, 2),
        "label_wall_s": round(label_s, 2),
        "torch_version": torch.__version__,
        "command": command or "",
        "probe": {"q_m": probe_q.tolist(), "u": probe_u.tolist()},
    }
    npz = save(output_path(scenario, role, out), res.weights, res.biases, res.in_offset,
               res.in_scale, res.out_offset, res.out_scale, meta)
    return npz, load(npz).meta


def _serves_note(scenario: Scenario, role: str, serves: tuple[str, ...]) -> str:
    if not scenario.use_irs and len(serves) == 3:
        return ("no IRS: the labels of all roles are identical (same direct-link distribution "
                "and eps), one network serves all")
    if vocab.ROLE_OMA in serves and vocab.ROLE_SIC in serves:
        return ("eps_sic == eps_oma and the IRS is aligned to the user in both roles: "
                "identical labels, one network serves both")
    return ""


# ---------------------------------------------------------------------- check
def check(path: str | Path, samples: int = 100_000, seed: int | None = None,
          out: Callable[[str], None] = print) -> bool:
    """Re-measure a shipped model on fresh samples; True if within its claims.

    The claim is NMSE <= ``surrogate.NMSE_TARGET`` (0.002) on the training mixture and
    on uniform samples. Max relative errors are printed next to the sidecar's values.
    """
    s = load(path)
    scenario = scenario_from_label_params(s.meta["label_params"])
    if scenario.label_hash() != s.label_hash:
        raise ValueError(f"{path}: its label_params hash to {scenario.label_hash()}, sidecar "
                         f"says {s.label_hash} (the label definition changed: retrain)")
    seed = int(s.meta.get("seed", 0)) + 1_000_003 if seed is None else int(seed)
    seq = np.random.SeedSequence(seed)
    rng_mix, rng_uni = (np.random.default_rng(x) for x in seq.spawn(2))
    sampling = SamplingSettings(**s.meta["sampling"]) if "sampling" in s.meta else None
    claims = s.meta.get("metrics", {})
    ok = True
    out(f"model {path} role {s.role} serves {','.join(s.serves)} hash {s.label_hash} "
        f"seed {seed} samples {samples}")
    out(f"{'set':<14}{'NMSE':>11}{'claimed':>11}{'max rel':>10}{'claimed':>10}{'p99 rel':>10}"
        f"{'med rel':>10}  worst q (m)")
    for name, rng, smp in (("fresh", rng_mix, sampling), ("fresh_uniform", rng_uni, UNIFORM)):
        m = evaluate(scenario, s.role, s.network, samples, rng, smp)
        c = claims.get(name, {})
        passed = m["nmse"] <= NMSE_TARGET
        ok &= passed
        out(f"{name:<14}{m['nmse']:>11.3e}{c.get('nmse', float('nan')):>11.3e}"
            f"{m['max_rel_err']:>10.3f}{c.get('max_rel_err', float('nan')):>10.3f}"
            f"{m['p99_rel_err']:>10.3f}{m['median_rel_err']:>10.4f}  {m['worst_q_m']}"
            f"{'' if passed else f'  FAIL (NMSE > {NMSE_TARGET:g})'}")
    out("PASS" if ok else "FAIL")
    return ok


def scenario_from_label_params(params: dict[str, Any]) -> Scenario:
    """A scenario with the given label parameters (users, start and end inside its box)."""
    lo = np.asarray(params["tmin_m"], dtype=float)
    hi = np.asarray(params["tmax_m"], dtype=float)
    centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0]
    try:
        return Scenario.from_dict({**params, "users_m": [centre], "t0_m": lo.tolist(),
                                   "tF_m": hi.tolist()})
    except (ValueError, TypeError) as exc:
        raise ValueError(f"label_params: cannot rebuild the scenario ({exc})") from None
