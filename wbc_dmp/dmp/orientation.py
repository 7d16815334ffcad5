"""The unit-quaternion transformation system, driven by the same clock as the position system.

Convention: quaternions are ``(w, x, y, z)``, scalar first (as pytransform3d and the demonstration
CSV; Pinocchio's ``Quaternion.coeffs()`` is ``(x, y, z, w)``: convert at the robot's boundary).
Angular velocities are in the world frame, ``q' = 1/2 omega (x) q``.

The unit-quaternion DMP (Ude et al. 2014; pytransform3d / movement_primitives' ``CartesianDMP``),
written as the analogue of (7) in phase time ``theta`` (``d theta = dt / tau``), in the goal's
exponential chart::

    e(q) = 2 log(g (x) q_bar)          rotation vector from q to the goal g (rad), |e| <= pi
    z = -e,   q = exp(z / 2) (x) g     the state: q is a function of z and g (unit by construction)
    dz/dtheta = zeta                   zeta = tau dz/dt
    dzeta/dtheta = -K z - D zeta - K e0 s + K S_o f(s)

with ``e0 = 2 log(g (x) q0_bar)`` and ``S_o`` the roto-dilation (8) carrying the demonstrated ``e0``
onto the new one (identity when either is zero). The outputs a controller needs follow from
``dz/dt = J_r^-1(e) omega`` (J_r the right Jacobian of SO(3)): ``omega = J_r(e) zeta / tau`` and,
since tau varies, ``omega' = [J_r(e) (dzeta/dtheta - zeta tau') + (dJ_r/dtheta) zeta] / tau^2`` (the
rotational twin of ``x'' = v'/tau - v tau'/tau^2``).

Reading, and where it departs from Ude's form. Ude's spring and damper act on ``eta = tau omega``
(``tau eta' = K e - D eta + ...``, q integrated as ``q' = exp(dt omega / 2) (x) q``); here they act on
``zeta = tau e'``-with-sign, the velocity in the goal's chart. The two are the same for a rotation
about a fixed axis (``J_r(e) v = v`` for v parallel to e), and differ by ``J_r - I = 1/2 e x . + O(e^2)``
otherwise. The reason is the integration: in the chart the system is the position system's
linear one, discretised exactly (:class:`.transform.Discretisation`, the same (2, 4) map), stable for
the stiff K when tau becomes small, and consistent to round-off between q, omega and omega'. Ude's
form has to integrate q and e separately, and with K = 1000 an O(h) drift of e between them shows
K-fold in omega' (measured with a curved rotation at 500 Hz: omega' off by 30 % of its peak).
The rotation of each step is still applied by the exponential map,
``q' = exp(z'/2) (x) exp(-z/2) (x) q = exp(z'/2) (x) g``. A new goal re-reads z the shortest way
and takes the sign of g that keeps q where it is (g and -g are the same goal; q never jumps
hemispheres), and zeta so that omega does not jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import compiled
from .basis import fit_weights
from .spatial import rotodilation3_values, unit3

__all__ = [
    "OrientationModel",
    "OrientationReference",
    "QuaternionSystem",
    "fit_orientation",
    "quat_mul",
    "quat_conj",
    "quat_log",
    "quat_exp",
    "quat_error",
    "continuous_hemisphere",
    "quat_to_matrix",
    "matrix_to_quat",
    "matrices_to_quats",
    "angle_between",
    "UNIT_NORM_TOL",
]

#: A demonstrated quaternion whose norm differs from 1 by more than this is an error (not a typo
#: to normalise away); smaller deviations (rounding in a CSV) are normalised.
UNIT_NORM_TOL = 1e-3
#: Orientation convergence: angle to the goal below ``max(mu |e0|, ORIENTATION_TOL_FLOOR)`` (rad).
ORIENTATION_TOL_FLOOR = 1e-3


# ---------------------------------------------------------------- quaternion algebra (scalar)
def quat_mul(a, b):
    """Hamilton product ``a (x) b`` of two (w, x, y, z) sequences -> tuple of 4 floats."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(q):
    """Conjugate (the inverse of a unit quaternion) -> tuple of 4 floats."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_log(q):
    """``log`` of a unit quaternion, shortest arc: the 3-vector ``v`` with ``q = +-exp(v)``,
    ``|v| <= pi/2`` (half the rotation angle times the axis) -> tuple of 3 floats."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-12:
        # log ~ v (1 + n^2/(3 w^2)) for small n: the first-order term suffices to round-off here
        return (x, y, z)
    k = math.atan2(n, w) / n
    return (k * x, k * y, k * z)


