"""Lazy package exports: a package's names imported from their submodule on first use.

A package keeps its imports cheap (no polars, Rerun or torch at ``import``) by naming what it exports
and where, and letting :func:`lazy_getattr` make its module ``__getattr__``::

    _EXPORTS = {"view_logs": "recording", "LAYERS": "registry"}
    __all__ = sorted(_EXPORTS)
    __getattr__ = lazy_getattr(__name__, _EXPORTS)

(:pep:`562`: Python calls a module's ``__getattr__`` only for names it does not hold.) mimic_viz
uses it too.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def lazy_getattr(package: str, exports: Mapping[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for ``package``: ``name`` -> ``getattr(<package>.<exports[name]>, name)``
    (the submodule imported then); AttributeError for a name not in ``exports``."""

    def __getattr__(name: str):
        mod = exports.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{mod}"), name)

    return __getattr__


__all__ = ["lazy_getattr"]
