"""One feasibility check: the earliest deadline the arm can meet along the DMP's remaining path
(:func:`check`: rollout, IK, spline, the uniform bound, optionally TOPP-RA)."""

from __future__ import annotations

import math
import time

import numpy as np

from .config import FeasibilityCheck, JointLimitSet, SupervisorConfig
from .ik import joint_path
from .path import remaining_path, sample_points
from .time_scaling import _spline, topp_time, uniform_scale


def _bound(ex, robot, q, R_ref, T_roll, cfg, limits):
    """(a) for the rollout with deadline ``T_roll``: ``(earliest, lam, binding, path, grid, final, T_r)``."""
    t = float(ex.t)
    sig, X, T_r, final = remaining_path(ex, T_roll, cfg.n_roll, cfg.min_remaining)
    # the path to convergence (or to the end of the rollout), n_points spread by sample_points
    end = (final - t) if math.isfinite(final) else sig[-1]
    end = max(min(end, sig[-1]), sig[1])
    idx = np.unique(
        np.concatenate(
            [
                np.arange(min(4, len(sig))),  # the change's own first steps, always
                np.searchsorted(sig, sample_points(sig, X, end, cfg.n_points)),
            ]
        ).clip(0, len(sig) - 1)
    )
    s_pts, X_pts = sig[idx], X[idx]  # rollout samples themselves (no interpolation between steps)
    Q = joint_path(robot, q, X_pts, R_ref)
    path = _spline(s_pts, Q)
    grid = sample_points(sig, X, s_pts[-1], cfg.n_grid)
    lam, binding = uniform_scale(path, grid, limits, robot.model)
    E = t + lam * (T_r - t) if math.isfinite(lam) else math.inf
    return E, lam, binding, path, grid, final, T_r


def check(
    ex,
    robot,
    q: np.ndarray,
    R_ref: np.ndarray,
    deadline: float,
    cfg: SupervisorConfig | None = None,
    limits: JointLimitSet | None = None,
    topp: bool | None = None,
) -> FeasibilityCheck:
    """Both bounds for the execution ``ex`` at its current time, the robot at ``q`` (6,) holding ``R_ref``.

    The rollout is made with the deadline in question, because the DMP's step at a deadline change is not
    a pure stretch: the goal-velocity feedback ``D tau gd`` of (21) changes with tau inside that step and
    bends the path's start (the acceleration of the change tick). So: roll out with
    ``T_0 = max(requested, t + min_remaining)``; feasible when ``earliest(T_0) <= requested``; otherwise
    re-roll with ``T_{k+1} = earliest(T_k)`` until a deadline is feasible by its own rollout
    (``earliest(T_k) <= T_k``), at most ``max_iter`` rollouts; that ``T_k`` is ``earliest_uniform``. For a
    feasible request ``earliest_uniform`` is the estimate of the requested deadline's own rollout (no
    iteration: it is not needed for the decision, and a shorter deadline's rollout would bend differently).

    Returns a :class:`FeasibilityCheck` (``adopted`` set by the policy of ``cfg``); never raises on a
    failed check (``failed`` says why)."""
    cfg = cfg or SupervisorConfig()
    limits = limits or JointLimitSet.of_robot(robot, cfg.a_max)
    topp = cfg.topp if topp is None else topp
    w0 = time.perf_counter()
    t = float(ex.t)
    res = FeasibilityCheck(t=t, requested=float(deadline), adopted=float(deadline))
    try:
        T_k = max(float(deadline), t + cfg.min_remaining)
        for it in range(1, cfg.max_iter + 1):
            E, lam, binding, path, grid, final, T_r = _bound(ex, robot, q, R_ref, T_k, cfg, limits)
            res.iterations = it
            if T_k == deadline and E <= deadline + 1e-9:
                earliest = E  # the requested deadline is feasible
                break
            if E <= T_k + 1e-9:
                earliest = T_k  # feasible by its own rollout
                break
            if not math.isfinite(E) or it == cfg.max_iter:
                earliest = E
                break
            T_k = E
        res.rolled, res.scale, res.binding = T_r, lam, binding
        res.earliest_uniform = earliest
        res.predicted_arrival = (
            earliest + (final - T_r) * (earliest - t) / (T_r - t)
            if math.isfinite(final) and math.isfinite(earliest)
            else math.nan
        )
        if topp and math.isfinite(lam):
            c0 = time.perf_counter()
            sd_end = 1.0 / lam if lam > 0.0 else 0.0
            T_opt = topp_time(path, grid, limits, robot.model, sd_end=sd_end)
            if not math.isfinite(T_opt):  # TOPP-RA's numerics failed on the graded grid: once more on an even one
                T_opt = topp_time(path, np.linspace(0.0, grid[-1], cfg.n_grid), limits, robot.model, sd_end=sd_end)
            res.earliest_topp = t + T_opt
            res.topp_ms = (time.perf_counter() - c0) * 1e3
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        res.failed = str(exc)
    if not res.failed and not math.isnan(res.earliest_uniform):
        res.feasible = res.earliest_uniform <= res.requested + 1e-9
        if not res.feasible and cfg.policy == "feasible" and math.isfinite(res.earliest_uniform):
            res.adopted = max(res.requested, res.earliest_uniform)
    res.wall_ms = (time.perf_counter() - w0) * 1e3
    return res
