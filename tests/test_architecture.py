"""Import boundaries of the package (issue 8 item 6), read from the source with ``ast``.

- The certificate (``evaluation``, ``certificate``, ``verify``) imports no optimizer
  module and no surrogate, directly or through the modules it imports: it checks a
  design from its arrays alone, so it must not share code paths that could hide an
  optimizer bug.
- ``plotting`` imports no solver (it reads Results, never solves).
- Only the training module imports torch.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "irs_casadi"
OPTIMIZER = frozenset({"scheduling", "trajectory", "alternating", "schemes", "surrogate",
                       "network", "gains", "train", "timesharing", "ipopt",
                       "flight_constraints", "sweep", "solve", "regression", "api",
                       "direct", "restoration", "multistart", "stopping",
                       "initial_trajectory"})
SOLVERS = OPTIMIZER - {"surrogate", "network"}


def _modules() -> dict[str, Path]:
    """Top-level module name of the package -> its files (a subpackage: all of them)."""
    out: dict[str, list[Path]] = {}
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        out.setdefault(rel.parts[0].removesuffix(".py"), []).append(path)
    return out


def _imports(paths: list[Path]) -> set[str]:
    """Every module imported anywhere in the files (function-level imports included):
    full dotted names, with ``from irs_casadi import x`` giving ``irs_casadi.x``."""
    found: set[str] = set()
    for path in paths:
        tree = ast.parse(path.read_text(), filename=str(path))
        parent = ".".join(("irs_casadi", *path.relative_to(PKG).parts[:-1]))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = parent.split(".")[: len(parent.split(".")) - node.level + 1]
                    base = ".".join([*up, base]) if base else ".".join(up)
                found.add(base)
                found.update(f"{base}.{a.name}" for a in node.names)
    return found


def _internal(names: set[str], known: set[str]) -> set[str]:
    """The package's own top-level modules among dotted names."""
    return {n.split(".")[1] for n in names
            if n.startswith("irs_casadi.") and n.split(".")[1] in known}


def _closure(start: str, mods: dict[str, list[Path]]) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(_internal(_imports(mods[m]), set(mods)) - seen)
    return seen - {start}


MODS = _modules()


def test_the_scan_sees_the_package():
    # guards the test itself: a broken scan would pass every boundary vacuously
    assert {"evaluation", "verify", "plotting", "train", "scheduling", "noma"} <= set(MODS)
    assert "scheduling" in _closure("alternating", MODS)
    assert "torch" in {n.split(".")[0] for n in _imports(MODS["train"])}
    assert {"channel", "noma", "schedule"} <= _closure("evaluation", MODS)
    assert "certificate" in _closure("verify", MODS)
    assert OPTIMIZER <= set(MODS), sorted(OPTIMIZER - set(MODS))   # no stale name


@pytest.mark.parametrize("module", ["evaluation", "verify", "certificate"])
def test_certificate_imports_no_optimizer(module):
    bad = _closure(module, MODS) & OPTIMIZER
    assert not bad, f"{module} imports optimizer modules {sorted(bad)}"


def test_plotting_imports_no_solver():
    bad = _closure("plotting", MODS) & SOLVERS
    assert not bad, f"plotting imports solver modules {sorted(bad)}"


def test_only_train_imports_torch():
    users = sorted(m for m, paths in MODS.items() if m != "train"
                   and "torch" in {n.split(".")[0] for n in _imports(paths)})
    assert not users, f"torch imported outside train: {users}"
