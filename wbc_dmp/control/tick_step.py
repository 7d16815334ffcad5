"""The controller's per-tick arithmetic around Pinocchio and ProxQP, written once.

Single source, in Cython's pure-Python mode: compiled when Cython and a C compiler were there at install
time, run as this plain Python otherwise (and under ``WBC_DMP_PURE_PYTHON=1``); the controller obtains it
with ``wbc_dmp._compiled.load``. Pinocchio and ProxQP are called by the controller, never from here.

Model / data, as Pinocchio does: the constants in a *model* (:class:`BoundsModel`, :class:`PidModel`,
:class:`ControllerModel`), the per-tick state in a *data* object of named float64 buffers
(:class:`BoundsData`, :class:`PidData`, :class:`ControllerData`), and each step a function of
``(model, data, inputs)``:

* :func:`joint_bounds` -- joint position / velocity / viability limits -> acceleration bounds for one
  control period, crossings resolved towards braking (the formulas of :mod:`wbc_dmp.control.limits`);
* :func:`pid_law` -- the Cartesian PID ``a* = ẍ_r + K_d (ẋ_r − ẋ) + K_p (x_r − x) + K_i I``,
  ``I ← clamp(I + dt (x_r − x), ±I_max)`` (:mod:`wbc_dmp.control.pid`);
* :func:`state` -- the measured state into the data and the bounds; :func:`task` -- the tool twist,
  the orientation task ``ω̇* = ω̇_r + k_d (ω_r − ω) + k_p log(R_r Rᵀ) + k_i ∫log(R_r Rᵀ)`` with Pinocchio's
  ``log3``, the position PID and the stacked residual; :func:`qp_data` -- ``H``, ``g`` and the torque rows;
  :func:`task_qp` both (:mod:`wbc_dmp.control.tasks`, :mod:`wbc_dmp.control.problem`);
* :func:`brake`, :func:`decode` -- the braking acceleration and ``τ = M q̈ + h`` of the fallback ladder
  (:mod:`wbc_dmp.control.ladder`); :func:`orientation_target` -- a quaternion reference into ``R_r``.

The controller's own buffers are C-contiguous; Pinocchio's (``data.M``, ``data.nle``, the tool placement)
and ProxQP's results are bound once and read through their strides. Per-tick inputs (``q``, ``v``, ``J``,
``J̇q̇``, the reference) may be strided float64; anything else is converted by the caller.
"""

from __future__ import annotations

import math

import cython  # type: ignore[import-untyped]
import numpy as np
from cython.cimports.libc.math import acos, atan2, isfinite, sin, sqrt  # type: ignore[import-untyped]

#: A reference farther than this from the measured state, ``|x_r − x|`` (m), ``|ẋ_r − ẋ|`` (m/s) and
#: ``|ẍ_r|`` (m/s²) per axis, is a fault, treated like a non-finite one (NaN out; the controller brakes).
#: No arm follows it, and beyond ~1e6 the QP spends its whole iteration budget (ms per tick).
REF_BOUND = (10.0, 100.0, 1000.0)
_B_X = cython.declare(cython.double, REF_BOUND[0])
_B_XD = cython.declare(cython.double, REF_BOUND[1])
_B_XDD = cython.declare(cython.double, REF_BOUND[2])
_NAN = cython.declare(cython.double, math.nan)
_EPS = cython.declare(cython.double, 2.220446049250313e-16)
#: Pinocchio's TaylorSeriesExpansion<double>::precision<2>(): where log3 switches branches
_PREC = cython.declare(cython.double, 2.220446049250313e-16 ** (1.0 / 3.0))

#: tick codes (the values of :class:`wbc_dmp.control.ladder.TickStatus`)
_BRAKE = cython.declare(cython.int, 3)
_HOLD = cython.declare(cython.int, 4)


