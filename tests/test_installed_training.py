"""Training in a non-editable install (issue 18 item 2): the shipped models are never
overwritten, a user-trained model is found by ``solve`` without flags, and a broken one
is refused before any solve (slow: installs the package into a temporary folder)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")

from irs_casadi.system import Scenario

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


def _run(args: list[str], env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "irs_casadi.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_train_in_installed_package_never_touches_shipped_models(tmp_path: Path) -> None:
    src, site = tmp_path / "src", tmp_path / "site"   # built from a copy: no build/ here
    junk = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in ("irs_casadi", "models"):
        shutil.copytree(REPO / name, src / name, ignore=junk)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--target", str(site), str(src)],
                   check=True, capture_output=True, timeout=300, cwd=tmp_path)
    user = tmp_path / "user"
    env = {**os.environ, "PYTHONPATH": str(site), "OMP_NUM_THREADS": "1",
           "IRS_CASADI_USER_MODELS": str(user)}
    env.pop("IRS_CASADI_MODELS", None)
    work = tmp_path / "work"         # a folder outside the repository
    work.mkdir()
    where = subprocess.run([sys.executable, "-c", "import irs_casadi; print(irs_casadi.__file__)"],
                           env=env, cwd=work, capture_output=True, text=True, check=True)
    assert Path(where.stdout.strip()).is_relative_to(site)
    h = Scenario().label_hash()
    shipped = site / "irs_casadi" / "models" / h / "sic.npz"
    before = hashlib.sha256(shipped.read_bytes()).hexdigest()
    # into the installed package: refused, one line, exit 2
    tiny = ["--role", "sic", "--samples", "2000", "--epochs", "2", "--hidden", "8,4", "--quiet"]
    bad = _run(["train", "--out", str(site / "irs_casadi" / "models"), *tiny], env, work)
    assert bad.returncode == 2 and bad.stderr.startswith("error: --out:"), bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    # the 2-epoch run without --out: the user folder
    ok = _run(["train", *tiny], env, work)
    assert ok.returncode == 0, ok.stderr
    assert (user / h / "sic.npz").is_file()
    assert hashlib.sha256(shipped.read_bytes()).hexdigest() == before
    # solve finds the user's model without flags and refuses it before any solve
    run = _run(["solve", "--no-plot", "--quiet", "--out", str(work / "o"), "N=20"], env, work)
    assert run.returncode == 2, run.stderr
    err = run.stderr.strip()
    assert len(err.splitlines()) == 1 and "broken model refused" in err, err
    assert str(user / h / "sic.json") in err and not (work / "o" / "result.json").exists()
