r"""The linear DMP (19)/(21) as a reference: a simple integrator of it (:func:`rollout_linear_dmp`, whose
result is a :class:`LinearRollout`) and a step of the linear model (20) alone with the interface of
:meth:`Execution.step <wbc_dmp.dmp.Execution.step>` (:class:`LinearStep`, a test double for the
contraction measurement).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._common import READINGS, Reading, _expm_A0, _fn_of_t


@dataclass
class LinearRollout:
    """Arrays of a simulated linear DMP (same fields a real DMP rollout exposes, plus goal_dot).

    Attributes
    ----------
    t, s, tau : ndarray, shape (n,)
        Time [s], phase [-], temporal scaling [s].
    x, v, goal, goal_dot : ndarray, shape (n, d)
        Position [m], tau-scaled velocity [m], goal [m], goal velocity [m/s].
    """

    t: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    v: np.ndarray
    goal: np.ndarray
    goal_dot: np.ndarray


def rollout_linear_dmp(
    T: float,
    dt: float,
    K: float,
    D: float,
    x0,
    goal,
    tau: float | Callable = 1.0,
    alpha: float = 4.0,
    reading: Reading = "none",
    goal_dot: Callable | None = None,
    forcing: Callable | None = None,
    v0=None,
    s0: float = 1.0,
    substeps: int | None = None,
) -> LinearRollout:
    r"""Integrate (19)/(21) with an exponential phase ``tau sdot = -alpha s`` (RK4, fixed step).

    ``tau xdot = v``, ``tau vdot = K(g - x) - D(v - fb) - K(g - x0) s + K f(s)`` with
    ``fb = 0`` (``"none"``, eq (7)), ``fb = tau gdot`` (``"consistent"``), ``fb = gdot``
    (``"printed"`` (21)).

    Parameters
    ----------
    T, dt : float
        Duration and output sample period [s].
    K, D : float
        Gains [-].
    x0 : array_like, shape (d,)
        Start position [m] (also the ``x0`` of the ``-K(g - x0)s`` term).
    goal : array_like, shape (d,), or callable ``t -> (d,)``
        Goal [m].
    tau : float or callable ``t -> float``
        Temporal scaling [s] (a negative value is integrated as given, to build violating cases).
    alpha : float
        Phase decay constant [-].
    reading : {"none", "consistent", "printed"}
    goal_dot : callable ``t -> (d,)``, optional
        Goal velocity [m/s]; default: central difference of ``goal`` (zero for a constant goal).
    forcing : callable ``s -> (d,)``, optional
        f(s) [m]; default 0.
    v0 : array_like, shape (d,), optional
        Initial tau-scaled velocity [m]; default 0.
    s0 : float
        Initial phase.
    substeps : int, optional
        RK4 steps per output sample; default: enough for ``h (|D| + sqrt|K| + alpha)/|tau(0)| <= 0.25``.

    Returns
    -------
    LinearRollout
    """
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {READINGS}")
    x0 = np.atleast_1d(np.asarray(x0, dtype=float))
    d = x0.size
    g_fn = _fn_of_t(goal)
    tau_fn = _fn_of_t(tau)
    if goal_dot is None:
        if callable(goal):
            h = 1e-6
            gd_fn = lambda tt: (np.asarray(g_fn(tt + h)) - np.asarray(g_fn(tt - h))) / (2 * h)
        else:
            gd_fn = lambda tt: np.zeros(d)
    else:
        gd_fn = goal_dot
    f_fn = forcing if forcing is not None else (lambda ss: np.zeros(d))

    def rhs(tt, y):
        ss, xx, vv = y[0], y[1 : 1 + d], y[1 + d :]
        ta = float(tau_fn(tt))
        g = np.asarray(g_fn(tt), dtype=float)
        if reading == "consistent":
            fb = ta * np.asarray(gd_fn(tt), dtype=float)
        elif reading == "printed":
            fb = np.asarray(gd_fn(tt), dtype=float)
        else:
            fb = 0.0
        sd = -alpha * ss / ta
        xd = vv / ta
        vd = (K * (g - xx) - D * (vv - fb) - K * (g - x0) * ss + K * np.asarray(f_fn(ss))) / ta
        return np.concatenate([[sd], xd, vd])

    n = int(round(T / dt)) + 1
    t = np.arange(n) * dt
    if substeps is None:
        rate = (abs(D) + np.sqrt(abs(K)) + abs(alpha)) / max(abs(float(tau_fn(0.0))), 1e-9)
        substeps = max(1, int(np.ceil(dt * rate / 0.25)))
    y = np.concatenate([[s0], x0, np.zeros(d) if v0 is None else np.asarray(v0, float)])
    Y = np.empty((n, 1 + 2 * d))
    Y[0] = y
    h = dt / substeps
    for k in range(n - 1):
        tt = t[k]
        for _ in range(substeps):
            k1 = rhs(tt, y)
            k2 = rhs(tt + h / 2, y + h / 2 * k1)
            k3 = rhs(tt + h / 2, y + h / 2 * k2)
            k4 = rhs(tt + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            tt += h
        Y[k + 1] = y
    taus = np.array([float(tau_fn(tt)) for tt in t])
    goals = np.array([np.broadcast_to(np.asarray(g_fn(tt), float), (d,)) for tt in t])
    gds = np.array([np.broadcast_to(np.asarray(gd_fn(tt), float), (d,)) for tt in t])
    return LinearRollout(t=t, s=Y[:, 0], tau=taus, x=Y[:, 1 : 1 + d], v=Y[:, 1 + d :], goal=goals, goal_dot=gds)


class LinearStep:
    r"""Test double of :meth:`Execution.step <wbc_dmp.dmp.Execution.step>`: the linear model (20) alone.

    ``tau xdot = v``, ``tau vdot = -K (x - g) - D v`` with the goal at rest and the phase already
    at its fixed point (``s = 0``, no forcing), tau constant.  It exposes the attributes
    :func:`run_ensemble` reads (``t, s, tau, x, v, goal, final_time, deadline_missed``), so the
    contraction measurement can be pointed at a step whose behaviour is known: the exact one, one
    with the damping sign flipped (``D < 0``), or a deliberately broken integrator.

    Parameters
    ----------
    K, D : float
        Gains the step integrates [-] (D may be negative: an unstable step).
    tau : float
        Temporal scaling [s], > 0.
    x0, goal : array_like, shape (d,)
        Start and goal [m].
    v0 : array_like, shape (d,), optional
        Start tau-scaled velocity [m].
    scheme : {"exact", "euler"}
        ``"exact"``: ``[e, v] <- exp(A0 dt/tau) [e, v]``, the discretisation the real step uses;
        ``"euler"``: explicit Euler of (20), ``[e, v] <- (I + A0 dt/tau) [e, v]``: a broken step
        (wrong rate for moderate ``dt/tau``, divergent once ``dt/tau`` exceeds ~``2 / sqrt(K)``).
    """

    def __init__(self, K: float, D: float, tau: float, x0, goal, v0=None, scheme: str = "exact"):
        if not tau > 0:
            raise ValueError(f"tau must be > 0, got {tau!r}")
        if scheme not in ("exact", "euler"):
            raise ValueError(f"scheme must be 'exact' or 'euler', got {scheme!r}")
        self.K, self.D, self.tau, self.scheme = float(K), float(D), float(tau), scheme
        self.x = np.array(x0, dtype=float)
        self.goal = np.array(goal, dtype=float)
        self.v = np.zeros_like(self.x) if v0 is None else np.array(v0, dtype=float)
        if self.goal.shape != self.x.shape or self.v.shape != self.x.shape:
            raise ValueError(
                f"x0, goal, v0 must have the same shape (d,), got {self.x.shape}, {self.goal.shape}, {self.v.shape}"
            )
        self.t, self.s = 0.0, 0.0
        self.final_time, self.deadline_missed = None, False
        self._dt: float | None = None
        self._M: np.ndarray | None = None

    def step(self, dt: float, deadline: float, goal=None, goal_velocity=None):
        """Advance by ``dt`` [s]; ``deadline`` and ``goal_velocity`` are ignored, ``goal`` must be at rest."""
        if goal is not None:
            self.goal[:] = goal
        if dt != self._dt:
            h = dt / self.tau
            A0 = np.array([[0.0, 1.0], [-self.K, -self.D]])
            self._M = _expm_A0(self.K, self.D, np.array([h]))[0] if self.scheme == "exact" else np.eye(2) + h * A0
            self._dt = dt
        z = self._M @ np.stack([self.x - self.goal, self.v])
        self.x, self.v = z[0] + self.goal, z[1]
        self.t += dt