# ------------------------------------------------------------------------------------ joint bounds
@cython.cclass
class BoundsModel:
    """Joint limits (float64, shape (n,)): ``q_min``, ``q_max`` (rad), ``v_max`` (rad/s), ``b`` the
    braking acceleration achievable in every state (rad/s²). Validated by the caller."""

    n = cython.declare(cython.Py_ssize_t, visibility="readonly")
    q_min = cython.declare(cython.double[::1], visibility="readonly")
    q_max = cython.declare(cython.double[::1], visibility="readonly")
    v_max = cython.declare(cython.double[::1], visibility="readonly")
    b = cython.declare(cython.double[::1], visibility="readonly")

    def __init__(self, q_min, q_max, v_max, brake_accel) -> None:
        self.q_min = np.array(q_min, dtype=np.float64)
        self.q_max = np.array(q_max, dtype=np.float64)
        self.v_max = np.array(v_max, dtype=np.float64)
        self.b = np.array(brake_accel, dtype=np.float64)
        self.n = self.q_min.shape[0]


@cython.cclass
class BoundsData:
    """The bounds of the last call, ``lo``, ``hi`` (rad/s², shape (n,)), and ``crossings``: calls on
    which ``lo > hi`` had to be resolved."""

    lo = cython.declare(cython.double[::1], visibility="readonly")
    hi = cython.declare(cython.double[::1], visibility="readonly")
    crossings = cython.declare(cython.Py_ssize_t, visibility="public")

    def __init__(self, n: cython.Py_ssize_t) -> None:
        self.lo = np.zeros(n)
        self.hi = np.zeros(n)
        self.crossings = 0


@cython.cfunc
@cython.exceptval(check=False)
def _upper(
    q: cython.double, v: cython.double, q_max: cython.double, v_max: cython.double, b: cython.double, dt: cython.double
) -> cython.double:
    """The upper acceleration bound of one joint before resolution: min of the velocity bound
    ``(v_max − v)/dt``, the one-step position bound ``2 (q_max − q − dt v)/dt²`` and the viability
    bound ``(sqrt(Δ) − v − b dt/2)/dt``, ``Δ = 2b (q_max − q) − b dt v + b² dt²/4``; at least ``−b``."""
    a_vel = (v_max - v) / dt
    a_pos = 2.0 * (q_max - q - dt * v) / (dt * dt)
    disc = 2.0 * b * (q_max - q) - b * dt * v + 0.25 * (b * dt) * (b * dt)
    a_via = (sqrt(max(disc, 0.0)) - v - 0.5 * b * dt) / dt
    return max(min(min(a_vel, a_pos), a_via), -b)


@cython.ccall
def joint_bounds(
    m: BoundsModel, d: BoundsData, q: cython.double[:], v: cython.double[:], dt: cython.double
) -> cython.bint:
    """Acceleration bounds ``lo ≤ q̈ ≤ hi`` for one control period ``dt`` (s) at the finite state
    ``(q, v)`` (rad, rad/s, shape (n,)), into ``d.lo``, ``d.hi``. The lower bound is the mirror image
    of the upper one (``q → −q, v → −v, q_max → −q_min``). Where ``lo > hi`` both become the bound that
    decelerates the motion (``hi`` if ``v > 0``, ``lo`` if ``v < 0``, their midpoint at rest).
    Returns whether that happened (and then counts it in ``d.crossings``)."""
    if q.shape[0] != m.n or v.shape[0] != m.n:
        raise ValueError(f"q, v must have shape ({m.n},), got ({q.shape[0]},), ({v.shape[0]},)")
    crossed: cython.bint = False
    i: cython.Py_ssize_t
    for i in range(m.n):
        qi: cython.double = float(q[i])  # (as Python: floats, which overflow to inf without a warning)
        vi: cython.double = float(v[i])
        hi = _upper(qi, vi, m.q_max[i], m.v_max[i], m.b[i], dt)
        lo = -_upper(-qi, -vi, -m.q_min[i], m.v_max[i], m.b[i], dt)
        if lo > hi:
            crossed = True
            if vi > 0.0:
                lo = hi
            elif vi < 0.0:
                hi = lo
            else:
                lo = hi = 0.5 * (lo + hi)
        d.lo[i] = lo
        d.hi[i] = hi
    if crossed:
        d.crossings += 1
    return crossed


