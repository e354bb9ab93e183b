"""Accuracy of a gain surrogate: the metrics of predicted against exact labels, the
acceptance target, and the measurement of a network on fresh samples. No torch here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from irs_casadi.system import Scenario

from .network import ReluNetwork
from .sampling import SamplingSettings, generate_dataset

#: Acceptance target for the NMSE on 1/f (held-out and fresh samples).
NMSE_TARGET = 0.002


def accuracy(predicted: ArrayLike, exact: ArrayLike) -> dict[str, float]:
    """Accuracy metrics of predicted u against exact u (both (B,)).

    Returns
    -------
    dict with ``nmse`` = mean((p - y)^2) / mean(y^2), ``max_rel_err`` = max |p - y| / y,
    ``p99_rel_err``, ``median_rel_err`` and ``argmax_rel_err`` (index of the worst point).
    """
    p = np.asarray(predicted, dtype=float)
    y = np.asarray(exact, dtype=float)
    rel = np.abs(p - y) / y
    return {
        "nmse": float(np.mean((p - y) ** 2) / np.mean(y * y)),
        "max_rel_err": float(rel.max()),
        "p99_rel_err": float(np.quantile(rel, 0.99)),
        "median_rel_err": float(np.median(rel)),
        "argmax_rel_err": int(np.argmax(rel)),
    }


def evaluate(scenario: Scenario, role: str, network: ReluNetwork, n: int,
             rng: np.random.Generator,
             sampling: SamplingSettings | None = None) -> dict[str, Any]:
    """Accuracy of a network on fresh samples, with the location of the worst point.

    Returns
    -------
    ``surrogate.accuracy`` fields plus ``worst_q_m`` (6,), ``worst_uav_user_horiz_m``,
    ``worst_user_irs_horiz_m``, and ``near_user_50m`` (accuracy where the horizontal
    UAV-user distance is below 50 m), ``samples``.
    """
    q, u = generate_dataset(scenario, role, n, rng, sampling)
    pred = network.forward(q)
    acc = accuracy(pred, u)
    i = acc.pop("argmax_rel_err")
    horiz = np.hypot(q[:, 0] - q[:, 3], q[:, 1] - q[:, 4])
    near = horiz < 50.0
    acc.update({
        "samples": int(n),
        "worst_q_m": [round(float(v), 3) for v in q[i]],
        "worst_uav_user_horiz_m": float(horiz[i]),
        "worst_user_irs_horiz_m": float(np.hypot(q[i, 3] - scenario.irs[0],
                                                 q[i, 4] - scenario.irs[1])),
        "min_output_over_label": float(np.min(pred / u)),
    })
    if np.any(near):
        a = accuracy(pred[near], u[near])
        a.pop("argmax_rel_err")
        acc["near_user_50m"] = {**a, "samples": int(near.sum())}
    return acc
