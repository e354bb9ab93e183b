"""Network versus exact outage-guaranteed gain (captions of Figs. ``comparisons_xy`` and
``comparisons_z``): eps = 0.01, kappa_min = 0 dB, the Table II users and IRS.

- ``comparisons_xy``: f over the x-y plane at 140 m altitude for each user: exact,
  network and their relative difference;
- ``comparisons_z``: f against altitude 100..300 m at the horizontal points (170, 200),
  (180, 300) and (60, 400) for users 1, 2 and 3 (0-based 0, 1, 2).

Both the SIC role (IRS aligned to the user; also OMA) and the non-SIC role are
computed; the shipped networks of ``models/`` are used (``--models`` to change).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from irs_casadi import surrogate
from studies import _common

NAME = "surrogate_comparison"
ALTITUDE_XY_M = 140.0
Z_POINTS_XY_M = ((170.0, 200.0), (180.0, 300.0), (60.0, 400.0))
ROLES = ("sic", "nsic")


def _extra(p: argparse.ArgumentParser) -> None:
    p.add_argument("--models", type=Path, default=None,
                   help="models folder (default: the repository's models/)")


def compute(args: argparse.Namespace) -> dict[str, Any]:
    """Exact and network gains on the two grids (no solver involved)."""
    scen = _common.base_scenario(args)   # Table II: eps = 0.01, a1_db = 0 (kappa_min = 0 dB)
    if scen.eps_sic != 0.01 or scen.a1_db != 0.0:
        raise ValueError("scenario: the comparison is defined for eps = 0.01, kappa_min = 0 dB")
    n_xy = 26 if args.quick else 81
    n_z = 21 if args.quick else 101
    models = getattr(args, "models", None)
    xs = np.linspace(scen.tmin[0], scen.tmax[0], n_xy)
    ys = np.linspace(scen.tmin[1], scen.tmax[1], n_xy)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    t_xy = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, ALTITUDE_XY_M)], axis=1)
    zs = np.linspace(scen.tmin[2], scen.tmax[2], n_z)
    data: dict[str, Any] = {"study": NAME, "quick": bool(args.quick),
                            "users_m": scen.users.tolist(), "irs_m": scen.irs.tolist(),
                            "altitude_xy_m": ALTITUDE_XY_M, "x_m": xs.tolist(),
                            "y_m": ys.tolist(), "z_m": zs.tolist(),
                            "z_points_xy_m": [list(p) for p in Z_POINTS_XY_M],
                            "roles": {}}
    for role in ROLES:
        sur = surrogate.load_for_scenario(scen, role, models_dir=models)
        xy = []
        for k in range(scen.K):
            exact = surrogate.inv_gain_labels(scen, t_xy, scen.users[k], role) ** -1
            net = sur.predict_gain(t_xy, scen.users[k])
            xy.append({"exact_db": _db(exact.reshape(gx.shape)),
                       "network_db": _db(net.reshape(gx.shape))})
        z = []
        for k, (px, py) in enumerate(Z_POINTS_XY_M):
            t_z = np.stack([np.full(n_z, px), np.full(n_z, py), zs], axis=1)
            exact = 1.0 / surrogate.inv_gain_labels(scen, t_z, scen.users[k], role)
            z.append({"exact_db": _db(exact),
                      "network_db": _db(sur.predict_gain(t_z, scen.users[k]))})
        data["roles"][role] = {"model": sur.meta.get("npz_file"), "label_hash":
                               sur.label_hash, "test_nmse": sur.meta.get("test_nmse"),
                               "xy": xy, "z": z}
    data["summary"] = summary(data)
    return data


def _db(f: np.ndarray) -> list[Any]:
    """Gains in dB rounded to 1e-4 dB (relative 2e-5: far below the network's error)."""
    return np.round(10.0 * np.log10(f), 4).tolist()


def _lin(g: dict[str, Any], key: str) -> np.ndarray:
    return 10.0 ** (np.asarray(g[f"{key}_db"], dtype=float) / 10.0)


def summary(data: dict[str, Any]) -> dict[str, Any]:
    """NMSE (on 1/f) and max relative error of f on each grid, per role and user."""
    out: dict[str, Any] = {}
    for role, d in data["roles"].items():
        rows = {}
        for grid in ("xy", "z"):
            for k, g in enumerate(d[grid]):
                fe = _lin(g, "exact").ravel()
                fn = _lin(g, "network").ravel()
                acc = surrogate.accuracy(1.0 / fn, 1.0 / fe)
                rows[f"{grid}_user{k}"] = {
                    "nmse_inv_gain": acc["nmse"],
                    "max_rel_err_gain": float(np.max(np.abs(fn - fe) / fe))}
        out[role] = rows
    return out


def draw(data: dict[str, Any], out: Path) -> list[Path]:
    """comparisons_xy_<role>.png (exact / network / error per user), comparisons_z.png."""
    users = np.asarray(data["users_m"])
    irs = np.asarray(data["irs_m"])
    xs, ys, zs = (np.asarray(data[k]) for k in ("x_m", "y_m", "z_m"))
    pngs = []
    for role, d in data["roles"].items():
        fig, axes = _common.figure(ncols=3, nrows=len(d["xy"]), size=(1.0, 0.92))
        for k, g in enumerate(d["xy"]):
            fe = np.asarray(g["exact_db"], dtype=float)
            fn = np.asarray(g["network_db"], dtype=float)
            lo, hi = float(min(fe.min(), fn.min())), float(max(fe.max(), fn.max()))
            err = 100.0 * (10 ** ((fn - fe) / 10) - 1.0)
            for j, (field, title) in enumerate(((fe, "exact"), (fn, "network"))):
                ax = axes[3 * k + j]
                im = ax.pcolormesh(xs, ys, field, vmin=lo, vmax=hi, shading="auto", rasterized=True,
                                   cmap="viridis")
                ax.figure.colorbar(im, ax=ax, label="f (dB)")
                ax.set_title(f"GU {k + 1}: {title}")
                ax.grid(False)
            ax = axes[3 * k + 2]
            lim = max(float(np.max(np.abs(err))), 1e-3)
            im = ax.pcolormesh(xs, ys, err, vmin=-lim, vmax=lim, shading="auto", cmap="RdBu_r",
                               rasterized=True)
            ax.figure.colorbar(im, ax=ax, label="network / exact - 1 (%)")
            ax.set_title(f"GU {k + 1}: error, max {lim:.1f} %")
            ax.grid(False)
            for j in range(3):
                ax = axes[3 * k + j]
                ax.plot(users[:, 0], users[:, 1], "w^", ms=3.5, mec="k", ls="none")
                ax.plot(users[k, 0], users[k, 1], "r^", ms=5, mec="k", ls="none")
                ax.plot(irs[0], irs[1], "ws", ms=4, mec="k", ls="none")
                ax.set_xlabel("x (m)")
                ax.set_ylabel("y (m)")
                ax.set_aspect("equal")
        fig.suptitle(f"outage-guaranteed gain f, role {role}, UAV altitude "
                     f"{data['altitude_xy_m']:.0f} m (eps = 0.01, kappa_min = 0 dB)")
        pngs += _common.save_figure(
            fig, out / f"comparisons_xy_{role}.png",
            f"Outage-guaranteed gain f (dB) of the {role} role over the x-y plane at UAV "
            f"altitude {data['altitude_xy_m']:.0f} m for each GU: exact (left), ReLU network "
            "(middle) and relative error (right); eps = 0.01, kappa_min = 0 dB. Triangles: "
            "GUs (red: the one evaluated), square: IRS.")
    fig, axes = _common.figure(ncols=len(data["z_points_xy_m"]), size=(1.0, 0.9))
    styles = {"sic": ("C0", "SIC/OMA"), "nsic": ("C1", "non-SIC")}
    for k, (px, py) in enumerate(data["z_points_xy_m"]):
        ax = axes[k]
        for role, d in data["roles"].items():
            color, label = styles.get(role, ("C2", role))
            g = d["z"][k]
            ax.plot(zs, g["exact_db"], color=color, ls="-" if role == "sic" else "--",
                    marker="none", label=f"exact, {label}")
            step = max(1, len(zs) // 20)
            ax.plot(zs[::step], np.asarray(g["network_db"])[::step],
                    "o" if role == "sic" else "s", color=color, mfc="none", ls="none",
                    label=f"network, {label}")
        ax.set_title(f"GU {k + 1}, UAV at ({px:.0f}, {py:.0f}) m")
        ax.set_xlabel("UAV altitude z (m)")
        ax.set_ylabel("gain f (dB)")
        ax.legend(fontsize="x-small")
    pngs += _common.save_figure(
        fig, out / "comparisons_z.png",
        "Outage-guaranteed gain f (dB) against UAV altitude at three horizontal points, "
        "exact (lines) and ReLU network (markers), SIC/OMA and non-SIC roles.")
    return pngs


def main(argv: list[str] | None = None) -> int:
    """CLI."""
    return _common.main_for(NAME, __doc__, compute, draw, argv, extra_args=_extra,
                            selectable=False)


if __name__ == "__main__":
    raise SystemExit(main())
