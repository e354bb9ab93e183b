"""Provenance (issue 11 item 3): the commit and the preset every computed data.json and
every sweep record carries, and the ``dirty`` flag of ``provenance.git_commit``."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from irs_casadi.results import provenance
from irs_casadi.workflows import sweep_spec, sweeps
from studies import _common

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), "-c", "user.name=t", "-c",
                           "user.email=t@example.org", "-c", "commit.gpgsign=false", *args],
                          check=True, capture_output=True, text=True).stdout.strip()


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    """A throwaway checkout with code, a study and a committed study result."""
    root = tmp_path / "checkout"
    for rel in ("irs_casadi/core.py", "studies/fig.py", "studies/results/fig/data.json",
                "docs/notes.md"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("x = 1\n")
    _git(root.parent, "init", "-q", str(root))
    _git(root, "add", ".")
    _git(root, "commit", "-q", "-m", "init")
    return root


@needs_git
def test_clean_checkout_and_what_makes_it_dirty(repo: Path):
    sha = _git(repo, "rev-parse", "HEAD")
    assert provenance.git_commit(repo) == {"sha": sha, "dirty": False}
    # a rerun rewrites committed results, the docs are no code, untracked files no change
    (repo / "studies/results/fig/data.json").write_text("{}\n")
    (repo / "docs/notes.md").write_text("edited\n")
    (repo / "irs_casadi/new_module.py").write_text("y = 2\n")
    assert provenance.git_commit(repo) == {"sha": sha, "dirty": False}
    # a tracked study or package file changed: dirty
    for rel in ("studies/fig.py", "irs_casadi/core.py"):
        (repo / rel).write_text("x = 2\n")
        assert provenance.git_commit(repo) == {"sha": sha, "dirty": True}, rel
        _git(repo, "checkout", "-q", "--", rel)
    assert provenance.git_commit(repo)["dirty"] is False
    # a new commit: a new sha
    (repo / "irs_casadi/core.py").write_text("x = 3\n")
    _git(repo, "commit", "-q", "-am", "change")
    new = provenance.git_commit(repo)
    assert new == {"sha": _git(repo, "rev-parse", "HEAD"), "dirty": False}
    assert new["sha"] != sha and len(new["sha"]) == 40


@needs_git
def test_not_a_checkout_is_none(tmp_path: Path, repo: Path):
    assert provenance.git_commit(tmp_path / "nowhere") is None
    plain = tmp_path / "plain"
    plain.mkdir()
    assert provenance.git_commit(plain) is None
    # a folder inside some other repository is not the package's checkout
    assert provenance.git_commit(repo / "irs_casadi") is None


@needs_git
def test_this_checkout():
    got = provenance.git_commit()
    if got is None:
        pytest.skip("the package does not run from a git checkout")
    assert got["sha"] == _git(provenance.ROOT, "rev-parse", "HEAD")
    assert isinstance(got["dirty"], bool)


def _trivial_study(argv: list[str], monkeypatch: pytest.MonkeyPatch,
                   commit: dict | None) -> dict:
    monkeypatch.setattr(provenance, "git_commit", lambda *a, **k: commit)
    out = Path(argv[argv.index("--out") + 1])
    code = _common.main_for("trivial", "doc", lambda args: {"value": 1},
                            lambda data, o: [], argv)
    assert code == 0
    return json.loads((out / "data.json").read_text())


def test_study_data_records_commit_and_preset(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch):
    stamp = {"sha": "a" * 40, "dirty": True}
    data = _trivial_study(["--out", str(tmp_path / "a")], monkeypatch, stamp)
    assert data["commit"] == stamp and data["preset"] is None and data["value"] == 1
    data = _trivial_study(["--out", str(tmp_path / "b"), "--preset", "paper_calibrated"],
                          monkeypatch, None)
    assert data["commit"] is None and data["preset"] == "paper_calibrated"


def test_sweep_record_carries_the_commit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A run proved infeasible by the flight geometry (no solve): its record, fresh and
    read back from the cache, carries the commit it was computed at, and so does the
    study's summary of it."""
    stamp = {"sha": "b" * 40, "dirty": False}
    monkeypatch.setattr(provenance, "git_commit", lambda *a, **k: stamp)
    spec = sweep_spec.RunSpec(scenario={"T_s": 5.0, "N": 10}, scheme="ps")
    rec = sweeps.run_spec(spec, tmp_path)
    assert rec.status == "infeasible" and rec.commit == stamp
    monkeypatch.setattr(provenance, "git_commit", lambda *a, **k: None)
    cached = sweeps.load_record(tmp_path, rec.key)
    assert cached is not None and cached.commit == stamp      # the computing commit
    assert _common.run_summary(cached)["commit"] == stamp
