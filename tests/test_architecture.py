"""The package's architecture, read from the source with ``ast`` (issue 17).

- The subpackages form layers in the order written once, in ``irs_casadi.LAYERS``; the
  modules directly in ``irs_casadi/`` are the entry points (command lines and the
  top-level API surface), above every layer. No module imports from a higher layer.
- The import graph has no cycle. It is read from every import that runs (function-level
  ones included, ``if TYPE_CHECKING:`` blocks excluded); an import of a name through a
  subpackage's lazy surface counts as an import of the module that defines the name,
  so a cycle cannot hide behind a surface.
- A module outside a subpackage imports from the subpackage's surface (its
  ``__init__``), never from its private modules, and only names the surface lists.
- The certificate imports no optimizer and no surrogate module, directly or through the
  modules it imports (it checks a design from its arrays alone); the figures import no
  solver and not the results layer (they read Results duck-typed); only the surrogate's
  training module imports torch.
- Size: at most 10 modules directly in the package, none over 500 lines, no function
  over 80 lines.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

import irs_casadi

PKG = Path(__file__).resolve().parents[1] / "irs_casadi"
ENTRY = "<entry points>"


def _name(path: Path) -> str:
    """Dotted module name of a file (a package ``__init__`` is the package)."""
    parts = ["irs_casadi", *path.relative_to(PKG).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


FILES = {_name(p): p for p in sorted(PKG.rglob("*.py"))}
PACKAGES = {_name(p) for p in PKG.rglob("__init__.py")}


def _is_package(mod: str) -> bool:
    return mod in PACKAGES


def _parent(mod: str) -> str:
    return mod.rsplit(".", 1)[0]


def _runtime_nodes(tree: ast.AST):
    """Every node outside ``if TYPE_CHECKING:`` blocks."""
    todo = [tree]
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        yield node
        todo.extend(ast.iter_child_nodes(node))


@cache
def _surface(pkg: str) -> dict[str, str]:
    """A package's surface: public name -> the module (dotted) that defines it."""
    tree = ast.parse(FILES[pkg].read_text())
    out: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            target = node.targets[0].id
            if target == "_NAMES":
                for name, mod in ast.literal_eval(node.value).items():
                    out[name] = f"{pkg}.{mod}"
            elif target == "_MODULES":
                for mod in ast.literal_eval(node.value):
                    out[mod] = f"{pkg}.{mod}"
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out[node.name] = pkg
        elif isinstance(node, ast.ImportFrom) and node.level == 1:
            for a in node.names:
                out[a.asname or a.name] = f"{pkg}.{node.module}" if node.module else \
                    f"{pkg}.{a.name}"
    return out


def _resolve(pkg_or_mod: str, name: str) -> str:
    """The module that ``from pkg_or_mod import name`` reaches (through surfaces)."""
    if f"{pkg_or_mod}.{name}" in FILES:
        return f"{pkg_or_mod}.{name}"
    if _is_package(pkg_or_mod) and name in _surface(pkg_or_mod):
        target = _surface(pkg_or_mod)[name]
        if target != pkg_or_mod and _is_package(target):
            return _resolve(target, name) if name in _surface(target) else target
        return target
    return pkg_or_mod