# ------------------------------------------------------------------------------------ Cartesian PID
@cython.cclass
class PidModel:
    """Gains per world axis (shape (3,)): ``kp`` (1/s²), ``kd`` (1/s), ``ki`` (1/s³) and the clamp of
    the integral ``limit`` (m·s)."""

    kp = cython.declare(cython.double[::1], visibility="readonly")
    kd = cython.declare(cython.double[::1], visibility="readonly")
    ki = cython.declare(cython.double[::1], visibility="readonly")
    limit = cython.declare(cython.double[::1], visibility="readonly")

    def __init__(self, kp, kd, ki, limit) -> None:
        self.kp = np.array(kp, dtype=np.float64)
        self.kd = np.array(kd, dtype=np.float64)
        self.ki = np.array(ki, dtype=np.float64)
        self.limit = np.array(limit, dtype=np.float64)


@cython.cclass
class PidData:
    """The PID's state: ``measured`` = ``[x; ẋ; 0]`` (9,), the tool state the law reads (m, m/s);
    ``e`` (3,) the last position error ``x_r − x`` (m); ``I`` (3,) the clamped integral (m·s)."""

    measured = cython.declare(cython.double[::1], visibility="readonly")
    e = cython.declare(cython.double[::1], visibility="readonly")
    I = cython.declare(cython.double[::1], visibility="readonly")  # noqa: E741

    def __init__(self) -> None:
        self.measured = np.zeros(9)
        self.e = np.zeros(3)
        self.I = np.zeros(3)


@cython.ccall
def pid_law(m: PidModel, d: PidData, ref: cython.double[:], dt: cython.double, out: cython.double[:]) -> cython.bint:
    """One tick of the law for ``ref = [x_r; ẋ_r; ẍ_r]`` (9,) against ``d.measured``: ``a*`` (m/s²)
    into ``out`` (3,). A reference that is not finite or beyond :data:`REF_BOUND` gives NaN and leaves
    the integral untouched (returns False)."""
    if ref.shape[0] != 9 or out.shape[0] != 3:
        raise ValueError(f"ref must have shape (9,) and out (3,), got ({ref.shape[0]},), ({out.shape[0]},)")
    ok: cython.bint = True
    k: cython.Py_ssize_t
    for k in range(3):
        ex = ref[k] - d.measured[k]
        d.e[k] = ex
        ok &= abs(ex) <= _B_X  # (False for NaN)
        ok &= abs(ref[3 + k] - d.measured[3 + k]) <= _B_XD
        ok &= abs(ref[6 + k]) <= _B_XDD
    if not ok:
        for k in range(3):
            out[k] = _NAN
        return False
    for k in range(3):
        I = min(max(d.I[k] + dt * d.e[k], -m.limit[k]), m.limit[k])
        d.I[k] = I
        out[k] = ref[6 + k] + m.kd[k] * (ref[3 + k] - d.measured[3 + k]) + m.kp[k] * d.e[k] + m.ki[k] * I
    return True


