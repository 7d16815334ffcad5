"""One tick's QP as data (ProxQP's form), before any solver sees it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["QpProblem"]


@dataclass(eq=False)
class QpProblem:
    """One tick's QP as data (ProxQP's form), plus what decoding needs.

    ``min ½ xᵀ H x + gᵀ x  s.t.  l ≤ C x ≤ u,  l_box ≤ x ≤ u_box`` with ``x = q̈``
    (rad/s²), ``H = Jᵀ W J + w_q I``, ``g = −Jᵀ W (a_task − J̇ q̇) − w_q q̈_post``, ``C = M``.

    Attributes
    ----------
    H : array, shape (n, n)
    g : array, shape (n,)
    C : array, shape (n, n)
        The mass matrix ``M`` (kg·m²).
    l, u : array, shape (n,)
        Torque bounds minus bias, ``∓τ_max − h`` (N·m).
    l_box, u_box : array, shape (n,)
        Joint acceleration bounds (rad/s²).
    M : array, shape (n, n)
        Mass matrix, for decoding ``τ = M q̈ + h``.
    h : array, shape (n,)
        Bias (Coriolis, centrifugal, gravity) torque (N·m).
    J : array, shape (6, n)
        Tool Jacobian (LOCAL_WORLD_ALIGNED), rows [linear; angular].
    Jdot_v : array, shape (6,)
        ``J̇ q̇``: tool classical acceleration at ``q̈ = 0`` (m/s², rad/s²).
    a_task : array, shape (6,)
        Desired tool acceleration ``[a*; ω̇*]``.

    Notes
    -----
    The instance returned by :meth:`TsidController.build_problem` is the
    controller's workspace and is overwritten by the next tick: use :meth:`copy`.
    """

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    l_box: np.ndarray
    u_box: np.ndarray
    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    a_task: np.ndarray

    def copy(self) -> QpProblem:
        """Deep copy (independent arrays)."""
        return QpProblem(**{k: np.array(getattr(self, k)) for k in self.__dataclass_fields__})

    def qpsolvers_kwargs(self) -> dict:
        """Arguments for ``qpsolvers.solve_qp(**kw, solver=...)`` (``G x ≤ h`` form)."""
        return dict(
            P=np.array(self.H),
            q=np.array(self.g),
            G=np.vstack([self.C, -self.C]),
            h=np.concatenate([self.u, -self.l]),
            lb=np.array(self.l_box),
            ub=np.array(self.u_box),
        )

    def torque(self, qdd: np.ndarray) -> np.ndarray:
        """Decode ``τ = M q̈ + h`` (N·m), shape (n,)."""
        return self.M @ qdd + self.h
