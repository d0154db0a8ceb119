"""Front doors whose names load on first use.

A package's ``__init__`` lists where each public name lives and gets its module-level
``__getattr__`` and ``__dir__`` from :func:`lazy_exports`: ``import wmr_ocp.switched`` then
costs no import of Pyomo, CasADi or pandas until a name that needs them is used (the
command line's start-up time, and the layer rule that importing the generic layer loads
no robot module).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable


def lazy_exports(
    package: str, where: dict[str, str], names: Iterable[str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package that loads ``where``'s names lazily.

    Parameters
    ----------
    package
        The package's ``__name__``.
    where
        For each lazily loaded name, the module that defines it.
    names
        The package's ``__all__``.
    """
    listed = tuple(names)

    def __getattr__(name: str):
        if name in where:
            value = getattr(importlib.import_module(where[name]), name)
            setattr(sys.modules[package], name, value)  # once
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(listed))

    return __getattr__, __dir__