# ------------------------------------------------------------------------------------ the controller
@cython.cclass
class ControllerModel:
    """The controller's constants: the joint limits (``bounds``), the position and orientation PIDs
    (``pid``, ``orientation``), the effort limit ``tau_max`` (n,) (N·m, margined), ``sw`` (6,) the square
    roots of the task weights normalised by the position weight (``[1, 1, 1, √w_o, √w_o, √w_o]``),
    ``sq_wq = √(w_q / w_p)``, the posture PD ``posture_kp``, ``posture_kd`` (1/s², 1/s), and whether the
    orientation task is on (``use_orientation``: weight > 0)."""

    n = cython.declare(cython.Py_ssize_t, visibility="readonly")
    bounds = cython.declare(BoundsModel, visibility="readonly")
    pid = cython.declare(PidModel, visibility="readonly")
    orientation = cython.declare(PidModel, visibility="readonly")
    tau_max = cython.declare(cython.double[::1], visibility="readonly")
    sw = cython.declare(cython.double[::1], visibility="readonly")
    sq_wq = cython.declare(cython.double, visibility="readonly")
    posture_kp = cython.declare(cython.double, visibility="readonly")
    posture_kd = cython.declare(cython.double, visibility="readonly")
    use_orientation = cython.declare(cython.bint, visibility="readonly")
    hold_only = cython.declare(cython.bint, visibility="readonly")

    def __init__(self, bounds, pid, orientation, tau_max, sw, sq_wq, posture_kp, posture_kd, use_orientation) -> None:
        self.n = bounds.n
        self.bounds = bounds
        self.pid = pid
        self.orientation = orientation
        self.tau_max = np.array(tau_max, dtype=np.float64)
        self.sw = np.array(sw, dtype=np.float64)
        self.sq_wq = sq_wq
        self.posture_kp = posture_kp
        self.posture_kd = posture_kd
        self.use_orientation = use_orientation
        # no integral gain: the hold law needs no integral state
        self.hold_only = not np.any(np.asarray(orientation.ki))


@cython.cclass
class ControllerData:
    """The controller's per-tick state (float64 buffers; shapes with ``n`` joints).

    Own buffers: ``q``, ``v`` (n,) the measured state; ``twist`` (6,) the tool ``[linear; angular]``
    velocity; ``a_task`` (6,) ``[a*; ω̇*]``; ``r`` (6 + n,) the stacked residual
    ``[W½ (J̇q̇ − a_task); −w_q½ q̈_post]``; ``A`` (6, n) ``W½ J``; ``H`` (n, n), ``g``, ``l``, ``u`` (n,)
    the QP data; ``qdd`` (n,) the braking acceleration; ``q_post`` (n,) the posture reference; ``R_ref``, ``R_err`` (3, 3); ``ori_ref`` (10,)
    ``[q_r; ω_r; ω̇_r]``; ``I_o`` (3,) the orientation integral (rad·s); ``tracking`` (ω_r, ω̇_r set).
    Bound once (external, read through their strides): ``M`` (n, n), ``nle`` (n,) of Pinocchio's data,
    ``tool_p`` (3,), ``tool_R`` (3, 3) the tool placement, ``x_main``, ``x_relaxed`` (n,) the solutions.
    """

    bounds = cython.declare(BoundsData, visibility="readonly")
    pid = cython.declare(PidData, visibility="readonly")
    q = cython.declare(cython.double[::1], visibility="readonly")
    v = cython.declare(cython.double[::1], visibility="readonly")
    twist = cython.declare(cython.double[::1], visibility="readonly")
    a_task = cython.declare(cython.double[::1], visibility="readonly")
    r = cython.declare(cython.double[::1], visibility="readonly")
    A = cython.declare(cython.double[:, ::1], visibility="readonly")
    H = cython.declare(cython.double[:, ::1], visibility="readonly")
    g = cython.declare(cython.double[::1], visibility="readonly")
    l = cython.declare(cython.double[::1], visibility="readonly")  # noqa: E741
    u = cython.declare(cython.double[::1], visibility="readonly")
    qdd = cython.declare(cython.double[::1], visibility="readonly")
    q_post = cython.declare(cython.double[::1], visibility="readonly")
    R_ref = cython.declare(cython.double[:, ::1], visibility="readonly")
    R_err = cython.declare(cython.double[:, ::1], visibility="readonly")
    ori_ref = cython.declare(cython.double[::1], visibility="readonly")
    I_o = cython.declare(cython.double[::1], visibility="readonly")
    tracking = cython.declare(cython.bint, visibility="public")
    M = cython.declare(cython.double[:, :], visibility="readonly")
    nle = cython.declare(cython.double[:], visibility="readonly")
    tool_p = cython.declare(cython.double[:], visibility="readonly")
    tool_R = cython.declare(cython.double[:, :], visibility="readonly")
    x_main = cython.declare(cython.double[:], visibility="readonly")
    x_relaxed = cython.declare(cython.double[:], visibility="readonly")
    # the last reference and torque arrays seen and their buffers (a caller reusing one array converts it once)
    _ref_obj: object
    _ref: cython.double[:]
    _tau_obj: object
    _tau: cython.double[:]

    def __init__(
        self, n: cython.Py_ssize_t, bounds: BoundsData, pid: PidData, M, nle, tool_p, tool_R, x_main, x_relaxed
    ) -> None:
        self.bounds = bounds
        self.pid = pid
        self.q = np.zeros(n)
        self.v = np.zeros(n)
        self.twist = np.zeros(6)
        self.a_task = np.zeros(6)
        self.r = np.zeros(6 + n)
        self.A = np.zeros((6, n))
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.l = np.zeros(n)
        self.u = np.zeros(n)
        self.qdd = np.zeros(n)
        self.q_post = np.zeros(n)
        self.R_ref = np.eye(3)
        self.R_err = np.zeros((3, 3))
        self.ori_ref = np.zeros(10)
        self.I_o = np.zeros(3)
        self.tracking = False
        self.M = M
        self.nle = nle
        self.tool_p = tool_p
        self.tool_R = tool_R
        self.x_main = x_main
        self.x_relaxed = x_relaxed
        self._ref_obj = None
        self._tau_obj = None


