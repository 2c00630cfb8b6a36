"""Faces whose names load from their defining modules when first asked for.

A folder's ``__init__`` that imported its modules would make every importer of one of
them import the whole folder (and, through it, other folders), imports the modules
themselves do not make; a lazy face lists its names and loads each from its home on
first use (PEP 562 module ``__getattr__``).
"""
from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_face(package: str, homes: dict[str, tuple[str, ...]]) -> tuple[Callable, Callable, list[str]]:
    """(``__getattr__``, ``__dir__``, ``__all__``) of the face ``package``: ``homes`` maps a
    module (absolute name) to the public names it defines."""
    where = {name: module for module, names in homes.items() for name in names}

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(where[name]), name)

    def __dir__() -> list[str]:
        return sorted(where)

    __getattr__.homes = where  # the face's map, name -> module (read by the tests)
    return __getattr__, __dir__, sorted(where)
