"""The moving-goal estimate (eq. 22): its gain, with the bound on its prediction horizon.

The DMP's own ``goal_estimate="eq22"`` and the tracker front-end (:mod:`wbc_dmp.tracking`, which
estimates the target from its samples) both use :func:`prediction_gain`; it lives here so that the
DMP never imports the tracker.
"""

from __future__ import annotations

import math

import numpy as np

#: Default of (22)'s largest prediction horizon ``k`` (s): T̂ / 4 at a 50 s deadline, the longest of the
#: paper's experiments, so that (22) is exactly as printed for every deadline up to 50 s (see :func:`prediction_gain`).
PREDICTION_HORIZON = 12.5

#: Readings of (22)'s gain (:func:`prediction_gain`).
PREDICTION_READINGS = ("eq22", "eq22_smooth", "none")


def goal_estimate(
    x_g: np.ndarray,
    xd_g: np.ndarray,
    t: float,
    deadline: float,
    out: np.ndarray | None = None,
    horizon: float = PREDICTION_HORIZON,
) -> np.ndarray:
    """Estimated final goal ``x_g + k xd_g`` (eq. 22), ``k = (T_hat - t) t / T_hat`` as printed up to
    the horizon bound of :func:`prediction_gain`.

    Parameters
    ----------
    x_g, xd_g : array, shape (d,)
        Measured goal position (m) and velocity (m/s).
    t : float
        Elapsed time (s).
    deadline : float
        Current desired execution time T_hat (s), > 0.
    out : array, shape (d,), optional
    horizon : float
        Largest prediction horizon (s); ``math.inf``: (22) as printed (see :func:`prediction_gain`).

    Notes
    -----
    The remaining time ``T_hat - t`` is clamped at zero: past the deadline the printed formula
    would extrapolate backwards along the goal's path.
    """
    k = goal_estimate_gain(t, deadline, horizon)
    if out is None:
        return x_g + k * xd_g
    np.multiply(xd_g, k, out=out)
    out += x_g
    return out


def goal_estimate_gain(t: float, deadline: float, horizon: float = PREDICTION_HORIZON) -> float:
    """The factor ``k`` (s) of eq. (22), ``x_g + k xd_g``: ``max(T_hat - t, 0) t / T_hat`` as printed,
    bounded by ``horizon`` (s) as :func:`prediction_gain` says (its ``"eq22"`` reading)."""
    return prediction_gain(t, deadline, "eq22", horizon)[0]


def _bend(x: float, c: float, b: float) -> tuple[float, float]:
    """``(y, dy/dx)`` of ``y = x`` up to ``c``, then ``c + b (1 - exp(-(x - c) / b))``: continuous with
    its derivative, increasing, at most ``c + b``; ``b = 0`` gives ``min(x, c)``; ``c = inf`` the identity."""
    if not x > c:
        return x, 1.0
    if not b > 0.0:
        return c, 0.0
    e = math.exp(-(x - c) / b)
    return c + b * (1.0 - e), e


def prediction_gain(
    t: float,
    deadline: float,
    reading: str = "eq22",
    horizon: float = PREDICTION_HORIZON,
    smooth_time: float = 2.0,
) -> tuple[float, float, float]:
    """(22)'s gain ``k`` (s) and its partial derivatives: ``x̂ = p + k v``, ``dx̂/dt = (1 + ∂k/∂t +
    ∂k/∂T̂ dT̂/dt) v + k a``. Returns ``(k, ∂k/∂t, ∂k/∂T̂)``; ``(0, 0, 0)`` for a deadline that is past,
    not finite or not positive, and for ``reading="none"``.

    ``"eq22"``: ``k = r t / T̂`` with ``r = max(T̂ - t, 0)``, as printed; the goal's velocity
    ``(1 + k̇) v = 2 r v / T̂`` falls to zero at T̂ and jumps back to ``v`` after it.
    ``"eq22_smooth"``: ``r`` replaced by ``h(r) = r (1 - exp(-r / t_b))`` (``t_b = smooth_time``), equal
    to r far from the deadline, with ``h(0) = h'(0) = 0``: the goal reaches the target at T̂ already
    moving with it, so the DMP has no velocity step to catch up with after the deadline.

    The horizon bound (``horizon`` = H, s; ``math.inf``: none, (22) as printed). As printed, ``k`` grows
    with the deadline: it peaks at T̂ / 4 (t = T̂ / 2) and for T̂ much longer than the run it is the
    elapsed time t itself, so (22) extrapolates the velocity estimate over tens of seconds, and its
    velocity ``(1 + k̇) v + k a`` carries the estimated acceleration times that horizon. A DMP at a
    long deadline (τ ∝ T̂) follows its goal's motion almost rigidly (its reference forgets a goal
    velocity only over ``D τ / K``, 7 s at τ = 100 s against 0.3 s at τ = 4 s), so those swings of
    the predicted goal became swings of the reference, out of the arm's reach. Bounded: the time to
    go is taken as at most ``4 H`` and ``k`` as at most ``H``, each cap bent smoothly over ``t_b`` in
    the ``"eq22_smooth"`` reading (at most ``4 H + t_b`` and ``H + t_b``; a plain ``min`` in
    ``"eq22"``). For every deadline up to ``4 H`` (50 s by default, the paper's longest) both caps are
    inactive, (22) is exactly as printed; beyond, the prediction never looks further ahead than H
    and a deadline far away predicts little (``k ≈ 4 H t / T̂`` while ``t`` is far from ``T̂``).
    """
    r = deadline - t
    if not (0.0 < deadline < math.inf) or not r > 0.0 or reading == "none":
        return 0.0, 0.0, 0.0
    w = t / deadline
    if reading == "eq22":
        if not (r > 4.0 * horizon or r * w > horizon):
            return r * w, 1.0 - 2.0 * w, w * w  # as printed
        h, dh, b = r, 1.0, 0.0
    else:
        b = smooth_time
        e = math.exp(-r / b)
        h = r * (1.0 - e)
        dh = 1.0 - e + (r / b) * e  # dh/dr
    rho, d_rho = _bend(h, 4.0 * horizon, b)
    d_rho *= dh  # dρ/dr
    k, dk = _bend(rho * w, horizon, b)
    # k = ρ(T̂ - t) t / T̂ (before its cap): ∂/∂t = ρ / T̂ - ρ' w, ∂/∂T̂ = ρ' w - ρ w / T̂
    return k, dk * (rho / deadline - d_rho * w), dk * (d_rho * w - rho * w / deadline)