@cython.ccall
def state(
    m: ControllerModel, d: ControllerData, q: cython.double[:], v: cython.double[:], dt: cython.double
) -> cython.int:
    """The measured state ``q``, ``v`` (rad, rad/s, shape (n,)) into ``d.q``, ``d.v``, and the joint
    bounds for the period ``dt``. Returns 4 (HOLD: not finite, nothing else done), 1 (bounds crossed and
    resolved) or 0."""
    n: cython.Py_ssize_t = m.n
    if q.shape[0] != n or v.shape[0] != n:
        raise ValueError(f"q and v must have shape ({n},), got ({q.shape[0]},) and ({v.shape[0]},)")
    finite: cython.bint = True
    i: cython.Py_ssize_t
    for i in range(n):
        d.q[i] = q[i]
        d.v[i] = v[i]
        finite &= isfinite(d.q[i]) and isfinite(d.v[i])
    if not finite:
        return _HOLD
    return 1 if joint_bounds(m.bounds, d.bounds, d.q, d.v, dt) else 0


@cython.ccall
def log3(R: cython.double[:, :], e: cython.double[::1]) -> cython.double:
    """Pinocchio's ``log3`` (``src/spatial/log.hxx``, ``log3_impl``), the same operations on both of its
    branches: ``e`` (3,) with ``exp3(e) = R`` for a rotation ``R`` (3, 3) renormalised first (columns 0, 1
    normalised, 2 = 0 × 1, 0 = 1 × 2); returns the angle (rad)."""
    c0x, c0y, c0z = R[0, 0], R[1, 0], R[2, 0]
    c1x, c1y, c1z = R[0, 1], R[1, 1], R[2, 1]
    n0 = sqrt(c0x * c0x + c0y * c0y + c0z * c0z)
    n1 = sqrt(c1x * c1x + c1y * c1y + c1z * c1z)
    c0x, c0y, c0z = c0x / n0, c0y / n0, c0z / n0
    c1x, c1y, c1z = c1x / n1, c1y / n1, c1z / n1
    c2x = c0y * c1z - c0z * c1y
    c2y = c0z * c1x - c0x * c1z
    c2z = c0x * c1y - c0y * c1x
    c0x = c1y * c2z - c1z * c2y
    c0y = c1z * c2x - c1x * c2z
    c0z = c1x * c2y - c1y * c2x
    # Rn(i, j) = column j, row i
    tr = c0x + c1y + c2z
    cos_value = (tr - 1.0) / 2.0
    if cos_value >= -1.0 + _PREC:  # nominal branch
        acos_expansion = sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
        theta = acos(cos_value) if tr <= 3.0 - _PREC else acos_expansion
        ax = 0.5 * (c1z - c2y)
        ay = 0.5 * (c2x - c0z)
        az = 0.5 * (c0y - c1x)
        n2 = ax * ax + ay * ay + az * az
        t = theta / sin(theta) if theta >= _PREC else 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
        e[0] = t * ax
        e[1] = t * ay
        e[2] = t * az
        return theta
    # near a half turn: the axis from the largest diagonal entry (compute_theta_axis)
    diag0, diag1, diag2 = c0x, c1y, c2z
    v0 = 2.0 * diag0 - tr + 1.0
    v1 = 2.0 * diag1 - tr + 1.0
    v2 = 2.0 * diag2 - tr + 1.0
    i0: cython.int = (0 if v0 >= v2 else 2) if v0 >= v1 else (1 if v1 >= v2 else 2)
    val = v0 if i0 == 0 else (v1 if i0 == 1 else v2)
    Rn = cython.declare(cython.double[9])  # row-major Rn(i, j) = Rn[3 i + j]
    Rn[0], Rn[1], Rn[2] = c0x, c1x, c2x
    Rn[3], Rn[4], Rn[5] = c0y, c1y, c2y
    Rn[6], Rn[7], Rn[8] = c0z, c1z, c2z
    i1: cython.int = (i0 + 1) % 3
    i2: cython.int = (i0 + 2) % 3
    s = sqrt(val + _EPS + _EPS * _EPS) * (1.0 if Rn[3 * i2 + i1] >= Rn[3 * i1 + i2] else -1.0)
    axis = cython.declare(cython.double[3])
    axis[i0] = s / 2.0
    axis[i1] = 1.0 / (2.0 * s) * (Rn[3 * i1 + i0] + Rn[3 * i0 + i1])
    axis[i2] = 1.0 / (2.0 * s) * (Rn[3 * i2 + i0] + Rn[3 * i0 + i2])
    w = 1.0 / (2.0 * s) * (Rn[3 * i2 + i1] - Rn[3 * i1 + i2])
    norm = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2])
    theta = 2.0 * atan2(norm, w)
    k: cython.Py_ssize_t
    for k in range(3):
        e[k] = theta * (axis[k] / norm)
    return theta


