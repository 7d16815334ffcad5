"""Joint position and velocity limits -> joint acceleration bounds for one control period.

The arithmetic is written once, in :func:`wbc_dmp.control.tick_step.joint_bounds` (compiled, or run as
Python); this module gives it its public face.

Formulation
-----------
The command is held for one control period ``dt``; over it the joint acceleration
``a`` is taken constant, so the next state is

    v⁺ = v + dt a,        q⁺ = q + dt v + ½ dt² a.

For the upper limits of one joint (the lower ones are the mirror image
``q → -q, v → -v, q_max → -q_min``) three bounds on ``a`` are taken:

1. velocity:  ``v⁺ <= v_max``                      ⇔ ``a <= (v_max - v) / dt``
2. position:  ``q⁺ <= q_max``                      ⇔ ``a <= 2 (q_max - q - dt v) / dt²``
3. viability: the next state can still stop before ``q_max`` with the braking
   acceleration ``b`` (achievable within the torque limits, see
   :mod:`wbc_dmp.robot.braking`):

       v⁺ <= sqrt(2 b (q_max - q⁺)).

   With ``q⁺`` depending on ``a`` this is quadratic in ``x = dt a``
   (Del Prete 2018, "Joint position and velocity bounds in discrete-time
   acceleration/torque control of robot manipulators", RA-L, Sec. IV; the same
   idea as the braking-distance bound ``q̇ + dt q̈ <= sqrt(2 a_max (q_max - q))``
   of PlaCo / Pink, but with ``q⁺`` instead of ``q``, which makes it exact for the
   discrete-time double integrator)::

       x² + (2v + b dt) x + v² - 2b (q_max - q - dt v) <= 0
       a <= ( sqrt(Δ) - v - ½ b dt ) / dt,   Δ = 2b (q_max - q) - b dt v + ¼ b² dt².

   Note that ``Δ`` is *affine* in ``(q, v)`` (the ``v²`` terms cancel).

The upper bound is ``hi = min(1, 2, 3)``. Properties (for the double integrator above;
checked in ``tests/test_control_limits.py``):

* from a viable state (``|v| <= v_max``, ``q`` in the limits, ``v <= sqrt(2b(q_max-q))``
  and the mirror condition) ``hi >= -b`` and ``lo <= b``: braking at ``b`` is always
  allowed, and the next state is viable again for any ``a`` in ``[lo, hi]``
  (recursive feasibility);
* at ``q = q_max`` with ``v > 0`` the bound is a braking bound (``hi < 0``).

Resolving towards the safe side
-------------------------------
A state that is *not* viable (after a disturbance, a model error, or a limit crossed
by the zero-order hold) can ask for more braking than the drives deliver, or make
``lo > hi``. Both are resolved towards safety, i.e. towards the hardest braking that
is actually achievable, so that the QP stays feasible:

* ``hi = max(hi, -b)``, ``lo = min(lo, b)``: never ask for more than ``b``; an
  infeasible "brake harder" becomes "brake as hard as you can";
* if still ``lo > hi`` (the two sides demand opposite accelerations), both are set to
  the bound that decelerates the current motion: ``hi`` if ``v > 0``, ``lo`` if
  ``v < 0``, their midpoint if ``v == 0``.

Because ``[lo, hi]`` then always meets ``[-b, b]``, and every ``|q̈_j| <= b_j`` is
reachable within the torque limits, the TSID QP always has a feasible point.

Departures from the plant
-------------------------
The plant integrates at its own (faster) rate with the *torque* held, so the realised
acceleration is not exactly constant and the realised ``q⁺`` differs from the formula
by ``O(dt² Δa)`` (with 2 semi-implicit sub-steps per period: ``¼ dt² a`` at most,
about 1e-6 rad at 2 ms). The controller's margined limits absorb this.
"""

from __future__ import annotations

import math

import numpy as np

from .._compiled import is_compiled, select

__all__ = ["acceleration_bounds", "JointAccelerationBounds", "is_viable"]