def quat_exp(v):
    """``exp`` of a 3-vector (half-angle times axis) -> unit quaternion, tuple (w, x, y, z)."""
    x, y, z = v
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-8:
        k = 1.0 - n * n / 6.0
        return (1.0 - n * n / 2.0, k * x, k * y, k * z)
    k = math.sin(n) / n
    return (math.cos(n), k * x, k * y, k * z)


def quat_error(g, q):
    """``e = 2 log(g (x) q_bar)``: the rotation vector (rad, world frame) taking q to g, the
    shortest way (angle in [0, pi]) -> tuple of 3 floats."""
    lx, ly, lz = quat_log(quat_mul(g, quat_conj(q)))
    return (2.0 * lx, 2.0 * ly, 2.0 * lz)


def _jr_coeffs(e0: float, e1: float, e2: float):
    """``(c_inv, c2, c3)`` of the right Jacobian of SO(3) at the rotation vector e:
    ``J_r^-1(e) v = v + 1/2 e x v + c_inv e x (e x v)``,
    ``J_r(e) v = v - c2 e x v + c3 e x (e x v)`` (c2, c3: :func:`_jr_output_coeffs`; series below 1e-4 rad)."""
    th2 = e0 * e0 + e1 * e1 + e2 * e2
    c2, c3 = _jr_output_coeffs(th2)[:2]
    if th2 < 1e-8:
        return 1.0 / 12.0 + th2 / 720.0, c2, c3
    th = math.sqrt(th2)
    sn, cs = math.sin(th), math.cos(th)
    c_inv = 1.0 / th2 - (1.0 + cs) / (2.0 * th * sn) if sn > 1e-9 else 1.0 / th2
    return c_inv, c2, c3


def _jr_output_coeffs(th2: float):
    """``(c2, c3, c2'/theta, c3'/theta)`` at ``theta^2 = th2``: :func:`_jr_coeffs`' c2, c3 and their
    derivatives by theta over theta (:func:`.core.jr_output_coeffs`)."""
    out = np.empty(4)
    compiled.core.jr_output_coeffs(float(th2), out)
    return tuple(out.tolist())


def _cross_terms(e0, e1, e2, a, b, v0, v1, v2):
    """``v + a e x v + b e x (e x v)`` for 3-vectors given as scalars -> 3 floats."""
    c0, c1, c2 = e1 * v2 - e2 * v1, e2 * v0 - e0 * v2, e0 * v1 - e1 * v0
    d0, d1, d2 = e1 * c2 - e2 * c1, e2 * c0 - e0 * c2, e0 * c1 - e1 * c0
    return v0 + a * c0 + b * d0, v1 + a * c1 + b * d1, v2 + a * c2 + b * d2


def angle_between(a, b) -> float:
    """Rotation angle (rad, in [0, pi]) between two unit quaternions (q and -q are the same)."""
    d = abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
    return 2.0 * math.acos(min(d, 1.0))


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    i = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if i == 0:
        r = math.sqrt(1.0 + tr)
        q = [r / 2, (R[2, 1] - R[1, 2]) / (2 * r), (R[0, 2] - R[2, 0]) / (2 * r), (R[1, 0] - R[0, 1]) / (2 * r)]
    else:
        j, k = (i % 3) + 1, ((i + 1) % 3) + 1
        a, b, c = i - 1, j - 1, k - 1
        r = math.sqrt(1.0 + R[a, a] - R[b, b] - R[c, c])
        q = [0.0] * 4
        q[0] = (R[c, b] - R[b, c]) / (2 * r)
        q[i] = r / 2
        q[j] = (R[b, a] + R[a, b]) / (2 * r)
        q[k] = (R[c, a] + R[a, c]) / (2 * r)
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[0] < 0 else qa