@cython.cfunc
def _orientation_task(
    m: ControllerModel, d: ControllerData, J: cython.double[:, :], R: cython.double[:, :], dt: cython.double
) -> cython.void:
    """The tool twist ``J v`` into ``d.twist``, ``R_err = R_r Rᵀ``, ``e = log(R_err)`` and the orientation
    PID into ``d.a_task[3:]`` (world frame): ``ω̇* = ω̇_r + k_d (ω_r − ω) + k_p e + k_i I``,
    ``I ← clamp(I + dt e, ±I_max)``; holding a fixed ``R_r`` without integral gain, ``k_p e − k_d ω``."""
    n: cython.Py_ssize_t = m.n
    i: cython.Py_ssize_t
    j: cython.Py_ssize_t
    k: cython.Py_ssize_t
    for i in range(6):
        acc: cython.double = 0.0
        for j in range(n):
            acc += J[i, j] * d.v[j]
        d.twist[i] = acc
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += d.R_ref[i, k] * R[j, k]
            d.R_err[i, j] = acc
    e = cython.declare(cython.double[3])
    ev: cython.double[::1] = e  # (a view of the stack array, for log3)
    log3(d.R_err, ev)
    o: PidModel = m.orientation
    if m.hold_only and not d.tracking:
        for k in range(3):
            d.a_task[3 + k] = e[k] * o.kp[k] - d.twist[3 + k] * o.kd[k]
        return
    for k in range(3):
        a = e[k] * o.kp[k] + (d.ori_ref[4 + k] - d.twist[3 + k]) * o.kd[k] + d.ori_ref[7 + k]
        if not m.hold_only:
            I = min(max(d.I_o[k] + e[k] * dt, -o.limit[k]), o.limit[k])
            d.I_o[k] = I
            a = a + I * o.ki[k]
        d.a_task[3 + k] = a


