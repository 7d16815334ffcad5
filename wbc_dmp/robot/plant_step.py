"""The simulated arm's per-step arithmetic around ``pinocchio.aba``, written once.

Single source, in Cython's pure-Python mode: compiled when Cython and a C compiler were there at
install time, run as this plain Python otherwise (and under ``WBC_DMP_PURE_PYTHON=1``);
:class:`wbc_dmp.robot.Plant` obtains it with ``wbc_dmp._compiled.load``.

Model / data, as Pinocchio does: :class:`PlantModel` holds the constants (limits), :class:`PlantData`
the state and workspaces, and a step is a function of ``(model, data, inputs)``:

* :func:`command` -- the drive's saturation of a new torque command,
  ``τ_cmd = clip(τ, −τ_max, τ_max)``, or "not finite" (the plant then holds its braking command);
* :func:`euler` -- one semi-implicit (symplectic) Euler step from the acceleration Pinocchio's
  ``aba`` left in its ``data.ddq``: ``v ← v + dt q̈``, ``q ← q + dt v``, then :func:`within_limits`;
* :func:`within_limits` -- ``|z − z_mid| ≤ z_half`` on ``z = [q; v]`` (false for NaN).

Everything else of the plant (Pinocchio's calls, friction, the braking command, RK4, the record of
violations) is :mod:`wbc_dmp.robot.plant`.
"""

from __future__ import annotations

import cython  # type: ignore[import-untyped]
import numpy as np
from cython.cimports.libc.math import isfinite  # type: ignore[import-untyped]

__all__ = ["PlantModel", "PlantData", "command", "euler", "within_limits"]


@cython.cclass
class PlantModel:
    """The plant's constants.

    Parameters
    ----------
    q_min, q_max : array, shape (n,)
        Hard position limits (rad).
    v_max : array, shape (n,)
        Hard speed limits (rad/s).
    tau_max : array, shape (n,)
        Effort limits (N·m), the drive's saturation.

    Attributes
    ----------
    n : int
    tau_max : array, shape (n,)
    z_mid, z_half : array, shape (2n,)
        Centre and half width of the box of ``[q; v]``: ``[(q_max + q_min) / 2; 0]``,
        ``[(q_max − q_min) / 2; v_max]``.
    """

    n = cython.declare(cython.Py_ssize_t, visibility="readonly")
    tau_max = cython.declare(cython.double[::1], visibility="readonly")
    z_mid = cython.declare(cython.double[::1], visibility="readonly")
    z_half = cython.declare(cython.double[::1], visibility="readonly")

    def __init__(self, q_min, q_max, v_max, tau_max) -> None:
        lo = np.array(q_min, dtype=np.float64)
        hi = np.array(q_max, dtype=np.float64)
        self.n = lo.shape[0]
        self.tau_max = np.array(tau_max, dtype=np.float64)
        self.z_mid = np.concatenate([0.5 * (hi + lo), np.zeros(self.n)])
        self.z_half = np.concatenate([0.5 * (hi - lo), np.array(v_max, dtype=np.float64)])


@cython.cclass
class PlantData:
    """The plant's state and workspaces, one buffer each (float64).

    Parameters
    ----------
    n : int
        Degrees of freedom.
    ddq : array, shape (n,)
        Where the forward dynamics leaves the acceleration (rad/s²): Pinocchio's ``data.ddq``,
        read by :func:`euler` (bound once; its memory does not move).

    Attributes
    ----------
    zt : array, shape (3n,)
        ``[q; v; τ_applied]``: the state (rad, rad/s) and the torque applied in the last step (N·m).
    z : array, shape (2n,)
        ``[q; v]``, a view of ``zt``.
    q, v, tau_applied : array, shape (n,)
        Views of ``zt``.
    tau_cmd : array, shape (n,)
        The held (saturated) command (N·m).
    """

    zt = cython.declare(cython.double[::1], visibility="readonly")
    z = cython.declare(cython.double[::1], visibility="readonly")
    q = cython.declare(cython.double[::1], visibility="readonly")
    v = cython.declare(cython.double[::1], visibility="readonly")
    tau_applied = cython.declare(cython.double[::1], visibility="readonly")
    tau_cmd = cython.declare(cython.double[::1], visibility="readonly")
    ddq = cython.declare(cython.double[::1], visibility="readonly")
    # the last command array seen and its buffer (a caller holding one array converts it once)
    _tau_obj: object
    _tau: cython.double[:]

    def __init__(self, n: cython.Py_ssize_t, ddq) -> None:
        zt = np.zeros(3 * n)
        self.zt = zt
        self.z = zt[: 2 * n]
        self.q = zt[:n]
        self.v = zt[n : 2 * n]
        self.tau_applied = zt[2 * n :]
        self.tau_cmd = np.zeros(n)
        self.ddq = ddq
        self._tau_obj = None


@cython.ccall
def command(m: PlantModel, d: PlantData, tau) -> cython.int:
    """Hold a new command ``tau`` (N·m), shape (n,), float64 (any stride).

    Returns 0 when ``Σ τ²`` is not finite (a NaN, an inf, or a square that overflows; nothing is
    written), else ``τ_cmd = τ_applied = clip(τ, −τ_max, τ_max)`` and 1 (held as given) or 2
    (clipped somewhere)."""
    if tau is not d._tau_obj:
        d._tau = tau
        d._tau_obj = tau
    t: cython.double[:] = d._tau
    n: cython.Py_ssize_t = m.n
    if t.shape[0] != n:
        raise ValueError(f"tau must have shape ({n},), got ({t.shape[0]},)")
    s: cython.double = 0.0
    c: cython.double
    i: cython.Py_ssize_t
    for i in range(n):
        c = float(t[i])  # (as Python: a float, whose square overflows to inf without a warning)
        s += c * c
    if not isfinite(s):
        return 0
    clipped: cython.int = 0
    for i in range(n):
        c = t[i]
        if c > m.tau_max[i]:
            c = m.tau_max[i]
            clipped = 2
        elif c < -m.tau_max[i]:
            c = -m.tau_max[i]
            clipped = 2
        d.tau_cmd[i] = c
        d.tau_applied[i] = c
    return clipped if clipped else 1


@cython.ccall
def euler(m: PlantModel, d: PlantData, dt: cython.double) -> cython.bint:
    """One semi-implicit Euler step from ``data.ddq``: ``v ← v + dt q̈``, ``q ← q + dt v`` (the new
    ``v``). Returns :func:`within_limits` of the new state."""
    i: cython.Py_ssize_t
    for i in range(m.n):
        d.v[i] = d.v[i] + d.ddq[i] * dt
        d.q[i] = d.q[i] + d.v[i] * dt
    return within_limits(m, d)


@cython.ccall
def within_limits(m: PlantModel, d: PlantData) -> cython.bint:
    """Whether ``|z − z_mid| ≤ z_half`` for every element of ``z = [q; v]`` (False for NaN)."""
    ok: cython.bint = True
    i: cython.Py_ssize_t
    for i in range(2 * m.n):
        ok &= abs(d.z[i] - m.z_mid[i]) <= m.z_half[i]
    return ok
