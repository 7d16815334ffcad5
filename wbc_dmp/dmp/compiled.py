"""Which implementation of the DMP step runs: :mod:`.core` compiled, or its ``.py`` as plain Python.

One control step of an :class:`~.primitive.Execution` is :func:`.core.step` (the clock's tau law,
sub-step grid and phase, the position system, the quaternion system, the convergence and deadline
bookkeeping) on the execution's :class:`.core.Model` and :class:`.core.Data`. :mod:`.core` is written
once, in Cython's pure-Python mode: where it was compiled at install time, :data:`ACCELERATED` is
True and new executions use the extension; under ``WBC_DMP_PURE_PYTHON=1`` or without a compiler they
run the same ``.py`` as Python (:mod:`wbc_dmp._compiled`). :func:`python_step` makes executions started
inside a block run the Python one even where it is built (a benchmark's baseline).

The tracker front-end's compiled kernels (``_goal``, the front-end part of ``_goal.c``, for :class:`wbc_dmp.tracking.TrackerFrontEnd`) are handed out by
:func:`goal_kernels` under the same switch.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import Any

from .. import _compiled

try:
    from . import _goal  # type: ignore[attr-defined]  # the front-end's kernels, when built
except ImportError:  # pragma: no cover - depends on the build
    _goal = None

#: the step module :func:`_compiled.load` selects (the extension when built and not WBC_DMP_PURE_PYTHON)
core: ModuleType = _compiled.load("wbc_dmp.dmp.core")

#: Whether new executions step in the compiled :mod:`.core` (False: the same code run as Python).
ACCELERATED = _compiled.is_compiled(core)


def step_module(accelerated: bool | None = None) -> ModuleType:
    """The step module new executions use: compiled when ``accelerated`` (default :data:`ACCELERATED`)
    and built, else :mod:`.core`'s source run as Python."""
    if accelerated is None:
        accelerated = ACCELERATED
    if accelerated and _compiled.is_compiled(core):
        return core
    return _compiled.load("wbc_dmp.dmp.core", python=True)


def is_step_module_compiled(module: ModuleType) -> bool:
    """Whether ``module`` (a :func:`step_module`) is the compiled extension."""
    return _compiled.is_compiled(module)


def goal_kernels() -> Any:
    """The tracker front-end's compiled kernels (``_goal``) when :data:`ACCELERATED` and built, else
    None (its Python reference). Read when a front-end is reset."""
    return _goal if ACCELERATED else None


@contextmanager
def python_step() -> Iterator[None]:
    """Executions started (and front-ends reset) inside the block run :mod:`.core` as Python."""
    global ACCELERATED
    prev = ACCELERATED
    ACCELERATED = False
    try:
        yield
    finally:
        ACCELERATED = prev


#: the name the benchmarks knew (the uncompiled step was a separate numpy implementation then)
numpy_step = python_step
