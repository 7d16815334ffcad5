"""Which implementation of a single-source module runs: compiled, or its ``.py`` as plain Python.

A module listed in ``setup.py``'s ``PURE_MODE`` is written once, in Cython's pure-Python mode. Where
Cython and a C compiler were there at install time, ``import`` finds the compiled extension; elsewhere
it finds the ``.py``. :func:`load` returns the module to use, and under ``WBC_DMP_PURE_PYTHON=1`` it
returns the ``.py`` run as Python even where the extension is built: the path a machine without a
compiler gets, which CI runs the whole suite on.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

__all__ = ["PURE_PYTHON", "is_compiled", "load", "load_python", "select"]

#: Whether ``WBC_DMP_PURE_PYTHON`` asks for the plain-Python path (read once, at import).
PURE_PYTHON = os.environ.get("WBC_DMP_PURE_PYTHON", "0") not in ("", "0")


def is_compiled(module: ModuleType) -> bool:
    """Whether ``module`` is a compiled extension (not a ``.py`` run by the interpreter)."""
    return not str(getattr(module, "__file__", "") or "").endswith((".py", ".pyc"))


def load(name: str, python: bool = False) -> ModuleType:
    """Module ``name`` (dotted): the compiled extension when built and :data:`PURE_PYTHON` is off,
    else its ``.py`` source run as Python (:func:`load_python`). ``python=True`` returns the source run as
    Python even then (a benchmark's baseline)."""
    module = importlib.import_module(name)
    if not (PURE_PYTHON or python) or not is_compiled(module):
        return module
    return load_python(name)


def load_python(name: str) -> ModuleType:
    """Module ``name``'s ``.py`` source run as Python, even where its extension is built (registered
    as ``name + "__py"``, loaded once); the module itself when it is not compiled."""
    module = importlib.import_module(name)
    if not is_compiled(module):
        return module
    alias = name + "__py"
    if alias in sys.modules:
        return sys.modules[alias]
    source = Path(str(module.__file__)).parent / (name.rsplit(".", 1)[-1] + ".py")
    if not source.is_file():
        raise ImportError(f"{name}'s source {source} is not installed (needed to run it as Python)")
    spec = importlib.util.spec_from_file_location(alias, source)
    assert spec is not None and spec.loader is not None
    pure = importlib.util.module_from_spec(spec)
    sys.modules[alias] = pure
    spec.loader.exec_module(pure)
    return pure


def select(name: str, compiled: bool | None = None) -> ModuleType:
    """Module ``name`` as a component's ``accelerated`` argument asks: None, :func:`load`'s choice; True, the
    compiled extension (a ``ValueError`` where it is not built or :data:`PURE_PYTHON` is set); False, its
    ``.py`` run as Python (:func:`load_python`)."""
    if compiled is None:
        return load(name)
    if not compiled:
        return load_python(name)
    module = load(name)
    if not is_compiled(module):
        raise ValueError(
            f"accelerated=True, but {name} is not compiled here (no Cython or C compiler at install, "
            "or WBC_DMP_PURE_PYTHON=1)"
        )
    return module
