"""Transformation systems (1), (7) and the moving-goal form (21), and their exact discretisation.

In phase time ``theta`` (``d theta = dt / tau``) every transformation system here is the
time-invariant linear system ``dx/dtheta = v``, ``dv/dtheta = -K (x - g) - D v + F(theta)``
driven by an input F. The linear part is therefore discretised *exactly*, for any tau, with the
closed-form matrix exponential of ``[[0, 1], [-K, -D]] h``; F is held first-order (linear in
phase time) over a step. This is why a stiff K = 1000 stays stable when tau becomes small
(a late 2 s -> 1 s deadline cut): an explicit Euler step of the same system diverges once
``sqrt(K) dt / tau`` exceeds about 2.
"""

from __future__ import annotations

import math

import numpy as np


def forcing_input(
    form: str,
    K: float,
    D: float,
    s: float,
    f: np.ndarray,
    x0: np.ndarray,
    g: np.ndarray,
    tau: float = 1.0,
    gd: np.ndarray | None = None,
    goal_feedback: str = "scaled",
) -> np.ndarray:
    """Input F of the phase-time system for the printed forms (for tests and clarity).

    Parameters
    ----------
    form : {"1", "7", "21"}
        (1): ``F = (g - x0) f``; (7): ``F = -K (g - x0) s + K f``; (21): (7) plus goal-velocity
        feedback ``D tau gd`` (``"scaled"``, the consistent reading) or ``D gd`` (``"printed"``).
    """
    if form == "1":
        return (g - x0) * f
    F = -K * (g - x0) * s + K * f
    if form == "21" and gd is not None:
        F = F + D * (tau if goal_feedback == "scaled" else 1.0) * gd
    return F


def differential_equation(x: np.ndarray, v: np.ndarray, g: np.ndarray, F: np.ndarray, K: float, D: float, tau: float):
    """Time derivatives ``(dx/dt, dv/dt) = (v / tau, (K (g - x) - D v + F) / tau)``."""
    return v / tau, (K * (g - x) - D * v + F) / tau


class Discretisation:
    """Exact zero/first-order-hold discretisation of ``[[0, 1], [-K, -D]]`` over phase time h.

    After :meth:`update`, one step is
    ``[e', v'] = Phi [e, v] + G0 F_a + G1 (F_b - F_a)`` with ``e = x - g``, where F is linear in
    phase time between ``F_a`` (start) and ``F_b`` (end); the same 2x2 system applies to every
    coordinate, so with the rows ``[e; v; F_a; F_b]`` stacked, a step is one (2, 4) product.

    Parameters
    ----------
    K, D : float
        Stiffness and damping (> 0).
    """

    def __init__(self, K: float, D: float):
        self.K = float(K)
        self.D = float(D)
        self.h = -1.0
        self.M = np.zeros((2, 4))
        """``[P | G]``: state transition ``exp(A h)`` and input matrix, shape (2, 4)."""
        self.M[0, 0] = self.M[1, 1] = 1.0
        self._m = self.M.reshape(-1)

    def __getstate__(self):
        state = self.__dict__.copy()
        del state["_m"]  # a view of M: rebuilt, not copied
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._m = self.M.reshape(-1)

    @property
    def P(self) -> np.ndarray:
        """State transition ``exp(A h)``, shape (2, 2)."""
        return self.M[:, :2]

    @property
    def G(self) -> np.ndarray:
        """Input matrix, columns multiplying ``F_a`` and ``F_b``, shape (2, 2)."""
        return self.M[:, 2:]

    def update(self, h: float) -> None:
        """Compute the coefficients for a phase-time step ``h`` (> 0); cached when h repeats."""
        if h == self.h:
            return
        self.h = h
        K, D = self.K, self.D
        mu = -0.5 * D
        disc = 0.25 * D * D - K
        z = disc * h * h
        if abs(z) < 1e-6:
            C = 1.0 + z / 2.0 + z * z / 24.0
            S = h * (1.0 + z / 6.0 + z * z / 120.0)
        elif disc > 0.0:
            w = math.sqrt(disc)
            C = math.cosh(w * h)
            S = math.sinh(w * h) / w
        else:
            w = math.sqrt(-disc)
            C = math.cos(w * h)
            S = math.sin(w * h) / w
        ex = math.exp(mu * h)
        # exp(A h) = e^{mu h} [(C - mu S) I + S A],  A = [[0, 1], [-K, -D]]
        p01 = ex * S
        p11 = ex * (C - mu * S - D * S)
        if h * (D + math.sqrt(K)) < 0.02:
            # series of G0 = sum A^k e2 h^(k+1)/(k+1)! and G1 = sum A^k e2 h^(k+1)/(k+2)!: the
            # closed forms below cancel catastrophically for tiny phase steps (tau near tau_max)
            a1 = (1.0, -D)
            a2 = (-D, D * D - K)
            a3 = (D * D - K, 2.0 * K * D - D**3)
            h2, h3, h4 = h * h, h**3, h**4
            g0e = a1[0] * h2 / 2 + a2[0] * h3 / 6 + a3[0] * h4 / 24
            g0v = h + a1[1] * h2 / 2 + a2[1] * h3 / 6 + a3[1] * h4 / 24
            g1e = a1[0] * h2 / 6 + a2[0] * h3 / 24 + a3[0] * h4 / 120
            g1v = h / 2 + a1[1] * h2 / 6 + a2[1] * h3 / 24 + a3[1] * h4 / 120
        else:
            # A^-1 = (1/K) [[-D, -1], [K, 0]];  G0 = A^-1 (Phi - I) e2
            g0e = (-D * p01 - (p11 - 1.0)) / K
            g0v = p01
            # G1 = A^-2 (Phi - I - h A) e2 / h = A^-1 (G0 - h e2) / h
            ye, yv = g0e, g0v - h
            g1e = (-D * ye - yv) / (K * h)
            g1v = ye / h
        # one assignment through the flat view (cheaper than eight item assignments)
        self._m[:] = (ex * (C - mu * S), p01, g0e - g1e, g1e, -K * p01, p11, g0v - g1v, g1v)

    def step(self, zf: np.ndarray, tmp: np.ndarray) -> None:
        """Advance the state rows of ``zf = [e; v; F_a; F_b]`` (shape (4, d)) in place.

        ``tmp`` is a (2, d) scratch array.
        """
        np.dot(self.M, zf, out=tmp)
        zf[:2] = tmp
