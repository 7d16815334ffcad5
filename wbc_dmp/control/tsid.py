"""Task-space inverse dynamics as one small QP, solved by ProxQP every tick.

Problem (variables ``x = q̈ ∈ R⁶``)
----------------------------------
::

    min   w_p ‖J_p q̈ + J̇_p q̇ − a*‖² + w_o ‖J_o q̈ + J̇_o q̇ − ω̇*‖² + w_q ‖q̈ − q̈_post‖²
    s.t.  −τ_max − h ≤ M q̈ ≤ τ_max − h           (torque limits, τ = M q̈ + h)
          lo ≤ q̈ ≤ hi                            (joint position/velocity/viability
                                                   bounds, :mod:`wbc_dmp.control.limits`)

* ``J_p, J_o`` are the linear and angular rows of the ``tool0`` Jacobian in
  ``LOCAL_WORLD_ALIGNED`` (origin at the tool, axes of the world); ``J̇ q̇`` is the
  frame's *classical* acceleration at ``q̈ = 0`` (``pinocchio.computeAllTerms``
  leaves exactly that drift in ``data.a``), so ``J_p q̈ + J̇_p q̇`` is the second
  derivative of the tool position.
* ``a*`` comes from the Cartesian PID (:class:`~wbc_dmp.control.pid.CartesianPid`);
  ``ω̇* = ω̇_r + k_d (ω_r − ω) + k_p log(R_r Rᵀ) + k_i ∫log(R_r Rᵀ)`` is the same PID on the
  orientation: it holds the start orientation (``ω_r = ω̇_r = 0``), or tracks a full-pose DMP's
  quaternion reference (:meth:`TsidController.set_orientation_target`) (weight 0 switches it
  off); ``q̈_post = k_p (q_post − q) − k_d q̇``.
* ``w_q > 0`` makes the Hessian positive definite whatever the Jacobian's rank.

In ProxQP's form ``½ xᵀ H x + gᵀ x``, ``l ≤ C x ≤ u``, ``l_box ≤ x ≤ u_box``::

    H = Jᵀ W J + w_q I,   g = −Jᵀ W (a_task − J̇ q̇) − w_q q̈_post,   C = M.

One ``proxsuite.proxqp.dense.QP(6, 0, 6, box_constraints=True)`` is built once and
updated every tick, warm-started from the previous solution
(``initial_guess = WARM_START_WITH_PREVIOUS_RESULT``, set explicitly) with
``check_duality_gap = True`` (warm-started solves were seen stopping early, at feasible but
suboptimal points, without it).

A tick is split as in TSID / Pink: :meth:`TsidController.build_problem` (the QP as
inspectable data, :class:`QpProblem`), :meth:`TsidController.solve`,
:meth:`TsidController.decode` (``τ = M q̈ + h``). :meth:`TsidController.compute`
does all three.

Where each part lives
---------------------
The tasks and their constants :mod:`wbc_dmp.control.tasks`; the QP as data :mod:`.problem`; the fault
ladder :mod:`.ladder`; the controller that runs a tick :mod:`.controller`; the per-tick arithmetic, written
once, :mod:`.tick_step` (Cython's pure-Python mode: compiled where it was built, else run as Python;
``WBC_DMP_PURE_PYTHON=1`` asks for the Python). Pinocchio and ProxQP are called by the controller.

Fault handling (never raises on values, never outputs a non-finite torque)
---------------------------------------------------------------------------
Every tick the solver status is checked; the rung of the fallback ladder taken is recorded as a
:class:`TickStatus`: ``SOLVED``, ``COLD_RETRY``, ``RELAXED`` (the closest feasible problem),
``BRAKE`` (joint braking within the bounds), ``HOLD`` (the bias torque of the last valid state);
one line per rung in :mod:`wbc_dmp.control.ladder`.

The output torque is always clipped to the controller's (margined) effort limit.
"""

from __future__ import annotations

from .controller import ACCELERATED, STAGES, TsidController
from .ladder import FallbackLadder, TickStatus
from .problem import QpProblem

__all__ = ["TickStatus", "QpProblem", "TsidController", "FallbackLadder", "STAGES", "ACCELERATED"]