@cython.ccall
def task(
    m: ControllerModel, d: ControllerData, J: cython.double[:, :], jdv: cython.double[:], ref, dt: cython.double
) -> cython.int:
    """The task accelerations and the stacked residual for this tick: the orientation task (when on),
    the measured tool state ``[p; J_p v]`` and the position PID on ``ref = [x_r; ẋ_r; ẍ_r]`` (9,), then
    ``r[:6] = W½ (J̇q̇ − a_task)``. ``J`` (6, n) is the tool Jacobian (LOCAL_WORLD_ALIGNED), ``jdv`` (6,)
    ``J̇q̇``. Returns 3 (BRAKE: a reference out of bounds or a residual not finite) or 0."""
    n: cython.Py_ssize_t = m.n
    if J.shape[0] != 6 or J.shape[1] != n or jdv.shape[0] != 6:
        raise ValueError(f"J must have shape (6, {n}) and jdv (6,)")
    if ref is not d._ref_obj:
        d._ref = ref
        d._ref_obj = ref
    if m.use_orientation:
        _orientation_task(m, d, J, d.tool_R, dt)
    meas: cython.double[::1] = d.pid.measured
    i: cython.Py_ssize_t
    j: cython.Py_ssize_t
    for i in range(3):
        meas[i] = d.tool_p[i]
        if m.use_orientation:
            meas[3 + i] = d.twist[i]
        else:
            acc: cython.double = 0.0
            for j in range(n):
                acc += J[i, j] * d.v[j]
            meas[3 + i] = acc
    pid_law(m.pid, d.pid, d._ref, dt, d.a_task[:3])
    finite: cython.bint = True
    for i in range(6):
        d.r[i] = (jdv[i] - d.a_task[i]) * m.sw[i]
        finite &= isfinite(d.r[i])
    return 0 if finite else _BRAKE


@cython.ccall
def qp_data(m: ControllerModel, d: ControllerData, J: cython.double[:, :]) -> cython.void:
    """The QP data from the residual: with ``A = [W½ J; w_q½ I]`` and the posture residual
    ``r_post = w_q½ (k_p (q − q_post) + k_d v)``, ``H = AᵀA``, ``g = Aᵀ r``; the torque rows
    ``l, u = ∓τ_max − h``."""
    n: cython.Py_ssize_t = m.n
    if J.shape[0] != 6 or J.shape[1] != n:
        raise ValueError(f"J must have shape (6, {n})")
    wq: cython.double = m.sq_wq * m.sq_wq
    i: cython.Py_ssize_t
    a: cython.Py_ssize_t
    b: cython.Py_ssize_t
    for i in range(n):
        d.r[6 + i] = m.sq_wq * (m.posture_kp * (d.q[i] - d.q_post[i]) + m.posture_kd * d.v[i])
    for i in range(6):
        for a in range(n):
            d.A[i, a] = J[i, a] * m.sw[i]
    for a in range(n):
        acc: cython.double = m.sq_wq * d.r[6 + a]
        for i in range(6):
            acc += d.A[i, a] * d.r[i]
        d.g[a] = acc
        for b in range(a, n):
            hab: cython.double = wq if a == b else 0.0
            for i in range(6):
                hab += d.A[i, a] * d.A[i, b]
            d.H[a, b] = hab
            d.H[b, a] = hab
    for i in range(n):
        d.l[i] = -m.tau_max[i] - d.nle[i]
        d.u[i] = m.tau_max[i] - d.nle[i]


@cython.ccall
def task_qp(
    m: ControllerModel, d: ControllerData, J: cython.double[:, :], jdv: cython.double[:], ref, dt: cython.double
) -> cython.int:
    """:func:`task`, then :func:`qp_data` when it returned 0: one call per tick."""
    code: cython.int = task(m, d, J, jdv, ref, dt)
    if code == 0:
        qp_data(m, d, J)
    return code


