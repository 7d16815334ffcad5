r"""Stability checks for the DMP transformation system (paper section III-C, eqs (19)-(22)).

Notation (one Cartesian axis; a d-dimensional DMP is d identical, decoupled copies):

* ``x`` position [m], ``v = tau * xdot`` the tau-scaled velocity [m] (tau in s, xdot in m/s),
* ``g`` goal [m], ``e = x - g`` position error [m], ``s`` phase [-], ``tau`` temporal scaling [s],
* ``K`` stiffness and ``D`` damping of (7) [dimensionless: they multiply lengths and give
  ``tau * vdot`` in m, so the natural frequency of (20) is ``sqrt(K)/tau`` rad/s].

Eq (20), the error dynamics once ``s = 0`` and ``f = 0``::

    d/dt [e, v] = A [e, v],   A = (1/tau_s) [[0, 1], [-K, -D]].

The paper picks the constant matrix (section III-C)::

    P = 1/2 [[K/D + 1/D + D/K, 1/K], [1/K, 1/D + 1/(K D)]]

and states that it gives ``P A + A^T P = -Q`` with ``Q = I / tau_s``.  :func:`check_lyapunov`
verifies that numerically against :func:`control.lyap` (python-control solves
``A X + X A^T + Q = 0``, so the equation ``P A + A^T P + Q = 0`` is ``lyap(A.T, Q)``).
Finding: for every ``K, D > 0`` (in particular K = 1000 and K = 800 with D = 2 sqrt(K)) the
printed ``P`` *is* the exact solution; the residual is at round-off level.  ``P`` does not depend on
``tau_s``, so ``dP/dt = 0`` even when tau varies and ``P A(t) + A(t)^T P = -I / tau(t)``.

The moving-goal system (21) is analysed in :func:`moving_goal_error_model`,
:func:`steady_state_tracking_error` and :func:`goal_speed_limit`, under two readings:

``"consistent"`` (the one chosen in this project)::

    tau xdot = v,  tau vdot = K(g - x) - D(v - tau gdot) - K(g - x0) s + K f(s)

``"printed"`` (the text of (21), which feeds back ``D(v - gdot)``; v is in m, gdot in m/s)::

    tau xdot = v,  tau vdot = K(g - x) - D(v - gdot)     - K(g - x0) s + K f(s)

and ``"none"`` = eq (7) (no goal-velocity feedback) for comparison.
(The printed (21) also writes ``f(s)`` instead of ``K f(s)``; that only rescales the learned weights
and is irrelevant once ``f = 0``.)

The package, one concept per module (each imports only :mod:`._common` and the modules listed before it):

* :mod:`.lyapunov`: the paper's ``P`` and ``A`` and :func:`check_lyapunov`;
* :mod:`.certificate`: the certificate along a recorded trajectory (contraction in ``P``, Lyapunov decay);
* :mod:`.trajectory`: phase and tau checks, :func:`check_trajectory` (all checks of one run), :func:`phase_jacobian`;
* :mod:`.linear`: the linear DMP (19)/(21) integrated as a reference (:func:`rollout_linear_dmp`) and the
  linear step (20) as a test double (:class:`LinearStep`);
* :mod:`.moving_goal`: the error model of (21) for a goal at constant speed and its goal speed limit;
* :mod:`.ensemble`: displaced copies of a real execution stepped side by side (:func:`run_ensemble`);
* :mod:`.contraction` and :mod:`.phase_contraction`: contraction measured on those ensembles, state and phase;
* :mod:`._common`: the helpers they share (the readings of (21), positive definiteness, the decay rate fit).
"""

from __future__ import annotations

from ._common import READINGS, RateComparison, Reading
from .certificate import ContractionCheck, DecayCheck, check_contraction, check_lyapunov_decay
from .contraction import MeasuredContraction, measure_contraction
from .ensemble import EnsembleRun, pair_state, perturb_execution, run_ensemble
from .linear import LinearRollout, LinearStep, rollout_linear_dmp
from .lyapunov import LyapunovCheck, check_lyapunov, paper_P, system_matrix
from .moving_goal import (
    GoalSpeedLimit,
    MovingGoalErrorModel,
    goal_speed_limit,
    moving_goal_error_model,
    steady_state_tracking_error,
)
from .phase_contraction import TAU_MODELS, MeasuredPhaseContraction, measure_phase_contraction, phase_model
from .trajectory import PhaseCheck, TauCheck, TrajectoryReport, check_phase, check_tau, check_trajectory, phase_jacobian

__all__ = [
    "paper_P",
    "system_matrix",
    "LyapunovCheck",
    "check_lyapunov",
    "PhaseCheck",
    "check_phase",
    "TauCheck",
    "check_tau",
    "ContractionCheck",
    "check_contraction",
    "DecayCheck",
    "check_lyapunov_decay",
    "TrajectoryReport",
    "check_trajectory",
    "LinearRollout",
    "rollout_linear_dmp",
    "MovingGoalErrorModel",
    "moving_goal_error_model",
    "steady_state_tracking_error",
    "GoalSpeedLimit",
    "goal_speed_limit",
    "phase_jacobian",
    "READINGS",
    "perturb_execution",
    "pair_state",
    "EnsembleRun",
    "run_ensemble",
    "MeasuredContraction",
    "measure_contraction",
    "TAU_MODELS",
    "phase_model",
    "MeasuredPhaseContraction",
    "measure_phase_contraction",
    "LinearStep",
    "Reading",
    "RateComparison",
]
