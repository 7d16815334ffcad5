"""The TSID controller: one tick = the state and bounds, Pinocchio's kinematics, the tasks and QP data,
the ProxQP solve with its fallback ladder, the torque.

The arithmetic is :mod:`wbc_dmp.control.tick_step`'s (compiled, or its ``.py`` run as Python): per
tick, three calls of it (``state``, ``task_qp``, ``decode``) around Pinocchio's and ProxQP's. The
problem is :mod:`wbc_dmp.control.tsid`'s docstring; the tasks :mod:`.tasks`, the QP as data
:mod:`.problem`, the ladder :mod:`.ladder`.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin

from .._compiled import is_compiled, select
from ..robot.model import Robot
from ..validation import real_array
from .config import TsidConfig
from .ladder import BRAKING, MAIN, RELAXED_X, SOLVED_STATUS, FallbackLadder, TickStatus
from .limits import JointAccelerationBounds
from .pid import CartesianPid
from .problem import QpProblem
from .tasks import check_rotation, task_model

__all__ = ["TsidController", "STAGES", "ACCELERATED"]

#: Whether controllers run the compiled per-tick arithmetic by default (built, and
#: ``WBC_DMP_PURE_PYTHON`` unset).
ACCELERATED = is_compiled(select("wbc_dmp.control.tick_step"))

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Names of the stages timed when ``profile=True`` (``TsidController.stage_ns``).
STAGES = ("limits", "kinematics", "task", "qp_data", "solve", "decode")

# the members as module constants (an enum's class attribute costs a lookup per tick)
_SOLVED, _COLD_RETRY, _RELAXED, _BRAKE, _HOLD = (
    TickStatus.SOLVED,
    TickStatus.COLD_RETRY,
    TickStatus.RELAXED,
    TickStatus.BRAKE,
    TickStatus.HOLD,
)
_BAD_INPUT = (TypeError, ValueError, BufferError, AttributeError, IndexError)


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
        Run the compiled per-tick arithmetic (:mod:`wbc_dmp.control.tick_step`; True) or its ``.py`` as
        Python (False). Default: :data:`ACCELERATED`. ``True`` where it is not compiled is an error.

    Attributes
    ----------
    status : TickStatus
        Path taken by the last tick.
    dt : float
        Control period (s) of the last tick.
    stage_ns : array of int, shape (6,)
        With ``profile=True``: ns spent in each of :data:`STAGES` in the last tick.
    bounds : JointAccelerationBounds
        The joint acceleration bounds (``.lo``, ``.hi`` of the last tick).
    pid : CartesianPid
        The position task's PID.
    ladder : FallbackLadder
        The ProxQP solvers and the fallback rungs.
    tick_model, tick_data : ControllerModel, ControllerData
        The per-tick arithmetic's constants and state (:mod:`wbc_dmp.control.tick_step`).
    twist : array, shape (6,)
        Tool ``[linear; angular]`` velocity (m/s, rad/s, world axes) of the last tick, computed by the
        orientation task (zeros while it is off); a view, overwritten by the next tick.
    uses_orientation : bool
        The orientation task is on (its weight > 0).

    Notes
    -----
    Every array is preallocated; per tick only Pinocchio's return values are allocated.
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
        step = self.step = select("wbc_dmp.control.tick_step", accelerated)
        self.accelerated = is_compiled(step)
        lim = robot.limits
        self.bounds = JointAccelerationBounds(
            lim.q_min, lim.q_max, lim.v_max, robot.brake_accel, cfg.dt, accelerated=self.accelerated
        )
        self.pid = CartesianPid(cfg.pid, accelerated=self.accelerated)
        self.ladder = lad = FallbackLadder(n, cfg.solver)
        self.uses_orientation = cfg.weights.orientation > 0.0
        # the tool placement's views, refreshed by updateFramePlacement (data.oMf does not move)
        self._tool_p = self.data.oMf[self.fid].translation
        self._tool_R = self.data.oMf[self.fid].rotation
        self._M = self.data.M  # views of pinocchio's workspace, refreshed by computeAllTerms
        self._h = self.data.nle
        self.tick_model = task_model(step, cfg, lim.tau_max, self.bounds.model, self.pid.model)
        d = self.tick_data = step.ControllerData(
            n, self.bounds.data, self.pid.data, self._M, self._h, self._tool_p, self._tool_R, lad.x_main, lad.x_relaxed
        )
        # numpy views of the data's buffers
        self.twist = np.asarray(d.twist)
        self._q, self._v = np.asarray(d.q), np.asarray(d.v)
        self._H, self._g, self._l, self._u = (np.asarray(a) for a in (d.H, d.g, d.l, d.u))
        self._lo, self._hi = self.bounds.lo, self.bounds.hi
        self._qdd = np.asarray(d.qdd)
        self._g_relaxed = np.zeros(n)  # the relaxed problem's linear term, −M q̈_b
        self._tau_max = np.asarray(self.tick_model.tau_max)
        self._R_ref = np.asarray(d.R_ref)
        self._ori_ref = np.asarray(d.ori_ref)
        self._I_o = np.asarray(d.I_o)
        self._q_post = np.asarray(d.q_post)
        self._tau = np.zeros(n)
        self._ref9 = np.zeros(9)  # [x_ref; xd_ref; xdd_ref] for compute()
        self._J = np.zeros((6, n))
        self._jdv = np.zeros(6)
        self._source = MAIN  # which acceleration the last torque was decoded from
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
            a_task=np.asarray(d.a_task),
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

        Zeroes the PID integrals, the status counters, and the warm start.
        """
        q = np.array(self.robot.q0 if q is None else q, dtype=float)
        p = np.array(self.robot.q0 if posture is None else posture, dtype=float)
        for name, a in (("q", q), ("posture", p)):
            if a.shape != (self.n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be a finite array of shape ({self.n},), got {a!r}")
        self._R_ref[:] = self.robot.tool_placement(q).rotation
        self._ori_ref[:] = 0.0
        self.tick_data.tracking = False
        self._I_o[:] = 0.0
        self._q_post[:] = p
        # leaves data.nle = g(q): the HOLD command until a valid state arrives
        pin.computeAllTerms(self.model, self.data, q, np.zeros(self.n))
        self.pid.reset()
        self._counts = [0] * len(TickStatus)
        self.status = TickStatus.SOLVED
        self.ladder.needs_init = True

    def set_orientation_reference(self, R: np.ndarray) -> None:
        """Set the tool orientation the orientation task holds, shape (3, 3), a rotation
        (``ω_r = ω̇_r = 0`` until :meth:`set_orientation_target`)."""
        self._R_ref[:] = check_rotation(R)
        self._ori_ref[4:] = 0.0
        self.tick_data.tracking = False

    def set_orientation_target(self, ref: np.ndarray) -> None:
        """The orientation reference of this tick, tracked with feedforward:
        ``ref = [q_r (w, x, y, z); ω_r (rad/s); ω̇_r (rad/s²)]``, shape (10,), world frame (e.g.
        the ``block`` of a :class:`wbc_dmp.dmp.OrientationReference`). ``q_r`` is normalised;
        a non-finite reference is kept out (the last one is held), as the position reference's
        faults are handled by the tick. Per tick: one call of ``tick_step.orientation_target``."""
        if type(ref) is np.ndarray and ref.dtype == np.float64:
            try:
                self.step.orientation_target(self.tick_model, self.tick_data, ref)
                return
            except _BAD_INPUT:
                pass
        vals = np.array(ref.tolist() if type(ref) is np.ndarray else list(ref), dtype=np.float64)
        if vals.shape != (10,):
            raise ValueError(f"ref must have shape (10,) ([q; w; wd]), got {np.shape(ref)}")
        self.step.orientation_target(self.tick_model, self.tick_data, vals)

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
        src = self._source
        lad = self.ladder
        return np.array(lad.x_main if src == MAIN else lad.x_relaxed if src == RELAXED_X else self._qdd)

    @property
    def orientation_integral(self) -> np.ndarray:
        """``∫ log(R_r Rᵀ) dt`` of the orientation PID (rad·s), shape (3,), a copy."""
        return self._I_o.copy()

    @property
    def orientation_reference(self) -> np.ndarray:
        """The rotation ``R_r`` the orientation task tracks, shape (3, 3), a copy."""
        return self._R_ref.copy()

    @property
    def orientation_target(self) -> np.ndarray:
        """The last orientation reference taken, ``[q_r; ω_r; ω̇_r]``, shape (10,), a copy."""
        return self._ori_ref.copy()

    @property
    def tracking_orientation(self) -> bool:
        """Whether a moving orientation reference is tracked (:meth:`set_orientation_target`)."""
        return bool(self.tick_data.tracking)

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
        r = self._ref9
        try:
            r[:3] = x_ref
            r[3:6] = xd_ref
            r[6:] = xdd_ref
        except ValueError:
            for name, a in (("x_ref", x_ref), ("xd_ref", xd_ref), ("xdd_ref", xdd_ref)):
                if np.shape(a) != (3,):
                    raise ValueError(f"{name} must have shape (3,), got {np.shape(a)}") from None
            raise
        return r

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
        if type(ref) is not np.ndarray or ref.dtype != np.float64:
            ref = real_array("ref", ref, "(3, 3) or (9,)").astype(np.float64)
        if ref.shape != (9,):
            if ref.shape != (3, 3):
                raise ValueError(f"ref must have shape (3, 3) or (9,), got {np.shape(ref)}")
            ref = ref.reshape(9)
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
        tau = self._tau if out is None else out
        code = self._build(q, v, ref, dt, self.profile)
        prof = self.profile
        if prof:
            t0 = time.perf_counter_ns()
        lad = self.ladder
        if code == _SOLVED:
            if lad.needs_init:
                code = self._solve_chain(dt)
            else:  # rung 0 inline (FallbackLadder.warm): the warm-started update and solve
                qp = lad.qp
                try:
                    qp.update(H=self._H, g=self._g, C=self._M, l=self._l, u=self._u, l_box=self._lo, u_box=self._hi)
                    qp.solve()
                    ok = lad.info_main.status == SOLVED_STATUS
                except Exception:
                    ok = False
                if ok:
                    self._source = MAIN
                else:
                    code = self._solve_chain(dt, warm_failed=True)
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[4] = t1 - t0
            t0 = t1
        if code == _SOLVED:  # the fast path of _decode
            try:
                finite = self.step.decode(self.tick_model, self.tick_data, MAIN, tau)
            except _BAD_INPUT:
                finite = False
                if np.shape(tau) != (self.n,):
                    raise ValueError(f"out must have shape ({self.n},), got {np.shape(tau)}") from None
            if not finite:
                code = self._decode(_BRAKE, dt, tau)
                lad.needs_init = True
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
        if code == _HOLD:
            raise ValueError(f"q and v must be finite, got q={q!r}, v={v!r}")
        if code == _BRAKE:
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
        """Solve the problem of the last :meth:`build_problem` (with the fallback ladder).

        Returns
        -------
        status : TickStatus
            ``SOLVED``, ``COLD_RETRY``, ``RELAXED`` or ``BRAKE``; the solution is used
            by :meth:`decode`.
        """
        self.status = self._solve_chain(self.dt)
        return self.status

    def decode(self, out: np.ndarray | None = None) -> np.ndarray:
        """Torque ``τ = M q̈ + h`` (N·m) of the last :meth:`solve`, clipped to the
        effort limit; shape (6,). Falls back to braking if it is not finite."""
        tau = self._tau if out is None else out
        self.status = self._decode(self.status, self.dt, tau)
        return tau.copy() if out is None else out

    # -------------------------------------------------------------- stages
    def _build(self, q, v, ref, dt, prof) -> TickStatus:
        """The state, the bounds, Pinocchio's kinematics, the tasks and the QP data for
        ``ref = [x_ref; xd_ref; xdd_ref]`` (9,). Returns SOLVED (data ready), BRAKE (bad
        reference) or HOLD (bad state)."""
        step, m, d = self.step, self.tick_model, self.tick_data
        if prof:
            t0 = time.perf_counter_ns()
        try:
            code = step.state(m, d, q, v, dt)
        except _BAD_INPUT:
            q, v = self._as_state(q, v)
            code = step.state(m, d, q, v, dt)
        if code == 4:
            return _HOLD
        if prof:
            t1 = time.perf_counter_ns()
            self.stage_ns[0] = t1 - t0
            t0 = t1
        try:  # Pinocchio on the state in the data (it should not raise on finite input; the tick then degrades)
            model, data, fid = self.model, self.data, self.fid
            pin.computeAllTerms(model, data, self._q, self._v)
            J = self._J = pin.getFrameJacobian(model, data, fid, _LWA)
            jdv = self._jdv = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector
            pin.updateFramePlacement(model, data, fid)
        except Exception:
            return _BRAKE
        if not prof:
            return _BRAKE if step.task_qp(m, d, J, jdv, ref, dt) else _SOLVED
        t1 = time.perf_counter_ns()
        self.stage_ns[1] = t1 - t0
        if step.task(m, d, J, jdv, ref, dt):
            return _BRAKE
        t2 = time.perf_counter_ns()
        self.stage_ns[2] = t2 - t1
        step.qp_data(m, d, J)
        self.stage_ns[3] = time.perf_counter_ns() - t2
        return _SOLVED

    def _as_state(self, q, v):
        """``q, v`` as float64 arrays of shape (n,), accepting what ``buf[:] = q`` accepts (lists,
        integers, broadcasting), or a ValueError naming the bad one."""
        out = []
        for name, a in (("q", q), ("v", v)):
            buf = np.empty(self.n)
            try:
                buf[:] = a
            except (TypeError, ValueError):
                raise ValueError(f"{name} must have shape ({self.n},), got {np.shape(a)}") from None
            out.append(buf)
        return out

    def _solve_chain(self, dt: float, warm_failed: bool = False) -> TickStatus:
        """Warm solve; else re-init and cold solve; else closest feasible; else BRAKE."""
        lad = self.ladder
        args = (self._H, self._g, self._M, self._l, self._u, self._lo, self._hi)
        if warm_failed:
            code = _COLD_RETRY
        elif not lad.needs_init:
            if lad.warm(*args):
                self._source = MAIN
                return _SOLVED
            code = _COLD_RETRY
        else:
            code = _SOLVED  # first tick after a reset or a fallback: a cold start is normal
        if lad.cold(*args):
            self._source = MAIN
            return code
        # closest feasible problem: task dropped, torque limits kept, joint bounds folded into the target
        step, m, d = self.step, self.tick_model, self.tick_data
        step.brake(m, d, dt)
        np.negative(self._M.dot(self._qdd), out=self._g_relaxed)  # (a rare rung: numpy)
        if lad.relaxed(self._M, self._g_relaxed, self._l, self._u):
            self._source = RELAXED_X
            return _RELAXED
        return _BRAKE

    def _decode(self, code: TickStatus, dt: float, tau: np.ndarray) -> TickStatus:
        """τ = M q̈ + h into ``tau`` for the rung taken; degrade to BRAKE, then HOLD."""
        step, m, d = self.step, self.tick_model, self.tick_data
        finite = False
        if code != _HOLD:
            if code == _BRAKE:
                step.brake(m, d, dt)
                self._source = BRAKING
            finite = step.decode(m, d, self._source, tau)
            if not finite and code != _BRAKE:
                code = _BRAKE
                step.brake(m, d, dt)
                self._source = BRAKING
                finite = step.decode(m, d, BRAKING, tau)
        if not finite:
            # HOLD: the bias torque h of the last valid state (gravity, plus the Coriolis terms of its
            # velocity); Pinocchio is never called on a non-finite state, so data.nle still holds it
            code = _HOLD
            self._qdd[:] = 0.0
            self._source = BRAKING
            tau[:] = self._h
            if not np.all(np.isfinite(tau)):
                tau[:] = 0.0
            np.minimum(np.maximum(tau, -self._tau_max, out=tau), self._tau_max, out=tau)
        if code >= _RELAXED:
            self.ladder.needs_init = True  # the main QP's warm start is stale
        return code
