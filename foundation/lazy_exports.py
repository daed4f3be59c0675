"""Lazy package exports: a package's ``__init__`` names what it offers without importing it.

A package ``__init__`` that imported its sub-modules would load numba, OpenCV, SciPy or Dask for any
``import package.submodule``, and with them every command's start. Instead, in ``__init__.py``::

    lazy_exports(__name__, {"Grid": ".grid", "reconstruct": ".reconstruct"})

imports ``package.grid`` the first time ``package.Grid`` is asked for (PEP 562 ``__getattr__``).
Targets are relative (``.module``, ``..sibling.module``). An export named like
a sub-module (``reconstruct`` the function, in ``reconstruct.py``) keeps meaning the export, as it did
when ``__init__`` imported it eagerly: importing the sub-module does not replace it on the package.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any


class _LazyPackage(types.ModuleType):
    """A package module whose exports win over its same-named sub-modules."""

    def __setattr__(self, name: str, value: Any) -> None:
        exports = self.__dict__.get("_lazy_exports", {})
        if (
            name in exports
            and isinstance(value, types.ModuleType)
            and value.__name__ == f"{self.__name__}.{name}"
        ):
            return  # the import system binding the sub-module: the export keeps the name
        super().__setattr__(name, value)


def lazy_exports(package: str, exports: dict[str, str]) -> None:
    """Make ``package`` (a package being initialised) export ``name -> ".module"`` on first access."""
    for name, target in exports.items():
        if not target.startswith("."):
            raise ValueError(f"{package}: export {name!r} -> {target!r}: targets are relative ('.module')")
    module = sys.modules[package]
    namespace = module.__dict__

    def __getattr__(name: str) -> Any:
        target = exports.get(name)
        if target is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(target, package), name)
        namespace[name] = value  # later look-ups are plain attribute reads
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    namespace.update(_lazy_exports=exports, __getattr__=__getattr__, __dir__=__dir__)
    module.__class__ = _LazyPackage
