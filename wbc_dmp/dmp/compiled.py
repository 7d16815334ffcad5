"""The compiled DMP step (``wbc_dmp.dmp._step``, ``_step.c``) and the switch that selects it.

One control step of an :class:`~.primitive.Execution` is :meth:`.Clock.advance` (tau law, sub-step
grid, phase), :meth:`.PositionSystem.advance` (kernels, forcing term, the exact spring step on
every sub-step, the outputs), :meth:`.QuaternionSystem.advance` and :meth:`.Clock.finish`. In
numpy that is ~40 small calls whose per-call overhead is most of the step; ``_step.c`` does the
same formulas in one call, on the same state: it binds the systems' preallocated numpy arrays
once and reads and writes their scalar state (``clock.s``, ``clock.tau``, ``position._Fa_valid``,
``orientation._z``, ...) in the objects' own attributes, so every attribute a caller or a test
reads is the same on either path, and the numpy step stays the readable statement of the
equations (``tests/test_dmp_compiled.py`` holds the two equal to 1e-12).

The goal path has its own compiled module, ``wbc_dmp.dmp._goal`` (``_goal.c``): the goal frame (8)
and the common case of :meth:`.PositionSystem.take_goal` (d = 3, roto-dilation, no (22) in the DMP:
``GoalFrame``), and the common cases of the tracker front-end (:class:`wbc_dmp.tracking.TrackerFrontEnd`:
a tracked sample's gate and Kalman update, a tick's (22), governor and hand-over), each falling back
to the Python code, which stays their reference (``tests/test_goal_compiled.py``), for everything
else (faults, jumps, re-acquisition, a lost tracker, the workspace boundary, (22) inside the DMP).
:func:`goal_kernels` hands it out under the same switch. Not compiled: the forward-simulation
baseline (9), whose predictor is a numpy forward simulation ~100x the cost of a step.

Selection: :data:`ACCELERATED` (the extension is built and ``WBC_DMP_PURE_PYTHON`` is not set,
the switch the controller's ``_glue`` uses too) is read when an execution starts; set it to False
(``wbc_dmp.dmp.compiled.ACCELERATED = False``) to start executions on the numpy path.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

try:
    from . import _step  # type: ignore[attr-defined]  # the compiled extension, when built
except ImportError:  # pragma: no cover - depends on the build
    _step = None
try:
    from . import _goal  # type: ignore[attr-defined]  # the goal path's kernels, when built
except ImportError:  # pragma: no cover - depends on the build
    _goal = None

#: Laws the compiled step implements (:data:`.timing.LAWS` minus the forward-simulation baseline).
LAW_CODES = {"polynomial": 0, "constant": 1, "exponential_exact": 2, "adaptive": 3}

#: Whether new executions step in ``_step.c`` (False: the numpy reference path).
ACCELERATED = _step is not None and os.environ.get("WBC_DMP_PURE_PYTHON", "0") in ("", "0")


def goal_kernels() -> Any:
    """The compiled goal-path kernels (``_goal``) when :data:`ACCELERATED` and built, else None
    (the Python reference). Read when a position system is made and when a front-end is reset."""
    return _goal if ACCELERATED else None


def bind(ex) -> Any:
    """A ``_step.Stepper`` bound to execution ``ex``'s clock and systems, or None when the numpy
    path runs it (not :data:`ACCELERATED`, the baseline law (9), or more dimensions than the
    extension's ``MAXD``)."""
    if not ACCELERATED or _step is None:
        return None
    clock, pos = ex.clock, ex.position
    cfg = ex.cfg
    law = LAW_CODES.get(clock.law)
    if law is None or pos.d > _step.MAXD:
        return None
    phase = clock.phase
    params = dict(
        law=law,
        poly=int(phase.name == "polynomial"),
        literal=int(cfg.tau_reading == "literal"),
        every_step=int(cfg.tau_update == "every_step"),
        fast_poly=int(clock._fast_poly),
        analytic=int(cfg.desired_phase == "analytic"),
        first_order=int(cfg.tau_response == "first_order"),
        scaled_fb=int(cfg.goal_feedback == "scaled"),
        d=pos.d,
        nk=pos._psi.shape[0],
        nt=ex.dmp._s_table.shape[0],
        alpha=phase.alpha,
        delta=phase.delta,
        alpha_prime=getattr(phase, "alpha_prime", 0.0),
        tau_min=clock.tau_min,
        tau_max=clock.tau_max,
        theta_max=clock.theta_max,
        max_rate=cfg.max_deadline_rate,
        k_tau=cfg.k_tau,
        tau_demo=ex.dmp.tau_demo,
        duration=ex.dmp.duration,
        K=pos._K,
        D=pos._D,
    )
    return _step.Stepper(clock, pos, ex.orientation, params)


@contextmanager
def numpy_step() -> Iterator[None]:
    """Executions started inside the block step on the numpy reference path (a benchmark's
    baseline; tests compare the two paths with it)."""
    global ACCELERATED
    prev = ACCELERATED
    ACCELERATED = False
    try:
        yield
    finally:
        ACCELERATED = prev
