r"""The two bounds on a joint path's duration: uniform scaling of the DMP's timing (:func:`uniform_scale`,
closed form in ``u = 1/λ²``) and the time-optimal parameterisation by TOPP-RA (:func:`topp_time`)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .config import JointLimitSet


def _spline(sigma, Q):
    import toppra

    return toppra.SplineInterpolator(np.asarray(sigma, float), np.asarray(Q, float))


def uniform_scale(path, grid: np.ndarray, limits: JointLimitSet, model=None, data=None):
    """Smallest stretch λ of ``path`` (a spline ``q(σ)``) keeping every limit at every grid point.

    Closed form (module docstring): with ``u = 1/λ²`` each constraint is linear in u.

    Parameters
    ----------
    path : toppra.SplineInterpolator (or callable ``path(s, order)``), dof n
    grid : (N,) path parameter values (s)
    limits : JointLimitSet
    model : pinocchio.Model, optional; needed for the torque limit.

    Returns
    -------
    lam : float  (0 when nothing limits, inf when the gravity torque alone exceeds a limit)
    binding : str  "velocity", "acceleration", "torque" or "none"
    """
    q = path(grid, 0)
    qd = path(grid, 1)
    qdd = path(grid, 2)
    u_best, binding = math.inf, "none"
    vb = np.array([limits.velocity_bounds(qi) for qi in q])  # (N, n, 2)
    lim_v = np.where(qd > 0.0, vb[:, :, 1], -vb[:, :, 0])  # speed limit in the direction of motion
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.where(np.abs(qd) > 0.0, (lim_v / np.abs(qd)) ** 2, math.inf)
    if np.any(lim_v <= 0.0) and np.any(uv[lim_v <= 0.0] == 0.0):
        return math.inf, "velocity"
    u = float(np.min(uv))
    if u < u_best:
        u_best, binding = u, "velocity"
    if limits.a_max is not None:
        with np.errstate(divide="ignore"):
            ua = np.where(np.abs(qdd) > 0.0, limits.a_max / np.abs(qdd), math.inf)
        u = float(np.min(ua))
        if u < u_best:
            u_best, binding = u, "acceleration"
    if limits.tau_max is not None and model is not None:
        data = data or model.createData()
        tmax = limits.tau_max
        for qi, qdi, qddi in zip(q, qd, qdd, strict=False):
            g = pin.computeGeneralizedGravity(model, data, qi).copy()
            if np.any(np.abs(g) > tmax):
                return math.inf, "torque"
            a = pin.rnea(model, data, qi, qdi, qddi) - g
            with np.errstate(divide="ignore", invalid="ignore"):
                ut = np.where(a > 0.0, (tmax - g) / a, np.where(a < 0.0, (tmax + g) / -a, math.inf))
            u = float(np.min(ut))
            if u < u_best:
                u_best, binding = u, "torque"
    if u_best == math.inf:
        return 0.0, "none"
    return 1.0 / math.sqrt(u_best), binding


def topp_time(
    path, grid: np.ndarray, limits: JointLimitSet, model=None, sd_end: float = 0.0, sd_start: float | None = None
) -> float:
    """Minimum duration (s) of ``path`` under the limits, by TOPP-RA (``toppra``).

    Parameters
    ----------
    path, grid, limits, model : as in :func:`uniform_scale` (the torque constraint uses ``pinocchio.rnea``).
    sd_end : float
        Path speed at the end (dσ/dt, dimensionless), >= 0.
    sd_start : float, optional
        Path speed at the start; default the largest controllable one.

    Returns
    -------
    float: the duration, nan if TOPP-RA found no parameterisation.
    """
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    n = path.dof
    cons = [constraint.JointVelocityConstraintVarying(lambda s: limits.velocity_bounds(path(s, 0)))]
    if limits.a_max is not None:
        cons.append(constraint.JointAccelerationConstraint(np.stack([-limits.a_max, limits.a_max], 1)))
    if limits.tau_max is not None and model is not None:
        data = model.createData()

        def inv_dyn(q, qd, qdd):
            return pin.rnea(model, data, np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float))

        cons.append(
            constraint.JointTorqueConstraint(inv_dyn, np.stack([-limits.tau_max, limits.tau_max], 1), np.zeros(n))
        )
    # a boundary speed exactly on the edge of the admissible set sometimes fails TOPP-RA's numerics: retry
    # just inside it (1e-6, then 1e-3 relative), which lengthens the result by as much at most
    for f in (1.0, 1.0 - 1e-6, 0.999):
        inst = algo.TOPPRA(cons, path, gridpoints=np.asarray(grid, float), solver_wrapper="seidel")
        K = inst.compute_controllable_sets(sd_end * f, sd_end * f)
        if K is None or np.isnan(K).any():
            continue
        sd0 = sd_start if sd_start is not None else math.sqrt(max(K[0, 1], 0.0)) * f
        sdd, sd, _ = inst.compute_parameterization(sd0, sd_end * f)
        if sd is not None and not np.isnan(sd).any():
            break
    else:
        return math.nan
    ds = np.diff(np.asarray(grid, float))
    v = sd[:-1] + sd[1:]
    if np.any(v <= 0.0):
        return math.inf
    return float(np.sum(2.0 * ds / v))
