"""Lazy public surfaces of the subpackages (PEP 562 module ``__getattr__``).

A subpackage's ``__init__`` lists its public names and the module that defines each;
a name is imported on first use, so importing one name does not import the whole layer
(``from irs_casadi.system import Scenario`` loads ``system.scenario`` only).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_surface(package: str, names: Mapping[str, str], modules: tuple[str, ...] = ()
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` of a package whose surface is imported lazily.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : Mapping[str, str]
        Public name -> the submodule (relative to ``package``) that defines it.
    modules : tuple of str
        Submodules exported as namespaces (``from irs_casadi.system import flight``).
    """
    public = sorted({*names, *modules})
    glb = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> Any:  # noqa: N807 (module __getattr__)
        if name in names:
            value = getattr(importlib.import_module(f"{package}.{names[name]}"), name)
        elif name in modules:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        glb[name] = value
        return value

    def __dir__() -> list[str]:  # noqa: N807
        return public

    return __getattr__, __dir__, public
