"""The DMP's remaining Cartesian path: a copy of the execution rolled out to convergence
(:func:`remaining_path`) and resampled along its own timing (:func:`sample_points`)."""

from __future__ import annotations

import copy
import math

import numpy as np

from ...dmp import Reference

#: steps one rollout of a check takes at most: bounds a check's time (~2 µs a compiled step). The finest step
#: (a quarter of tau / sqrt(K)) asked for 40,000 in the campaign (tau small, the deadline far), 3 s in one tick
MAX_ROLL_STEPS = 6000


def remaining_path(ex, deadline: float, n_roll: int = 400, min_remaining: float = 0.2):
    """Roll a copy of the execution ``ex`` out to convergence; the execution itself is not touched.

    Parameters
    ----------
    ex : wbc_dmp.dmp.Execution
    deadline : float
        Requested deadline (s since the start). When it is less than ``min_remaining`` ahead, the
        deadline the DMP was on is used (or ``t + 1 s`` if that is past too): the phase-time path is the same.
    n_roll : int
        Steps to the deadline (and at most :data:`MAX_ROLL_STEPS` in all: the step is coarsened to fit).

    Returns
    -------
    sigma : (m,) s since ``ex.t`` along the rollout's own timing (row 0: now)
    x : (m, 3) reference positions (m)
    rolled : float  the deadline rolled out with (s)
    final : float   convergence time of the rollout (s since the start; nan if it did not converge)
    """
    t0 = ex.t
    T = float(deadline)
    if T - t0 < min_remaining:
        T = float(ex.last_deadline)
        if T - t0 < min_remaining:
            T = t0 + 1.0
    c = copy.deepcopy(ex, memo={id(ex.dmp): ex.dmp})
    # the step: n_roll to the deadline, and fine enough to resolve the transformation system's own time
    # constant tau / sqrt(K) four times over (the stop of a demonstration that ends in motion)
    probe = copy.deepcopy(c, memo={id(ex.dmp): ex.dmp})
    probe.step((T - t0) / n_roll, T)
    dt = min((T - t0) / n_roll, probe.tau / math.sqrt(ex.cfg.K) / 4.0)
    dt = max(dt, 3.0 * (T - t0) / MAX_ROLL_STEPS)  # the exact spring step stays exact, only coarser
    n_max = min(3 * int(math.ceil((T - t0) / dt)), MAX_ROLL_STEPS)
    sig = np.empty(n_max + 1)
    X = np.empty((n_max + 1, ex.d))
    sig[0] = 0.0
    X[0] = c.x
    ref = Reference.zeros(ex.d)
    m = 1
    peak = 0.0
    for _ in range(n_max):
        c.step(dt, T, out=ref)
        sig[m] = c.t - t0
        X[m] = ref.x
        m += 1
        speed = float(np.sqrt(ref.xd @ ref.xd))
        peak = max(peak, speed)
        # past the deadline: stop once converged or (a goal-velocity feedback can park the DMP just
        # outside the mu ball) once the reference has all but stopped
        if c.t >= T - 1e-9 and (c.converged or speed <= 1e-2 * peak):
            break
    final = c.final_time if c.final_time is not None and c.final_time > t0 else math.nan
    return sig[:m], X[:m], T, (math.nan if final is None else float(final))


def sample_points(sigma: np.ndarray, X: np.ndarray, end: float, n: int) -> np.ndarray:
    """``n`` path parameters in ``[0, end]`` (s), half spread evenly in σ, half at equal increments of
    ``∫ sqrt(|ẍ(σ)|) dσ`` (the spacing that equalises the interpolation error of a curve: dense where the
    rollout accelerates, e.g. the stop at the end of a demonstration that ends in motion).

    ``sigma`` (m,), ``X`` (m, d): the rollout (:func:`remaining_path`). Returns (n,), increasing."""
    m = np.searchsorted(sigma, end, side="right")
    sg, Xg = sigma[: max(m, 3)], X[: max(m, 3)]
    acc = np.linalg.norm(np.gradient(np.gradient(Xg, sg, axis=0), sg, axis=0), axis=1)
    w = np.sqrt(acc)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(sg))])
    total = cum[-1]
    even = sg - sg[0]
    dens = even / max(even[-1], 1e-12) + (cum / total if total > 0.0 else even / max(even[-1], 1e-12))
    u = np.linspace(0.0, dens[-1], n)
    s = np.interp(u, dens, sg)
    s[0], s[-1] = 0.0, end
    s = np.maximum.accumulate(s)
    s[1:] = np.maximum(s[1:], s[:-1] + 1e-9 * max(end, 1.0))
    return s
