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

import numpy as np

from . import compiled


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
        """Compute the coefficients for a phase-time step ``h`` (> 0) (:func:`.core.discretise`);
        cached when h repeats."""
        if h == self.h:
            return
        self.h = h
        compiled.core.discretise(self.K, self.D, float(h), self._m)

    def step(self, zf: np.ndarray, tmp: np.ndarray) -> None:
        """Advance the state rows of ``zf = [e; v; F_a; F_b]`` (shape (4, d)) in place.

        ``tmp`` is a (2, d) scratch array.
        """
        np.dot(self.M, zf, out=tmp)
        zf[:2] = tmp
