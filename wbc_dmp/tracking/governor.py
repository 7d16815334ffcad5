"""The goal governor: the goal handed to the DMP follows the projected estimate through a critically
damped second-order filter with the estimate's velocity fed forward, its acceleration bounded by
``a_max`` and its speed by ``v_max`` (:func:`govern`). The bound is what the DMP's reference sees of it:
at most :func:`goal_acceleration_gain` times ``a_max``.
"""

from __future__ import annotations

import math

import numpy as np

from ..validation import positive
from .workspace import project_goal

__all__ = ["govern", "goal_acceleration_gain"]


def goal_acceleration_gain(K: float, D: float | None = None) -> float:
    """L1 norm of the impulse response of ``(D s + K) / (s² + D s + K)``: the largest factor by
    which a goal acceleration bounded by a can show in the DMP's reference acceleration (the
    L-infinity gain of the map). ``1 + 2 e⁻²`` for ``D = 2 sqrt(K)``; numerically otherwise."""
    K = positive("K", K)
    D = 2.0 * math.sqrt(K) if D is None else positive("D", D)
    if abs(D - 2.0 * math.sqrt(K)) <= 1e-12 * D:
        return 1.0 + 2.0 * math.exp(-2.0)
    from scipy import signal

    t = np.linspace(0.0, 40.0 / min(D / 2.0, K / D), 400001)
    _, h = signal.impulse(([D, K], [1.0, D, K]), T=t)
    return float(np.trapezoid(np.abs(h), t))


def govern(g, gd, target, target_v, h, dt, omega, a_max, v_max, feed, workspace):
    """One step (of length ``dt``, s) of the goal filter ``g̈ = ω² (ĝ - g) + 2 ω (ġ_est - ġ)``
    (``feed``; else ``g̈ = ω² (ĝ - g) - 2 ω ġ``), ``|g̈| <= a_max`` (m/s²), ``|ġ| <= v_max`` (m/s),
    semi-implicit Euler; ĝ is the estimate ``target`` (m) extrapolated over ``h`` (s, since it was
    made) at its velocity ``target_v`` (m/s). The filter's goal stays on ``workspace``.

    Returns ``(g, gd, gacc, limited, speed)``: the goal and its velocity after the step, the
    acceleration it actually had over the step (bound, speed clamp and boundary included), whether
    a bound acted, and ``|gd|`` before the boundary (lists of d floats; m, m/s, m/s²)."""
    gd0 = gd
    w2, w1 = omega * omega, 2.0 * omega
    if feed:
        acc = [w2 * (a + h * b - x) + w1 * (b - v) for a, b, x, v in zip(target, target_v, g, gd, strict=True)]
    else:
        acc = [w2 * (a - x) - w1 * v for a, x, v in zip(target, g, gd, strict=True)]
    an = math.hypot(*acc)
    limited = an > a_max
    r = dt * (a_max / an) if limited else dt
    gd = [v + r * a for v, a in zip(gd, acc, strict=True)]
    vn = math.hypot(*gd)
    if vn > v_max:
        gd = [v * (v_max / vn) for v in gd]
        limited = True
    g = [x + dt * v for x, v in zip(g, gd, strict=True)]
    g, gd, _ = project_goal(workspace, g, gd)  # the filter may overshoot the boundary by a little
    gacc = [(b - a) / dt for a, b in zip(gd0, gd, strict=True)]
    return g, gd, gacc, limited, vn
