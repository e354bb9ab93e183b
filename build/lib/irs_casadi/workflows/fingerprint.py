"""The code fingerprint of the sweep cache: a hash of the code that decides results.

``code_fingerprint`` hashes every module of the package (subpackages too) except
``FINGERPRINT_EXCLUDES`` (the command lines, the figures layer, summaries, provenance,
I/O helpers and the sweep and regression front ends), plus the shipped model sidecars:
a change to the optimizer or a model never reuses a cached run, while an edit to
plotting keeps the cache.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

#: files and folders (relative to the package) that cannot change a run's result: the
#: command lines, the figures layer, summaries, provenance, I/O helpers, and the
#: workflows' front ends (the API, the resource check, the executor, sweeps, regression)
FINGERPRINT_EXCLUDES = frozenset({
    "cli.py", "regression.py", "solve.py", "sweep.py", "train.py", "verify.py",
    "figures", "common/interrupt.py", "common/storage.py", "results/summary.py",
    "results/provenance.py", "surrogate/training.py", "workflows/api.py",
    "workflows/resources.py", "workflows/executor.py", "workflows/fingerprint.py",
    "workflows/sweeps.py", "workflows/sweep_spec.py", "workflows/regression.py",
})


def _package_root() -> Path:
    import irs_casadi
    return Path(irs_casadi.__file__).resolve().parent


def _excluded(rel: Path) -> bool:
    return rel.as_posix() in FINGERPRINT_EXCLUDES or rel.parts[0] in FINGERPRINT_EXCLUDES


def fingerprint_files() -> list[Path]:
    """The files ``code_fingerprint`` hashes: every module of the package (subpackages
    too) except ``FINGERPRINT_EXCLUDES``, and the model sidecars."""
    pkg = _package_root()
    files = sorted(f for f in pkg.rglob("*.py")
                   if "__pycache__" not in f.parts
                   and not _excluded(f.relative_to(pkg)))
    for models in (pkg.parent / "models", pkg / "models"):
        if models.is_dir():
            files += sorted(models.glob("*/*.json"))
    return files


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the code that decides results and of the shipped model sidecars: a
    changed optimizer or model never reuses a cached run (``fingerprint_files``)."""
    h = hashlib.sha256()
    pkg = _package_root()
    for f in fingerprint_files():
        rel = f.relative_to(pkg) if f.is_relative_to(pkg) else f.relative_to(pkg.parent)
        h.update(str(rel).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]
