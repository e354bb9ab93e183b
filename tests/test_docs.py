"""The documentation site (Sphinx, ``docs/site``) builds, and its API reference has every
public module: a broken build (an import error, a module that autodoc cannot document,
a page that is missing) fails here. About 10 s of CPU."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SITE = REPO / "docs" / "site"
#: messages that mean the reference is wrong or incomplete (docutils layout nits in a
#: docstring, e.g. "Unexpected indentation", only change how a paragraph renders)
BROKEN = re.compile(r"failed to import|autodoc: failed|CRITICAL|Traceback|Exception occurred"
                    r"|Undefined substitution|toctree contains reference to nonexisting")


def test_docs_build(tmp_path: Path) -> None:
    pytest.importorskip("sphinx")
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-q", "-E",
                           str(SITE), str(out)], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    broken = [ln for ln in proc.stderr.splitlines() if BROKEN.search(ln)]
    assert not broken, "\n".join(broken[:20])
    api = (out / "api.html").read_text()
    documented = set(re.findall(r'id="module-(irs_casadi[\w.]*)"', api))
    wanted = set(re.findall(r"automodule:: (irs_casadi[\w.]*)", (SITE / "api.rst").read_text()))
    assert wanted and wanted <= documented, f"not documented: {sorted(wanted - documented)}"
    # the one-call API is there with its NumPy docstring sections
    assert 'id="irs_casadi.workflows.api.optimize"' in api
    assert "Parameters" in api and "Raises" in api
    assert (out / "quickstart.html").is_file() and (out / "index.html").is_file()