@cache
def _imports(mod: str) -> frozenset[tuple[str, str, str | None]]:
    """(imported module or package, resolved module, imported name) of every runtime
    import of the package's own code in ``mod``."""
    tree = ast.parse(FILES[mod].read_text(), filename=str(FILES[mod]))
    here = mod if _is_package(mod) else _parent(mod)
    out: set[tuple[str, str, str | None]] = set()
    for node in _runtime_nodes(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "irs_casadi":
                    out.add((a.name, a.name, None))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")[: len(here.split(".")) - node.level + 1]
                src = ".".join([*base, *([node.module] if node.module else [])])
            else:
                src = node.module or ""
            if src.split(".")[0] != "irs_casadi":
                continue
            for a in node.names:
                out.add((src, _resolve(src, a.name), a.name))
    return frozenset(out)


def _ancestors(mod: str) -> list[str]:
    parts = mod.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


@cache
def _edges(mod: str) -> frozenset[str]:
    """Modules ``mod`` depends on: the resolved targets, and the packages whose
    ``__init__`` an import runs (except ``mod``'s own ancestors, and a package's own
    submodules from its ``__init__``)."""
    out: set[str] = set()
    own = set(_ancestors(mod))
    for src, target, _ in _imports(mod):
        for m in (src, target, *_ancestors(src), *_ancestors(target)):
            if m in FILES and m != mod and m not in own:
                out.add(m)
    if _is_package(mod):
        out = {m for m in out if not m.startswith(mod + ".")}
    return frozenset(out)


def _layer(mod: str) -> str:
    parts = mod.split(".")
    if len(parts) == 1 or f"irs_casadi.{parts[1]}" not in PACKAGES:
        return ENTRY
    return parts[1]


def _rank(layer: str) -> int:
    return len(irs_casadi.LAYERS) if layer == ENTRY else irs_casadi.LAYERS.index(layer)


def _closure(start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(_edges(m))
    return seen - {start}


def _layer_modules(layer: str) -> list[str]:
    return [m for m in FILES if _layer(m) == layer]


def test_the_scan_sees_the_package():
    # guards the test itself: a broken scan would pass every rule vacuously
    assert {"common", "system", "optimizer", "certificate"} <= set(irs_casadi.LAYERS)
    assert "irs_casadi.system.channel" in _closure("irs_casadi.certificate.evaluation")
    assert "irs_casadi.optimizer.scheduling.solve" in _closure("irs_casadi.solve")
    # a surface import counts as an import of the defining module
    assert "irs_casadi.system.scenario" in _edges("irs_casadi.optimizer.gains")
    assert sum(len(_edges(m)) for m in FILES) > 200


def test_every_subpackage_is_in_the_layer_order():
    top = {m.split(".")[1] for m in PACKAGES if m.count(".") == 1}
    assert top == set(irs_casadi.LAYERS), "irs_casadi.LAYERS must list every subpackage"


def test_no_import_from_a_higher_layer():
    bad = [f"{m} -> {t}" for m in FILES for t in _edges(m)
           if _rank(_layer(t)) > _rank(_layer(m))]
    assert not bad, "imports against the layer order:\n" + "\n".join(sorted(bad))


def test_no_import_cycle():
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(_edges(m)):
            if state.get(t) == 1:
                cycles.append([*stack[stack.index(t):], t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(FILES):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_cycle_detection_finds_a_cycle(monkeypatch):
    # the detector itself: a fake edge from the lowest layer back up must be reported
    real = _edges.__wrapped__

    def fake(mod: str) -> frozenset[str]:
        out = real(mod)
        if mod == "irs_casadi.system.scenario":
            out = out | {"irs_casadi.optimizer.gains"}
        return out

    monkeypatch.setitem(globals(), "_edges", fake)
    with pytest.raises(AssertionError, match="import cycles"):
        test_no_import_cycle()
    with pytest.raises(AssertionError, match="layer order"):
        test_no_import_from_a_higher_layer()


def test_outside_imports_go_through_the_surface():
    bad = []
    for m in FILES:
        for src, _, name in _imports(m):
            for pkg in (p for p in PACKAGES if p != "irs_casadi"):
                inside = m == pkg or m.startswith(pkg + ".")
                if inside:
                    continue
                if src.startswith(pkg + "."):
                    bad.append(f"{m}: imports private {src}")
                elif src == pkg and name is not None and name not in _surface(pkg):
                    bad.append(f"{m}: {name} is not on the surface of {pkg}")
    assert not bad, "\n".join(sorted(set(bad)))


@pytest.mark.parametrize("layer", ["certificate"])
def test_certificate_imports_no_optimizer_or_surrogate(layer):
    for m in _layer_modules(layer):
        bad = {t for t in _closure(m) if _layer(t) in ("optimizer", "surrogate", "workflows")}
        assert not bad, f"{m} imports {sorted(bad)}"


def test_figures_import_no_solver_and_no_results():
    for m in _layer_modules("figures"):
        bad = {t for t in _closure(m) if _layer(t) in ("optimizer", "results", "workflows",
                                                       "certificate", "surrogate")}
        assert not bad, f"{m} imports {sorted(bad)}"


def test_only_training_imports_torch():
    users = []
    for m, path in FILES.items():
        tree = ast.parse(path.read_text())
        for node in _runtime_nodes(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == "torch" for n in names):
                users.append(m)
    assert users and set(users) <= {"irs_casadi.surrogate.training"}, users


def test_few_modules_at_the_top():
    top = [p.name for p in PKG.glob("*.py")]
    assert len(top) <= 10, top


def test_module_and_function_sizes():
    long_modules = [f"{m}: {n}" for m, p in FILES.items()
                    if (n := len(p.read_text().splitlines())) > 500]
    long_functions = []
    for m, p in FILES.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 80:
                    long_functions.append(f"{m}.{node.name}: {n}")
    assert not long_modules and not long_functions, (long_modules, long_functions)