@cython.ccall
def brake(m: ControllerModel, d: ControllerData, dt: cython.double) -> cython.void:
    """The braking acceleration ``q̈ = clip(clip(−v/dt, −b, b), lo, hi)`` into ``d.qdd``: stop as fast as the
    drives surely can, within this tick's bounds."""
    b: cython.double[::1] = m.bounds.b
    i: cython.Py_ssize_t
    for i in range(m.n):
        a = min(max(d.v[i] * (-1.0 / dt), -b[i]), b[i])
        d.qdd[i] = max(min(a, d.bounds.hi[i]), d.bounds.lo[i])


@cython.ccall
def decode(m: ControllerModel, d: ControllerData, source: cython.int, out) -> cython.bint:
    """``τ = M q̈ + h`` (N·m) into ``out`` (n,) from the main QP's solution (``source`` 0), the relaxed
    one's (1) or ``d.qdd`` (2), clipped to ``±τ_max``; returns False (``out`` holds the unclipped value)
    when it is not finite."""
    if out is not d._tau_obj:
        d._tau = out
        d._tau_obj = out
    tau: cython.double[:] = d._tau
    n: cython.Py_ssize_t = m.n
    if tau.shape[0] != n:
        raise ValueError(f"tau must have shape ({n},), got ({tau.shape[0]},)")
    x: cython.double[:]
    if source == 0:
        x = d.x_main
    elif source == 1:
        x = d.x_relaxed
    else:
        x = d.qdd
    finite: cython.bint = True
    i: cython.Py_ssize_t
    j: cython.Py_ssize_t
    for i in range(n):
        acc: cython.double = 0.0
        for j in range(n):
            acc += d.M[i, j] * x[j]
        tau[i] = acc + d.nle[i]
        finite &= isfinite(tau[i])
    if finite:
        _clip_torque(m, tau)
    return finite


@cython.cfunc
def _clip_torque(m: ControllerModel, tau: cython.double[:]) -> cython.void:
    i: cython.Py_ssize_t
    for i in range(m.n):
        tau[i] = min(max(tau[i], -m.tau_max[i]), m.tau_max[i])


@cython.ccall
def orientation_target(m: ControllerModel, d: ControllerData, ref: cython.double[:]) -> cython.bint:
    """This tick's orientation reference ``ref = [q_r (w, x, y, z); ω_r; ω̇_r]`` (10,): ``R_r`` from ``q_r``
    normalised, ``d.ori_ref = ref``, tracking on. A reference whose sum is not finite, or a zero
    quaternion, is kept out (returns False, nothing written)."""
    if ref.shape[0] != 10:
        raise ValueError(f"ref must have shape (10,) ([q; w; wd]), got ({ref.shape[0]},)")
    total: cython.double = 0.0
    i: cython.Py_ssize_t
    for i in range(10):
        total += float(ref[i])  # (as Python: floats, whose sum overflows to inf without a warning)
    if not isfinite(total):
        return False
    w, x, y, z = ref[0], ref[1], ref[2], ref[3]
    n2 = w * w + x * x + y * y + z * z
    if not n2 > 0.0:
        return False
    k = 2.0 / n2
    R: cython.double[:, ::1] = d.R_ref
    R[0, 0] = 1.0 - k * (y * y + z * z)
    R[0, 1] = k * (x * y - z * w)
    R[0, 2] = k * (x * z + y * w)
    R[1, 0] = k * (x * y + z * w)
    R[1, 1] = 1.0 - k * (x * x + z * z)
    R[1, 2] = k * (y * z - x * w)
    R[2, 0] = k * (x * z - y * w)
    R[2, 1] = k * (y * z + x * w)
    R[2, 2] = 1.0 - k * (x * x + y * y)
    for i in range(10):
        d.ori_ref[i] = ref[i]
    d.tracking = True
    return True
