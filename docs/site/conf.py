"""Sphinx configuration of the irs-casadi documentation site (API reference from the
NumPy docstrings, plus the quick start). Build: ``python -m sphinx -W -b html docs/site
out/docs`` (``tests/test_docs.py`` runs it; warnings are errors)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))   # the checkout's irs_casadi, also without installing
os.environ.setdefault("OMP_NUM_THREADS", "1")

import irs_casadi  # noqa: E402

project = "irs-casadi"
author = "irs-casadi contributors"
release = version = irs_casadi.__version__
copyright = "irs-casadi contributors, MIT licence"

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True   # dataclass fields are documented once, by autodoc
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports = ["torch"]   # surrogate.training documents without the train extra
suppress_warnings = ["ref.python"]   # ambiguous cross-references of re-exported names
html_theme = "alabaster"
html_title = f"irs-casadi {release}"
exclude_patterns = ["_build"]


def _plain_text_bars(app, what, name, obj, options, lines) -> None:
    """The docstrings are plain text: |x| is an absolute value and |a|b| a table row,
    never an RST substitution; escape the bars before docutils parses them."""
    for i, line in enumerate(lines):
        if "|" in line:
            lines[i] = line.replace("\\|", "|").replace("|", "\\|")


def setup(app):
    app.connect("autodoc-process-docstring", _plain_text_bars)