def matrices_to_quats(R: np.ndarray) -> np.ndarray:
    """:func:`matrix_to_quat` over a stack, (n, 3, 3) -> (n, 4) (w, x, y, z), w >= 0."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    # 4 |q_i|^2 for each component; the largest gives the best-conditioned formula
    cand = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], 1)
    i = np.argmax(cand, axis=1)
    r = np.sqrt(np.maximum(cand[np.arange(len(R)), i], 1e-300))
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    rows = {0: (r * r, d21, d02, d10), 1: (d21, r * r, s01, s02), 2: (d02, s01, r * r, s12), 3: (d10, s02, s12, r * r)}
    Q = np.empty((len(R), 4))
    for k, comps in rows.items():
        m = i == k
        Q[m] = np.stack([c[m] for c in comps], 1) / (2.0 * r[m, None])
    Q /= np.linalg.norm(Q, axis=1)[:, None]
    Q[Q[:, 0] < 0] *= -1.0
    return Q


def continuous_hemisphere(Q: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive quaternions have a non-negative dot product (q and -q are
    the same rotation; a demonstration may switch between them): (n, 4) -> a new (n, 4)."""
    Q = np.array(Q, dtype=float)
    for k in range(1, Q.shape[0]):
        if float(Q[k] @ Q[k - 1]) < 0.0:
            Q[k] = -Q[k]
    return Q


# ---------------------------------------------------------------- learning
@dataclass(frozen=True, eq=False)
class OrientationModel:
    """What a DMP learned about orientation from one demonstration.

    Attributes
    ----------
    q_demo : array, shape (n, 4)
        Demonstrated unit quaternions (w, x, y, z), hemisphere-continuous.
    weights : array, shape (n_kernels, 3)
        Forcing weights (the kernels are the position forcing term's: same phase, same centres).
    q0_demo, goal_demo : array, shape (4,)
    e0_demo : array, shape (3,)
        ``2 log(g_d (x) q0_d_bar)`` (rad), the chart's start (|e0| > pi for a turn of more than pi).
    """

    q_demo: np.ndarray
    weights: np.ndarray
    q0_demo: np.ndarray
    goal_demo: np.ndarray
    e0_demo: np.ndarray


