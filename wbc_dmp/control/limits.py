"""Joint position and velocity limits -> joint acceleration bounds for one control period.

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

   Note that ``Δ`` is *affine* in ``(q, v)`` (the ``v²`` terms cancel): the fast
   implementation below evaluates all bounds with one matrix-vector product.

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

import numpy as np

__all__ = ["acceleration_bounds", "JointAccelerationBounds", "is_viable"]


def _resolve(lo: np.ndarray, hi: np.ndarray, v: np.ndarray) -> None:
    """In place: where ``lo > hi`` set both to the bound that decelerates ``v``."""
    cross = lo > hi
    if cross.any():
        brake = np.where(v > 0.0, hi, np.where(v < 0.0, lo, 0.5 * (lo + hi)))
        lo[cross] = brake[cross]
        hi[cross] = brake[cross]


def _upper(q, v, q_max, v_max, b, dt):
    """Upper acceleration bound of the module docstring, before resolution."""
    a_vel = (v_max - v) / dt
    a_pos = 2.0 * (q_max - q - dt * v) / dt**2
    disc = 2.0 * b * (q_max - q) - b * dt * v + 0.25 * (b * dt) ** 2
    a_via = (np.sqrt(np.maximum(disc, 0.0)) - v - 0.5 * b * dt) / dt
    return np.maximum(np.minimum(np.minimum(a_vel, a_pos), a_via), -b)


def acceleration_bounds(
    q: np.ndarray,
    v: np.ndarray,
    dt: float,
    q_min: np.ndarray,
    q_max: np.ndarray,
    v_max: np.ndarray,
    brake_accel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint acceleration bounds for one control period (reference implementation).

    Plain, allocating numpy; :class:`JointAccelerationBounds` computes the same thing
    without allocating, for the control loop.

    Parameters
    ----------
    q, v : array, shape (n,)
        Joint positions (rad) and velocities (rad/s).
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
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    b = np.asarray(brake_accel, float)
    hi = _upper(q, v, np.asarray(q_max, float), np.asarray(v_max, float), b, dt)
    lo = -_upper(-q, -v, -np.asarray(q_min, float), np.asarray(v_max, float), b, dt)
    _resolve(lo, hi, v)
    return lo, hi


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
    """Preallocated evaluator of :func:`acceleration_bounds` for the control loop.

    All bounds of both sides are affine in ``z = [q; v]`` except for one square
    root, so a tick is one ``(4·2n) x (2n+1)`` matrix-vector product (on ``[q; v; 1]``) and a handful of
    in-place ufuncs on ``2n`` numbers (about 3-5 µs for the UR5, no allocation unless
    bounds cross). :class:`~wbc_dmp.control.TsidController` with the compiled glue
    evaluates the same map on this object's buffers (``_A`` is rebuilt in place by
    :meth:`set_dt` for that reason).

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

    Attributes
    ----------
    lo, hi : array, shape (n,)
        Bounds of the last :meth:`compute_stacked` (buffers, overwritten each call).
    crossings : int
        Ticks on which ``lo > hi`` had to be resolved (diagnostic).

    Raises
    ------
    ValueError
        On a bad limit or ``dt``, naming it.
    """

    def __init__(self, q_min, q_max, v_max, brake_accel, dt: float) -> None:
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
        self._z = np.empty(2 * n + 1)
        self._z[2 * n] = 1.0
        self._Y = np.empty(8 * n)
        self._Yv = self._Y.reshape(4, 2 * n)
        self._h = np.empty(2 * n)
        # views made once (creating a view costs about as much as a small ufunc)
        self._Y0, self._Y1, self._Y2, self._Y3 = self._Yv
        self._h_up, self._h_dn = self._h[:n], self._h[n:]
        self._zeros = np.zeros(2 * n)
        self.lo = np.zeros(n)  # lower bound buffer (rad/s²)
        self.hi = self._h_up  # upper bound buffer (rad/s²), a view
        self._neg_b2 = -np.concatenate([self.brake_accel, self.brake_accel])
        self.crossings = 0
        self.dt = -1.0
        self._A: np.ndarray = None  # type: ignore[assignment]  # built by set_dt below
        self.set_dt(dt)

    def set_dt(self, dt: float) -> None:
        """Rebuild the affine maps for control period ``dt`` (s), > 0."""
        dt = float(dt)
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        if dt == self.dt:
            return
        n = self.n
        S = np.vstack([np.eye(n), -np.eye(n)])  # side k: s_k = S q, w_k = S v
        P = np.concatenate([self.q_max, -self.q_min])  # mirrored upper limits
        b = np.concatenate([self.brake_accel, self.brake_accel])
        vmax = np.concatenate([self.v_max, self.v_max])
        Z = np.zeros((2 * n, n))
        bS = b[:, None] * S
        A = np.block(
            [
                [Z, -S / dt],  # velocity bound
                [-2.0 * S / dt**2, -2.0 * S / dt],  # one-step position bound
                [-2.0 * bS / dt**2, -bS / dt],  # Δ / dt²
                [Z, -S / dt],  # -v/dt (then - b/2)
            ]
        )
        c = np.concatenate(
            [
                vmax / dt,
                2.0 * P / dt**2,
                (2.0 * b * P) / dt**2 + 0.25 * b**2,
                -0.5 * b,
            ]
        )
        Ac = np.hstack([A, c[:, None]])  # acts on [q; v; 1]
        if self._A is None:
            self._A = np.ascontiguousarray(Ac)
        else:
            self._A[:] = Ac  # in place: the compiled controller path holds this buffer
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
        n = self.n
        z = self._z
        z[:n] = q
        z[n : 2 * n] = v
        self.compute_stacked(z)
        if lo is None:
            lo = np.empty(n)
        if hi is None:
            hi = np.empty(n)
        lo[:] = self.lo
        hi[:] = self.hi
        return lo, hi

    def compute_stacked(self, z: np.ndarray) -> bool:
        """Hot-path variant: bounds into :attr:`lo`, :attr:`hi` for ``z = [q; v; 1]``.

        Parameters
        ----------
        z : array, shape (2n + 1,)
            Stacked state with a trailing 1.

        Returns
        -------
        crossed : bool
            True if ``lo > hi`` had to be resolved on some joint.

        Notes
        -----
        ``lo`` and ``hi`` are this object's buffers, overwritten by the next call.
        """
        self._A.dot(z, out=self._Y)
        d = self._Y2
        np.maximum(d, self._zeros, out=d)  # (array operands: a scalar costs ~0.2 µs more)
        np.sqrt(d, out=d)
        d += self._Y3  # viability bound
        h = self._h
        np.minimum(self._Y0, self._Y1, out=h)
        np.minimum(h, d, out=h)
        np.maximum(h, self._neg_b2, out=h)  # never ask for more than b
        lo = self.lo
        np.negative(self._h_dn, out=lo)
        hl = h.tolist()  # hi − lo = h_up + h_dn, in scalars
        n = self.n
        for i in range(n):
            if hl[i] + hl[i + n] < 0.0:
                _resolve(lo, self.hi, z[n : 2 * n])
                self.crossings += 1
                return True
        return False
