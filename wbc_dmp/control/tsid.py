"""Task-space inverse dynamics as one small QP, solved by ProxQP every tick.

Problem (variables ``x = q̈ ∈ R⁶``)
----------------------------------
::

    min   w_p ‖J_p q̈ + J̇_p q̇ − a*‖² + w_o ‖J_o q̈ + J̇_o q̇ − ω̇*‖² + w_q ‖q̈ − q̈_post‖²
    s.t.  −τ_max − h ≤ M q̈ ≤ τ_max − h           (torque limits, τ = M q̈ + h)
          lo ≤ q̈ ≤ hi                            (joint position/velocity/viability
                                                   bounds, :mod:`wbc_dmp.control.limits`)

* ``J_p, J_o`` are the linear and angular rows of the ``tool0`` Jacobian in
  ``LOCAL_WORLD_ALIGNED`` (origin at the tool, axes of the world); ``J̇ q̇`` is the
  frame's *classical* acceleration at ``q̈ = 0`` (``pinocchio.computeAllTerms``
  leaves exactly that drift in ``data.a``), so ``J_p q̈ + J̇_p q̇`` is the second
  derivative of the tool position.
* ``a*`` comes from the Cartesian PID (:class:`~wbc_dmp.control.pid.CartesianPid`);
  ``ω̇* = ω̇_r + k_d (ω_r − ω) + k_p log(R_r Rᵀ) + k_i ∫log(R_r Rᵀ)`` is the same PID on the
  orientation: it holds the start orientation (``ω_r = ω̇_r = 0``), or tracks a full-pose DMP's
  quaternion reference (:meth:`TsidController.set_orientation_target`) (weight 0 switches it
  off); ``q̈_post = k_p (q_post − q) − k_d q̇``.
* ``w_q > 0`` makes the Hessian positive definite whatever the Jacobian's rank.

In ProxQP's form ``½ xᵀ H x + gᵀ x``, ``l ≤ C x ≤ u``, ``l_box ≤ x ≤ u_box``::

    H = Jᵀ W J + w_q I,   g = −Jᵀ W (a_task − J̇ q̇) − w_q q̈_post,   C = M.

One ``proxsuite.proxqp.dense.QP(6, 0, 6, box_constraints=True)`` is built once and
updated every tick, warm-started from the previous solution
(``initial_guess = WARM_START_WITH_PREVIOUS_RESULT``, set explicitly) with
``check_duality_gap = True`` (NOTES.md).

A tick is split as in TSID / Pink: :meth:`TsidController.build_problem` (the QP as
inspectable data, :class:`QpProblem`), :meth:`TsidController.solve`,
:meth:`TsidController.decode` (``τ = M q̈ + h``). :meth:`TsidController.compute`
does all three.

Two implementations of the arithmetic around Pinocchio and ProxQP
-------------------------------------------------------------------
The bounds, the PID, the orientation task (``log3`` and its PID), the stacked residual,
``H``, ``g``, the torque bounds and the decoding run either in numpy (the reference, in this
file, :mod:`.limits` and :mod:`.pid`) or in the compiled ``wbc_dmp.control._glue``
(``_glue.c``), which binds the same preallocated buffers once and does the same formulas in
three calls per tick (``state``; ``task_qp``: orientation, task and QP data; ``decode``). The
numpy path's ~30 small calls cost more than the QP solve; ``tests/test_control_glue.py``
holds the two paths to the same QP data, torques, statuses and faults. Pinocchio and
ProxQP are called from Python on either path.

Fault handling (never raises on values, never outputs a non-finite torque)
---------------------------------------------------------------------------
Every tick the solver status is checked; the path taken is recorded as a
:class:`TickStatus`:

0. ``SOLVED`` — warm-started solve accepted;
1. ``COLD_RETRY`` — it failed; the QP was re-initialised and solved cold;
2. ``RELAXED`` — that failed too; the closest feasible problem was solved: the task
   is dropped and the joint-acceleration bounds become the target of the cost,
   ``min ½‖q̈ − q̈_b‖²_M  s.t. −τ_max ≤ M q̈ + h ≤ τ_max`` with the braking
   acceleration ``q̈_b`` of path 3 (always feasible: the torque box is not empty). It
   is the torque-feasible acceleration nearest, in the kinetic-energy metric, to the
   braking one; its torque needs no clipping, so the plant realises the planned
   acceleration (clipping one row of ``M q̈_b + h`` would disturb every joint).
   (ProxQP's ``primal_infeasibility_solving`` was tried for this and rejected: in 0.8.0,
   with box constraints it returned PRIMAL_INFEASIBLE after many iterations, and without
   them its "closest" point spread the violation through the inertial coupling, e.g. the
   elbow at +1200 rad/s² to relieve the shoulder's torque row);
3. ``BRAKE`` — no acceptable solution, or a non-finite reference: joint braking
   ``q̈ = clip(clip(−q̇/dt, −b, b), lo, hi)`` with the braking acceleration ``b``
   achievable within the torque limits (:mod:`wbc_dmp.robot.braking`);
4. ``HOLD`` — non-finite measured state: the bias torque ``h`` (gravity and
   Coriolis) of the last valid state, i.e. gravity compensation there (zero torque
   if even that is unusable).

The output torque is always clipped to the controller's (margined) effort limit.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
import pinocchio as pin
import proxsuite

from ..robot.model import Robot
from ..validation import real_array
from .config import TsidConfig
from .limits import JointAccelerationBounds, _resolve
from .pid import CartesianPid, _all_finite

try:
    from . import _glue  # type: ignore[attr-defined]  # the compiled extension, when built
except ImportError:  # not built (no C compiler at install): the numpy implementation is used
    _glue = None

__all__ = ["TickStatus", "QpProblem", "TsidController", "STAGES", "ACCELERATED"]

#: Whether controllers use the compiled per-tick arithmetic by default (built, and not
#: disabled with the environment variable ``WBC_DMP_PURE_PYTHON=1``).
ACCELERATED = _glue is not None and os.environ.get("WBC_DMP_PURE_PYTHON", "0") in ("", "0")

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_COLD = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS

#: Names of the stages timed when ``profile=True`` (``TsidController.stage_ns``).
STAGES = ("limits", "kinematics", "task", "qp_data", "solve", "decode")


class TickStatus(IntEnum):
    """Which path a tick took (see module docstring)."""

    SOLVED = 0
    COLD_RETRY = 1
    RELAXED = 2
    BRAKE = 3
    HOLD = 4


# the members as module constants (an enum's class attribute costs a lookup per tick)
_T_SOLVED, _T_BRAKE, _T_HOLD = TickStatus.SOLVED, TickStatus.BRAKE, TickStatus.HOLD


@dataclass(eq=False)
class QpProblem:
    """One tick's QP as data (ProxQP's form), plus what decoding needs.

    ``min ½ xᵀ H x + gᵀ x  s.t.  l ≤ C x ≤ u,  l_box ≤ x ≤ u_box`` with ``x = q̈``
    (rad/s²).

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


