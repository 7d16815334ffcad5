"""Braking acceleration that the drives can deliver in every state.

The viability bounds (:mod:`wbc_dmp.control.limits`) assume that each joint can
decelerate at ``b_j`` rad/s². That assumption is only safe if, in *every* state of
the workspace, *any* joint acceleration with ``|q̈_j| <= b_j`` is reachable within
the torque limits. Componentwise,

    |τ_i| = |Σ_j M_ij(q) q̈_j + h_i(q, v)| <= Σ_j |M_ij(q)| b_j + |h_i(q, v)|,

so it suffices that ``Σ_j M̄_ij b_j + h̄_i <= τ_lim,i`` for every row ``i``, with
``M̄_ij = max_q |M_ij(q)|`` and ``h̄_i = max_{q,v} |h_i(q, v)|``. Note the *row sum*
of ``|M|``: dividing by the diagonal alone (a common shortcut) is not sufficient,
because the off-diagonal inertia couples the joints.

This module estimates ``M̄`` and ``h̄`` by sampling (``q`` uniform in the joint box,
``v`` uniform in ``[-v_max, v_max]`` for half of the samples and on the box
vertices for the other half, where the quadratic Coriolis terms are largest), takes
the largest uniform ``b`` that satisfies every row, and multiplies it by a safety
factor: a sampled maximum is an estimate, not a certificate.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["achievable_braking", "braking_torque_bounds"]


def _sample_bounds(model, q_min, q_max, v_max, n_samples, seed):
    """Sampled ``M̄`` (n, n) and ``h̄`` (n,), see module docstring."""
    data = model.createData()
    rng = np.random.default_rng(seed)
    n = model.nv
    # Joint angles enter M and h only through sin/cos: sampling beyond ±π adds nothing.
    lo = np.maximum(q_min, -np.pi)
    hi = np.minimum(q_max, np.pi)
    m_bar = np.zeros((n, n))
    h_bar = np.zeros(n)
    for k in range(n_samples):
        q = rng.uniform(lo, hi)
        if k % 2:
            v = rng.choice((-1.0, 1.0), size=n) * v_max
        else:
            v = rng.uniform(-v_max, v_max)
        M = pin.crba(model, data, q)
        h = pin.nonLinearEffects(model, data, q, v)
        np.maximum(m_bar, np.abs(M), out=m_bar)
        np.maximum(h_bar, np.abs(h), out=h_bar)
    return m_bar, h_bar


def achievable_braking(
    model: pin.Model,
    q_min: np.ndarray,
    q_max: np.ndarray,
    v_max: np.ndarray,
    tau_max: np.ndarray,
    *,
    safety: float = 0.9,
    n_samples: int = 4000,
    seed: int = 0,
) -> np.ndarray:
    """Uniform braking acceleration achievable in every sampled state.

    Parameters
    ----------
    model : pinocchio.Model
        Arm model (gravity as it will be simulated), ``nq == nv == n``.
    q_min, q_max : array, shape (n,)
        Joint position box to sample (rad).
    v_max : array, shape (n,)
        Joint speed bound to sample (rad/s); use the *hard* limit, the arm may be
        slightly faster than the controller's margined limit.
    tau_max : array, shape (n,)
        Torque available to the controller (N·m), e.g. the margined effort limit.
    safety : float
        Factor in ``(0, 1]`` applied to the sampled value.
    n_samples : int
        Number of sampled states.
    seed : int
        Sampler seed.

    Returns
    -------
    b : array, shape (n,)
        Braking acceleration (rad/s²), the same value for every joint:
        ``safety * min_i (tau_max_i - h̄_i) / Σ_j M̄_ij``.

    Raises
    ------
    ValueError
        If gravity and bias alone can exceed ``tau_max`` on some joint (no braking
        margin is left), naming the joint.
    """
    if not 0.0 < safety <= 1.0:
        raise ValueError(f"safety must be in (0, 1], got {safety!r}")
    m_bar, h_bar = _sample_bounds(
        model, np.asarray(q_min, float), np.asarray(q_max, float), np.asarray(v_max, float), int(n_samples), int(seed)
    )
    slack = np.asarray(tau_max, float) - h_bar
    if np.any(slack <= 0.0):
        j = int(np.argmin(slack))
        raise ValueError(
            f"tau_max[{j}] = {tau_max[j]!r} N·m does not exceed the sampled bias torque "
            f"{h_bar[j]:.3g} N·m: no braking acceleration is achievable"
        )
    b = safety * float(np.min(slack / m_bar.sum(axis=1)))
    return np.full(model.nv, b)


def braking_torque_bounds(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    brake_accel: np.ndarray,
) -> np.ndarray:
    """Worst-case torque needed for any ``|q̈_j| <= b_j`` in state ``(q, v)``.

    Parameters
    ----------
    model : pinocchio.Model
    q, v : array, shape (n,)
        State (rad, rad/s).
    brake_accel : array, shape (n,)
        Braking acceleration ``b`` (rad/s²).

    Returns
    -------
    tau_worst : array, shape (n,)
        ``|M(q)| b + |h(q, v)|`` (N·m): an upper bound of ``|τ|`` over the box of
        accelerations (exact when the box vertex matching the signs is taken).
    """
    data = model.createData()
    M = pin.crba(model, data, np.asarray(q, float))
    h = pin.nonLinearEffects(model, data, np.asarray(q, float), np.asarray(v, float))
    return np.abs(M) @ np.asarray(brake_accel, float) + np.abs(h)
