"""The tasks of the QP and their constants: the tool position, the tool orientation, the posture.

Each task is a least-squares term on ``x = q̈`` (weights normalised by the position weight, which
does not change the minimiser)::

    position     ‖J_p q̈ + J̇_p q̇ − a*‖²,       a* = ẍ_r + K_d (ẋ_r − ẋ) + K_p (x_r − x) + K_i ∫(x_r − x)
    orientation  w_o ‖J_o q̈ + J̇_o q̇ − ω̇*‖²,   ω̇* = ω̇_r + k_d (ω_r − ω) + k_p log(R_r Rᵀ) + k_i ∫log(R_r Rᵀ)
    posture      w_q ‖q̈ − q̈_post‖²,            q̈_post = k_p (q_post − q) − k_d q̇

``J_p, J_o`` are the linear and angular rows of the tool Jacobian in ``LOCAL_WORLD_ALIGNED``; the
orientation task holds the start orientation (``ω_r = ω̇_r = 0``) or tracks a full-pose DMP's quaternion
reference; weight 0 switches it off. ``w_q > 0`` keeps the Hessian positive definite whatever the
Jacobian's rank. The per-tick arithmetic is :func:`wbc_dmp.control.tick_step.task`.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np

from .config import TsidConfig

__all__ = ["task_model", "check_rotation"]


def task_model(step: ModuleType, config: TsidConfig, tau_max, bounds, pid):
    """The tasks' constants as a ``step.ControllerModel`` (``step``: :mod:`wbc_dmp.control.tick_step`,
    compiled or as Python), around the bounds' and the position PID's models."""
    w = config.weights
    o = config.orientation
    sw = np.sqrt(np.array([1.0] * 3 + [w.orientation / w.position] * 3))
    return step.ControllerModel(
        bounds,
        pid,
        step.PidModel(o.kp, o.kd, o.ki, o.integral_limit),
        tau_max,
        sw,
        math.sqrt(w.posture / w.position),
        float(config.posture.kp),
        float(config.posture.kd),
        w.orientation > 0.0,
    )


def check_rotation(R) -> np.ndarray:
    """``R`` as a float64 (3, 3) rotation matrix, or a ValueError naming it."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(f"R must be a 3x3 rotation matrix, got {R!r}")
    return R