def acceleration_bounds(
    q: np.ndarray,
    v: np.ndarray,
    dt: float,
    q_min: np.ndarray,
    q_max: np.ndarray,
    v_max: np.ndarray,
    brake_accel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint acceleration bounds for one control period (one call; :class:`JointAccelerationBounds`
    keeps its workspace for the control loop).

    Parameters
    ----------
    q, v : array, shape (n,)
        Joint positions (rad) and velocities (rad/s), finite.
    dt : float
        Control period (s), > 0.
    q_min, q_max : array, shape (n,)
        Position limits (rad).
    v_max : array, shape (n,)
        Speed limits (rad/s).
    brake_accel : array, shape (n,)
        Braking acceleration ``b`` (rad/s²) achievable in every state.

    Returns
    -------
    lo, hi : array, shape (n,)
        Bounds (rad/s²) with ``lo <= hi``, ``lo <= b``, ``hi >= -b``.
    """
    return JointAccelerationBounds(q_min, q_max, v_max, brake_accel, dt).compute(q, v)


def is_viable(q, v, q_min, q_max, v_max, brake_accel, tol: float = 0.0) -> np.ndarray:
    """Per joint: inside the limits and able to stop before either position limit.

    Parameters
    ----------
    q, v, q_min, q_max, v_max, brake_accel : array, shape (n,)
        As in :func:`acceleration_bounds`.
    tol : float
        Slack (rad, rad/s) allowed on each test.

    Returns
    -------
    ok : array of bool, shape (n,)
    """
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    b = np.asarray(brake_accel, float)
    up = np.sqrt(2.0 * b * np.maximum(np.asarray(q_max) - q, 0.0))
    dn = np.sqrt(2.0 * b * np.maximum(q - np.asarray(q_min), 0.0))
    return (
        (q <= np.asarray(q_max) + tol)
        & (q >= np.asarray(q_min) - tol)
        & (np.abs(v) <= np.asarray(v_max) + tol)
        & (v <= up + tol)
        & (-v <= dn + tol)
    )


class JointAccelerationBounds:
    """The bounds of the module docstring for the control loop: a model (the limits) and a data
    workspace (the last bounds) of :mod:`wbc_dmp.control.tick_step`, reused every call.

    Parameters
    ----------
    q_min, q_max : array, shape (n,)
        Position limits (rad), ``q_min < q_max``.
    v_max : array, shape (n,)
        Speed limits (rad/s), > 0.
    brake_accel : array, shape (n,)
        Braking acceleration (rad/s²), > 0.
    dt : float
        Control period (s), > 0.
    accelerated : bool, optional
        The compiled arithmetic (True), its ``.py`` run as Python (False); default: compiled where built.

    Attributes
    ----------
    lo, hi : array, shape (n,)
        Bounds of the last call (the data's buffers, overwritten each call).
    model, data : BoundsModel, BoundsData
        The limits and the workspace (:mod:`wbc_dmp.control.tick_step`).

    Raises
    ------
    ValueError
        On a bad limit or ``dt``, naming it.
    """

    def __init__(self, q_min, q_max, v_max, brake_accel, dt: float, *, accelerated: bool | None = None) -> None:
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)
        self.v_max = np.array(v_max, dtype=float)
        self.brake_accel = np.array(brake_accel, dtype=float)
        n = self.q_min.shape[0]
        for name in ("q_max", "v_max", "brake_accel"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {getattr(self, name).shape}")
        if not np.all(self.q_max > self.q_min):
            raise ValueError(f"q_max must exceed q_min, got q_min={self.q_min!r}, q_max={self.q_max!r}")
        if not np.all(self.v_max > 0):
            raise ValueError(f"v_max must be > 0, got {self.v_max!r}")
        if not (np.all(self.brake_accel > 0) and np.all(np.isfinite(self.brake_accel))):
            raise ValueError(f"brake_accel must be finite and > 0, got {self.brake_accel!r}")
        self.n = n
        step = self.step = select("wbc_dmp.control.tick_step", accelerated)
        self.accelerated = is_compiled(step)
        self.model = step.BoundsModel(self.q_min, self.q_max, self.v_max, self.brake_accel)
        self.data = step.BoundsData(n)
        self.lo = np.asarray(self.data.lo)
        self.hi = np.asarray(self.data.hi)
        self.dt = -1.0
        self.set_dt(dt)

    @property
    def crossings(self) -> int:
        """Calls on which ``lo > hi`` had to be resolved (diagnostic)."""
        return int(self.data.crossings)

    def set_dt(self, dt: float) -> None:
        """The control period ``dt`` (s), > 0, of the next calls."""
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        self.dt = dt

    def compute(self, q, v, lo: np.ndarray | None = None, hi: np.ndarray | None = None):
        """Bounds for state ``(q, v)``.

        Parameters
        ----------
        q, v : array, shape (n,)
            Joint positions (rad) and velocities (rad/s), finite.
        lo, hi : array, shape (n,), optional
            Output buffers (written in place). If omitted, new arrays are returned.

        Returns
        -------
        lo, hi : array, shape (n,)
            Acceleration bounds (rad/s²), as :func:`acceleration_bounds`.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        v = np.ascontiguousarray(v, dtype=np.float64)
        for name, a in (("q", q), ("v", v)):
            if a.shape != (self.n,):
                raise ValueError(f"{name} must have shape ({self.n},), got {a.shape}")
        self.step.joint_bounds(self.model, self.data, q, v, self.dt)
        lo = np.empty(self.n) if lo is None else lo
        hi = np.empty(self.n) if hi is None else hi
        lo[:] = self.lo
        hi[:] = self.hi
        return lo, hi

    def compute_stacked(self, z: np.ndarray) -> bool:
        """Bounds into :attr:`lo`, :attr:`hi` for ``z = [q; v; 1]`` (2n + 1,); returns whether ``lo > hi``
        had to be resolved on some joint."""
        n = self.n
        z = np.ascontiguousarray(z, dtype=np.float64)
        return bool(self.step.joint_bounds(self.model, self.data, z[:n], z[n : 2 * n], self.dt))