class TsidController:
    """Cartesian PID + task-space inverse dynamics QP for the UR5 ``tool0`` position.

    Parameters
    ----------
    robot : Robot
        From :func:`wbc_dmp.robot.load_ur5`; the controller respects
        ``robot.limits`` (margined) and assumes ``robot.brake_accel``.
    config : TsidConfig, optional
        Gains, weights, solver settings. Default: code defaults (= ``controllers/tsid.toml``).
    profile : bool
        Record the duration of each stage of the last tick in :attr:`stage_ns`
        (costs about 0.5 µs per tick).
    accelerated : bool, optional
        Do the per-tick arithmetic around Pinocchio and ProxQP (bounds, PID, QP data,
        decoding) in the compiled module ``wbc_dmp.control._glue`` instead of numpy: the
        same formulas on the same buffers, in a few calls instead of about thirty (numpy's
        per-call overhead dominated the tick). Default: :data:`ACCELERATED`. ``True``
        without the compiled module is an error.

    Attributes
    ----------
    status : TickStatus
        Path taken by the last tick.
    dt : float
        Control period (s) of the last tick.
    stage_ns : array of int, shape (6,)
        With ``profile=True``: ns spent in each of :data:`STAGES` in the last tick.

    Notes
    -----
    Hot-path layout: the residual of all least-squares terms is stacked,
    ``r = [W½ (J̇q̇ − a_task); −w_q½ q̈_post]`` against ``A = [W½ J; w_q½ I]``, so
    ``H = AᵀA`` and ``g = Aᵀ r`` are two products; the posture target and the joint
    bounds are affine in ``[q; v; 1]`` and are single products too. Every array is
    preallocated; per tick only Pinocchio's return values are allocated.
    Not thread-safe (one workspace per controller).
    """

    def __init__(
        self, robot: Robot, config: TsidConfig | None = None, *, profile: bool = False, accelerated: bool | None = None
    ) -> None:
        cfg = TsidConfig() if config is None else config
        if not isinstance(cfg, TsidConfig):
            raise ValueError(f"config must be a TsidConfig, got {cfg!r}")
        if not isinstance(robot, Robot):
            raise ValueError(f"robot must be a wbc_dmp.robot.Robot, got {robot!r}")
        self.robot = robot
        self.config = cfg
        self.profile = bool(profile)
        self.model = robot.model
        self.data = robot.create_data()
        self.fid = robot.tool_frame_id
        n = self.n = robot.nv
        self.dt = cfg.dt
        lim = robot.limits
        self.bounds = JointAccelerationBounds(lim.q_min, lim.q_max, lim.v_max, robot.brake_accel, cfg.dt)
        self.pid = CartesianPid(cfg.pid)
        self._tau_max = np.array(lim.tau_max)
        self._neg_tau_max = -self._tau_max
        self._b = np.array(robot.brake_accel)
        self._neg_b = -self._b

        # Weights are normalised by the position weight (the minimiser does not change),
        # so the position rows need no scaling and, without orientation, r needs none.
        w = cfg.weights
        self._use_ori = w.orientation > 0.0
        self._sw = np.sqrt(np.array([1.0] * 3 + [w.orientation / w.position] * 3))
        self._SW = np.repeat(self._sw[:, None], n, axis=1)  # (6, n): no broadcasting in the hot path
        self._sq_wq = math.sqrt(w.posture / w.position)
        o = cfg.orientation
        self._kp_o = np.array(o.kp)
        self._kd_o = np.array(o.kd)
        self._ki_o = np.array(o.ki)
        self._lim_o = np.array(o.integral_limit)
        self._neg_lim_o = -self._lim_o
        self._hold_only = not any(o.ki)  # no integral: the hold law needs no integral state

        # workspaces --------------------------------------------------------
        self._z = np.zeros(2 * n + 1)  # [q; v; 1]
        self._z[2 * n] = 1.0
        self._q = self._z[:n]
        self._v = self._z[n : 2 * n]
        self._twist = np.zeros(6)  # tool [linear; angular] velocity
        self._xd = self._twist[:3]
        self._omega = self._twist[3:]
        self._a_task = np.zeros(6)  # [a*; ω̇*]
        self._a_pos = self._a_task[:3]
        self._a_ori = self._a_task[3:]
        self._A = np.zeros((6 + n, n))  # [W½ J; w_q½ I]
        self._A[6:] = self._sq_wq * np.eye(n)
        self._A_top = self._A[:6]
        self._AT = self._A.T
        self._r = np.zeros(6 + n)  # [W½ (J̇q̇ − a_task); −w_q½ q̈_post]
        self._r_task = self._r[:6]
        self._r_post = self._r[6:]
        self._P_post = np.zeros((n, 2 * n + 1))  # r_post = P_post @ [q; v; 1]
        self._H = np.zeros((n, n))
        self._g = np.zeros(n)
        self._l = np.zeros(n)
        self._u = np.zeros(n)
        self._ref9 = np.zeros(9)  # [x_ref; xd_ref; xdd_ref] for compute()
        self._ref_x, self._ref_xd, self._ref_xdd = self._ref9[:3], self._ref9[3:6], self._ref9[6:]
        self._meas = self.pid.measured  # [x; xd; 0] of the tool, read by the PID
        self._meas_xd = self._meas[3:6]
        self._lo = self.bounds.lo  # the bounds object's buffers (stable)
        self._hi = self.bounds.hi
        self._qdd = np.zeros(n)
        self._qdd_src = self._qdd  # array the last torque was decoded from
        self._tau = np.zeros(n)
        self._tmp3 = np.zeros(3)
        self._R_err = np.zeros((3, 3))
        self._M = self.data.M  # views of pinocchio's workspace, refreshed by computeAllTerms
        self._h = self.data.nle
        # the tool placement's views, refreshed by updateFramePlacement (data.oMf does not move)
        self._tool_p = self.data.oMf[self.fid].translation
        self._tool_R = self.data.oMf[self.fid].rotation
        self._J = np.zeros((6, n))
        self._jdv = np.zeros(6)
        self._R_ref = np.eye(3)
        self._R_ref_flat = self._R_ref.reshape(9)
        self._ori_ref = np.zeros(10)  # [q_r (w, x, y, z); ω_r; ω̇_r] of a tracked orientation
        self._w_ref = self._ori_ref[4:7]
        self._wd_ref = self._ori_ref[7:10]
        self._tracking = False  # ω_r, ω̇_r set (a full-pose reference), else R_ref held
        self._I_o = np.zeros(3)  # ∫ log(R_r Rᵀ) dt, clamped (rad·s)
        self._e_o = np.zeros(3)
        self._q_post = np.array(robot.q0)
        self.problem = QpProblem(
            H=self._H,
            g=self._g,
            C=np.zeros((n, n)),
            l=self._l,
            u=self._u,
            l_box=self._lo,
            u_box=self._hi,
            M=np.zeros((n, n)),
            h=np.zeros(n),
            J=np.zeros((6, n)),
            Jdot_v=np.zeros(6),
            a_task=self._a_task,
        )

        s = cfg.solver
        self._qp = proxsuite.proxqp.dense.QP(n, 0, n, box_constraints=True)
        self._qp_relaxed = proxsuite.proxqp.dense.QP(n, 0, n)  # torque limits only
        self._g_relaxed = np.zeros(n)
        for qp, guess in ((self._qp, _WARM), (self._qp_relaxed, _COLD)):
            st = qp.settings
            st.eps_abs = s.eps_abs
            st.eps_rel = 0.0
            st.check_duality_gap = True
            st.eps_duality_gap_abs = s.eps_duality_gap_abs
            st.eps_duality_gap_rel = 0.0
            st.max_iter = s.max_iter
            st.max_iter_in = s.max_iter_in
            st.initial_guess = guess
            st.verbose = False
            st.compute_timings = False
        # nanobind views of the results: stable for the solver's lifetime (fixed sizes)
        self._x_main = self._qp.results.x
        self._info_main = self._qp.results.info
        self._x_relaxed = self._qp_relaxed.results.x
        self._info_relaxed = self._qp_relaxed.results.info

        if accelerated is None:
            accelerated = ACCELERATED and n <= _glue.MAXN
        if accelerated and _glue is None:
            raise ValueError(
                "accelerated=True, but wbc_dmp.control._glue is not built (reinstall with a C compiler: "
                "pip install -e .)"
            )
        self.accelerated = bool(accelerated)
        self._glue = None
        self._ori_glue = None
        if self.accelerated:
            b, pid = self.bounds, self.pid
            self._glue = _glue.Glue(
                n,
                self._z,
                b._A,
                b._Y,
                b._neg_b2,
                b._h,
                b.lo,
                pid._z,
                pid._G,
                pid._lim_s,
                pid._neg_lim_s,
                pid.measured,
                self._P_post,
                self._SW,
                self._sw,
                self._A,
                self._r,
                self._a_task,
                self._H,
                self._g,
                self._l,
                self._u,
                self._tau_max,
                self._neg_tau_max,
                (self._M, self._h, self._x_main),
            )
            # the orientation task's glue (None: its numpy path; bench_tick's "before #16" baseline)
            self._ori_glue = self._glue
            self._glue.bind_orientation(
                self._twist,
                self._R_ref,
                self._R_err,
                self._kp_o,
                self._kd_o,
                self._ki_o,
                self._lim_o,
                self._neg_lim_o,
                self._ori_ref,
                self._I_o,
            )

        self.status = TickStatus.SOLVED
        self._counts = [0] * len(TickStatus)
        self.stage_ns = np.zeros(len(STAGES), dtype=np.int64)
        self.reset()

    # ------------------------------------------------------------------ setup
    def reset(self, q: np.ndarray | None = None, *, posture: np.ndarray | None = None) -> None:
        """Start a new run.

        Parameters
        ----------
        q : array, shape (6,), optional
            Start configuration (rad): the orientation task keeps the tool
            orientation it has here. Default ``robot.q0``.
        posture : array, shape (6,), optional
            Reference of the posture term (rad). Default ``robot.q0``.

        Zeroes the PID integral, the status counters, and the warm start.
        """
        q = np.array(self.robot.q0 if q is None else q, dtype=float)
        p = np.array(self.robot.q0 if posture is None else posture, dtype=float)
        for name, a in (("q", q), ("posture", p)):
            if a.shape != (self.n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be a finite array of shape ({self.n},), got {a!r}")
        n = self.n
        self._R_ref[:] = self.robot.tool_placement(q).rotation
        self._ori_ref[:] = 0.0
        self._tracking = False
        self._I_o[:] = 0.0
        self._q_post[:] = p
        # r_post = −w_q½ (k_p (q_post − q) − k_d v) = w_q½ (k_p q + k_d v − k_p q_post)
        kp, kd = self.config.posture.kp, self.config.posture.kd
        P = self._P_post
        P[:, :n] = self._sq_wq * kp * np.eye(n)
        P[:, n : 2 * n] = self._sq_wq * kd * np.eye(n)
        P[:, 2 * n] = -self._sq_wq * kp * p
        # leaves data.nle = g(q): the HOLD command until a valid state arrives
        pin.computeAllTerms(self.model, self.data, q, np.zeros(self.n))
        self.pid.reset()
        self._counts = [0] * len(TickStatus)
        self.status = TickStatus.SOLVED
        self._needs_init = True

    def set_orientation_reference(self, R: np.ndarray) -> None:
        """Set the tool orientation the orientation task holds, shape (3, 3), a rotation
        (``ω_r = ω̇_r = 0`` until :meth:`set_orientation_target`)."""
        R = np.asarray(R, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError(f"R must be a 3x3 rotation matrix, got {R!r}")
        self._R_ref[:] = R
        self._ori_ref[4:] = 0.0
        self._tracking = False

    def set_orientation_target(self, ref: np.ndarray) -> None:
        """The orientation reference of this tick, tracked with feedforward:
        ``ref = [q_r (w, x, y, z); ω_r (rad/s); ω̇_r (rad/s²)]``, shape (10,), world frame (e.g.
        the ``block`` of a :class:`wbc_dmp.dmp.OrientationReference`). ``q_r`` is normalised;
        a non-finite reference is kept out (the last one is held), as the position reference's
        faults are handled by the tick. Per tick: scalar arithmetic, no allocation (one call into the
        compiled glue when it is built and ``ref`` is a float64 array; this Python is its reference)."""
        og = self._ori_glue
        if og is not None and type(ref) is np.ndarray:
            try:
                taken = og.orientation_target(ref)
            except ValueError:  # not a float64 (10,) array: the checks below
                taken = -1
            if taken >= 0:
                if taken:
                    self._tracking = True
                return
        vals = ref.tolist() if type(ref) is np.ndarray else list(ref)
        if len(vals) != 10:
            raise ValueError(f"ref must have shape (10,) ([q; w; wd]), got {np.shape(ref)}")
        if not math.isfinite(sum(vals)):
            return
        w, x, y, z = vals[:4]
        n2 = w * w + x * x + y * y + z * z
        if not n2 > 0.0:
            return
        k = 2.0 / n2
        self._R_ref_flat[:] = (
            1.0 - k * (y * y + z * z),
            k * (x * y - z * w),
            k * (x * z + y * w),
            k * (x * y + z * w),
            1.0 - k * (x * x + z * z),
            k * (y * z - x * w),
            k * (x * z - y * w),
            k * (y * z + x * w),
            1.0 - k * (x * x + y * y),
        )
        self._ori_ref[:] = vals
        self._tracking = True

    @property
    def counts(self) -> np.ndarray:
        """Ticks per :class:`TickStatus` since the last :meth:`reset`, shape (5,)."""
        return np.array(self._counts, dtype=np.int64)

    @property
    def tool_position(self) -> np.ndarray:
        """Tool position (m, world frame) at the last tick's state, shape (3,): a view of Pinocchio's
        ``data.oMf``, overwritten by the next tick (copy to keep)."""
        return self._tool_p

    @property
    def tool_rotation(self) -> np.ndarray:
        """Tool orientation at the last tick's state, shape (3, 3): a view like :attr:`tool_position`."""
        return self._tool_R

    @property
    def qdd(self) -> np.ndarray:
        """Joint acceleration (rad/s²) the last torque was decoded from, shape (6,), a copy."""
        return np.array(self._qdd_src)

    def _set_dt(self, dt: float | None) -> float:
        if dt is None:
            return self.dt
        if dt != self.dt:
            dt = float(dt)
            if not (dt > 0.0 and math.isfinite(dt)):
                raise ValueError(f"dt must be finite and > 0, got {dt!r}")
            self.bounds.set_dt(dt)
            self.dt = dt
        return dt

    # ------------------------------------------------------------- the tick
    def compute(
        self, q, v, x_ref, xd_ref, xdd_ref, dt: float | None = None, out: np.ndarray | None = None
    ) -> np.ndarray:
        """One control tick: measured state and tool reference -> joint torque.

        Parameters
        ----------
        q, v : array, shape (6,)
            Measured joint positions (rad) and velocities (rad/s).
        x_ref, xd_ref, xdd_ref : array, shape (3,)
            Tool position (m), velocity (m/s) and acceleration (m/s²) reference,
            world frame.
        dt : float, optional
            Control period (s) until the next tick. Default: the current :attr:`dt`.
        out : array, shape (6,), optional
            Written in place and returned; otherwise a new array is returned.

        Returns
        -------
        tau : array, shape (6,)
            Joint torque (N·m), finite, within ``robot.limits.tau_max``. The path
            taken is in :attr:`status`.
        """
        return self._tick(q, v, self._load_reference(x_ref, xd_ref, xdd_ref), dt, out)

    def _load_reference(self, x_ref, xd_ref, xdd_ref) -> np.ndarray:
        """Copy the three reference vectors into the stacked buffer (9,), or raise a ValueError
        naming the one that is not a 3-vector."""
        try:
            self._ref_x[:] = x_ref
            self._ref_xd[:] = xd_ref
            self._ref_xdd[:] = xdd_ref
        except ValueError:
            for name, a in (("x_ref", x_ref), ("xd_ref", xd_ref), ("xdd_ref", xdd_ref)):
                if np.shape(a) != (3,):
                    raise ValueError(f"{name} must have shape (3,), got {np.shape(a)}") from None
            raise
        return self._ref9

    def compute_stacked(
        self, q, v, ref: np.ndarray, dt: float | None = None, out: np.ndarray | None = None
    ) -> np.ndarray:
        """:meth:`compute` with the reference as one array (saves a few copies per tick).

        Parameters
        ----------
        ref : array, shape (3, 3) or (9,), C-contiguous
            Rows ``x_ref`` (m), ``xd_ref`` (m/s), ``xdd_ref`` (m/s²), e.g. the ``block`` of a
            :class:`wbc_dmp.dmp.Reference`.

        The other arguments and the result are those of :meth:`compute`.
        """
        if type(ref) is not np.ndarray or ref.dtype.kind != "f":
            ref = real_array("ref", ref, "(3, 3) or (9,)")
        if ref.shape != (9,):
            if np.shape(ref) != (3, 3):
                raise ValueError(f"ref must have shape (3, 3) or (9,), got {np.shape(ref)}")
            ref = ref.reshape(9)
        if ref.dtype != np.float64:
            ref = ref.astype(np.float64)
        return self._tick(q, v, ref, dt, out)

    def _tick(self, q, v, ref, dt, out):
        if type(q) is not np.ndarray or q.dtype.kind != "f":
            q = real_array("q", q, f"({self.n},)")
        if type(v) is not np.ndarray or v.dtype.kind != "f":
            v = real_array("v", v, f"({self.n},)")
        if dt is None:
            dt = self.dt
        elif dt != self.dt:
            dt = self._set_dt(dt)
        prof = self.profile
        code = self._build(q, v, ref, dt, prof) if self._glue is None else self._build_compiled(q, v, ref, dt, prof)
        if prof:
            t0 = time.perf_counter_ns()
        if code == 0:
            if self._needs_init:
                code = self._solve_chain()
            else:  # fast path of _solve_chain: warm-started update + solve
                qp = self._qp
                try:
                    qp.update(H=self._H, g=self._g, C=self._M, l=self._l, u=self._u, l_box=self._lo, u_box=self._hi)
                    qp.solve()
                    ok = self._info_main.status == _SOLVED
                except Exception:
                    ok = False
                if ok:
                    self._qdd_src = self._x_main
                else:
                    code = self._solve_chain(warm_failed=True)
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[4] = t1 - t0
            t0 = t1
        tau = self._tau if out is None else out
        if code == 0:  # fast path of _decode
            if self._glue is not None:
                finite = self._glue.decode(tau)
            else:
                self._M.dot(self._x_main, out=tau)
                tau += self._h
                finite = _all_finite(tau.tolist())
                if finite:
                    # the public ufuncs: np.clip's wrapper costs ~1 µs more, the private umath.clip is not API
                    np.minimum(np.maximum(tau, self._neg_tau_max, out=tau), self._tau_max, out=tau)
            if not finite:
                code = self._decode(TickStatus.BRAKE, dt, tau)
                self._needs_init = True
        else:
            code = self._decode(code, dt, tau)
        if prof:
            self.stage_ns[5] = time.perf_counter_ns() - t0
        self.status = code
        self._counts[code] += 1
        if out is None:
            return tau.copy()
        return out

    def build_problem(self, q, v, x_ref, xd_ref, xdd_ref, dt: float | None = None) -> QpProblem:
        """Compute this tick's QP data (kinematics, PID, bounds) without solving.

        Same arguments as :meth:`compute`. Advances the PID integral like a tick.

        Returns
        -------
        problem : QpProblem
            The controller's workspace (overwritten next tick; ``.copy()`` to keep).

        Raises
        ------
        ValueError
            If the state or the reference is not finite (``compute`` degrades instead).
        """
        dt = self._set_dt(dt)
        code = self._build(q, v, self._load_reference(x_ref, xd_ref, xdd_ref), dt, False)
        if code == TickStatus.HOLD:
            raise ValueError(f"q and v must be finite, got q={q!r}, v={v!r}")
        if code == TickStatus.BRAKE:
            raise ValueError("x_ref, xd_ref, xdd_ref must be finite")
        p = self.problem
        p.C[:] = self._M
        p.M[:] = self._M
        p.h[:] = self._h
        p.J[:] = self._J
        p.Jdot_v[:] = self._jdv
        self.status = TickStatus.SOLVED
        return p

    def solve(self) -> TickStatus:
        """Solve the problem of the last :meth:`build_problem` (with the fallback chain).

        Returns
        -------
        status : TickStatus
            ``SOLVED``, ``COLD_RETRY``, ``RELAXED`` or ``BRAKE``; the solution is used
            by :meth:`decode`.
        """
        self.status = self._solve_chain()
        return self.status

    def decode(self, out: np.ndarray | None = None) -> np.ndarray:
        """Torque ``τ = M q̈ + h`` (N·m) of the last :meth:`solve`, clipped to the
        effort limit; shape (6,). Falls back to braking if it is not finite."""
        tau = self._tau if out is None else out
        self.status = self._decode(self.status, self.dt, tau)
        return tau.copy() if out is None else out

    # -------------------------------------------------------------- stages
    def _build(self, q, v, ref, dt, prof) -> TickStatus:
        """Fill the workspace from the state and ``ref = [x_ref; xd_ref; xdd_ref]`` (9,).

        Returns SOLVED (data ready), BRAKE (bad reference) or HOLD (bad state)."""
        if self._glue is not None:
            return self._build_compiled(q, v, ref, dt, prof)
        if prof:
            t0 = time.perf_counter_ns()
        n = self.n
        z = self._z
        try:
            z[:n] = q
            z[n : 2 * n] = v
        except ValueError:
            for name, a in (("q", q), ("v", v)):
                if np.shape(a) != (n,):
                    raise ValueError(f"{name} must have shape ({n},), got {np.shape(a)}") from None
            raise
        if not _all_finite(z.tolist()):
            return TickStatus.HOLD
        # bounds first: the braking fallback needs them whatever fails later
        self.bounds.compute_stacked(z)
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[0] = t1 - t0
            t0 = t1

        kin = self._kinematics()
        if kin is None:
            return TickStatus.BRAKE
        J, jdv, oMf = kin
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[1] = t1 - t0
            t0 = t1

        # task accelerations and the stacked residual
        meas = self._meas
        meas[:3] = oMf.translation
        if self._use_ori:
            self._orientation_task(J, oMf, dt)
            meas[3:6] = self._xd
        else:
            J[:3].dot(self._v, out=self._meas_xd)
        self.pid.update_stacked(ref, dt, self._a_pos)
        r = self._r_task
        np.subtract(jdv, self._a_task, out=r)
        if self._use_ori:
            r *= self._sw
        if not _all_finite(r.tolist()):
            return TickStatus.BRAKE
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[2] = t1 - t0
            t0 = t1

        self._P_post.dot(z, out=self._r_post)
        np.multiply(J, self._SW, out=self._A_top)
        self._AT.dot(self._A, out=self._H)
        self._r.dot(self._A, out=self._g)
        np.subtract(self._neg_tau_max, self._h, out=self._l)
        np.subtract(self._tau_max, self._h, out=self._u)
        if prof:
            self.stage_ns[3] = time.perf_counter_ns() - t0
        return TickStatus.SOLVED

    def _build_compiled(self, q, v, ref, dt, prof) -> TickStatus:
        """:meth:`_build` with the arithmetic in ``_glue`` (same stages, same buffers)."""
        if prof:
            t0 = time.perf_counter_ns()
        glue: Any = self._glue  # not None on this path
        try:
            crossed = glue.state(q, v)
        except (TypeError, ValueError, BufferError):
            q, v = self._as_state(q, v)
            crossed = glue.state(q, v)
        if crossed:
            if crossed == 4:
                return _T_HOLD
            _resolve(self._lo, self._hi, self._v)
            self.bounds.crossings += 1
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[0] = t1 - t0
            t0 = t1

        kin = self._kinematics()
        if kin is None:
            return _T_BRAKE
        J, jdv, oMf = kin
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[1] = t1 - t0
            t0 = t1

        pid = self.pid
        if dt != pid._dt:
            pid._set_dt(dt)
        use_ori = self._use_ori
        og = self._ori_glue if use_ori else None  # _orientation_task's arithmetic compiled
        if not prof and (og is not None or not use_ori):
            # orientation, task and QP data in one call; 5: near a half turn, where the numpy
            # orientation task runs and then the rest
            ori = self._hold_only + 2 * self._tracking if use_ori else -1  # (bools: 0..3)
            try:
                code = glue.task_qp(J, jdv, self._tool_p, ref, self._tool_R, dt, ori)
            except ValueError:  # a reference it cannot read in place: a copy (see _glue_call)
                ref = np.ascontiguousarray(ref, dtype=np.float64)
                code = glue.task_qp(J, jdv, self._tool_p, ref, self._tool_R, dt, ori)
            if code == 5:
                self._orientation_task(J, oMf, dt)
                code = glue.task_qp(J, jdv, self._tool_p, ref, None, dt, -1)
            return _T_BRAKE if code else _T_SOLVED
        # the same one stage at a time (timed apart), or with the numpy orientation task
        if self._use_ori and (og is None or og.orientation(J, oMf.rotation, dt, self._hold_only, self._tracking)):
            self._orientation_task(J, oMf, dt)  # (1 from the glue: near a half turn)
        if self._glue_call(glue.task, J, jdv, oMf, ref):
            return TickStatus.BRAKE
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[2] = t1 - t0
            glue.qp_data(J)
            self.stage_ns[3] = time.perf_counter_ns() - t1
        else:
            glue.qp_data(J)
        return TickStatus.SOLVED

    @staticmethod
    def _glue_call(fn, J, jdv, oMf, ref, *extra):
        """``fn(J, jdv, p, ref, *extra)`` of the glue (``task``, ``task_qp``), with a copy of a
        reference it cannot read in place (a byte-swapped or odd layout from compute_stacked)."""
        try:
            return fn(J, jdv, oMf.translation, ref, *extra)
        except ValueError:
            return fn(J, jdv, oMf.translation, np.ascontiguousarray(ref, dtype=np.float64), *extra)

    def _kinematics(self):
        """Pinocchio on the state in ``z``: FK, J, M, h (``data.a`` = drift at q̈ = 0), the tool
        Jacobian, J̇q̇ and placement. Returns ``(J, jdv, oMf)``, or None if Pinocchio raised
        (it should not on finite input; the tick then degrades)."""
        model, data, fid = self.model, self.data, self.fid
        try:
            pin.computeAllTerms(model, data, self._q, self._v)
            J = pin.getFrameJacobian(model, data, fid, _LWA)
            jdv = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector
            oMf = pin.updateFramePlacement(model, data, fid)
        except Exception:
            return None
        self._J = J
        self._jdv = jdv
        return J, jdv, oMf

    def _orientation_task(self, J, oMf, dt) -> None:
        """Tool twist into ``_twist`` and the orientation PID into ``_a_ori`` (world frame):

        ``ω̇* = ω̇_r + k_d (ω_r − ω) + k_p e + k_i I``, ``e = log(R_r Rᵀ)``,
        ``I_k = clamp(I_{k−1} + dt e_k, ±integral_limit)`` (the position PID's structure).
        Holding a fixed R_r with no integral gain this is ``k_p e − k_d ω``, computed as such.
        The compiled ``_glue.orientation`` (called instead of this by :meth:`_build_compiled`) does the
        same arithmetic (and Pinocchio's ``log3`` on its nominal branch) in one call; this numpy is its
        reference, and runs for it within ~3.5e-3 rad of a half turn (``log3``'s singular branch).
        """
        J.dot(self._v, out=self._twist)
        self._R_ref.dot(oMf.rotation.T, out=self._R_err)
        e = pin.log3(self._R_err)
        a = self._a_ori
        np.multiply(e, self._kp_o, out=a)
        if self._hold_only and not self._tracking:
            np.multiply(self._omega, self._kd_o, out=self._tmp3)
            a -= self._tmp3
            return
        tmp = self._tmp3
        np.subtract(self._w_ref, self._omega, out=tmp)
        tmp *= self._kd_o
        a += tmp
        a += self._wd_ref
        if not self._hold_only:
            I = self._I_o
            np.multiply(e, dt, out=tmp)
            I += tmp
            np.minimum(np.maximum(I, self._neg_lim_o, out=I), self._lim_o, out=I)
            np.multiply(I, self._ki_o, out=tmp)
            a += tmp

    @property
    def orientation_integral(self) -> np.ndarray:
        """``∫ log(R_r Rᵀ) dt`` of the orientation PID (rad·s), shape (3,), a copy."""
        return self._I_o.copy()

    def _as_state(self, q, v):
        """``q, v`` as native float64 arrays of shape (n,), accepting what the numpy path's
        ``z[:n] = q`` accepts, or a ValueError naming the bad one."""
        out = []
        for name, a in (("q", q), ("v", v)):
            buf = np.empty(self.n)
            try:
                buf[:] = a
            except (TypeError, ValueError):
                raise ValueError(f"{name} must have shape ({self.n},), got {np.shape(a)}") from None
            out.append(buf)
        return out

    def _solve_chain(self, warm_failed: bool = False) -> TickStatus:
        """Warm solve; else re-init and cold solve; else closest feasible; else BRAKE."""
        qp = self._qp
        try:
            if warm_failed:
                code = TickStatus.COLD_RETRY
            elif not self._needs_init:
                qp.update(H=self._H, g=self._g, C=self._M, l=self._l, u=self._u, l_box=self._lo, u_box=self._hi)
                qp.solve()
                if self._info_main.status == _SOLVED:
                    self._qdd_src = self._x_main
                    return TickStatus.SOLVED
                code = TickStatus.COLD_RETRY
            else:
                code = TickStatus.SOLVED  # first tick after a reset or a fallback: cold start is normal
            self._needs_init = True
            qp.settings.initial_guess = _COLD
            qp.init(H=self._H, g=self._g, C=self._M, l=self._l, u=self._u, l_box=self._lo, u_box=self._hi)
            qp.solve()
            qp.settings.initial_guess = _WARM
            if self._info_main.status == _SOLVED:
                self._needs_init = False
                self._qdd_src = self._x_main
                return code
        except Exception:
            qp.settings.initial_guess = _WARM
        try:
            # closest feasible problem: task dropped, torque limits kept, joint bounds
            # folded into the target: min ½‖q̈ − q̈_b‖²_M  s.t.  −τ_max ≤ M q̈ + h ≤ τ_max
            self._brake_qdd(self.dt)
            M = self._M
            M.dot(self._qdd, out=self._g_relaxed)
            np.negative(self._g_relaxed, out=self._g_relaxed)
            qr = self._qp_relaxed
            qr.init(H=M, g=self._g_relaxed, C=M, l=self._l, u=self._u)
            qr.solve()
            if self._info_relaxed.status == _SOLVED:
                self._qdd_src = self._x_relaxed
                return TickStatus.RELAXED
        except Exception:
            pass
        return TickStatus.BRAKE

    def _brake_qdd(self, dt: float) -> None:
        """q̈ = clip(clip(−v/dt, −b, b), lo, hi): stop as fast as the drives surely can."""
        qdd = self._qdd
        np.multiply(self._v, -1.0 / dt, out=qdd)
        np.minimum(qdd, self._b, out=qdd)
        np.maximum(qdd, self._neg_b, out=qdd)
        np.minimum(qdd, self._hi, out=qdd)
        np.maximum(qdd, self._lo, out=qdd)
        self._qdd_src = qdd

    def _decode(self, code: TickStatus, dt: float, tau: np.ndarray) -> TickStatus:
        """τ = M q̈ + h into ``tau`` for the path taken; degrade to BRAKE, then HOLD."""
        try:
            if code == TickStatus.HOLD:
                raise FloatingPointError("non-finite state")
            if code == TickStatus.BRAKE:
                self._brake_qdd(dt)
            self._M.dot(self._qdd_src, out=tau)
            tau += self._h
            if not _all_finite(tau.tolist()):
                if code == TickStatus.BRAKE:
                    raise FloatingPointError("non-finite braking torque")
                code = TickStatus.BRAKE
                self._brake_qdd(dt)
                self._M.dot(self._qdd_src, out=tau)
                tau += self._h
                if not _all_finite(tau.tolist()):
                    raise FloatingPointError("non-finite braking torque")
            if code >= TickStatus.RELAXED:
                self._needs_init = True  # the main QP's warm start is stale
        except Exception:
            # HOLD: the bias torque h of the last valid state (gravity, plus the Coriolis
            # terms of its velocity); pinocchio is never called on a non-finite state,
            # so data.nle still holds it. Zero torque if even that is unusable.
            code = TickStatus.HOLD
            self._needs_init = True
            self._qdd[:] = 0.0
            self._qdd_src = self._qdd
            tau[:] = self._h
            if not _all_finite(tau.tolist()):
                tau[:] = 0.0
        np.minimum(tau, self._tau_max, out=tau)
        np.maximum(tau, self._neg_tau_max, out=tau)
        return code
