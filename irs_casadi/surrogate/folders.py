"""Where surrogate models are read from and written to. No torch here.

Reading (``models_search_path``): an explicit folder (``--models DIR``, the
``models_dir`` option) or ``$IRS_CASADI_MODELS`` is the only folder searched; without
either, the user folder (``user_models_dir``: what ``irs-casadi train`` writes by
default) is searched first, then the models that ship with the package
(``shipped_models_dir``), per role.

Writing (``output_path``): the default is ``$IRS_CASADI_MODELS`` or the user folder,
never the shipped models. A path inside the installed package is refused (a training
run never overwrites a shipped model); in a source checkout the repository's
``models/`` (the shipped models' source) is written only when given explicitly
(``train --out models``: how the shipped models are regenerated).
"""

from __future__ import annotations

import importlib.resources
import os
import sys
from pathlib import Path

from irs_casadi.common import check_output_folder
from irs_casadi.system import Scenario

#: Environment variable that names the only models folder to read (and the default
#: folder to write).
MODELS_ENV = "IRS_CASADI_MODELS"
#: Environment variable that overrides the platform's user folder (``user_models_dir``).
USER_MODELS_ENV = "IRS_CASADI_USER_MODELS"


def default_models_dir() -> Path:
    """The models folder: ``$IRS_CASADI_MODELS``, else ``shipped_models_dir()``."""
    env = os.environ.get(MODELS_ENV)
    if env:
        return Path(env)
    return shipped_models_dir()


def shipped_models_dir() -> Path:
    """The networks that ship with the package.

    An installed package (``pip install .``) carries them as package data
    ``irs_casadi/models/``, found through ``importlib.resources``; a source checkout
    (editable install) reads the repository's top-level ``models/`` folder, which is
    what the wheel maps into the package (``pyproject.toml``, ``package-dir``).
    """
    packaged = importlib.resources.files("irs_casadi").joinpath("models")
    if isinstance(packaged, Path) and packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "models"


def user_models_dir() -> Path:
    """The user's models folder, where ``irs-casadi train`` writes by default.

    ``$IRS_CASADI_USER_MODELS`` if set, else the platform's user data folder +
    ``irs-casadi/models``: ``$XDG_DATA_HOME`` (an absolute path) or ``~/.local/share``
    on Linux and other POSIX systems, ``~/Library/Application Support`` on macOS,
    ``%LOCALAPPDATA%`` (or ``~/AppData/Local``) on Windows. Nothing is created here.
    """
    env = os.environ.get(USER_MODELS_ENV)
    if env:
        return Path(env)
    home = Path.home()
    if sys.platform == "win32":
        local = os.environ.get("LOCALAPPDATA")
        base = Path(local) if local else home / "AppData" / "Local"
    elif sys.platform == "darwin":
        base = home / "Library" / "Application Support"
    else:
        xdg = os.environ.get("XDG_DATA_HOME")
        base = Path(xdg) if xdg and os.path.isabs(xdg) else home / ".local" / "share"
    return base / "irs-casadi" / "models"


def models_search_path(models_dir: str | os.PathLike[str] | None = None) -> tuple[Path, ...]:
    """The folders searched for a model, first first.

    ``(models_dir,)`` when given, else ``($IRS_CASADI_MODELS,)`` when set, else
    ``(user_models_dir(), shipped_models_dir())``.
    """
    if models_dir is not None:
        return (Path(models_dir),)
    env = os.environ.get(MODELS_ENV)
    if env:
        return (Path(env),)
    return (user_models_dir(), shipped_models_dir())


def model_dir_for(scenario: Scenario, models_dir: str | Path | None = None) -> Path:
    """``<models_dir>/<scenario.label_hash()>``."""
    root = default_models_dir() if models_dir is None else Path(models_dir)
    return root / scenario.label_hash()


def _package_dir() -> Path:
    return Path(__file__).resolve().parents[1]


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def output_path(scenario: Scenario, role: str, out: str | os.PathLike[str] | None = None
                ) -> Path:
    """The npz a training run of ``role`` writes, after refusing a protected place.

    Parameters
    ----------
    out : a models root (the file is ``<out>/<label_hash>/<role>.npz``) or an explicit
        ``.npz`` path; default ``$IRS_CASADI_MODELS``, else ``user_models_dir()``.

    Raises
    ------
    ValueError ``"out: ..."`` (one line) for a path inside the installed package, the
    shipped models folder when ``out`` is not given explicitly, or a place that cannot
    receive the file (a root that is a file, a folder this process cannot write;
    ``common.check_output_folder``). Nothing is written.
    """
    if out is not None and os.fspath(out).endswith(".npz"):
        path = Path(out)
    else:
        env = os.environ.get(MODELS_ENV)
        root = Path(out) if out is not None else Path(env) if env else user_models_dir()
        path = root / scenario.label_hash() / f"{role}.npz"
    full = path.resolve()
    package = _package_dir()
    if _inside(full, package):
        raise ValueError(f"out: {path} lies inside the installed package ({package}); "
                         f"shipped models are never overwritten: train into another "
                         f"folder (default {user_models_dir()})")
    shipped = shipped_models_dir().resolve()
    if out is None and _inside(full, shipped):
        raise ValueError(f"out: the default models folder {path.parent.parent} is the "
                         f"shipped models folder; regenerate shipped models only with an "
                         f"explicit --out")
    if path.is_dir():
        raise ValueError(f"out: {path} is a folder; give a models root or a file name "
                         f"ending in .npz")
    check_output_folder(path.parent, "out", "the model and its sidecar")
    return path
