r"""Ensembles of real executions stepped side by side: a displaced copy of a running execution
(:func:`perturb_execution`), the state a pair is compared in (:func:`pair_state`) and the stepping of
every member on the same deadline and goal (:func:`run_ensemble`, giving an :class:`EnsembleRun`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def perturb_execution(ex, dx=None, dv=None, ds: float = 0.0):
    r"""A copy of a running :class:`~wbc_dmp.dmp.Execution` with its state displaced.

    The one place that writes an execution's state from outside: the copy (``copy.deepcopy``,
    which rebinds the internal views; the learned :class:`~wbc_dmp.dmp.Dmp` is shared, not
    copied) gets ``x += dx`` (the row ``e = x - goal`` of its state moves with it), ``v += dv``
    and ``s += ds``.  A phase displacement also invalidates the cached forcing input of the next
    step (it was evaluated at the old phase).  tau is *not* touched: what the temporal law does
    with the displaced phase is what is being measured.

    Parameters
    ----------
    ex : Execution
        Left unchanged.
    dx : array_like, shape (d,), optional
        Position displacement [m].
    dv : array_like, shape (d,), optional
        Displacement of the tau-scaled velocity ``v = tau xdot`` [m].
    ds : float
        Phase displacement [-]; the displaced phase must stay in (0, 1].

    Returns
    -------
    Execution
        The displaced copy.
    """
    import copy

    d = ex.d

    def vec(name, a):
        a = np.asarray(a, dtype=float)
        if a.shape != (d,) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be a finite array of shape ({d},), got {a!r}")
        return a

    ds = float(ds)
    if not np.isfinite(ds) or not 0.0 < ex.s + ds <= 1.0:
        raise ValueError(f"ds must keep the phase in (0, 1]: s = {ex.s!r}, ds = {ds!r}")
    c = copy.deepcopy(ex, memo={id(ex.dmp): ex.dmp, id(ex.phase): ex.phase})
    pos = c.position
    if dx is not None:
        dx = vec("dx", dx)
        pos.x += dx
        pos._zf[0] += dx  # row 0 of the state: e = x - goal
    if dv is not None:
        pos._zf[1] += vec("dv", dv)  # row 1: v (``c.v`` is a view of it)
    if ds:
        c.s += ds  # the clock's phase; the forcing inputs cached for the next step are dropped
    return c


def pair_state(x, v, goal, tau, goal_velocity=None) -> np.ndarray:
    r"""The state compared between executions, ``z = [x - goal, v - tau xdot_g]``.

    This is the state in which the consistent (21) reduces to (20) (``w = v - tau xdot_g``; for a
    goal at rest ``z = [e, v]`` of (19)).  Two executions running with different tau but the same
    goal then converge to the same z, whereas their ``v = tau xdot`` differ by ``(tau_a - tau_b)
    xdot_g`` forever.

    Parameters
    ----------
    x, v, goal : array_like, shape (d,)
        Position [m], tau-scaled velocity [m], goal in use [m].
    tau : float
        Temporal scaling [s].
    goal_velocity : array_like, shape (d,), optional
        Goal velocity fed to the step [m/s]; None = goal at rest.

    Returns
    -------
    ndarray, shape (2, d)
    """
    x = np.asarray(x, dtype=float)
    w = np.array(v, dtype=float)
    if goal_velocity is not None:
        w = w - tau * np.asarray(goal_velocity, dtype=float)
    return np.stack([x - np.asarray(goal, dtype=float), w])


@dataclass
class EnsembleRun:
    r"""Recorded steps of an ensemble of executions driven by the same inputs (:func:`run_ensemble`).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time after each recorded step [s] (row 0 = the state before the first step).
    s, tau : ndarray, shape (m, n)
        Phase [-] and temporal scaling [s] of each of the m members.
    z : ndarray, shape (m, n, 2, d)
        :func:`pair_state` of each member [m].
    deadline : ndarray, shape (n,)
        T_hat fed at each step [s].
    goal : ndarray, shape (n, d)
        Goal member 0 used in the step ending at each sample (the estimate (22) when a goal
        velocity is fed) [m].
    goal_velocity : ndarray, shape (n, d)
        Goal velocity fed in that step (zeros when none) [m/s].
    final_time : list of (float or None), length m
        Each member's convergence time [s] (``Execution.final_time``).
    deadline_missed : list of bool, length m
    """

    t: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    z: np.ndarray
    deadline: np.ndarray
    goal: np.ndarray
    goal_velocity: np.ndarray
    final_time: list
    deadline_missed: list


def _value_at(spec, t):
    if spec is None:
        return None
    return spec(t) if callable(spec) else spec


def run_ensemble(members, dt: float, t_end: float, deadline, goal=None, goal_velocity=None) -> EnsembleRun:
    r"""Step every member with the same deadline and goal inputs until ``t_end``; record their states.

    ``members`` are objects with the interface of :class:`~wbc_dmp.dmp.Execution`: a method
    ``step(dt, deadline, goal, goal_velocity)`` and readable ``t, s, tau, x, v, goal`` (the real
    step, or a test double such as :class:`LinearStep`).  They must all be at the same time ``t``.

    Parameters
    ----------
    members : sequence of Execution-like, length m >= 2
    dt : float
        Control period [s], > 0.
    t_end : float
        Time to run to [s] (absolute, as ``Execution.t``).
    deadline : float or callable ``t -> T_hat``
        Desired execution time [s], evaluated at the start of each step.
    goal, goal_velocity : array_like (d,) or callable ``t -> (d,)``, optional
        Measured goal [m] and goal velocity [m/s] fed at each step (None: not fed).

    Returns
    -------
    EnsembleRun
    """
    members = list(members)
    if len(members) < 2:
        raise ValueError(f"members must hold at least 2 executions, got {len(members)}")
    if not (dt > 0.0 and np.isfinite(dt)):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    t0 = float(members[0].t)
    if any(abs(float(m.t) - t0) > 1e-9 for m in members):
        raise ValueError(f"members must be at the same time, got t = {[float(m.t) for m in members]}")
    n = int(round((t_end - t0) / dt)) + 1
    if n < 2:
        raise ValueError(f"t_end must be at least one step after t = {t0:g} s, got {t_end!r}")
    m_, d = len(members), np.asarray(members[0].x).shape[0]
    t = np.empty(n)
    s = np.empty((m_, n))
    tau = np.empty((m_, n))
    z = np.empty((m_, n, 2, d))
    dl = np.empty(n)
    goal_used = np.empty((n, d))
    gvel_fed = np.zeros((n, d))
    gv = _value_at(goal_velocity, t0)

    def record(k, gvel):
        t[k] = members[0].t
        for i, mb in enumerate(members):
            s[i, k], tau[i, k] = mb.s, mb.tau
            z[i, k] = pair_state(mb.x, mb.v, mb.goal, mb.tau, gvel)
        goal_used[k] = members[0].goal
        if gvel is not None:
            gvel_fed[k] = gvel

    record(0, gv)
    dl[0] = float(_value_at(deadline, t0))
    for k in range(1, n):
        tk = t0 + (k - 1) * dt
        T_hat = float(_value_at(deadline, tk))
        g, gv = _value_at(goal, tk), _value_at(goal_velocity, tk)
        for mb in members:
            mb.step(dt, T_hat, g, gv)
        dl[k] = T_hat
        record(k, gv)
    return EnsembleRun(
        t,
        s,
        tau,
        z,
        dl,
        goal_used,
        gvel_fed,
        [getattr(mb, "final_time", None) for mb in members],
        [bool(getattr(mb, "deadline_missed", False)) for mb in members],
    )
