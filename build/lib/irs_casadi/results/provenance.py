"""Provenance of computed data: the git commit of the checkout that computed it.

``git_commit()`` is ``{"sha": <git rev-parse HEAD>, "dirty": <bool>}``, or None when the
package does not run from a git checkout (an installed wheel, no git). ``dirty`` is True
when tracked files under ``CODE_PATHS`` have uncommitted changes: the code and models that
decide results and the studies' code, not the studies' committed results (a rerun writes
them, and must not make the next study of the same rerun look dirty). Untracked files do
not count. Git is called read-only and without optional locks (``--no-optional-locks``),
so it never takes the index lock of a concurrent commit.
"""

from __future__ import annotations

import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: the checkout this package runs from, if any (the folder holding ``irs_casadi/``)
ROOT = Path(__file__).resolve().parents[2]
#: pathspecs whose uncommitted changes (tracked files) make the checkout dirty
CODE_PATHS: tuple[str, ...] = ("irs_casadi", "studies", "models",
                               ":(exclude)studies/results")
#: seconds allowed for one git call
GIT_TIMEOUT_S = 20.0


def _git(root: Path, *args: str) -> str | None:
    """stdout of ``git -C root <args>`` (stripped), None when git fails or is missing."""
    try:
        out = subprocess.run(["git", "--no-optional-locks", "-C", str(root), *args],
                             capture_output=True, text=True, timeout=GIT_TIMEOUT_S,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_commit(root: str | Path | None = None,
               paths: Sequence[str] = CODE_PATHS) -> dict[str, Any] | None:
    """The commit of the checkout at ``root`` (default ``ROOT``).

    Parameters
    ----------
    root : folder of the checkout; it must be the repository's top level (a package
        copied into some other repository is not "in a git checkout").
    paths : pathspecs (relative to ``root``) that decide ``dirty``.

    Returns
    -------
    ``{"sha": str (40 hex digits), "dirty": bool}``, or None when ``root`` is not the top
    level of a git checkout or git is unavailable.
    """
    root = Path(ROOT if root is None else root).resolve()
    top = _git(root, "rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != root:
        return None
    sha = _git(root, "rev-parse", "HEAD")
    if not sha:            # a repository without commits
        return None
    status = _git(root, "status", "--porcelain", "--untracked-files=no", "--", *paths)
    if status is None:
        return None
    return {"sha": sha, "dirty": bool(status)}
