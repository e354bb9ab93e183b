"""A trained ReLU network as plain arrays: NumPy forward pass, CasADi MX form,
activation pattern, local affine map and interval-arithmetic pre-activation bounds.

This is the optimizer-facing half of the surrogate (paper eq. ``neural_network_model``):
y = w_L^T [ ... [W_2 [W_1 q + b_1]^+ + b_2]^+ ... ] + b_L. Input and output scaling
are folded into the first and last layers, so ``forward`` maps raw SI inputs to raw
SI outputs. No torch here.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class ReluNetwork:
    """Feed-forward network with ReLU hidden layers and a linear scalar output.

    Attributes
    ----------
    weights : tuple of arrays, layer l has shape (n_l, n_{l-1}); the last is (1, n_{L-1}).
    biases : tuple of arrays, layer l has shape (n_l,).
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        ws = tuple(np.asarray(w, dtype=float) for w in self.weights)
        bs = tuple(np.asarray(b, dtype=float).reshape(-1) for b in self.biases)
        if len(ws) != len(bs) or len(ws) < 1:
            raise ValueError("weights: need as many weight matrices as bias vectors (>= 1)")
        for i, (w, b) in enumerate(zip(ws, bs, strict=True)):
            if w.ndim != 2 or w.shape[0] != b.shape[0]:
                raise ValueError(f"weights[{i}]: shape {w.shape} does not match bias {b.shape}")
            if i > 0 and w.shape[1] != ws[i - 1].shape[0]:
                raise ValueError(f"weights[{i}]: input size {w.shape[1]} != {ws[i - 1].shape[0]}")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ValueError(f"weights[{i}]: non-finite values")
        if ws[-1].shape[0] != 1:
            raise ValueError(f"weights[-1]: output layer must have 1 unit, has {ws[-1].shape[0]}")
        object.__setattr__(self, "weights", ws)
        object.__setattr__(self, "biases", bs)

    # ------------------------------------------------------------------ shape
    @property
    def n_inputs(self) -> int:
        """Input dimension (6 for q = [t; l_k])."""
        return self.weights[0].shape[1]

    @property
    def hidden_sizes(self) -> tuple[int, ...]:
        """Widths of the ReLU layers, e.g. (200, 100)."""
        return tuple(w.shape[0] for w in self.weights[:-1])

    # ------------------------------------------------------------------ transforms
    def with_affine_io(self, in_offset: ArrayLike, in_scale: ArrayLike,
                       out_offset: float, out_scale: float) -> ReluNetwork:
        """Fold input scaling x = (q - in_offset) / in_scale and output scaling
        y = out_scale * net(x) + out_offset into the first/last layer.

        Parameters
        ----------
        in_offset, in_scale : arrays (n_in,) (units of q; ``in_scale`` > 0).
        out_offset, out_scale : floats (units of y; ``out_scale`` != 0).

        Returns
        -------
        ReluNetwork whose ``forward(q)`` equals ``out_scale * self.forward(x) + out_offset``
        (up to rounding), with the same activation pattern at q as ``self`` at x.
        """
        mu = np.asarray(in_offset, dtype=float)
        sd = np.asarray(in_scale, dtype=float)
        if mu.shape != (self.n_inputs,) or sd.shape != (self.n_inputs,):
            raise ValueError(f"in_offset: expected shape ({self.n_inputs},) for offset and "
                             f"scale, got {mu.shape} and {sd.shape}")
        if not np.all(sd > 0):
            raise ValueError("in_scale: must be > 0")
        if not (np.isfinite(out_scale) and out_scale != 0):
            raise ValueError(f"out_scale: must be finite and non-zero, got {out_scale!r}")
        ws, bs = list(self.weights), list(self.biases)
        ws[0] = ws[0] / sd[None, :]
        bs[0] = bs[0] - ws[0] @ mu
        ws[-1] = ws[-1] * out_scale
        bs[-1] = bs[-1] * out_scale + out_offset
        return ReluNetwork(tuple(ws), tuple(bs))

    # ------------------------------------------------------------------ NumPy
    def preactivations(self, q: ArrayLike) -> list[np.ndarray]:
        """Pre-activations of every hidden layer, each of shape (B, n_l)."""
        x = np.atleast_2d(np.asarray(q, dtype=float))
        out = []
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            z = x @ w.T + b
            out.append(z)
            x = np.maximum(z, 0.0)
        return out

    def forward(self, q: ArrayLike) -> np.ndarray:
        """Network output for inputs of shape (B, n_in) (or (n_in,)); returns (B,)."""
        x = np.atleast_2d(np.asarray(q, dtype=float))
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            x = np.maximum(x @ w.T + b, 0.0)
        return (x @ self.weights[-1].T + self.biases[-1])[:, 0]

    def activation_pattern(self, q: ArrayLike) -> list[np.ndarray]:
        """Boolean masks (pre-activation > 0) of every hidden layer, each (B, n_l)."""
        return [z > 0.0 for z in self.preactivations(q)]

    def affine_map(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Local affine map of the network at ``q``: net(x) = J x + c inside the region.

        Returns
        -------
        (J, c): J of shape (B, n_in) (the gradient), c of shape (B,).
        """
        x = np.atleast_2d(np.asarray(q, dtype=float))
        masks = self.activation_pattern(x)
        g = np.broadcast_to(self.weights[-1][0], (x.shape[0], self.weights[-1].shape[1]))
        for w, m in zip(reversed(self.weights[:-1]), reversed(masks), strict=True):
            g = (g * m) @ w
        c = self.forward(x) - np.einsum("bi,bi->b", g, x)
        return g, c

    def interval_bounds(self, lo: ArrayLike, hi: ArrayLike) -> list[tuple[np.ndarray, np.ndarray]]:
        """Pre-activation bounds of every hidden layer over the box [lo, hi] (interval arithmetic).

        Parameters
        ----------
        lo, hi : arrays (n_in,) or (B, n_in) (a box per input row).

        Returns
        -------
        list of (lower, upper) per hidden layer, each of shape (n_l,) or (B, n_l).
        These are valid big-M constants (PAPER-NOTES 10): every pre-activation of a
        point in the box lies in [lower, upper].
        """
        lo_x = np.asarray(lo, dtype=float)
        hi_x = np.asarray(hi, dtype=float)
        if np.any(lo_x > hi_x):
            raise ValueError("interval_bounds: lo must be <= hi")
        out = []
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            wp, wn = np.maximum(w, 0.0), np.minimum(w, 0.0)
            zl = lo_x @ wp.T + hi_x @ wn.T + b
            zu = hi_x @ wp.T + lo_x @ wn.T + b
            out.append((zl, zu))
            lo_x, hi_x = np.maximum(zl, 0.0), np.maximum(zu, 0.0)
        return out

    def stable_neurons(self, lo: ArrayLike, hi: ArrayLike) -> list[tuple[np.ndarray, np.ndarray]]:
        """Neurons whose state is fixed over the box [lo, hi] (from ``interval_bounds``).

        Returns
        -------
        list of (always_active, always_inactive) boolean masks per hidden layer, each of
        shape (n_l,) or (B, n_l). An always-active neuron (lower bound >= 0) is affine
        over the box, an always-inactive one (upper bound <= 0) is zero: neither needs a
        big-M indicator.
        """
        return [(zl >= 0.0, zu <= 0.0) for zl, zu in self.interval_bounds(lo, hi)]

    @property
    def n_parameters(self) -> int:
        """Number of weights and biases."""
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases, strict=True)))

    # ------------------------------------------------------------------ CasADi
    def casadi_expr(self, q: ca.MX) -> ca.MX:
        """The network as a matrix-valued CasADi expression: q (n_in, B) -> (1, B)."""
        x = q
        nb = q.shape[1]
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            x = ca.fmax(ca.mtimes(ca.DM(w), x) + ca.repmat(ca.DM(b), 1, nb), 0)
        return ca.mtimes(ca.DM(self.weights[-1]), x) + float(self.biases[-1][0])

    def casadi_function(self, batch: int, name: str = "net") -> ca.Function:
        """A ``ca.Function`` mapping (n_in, batch) to (1, batch)."""
        q = ca.MX.sym("q", self.n_inputs, batch)
        return ca.Function(name, [q], [self.casadi_expr(q)], ["q"], ["y"])


def stack_inputs(t_m: ArrayLike, user_m: ArrayLike) -> np.ndarray:
    """q = [t; l_k] rows: UAV positions (B, 3) and user positions (B, 3) or (3,) -> (B, 6)."""
    t = np.atleast_2d(np.asarray(t_m, dtype=float))
    u = np.broadcast_to(np.asarray(user_m, dtype=float), t.shape)
    return np.concatenate([t, u], axis=1)


def random_network(sizes: Sequence[int], rng: np.random.Generator) -> ReluNetwork:
    """A network with He-initialized random weights (tests and benchmarks)."""
    ws, bs = [], []
    for n_in, n_out in itertools.pairwise(sizes):
        ws.append(rng.standard_normal((n_out, n_in)) * np.sqrt(2.0 / n_in))
        bs.append(0.1 * rng.standard_normal(n_out))
    return ReluNetwork(tuple(ws), tuple(bs))