def angular_velocity(t: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """World-frame angular velocity (rad/s) along a sampled quaternion path, (n,) and (n, 4) ->
    (n, 3): central differences ``2 log(q_{k+1} (x) q_{k-1}_bar) / (t_{k+1} - t_{k-1})``, one-sided
    at the ends (second order inside, first at the ends). For checks and figures."""
    n = Q.shape[0]
    W = np.empty((n, 3))
    for k in range(n):
        a, b = max(k - 1, 0), min(k + 1, n - 1)
        W[k] = quat_error(Q[b], Q[a])
        W[k] /= t[b] - t[a]
    return W


def chart_path(Q: np.ndarray, g) -> np.ndarray:
    """``z_k = -2 log(g (x) q_k_bar)`` along a path (n, 4) -> (n, 3), continuous: walking back from
    the goal, each sample takes the representative (``z`` or ``z (1 - 2 pi / |z|)``, the same
    rotation) nearest its successor, so a turn of more than pi is not folded back."""
    Z = np.array([[-c for c in quat_error(g, q)] for q in Q])
    for k in range(len(Z) - 2, -1, -1):
        n = float(np.linalg.norm(Z[k]))
        if n > 1e-9:
            alt = Z[k] * (1.0 - 2.0 * math.pi / n)
            if np.linalg.norm(alt - Z[k + 1]) < np.linalg.norm(Z[k] - Z[k + 1]):
                Z[k] = alt
    return Z


def fit_orientation(t, Q, s, tau, K, D, centres, widths, regression, ridge, delta) -> OrientationModel:
    """Learn the orientation forcing term from a demonstration (the analogue of (7)'s fit).

    Parameters
    ----------
    t : array, shape (n,)
        Times from 0 (s).
    Q : array, shape (n, 4)
        Unit quaternions (w, x, y, z), already checked and hemisphere-continuous.
    s, tau : array, shape (n,)
        Phase and tau along the demonstration (from the position fit: one clock).
    K, D, centres, widths, regression, ridge, delta
        As for the position system.

    Notes
    -----
    ``f_target = (tau zeta' + K z + D zeta) / K + e0 s`` with ``z = -2 log(g (x) q_bar)`` along the
    demonstration (:func:`chart_path`), ``zeta = tau dz/dt``: (7)'s fit with ``x - g`` replaced by z.
    """
    g, q0 = Q[-1], Q[0]
    Z = chart_path(Q, g)
    zeta = tau[:, None] * np.gradient(Z, t, axis=0, edge_order=2)
    zetad = np.gradient(zeta, t, axis=0, edge_order=2)
    e0 = -Z[0]
    f_target = (tau[:, None] * zetad + K * Z + D * zeta) / K + e0 * s[:, None]
    fit = s > delta
    W = fit_weights(s[fit], f_target[fit], centres, widths, regression, ridge)
    arrays = [np.array(a, dtype=float) for a in (Q, W, q0, g, e0)]
    for a in arrays:
        a.setflags(write=False)
    return OrientationModel(*arrays)


# ---------------------------------------------------------------- outputs
class OrientationReference:
    """Orientation reference handed to a tracking controller, rows of one (10,) ``block``.

    Attributes
    ----------
    q : array, shape (4,)
        Unit quaternion (w, x, y, z).
    w : array, shape (3,)
        Angular velocity (rad/s, world frame).
    wd : array, shape (3,)
        Angular acceleration (rad/s^2, world frame), with the tau-dot term.
    """

    __slots__ = ("block", "q", "w", "wd")

    def __init__(self, block: np.ndarray | None = None):
        b = np.zeros(10) if block is None else block
        b[0] = 1.0 if block is None else b[0]
        self.block = b
        self.q, self.w, self.wd = b[0:4], b[4:7], b[7:10]

    def __getstate__(self):
        return {"block": self.block}

    def __setstate__(self, state):
        self.__init__(state["block"])

    def __repr__(self):
        return f"OrientationReference(q={self.q.tolist()}, w={self.w.tolist()}, wd={self.wd.tolist()})"


# ---------------------------------------------------------------- the running system
class QuaternionSystem:
    """The orientation transformation system of one run, driven by a :class:`~.clock.Clock`.

    Parameters
    ----------
    dmp : Dmp
        A DMP with an orientation part (``dmp.orientation``).
    clock : Clock
        The run's temporal core (shared with the position system): its model and data hold this
        system's constants and state too.
    shared : PositionSystem
        The run's position system, whose kernels this system shares (same phase, same centres):
        its kernel values are reused when they are current, saving one evaluation per step.
    q0, goal : array, shape (4,), optional
        Start and goal orientation (default: the demonstration's), unit quaternions (w, x, y, z).

    Attributes (read them)
    ----------
    q : tuple of 4 float
        Current orientation; ``zeta`` (3 floats): tau-scaled velocity in the goal's chart (rad).
    goal : tuple of 4 float
    out : OrientationReference
        q, omega (rad/s), omega' (rad/s^2) at the end of the last step (written in place; its block
        is the execution's data).
    """

    def __init__(self, dmp, clock, shared, q0=None, goal=None):
        om = dmp.orientation
        cfg = dmp.config
        self.clock = clock
        self.shared = shared
        self._mu = cfg.mu
        self._spatial = cfg.spatial == "rotodilation"
        self._WT = np.ascontiguousarray(om.weights.T)  # (3, n_k), demonstration frame
        e0d = om.e0_demo.tolist()
        self._e0_demo = e0d
        self._demo_unit = unit3(e0d) if math.hypot(*e0d) > 1e-9 else None
        self.q0 = _unit("q0", om.q0_demo if q0 is None else q0)
        self._started = False
        self._bind()
        self.out.block[:4] = self.q0
        self.set_goal(om.goal_demo if goal is None else goal)
        self._started = True
        self.reference()

    def _bind(self):
        data = self.clock.data
        self.out = OrientationReference(np.asarray(data.oblock))
        self._B = np.asarray(data.oB)
        self._zv = np.asarray(data.oz)
        self._zetav = np.asarray(data.zeta)

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in ("out", "_B", "_zv", "_zetav"):
            state.pop(k, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    # -------------------------------------------------------------- the state, read from data
    zeta = property(lambda self: tuple(self._zetav.tolist()), doc="tau-scaled chart velocity (3 floats, rad).")
    _z = property(lambda self: tuple(self._zv.tolist()), doc="The chart coordinate z = -e (3 floats, rad).")
    _Fa = property(lambda self: tuple(np.asarray(self.clock.data.oFa).tolist()))
    goal = property(lambda self: tuple(np.asarray(self.clock.data.ogoal).tolist()), doc="Goal (w, x, y, z).")

    @property
    def _Fa_valid(self) -> bool:
        return bool(self.clock.data.oFa_valid)

    @_Fa_valid.setter
    def _Fa_valid(self, value: bool) -> None:
        self.clock.data.oFa_valid = bool(value)

    # -------------------------------------------------------------- goal
    def set_goal(self, goal) -> None:
        """A new goal orientation (4,), unit quaternion (either sign). q and omega are kept (no
        jump): z is re-read the shortest way, zeta = J_r^-1(e) tau omega; e0, S_o and the forcing
        input follow the new goal."""
        g = _unit("goal", goal)
        data = self.clock.data
        if self._started:
            cur = self.goal
            if g == cur or g == (-cur[0], -cur[1], -cur[2], -cur[3]):
                return  # the same goal handed again (e.g. every tick): nothing to recompute
        q = self.q
        z = tuple(-c for c in quat_error(g, q))
        # the sign of g that gives back q itself (not -q): exp(z/2) (x) g = +q
        qz = quat_mul(quat_exp((0.5 * z[0], 0.5 * z[1], 0.5 * z[2])), g)
        if qz[0] * q[0] + qz[1] * q[1] + qz[2] * q[2] + qz[3] * q[3] < 0.0:
            g = (-g[0], -g[1], -g[2], -g[3])
        if self._started:  # a change mid-run: carry omega over
            tw = self._tau_omega()
            c_inv = _jr_coeffs(*z)[0]
            # J_r^-1(-z) v = v - z x v / 2 + c z x (z x v)
            self._zetav[:] = _cross_terms(z[0], z[1], z[2], -0.5, c_inv, tw[0], tw[1], tw[2])
        np.asarray(data.ogoal)[:] = g
        self._zv[:] = z
        e0 = quat_error(g, self.q0)
        np.asarray(data.e0)[:] = e0
        n0 = math.sqrt(e0[0] * e0[0] + e0[1] * e0[1] + e0[2] * e0[2])
        tol = max(self._mu * min(n0, math.pi), ORIENTATION_TOL_FLOOR)
        data.otol2 = tol * tol
        vals = None
        if self._spatial and self._demo_unit is not None and n0 > 1e-9:
            vals = rotodilation3_values(self._e0_demo, list(e0), self._demo_unit)
        S = np.eye(3) if vals is None else np.array(vals).reshape(3, 3)
        np.dot(S, self._WT, out=self._B[:3])
        data.oFa_valid = False

    def _tau_omega(self):
        """``tau omega = J_r(e) zeta`` (3 floats)."""
        z = self._z
        c2, c3 = _jr_output_coeffs(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])[:2]
        return _cross_terms(*z, c2, c3, *self.zeta)

    # -------------------------------------------------------------- the step
    def advance(self) -> bool:
        """Walk the clock's sub-step grid of this step (after :meth:`.PositionSystem.advance`, whose
        discretisation it shares); write ``q``, ``omega``, ``omega'`` into :attr:`out`; return whether
        the angle to the goal is below the tolerance now (:func:`.core.orientation_advance`)::

            [z'; zeta'] = [P | G] [z; zeta; F_a; F_b]
        """
        c = self.clock
        return bool(c.core.orientation_advance(c.model, c.data))

    def reference(self) -> OrientationReference:
        """The reference at the current time without advancing (tau held), into :attr:`out`."""
        c = self.clock
        c.core.orientation_reference(c.model, c.data)
        return self.out

    @property
    def q(self) -> tuple:
        """Current orientation (w, x, y, z), 4 floats (the last one written to :attr:`out`)."""
        return tuple(self.out.block[:4].tolist())


def _unit(name, q) -> tuple:
    """A (4,) quaternion within :data:`UNIT_NORM_TOL` of unit norm, normalised -> tuple."""
    a = np.asarray(q, dtype=float)
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite quaternion (w, x, y, z) of shape (4,), got {q!r}")
    n = float(np.linalg.norm(a))
    if abs(n - 1.0) > UNIT_NORM_TOL:
        raise ValueError(f"{name} must be a unit quaternion (|q| within {UNIT_NORM_TOL} of 1), got |q| = {n!r}")
    return tuple((a / n).tolist())
