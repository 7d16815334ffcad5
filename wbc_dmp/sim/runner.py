"""The closed loop: target sensor -> goal estimate -> DMP -> PID + TSID QP -> torque -> plant.

Three clocks: the plant integrates at its own rate (default 1 kHz), the controller ticks at the
control rate (60 Hz as in the paper, 125 / 500 Hz as UR's CB3 / e-Series), and the target sensor
samples at 60 Hz. Only this module composes the boxes of the tick (sensor, front-end, DMP,
controller, plant); each knows nothing of the others. :meth:`ClosedLoop.run` lists its stages.

The feedforward the controller is handed (:data:`FEEDFORWARDS`)
---------------------------------------------------------------
The controller holds its command over the tick (zero-order hold) and the arm, after inverse
dynamics, is a double integrator per Cartesian axis (:mod:`wbc_dmp.analysis.loop`). The acceleration
that carries the reference's velocity from ``ẋ_r(t_k)`` to ``ẋ_r(t_k+1)`` under that hold is the
reference's mean acceleration over the tick::

    a_ff,k = (ẋ_r(t_k + dt) − ẋ_r(t_k)) / dt = (1/dt) ∫ ẍ_r dt   over [t_k, t_k + dt]

(``"tick"``, the default). The DMP's instantaneous ``ẍ_r(t_k)`` held for the tick (``"sampled"``, the
loop as it was) equals it only while ẍ_r barely changes within a tick; with the loop linear and
exact, the difference ``d_k = ẍ_r(t_k) − a_ff,k`` enters the error dynamics like a disturbance
acceleration and leaves a quasi-static error ``≈ d / Kp``. After a deadline cut the DMP's spring has
the real-time bandwidth ``√K / τ`` (107 rad/s in the stress run, τ = 0.264 s; a 60 Hz tick is 1.8
of its time constants), and the governed goal moves in per-tick steps that its spring answers within
the tick: ``|d|`` reached 2.7 m/s² at 60 Hz (0.6 at 500 Hz) and the tool was 25 mm off the DMP's path
(8.3 mm at 125 Hz) with no torque or speed limit active (the linear loop on the logged reference
gives the same 25.2 mm). ``a_ff`` needs the next reference, so the tick steps the DMP before the
controller (the same goal and deadline as before: the DMP's step never depended on the torque);
``ẍ_r(t_k)`` is still logged as ``ref_xdd`` (the DMP's own acceleration), ``a_ff`` as ``ff_xdd``.
The orientation reference's ``ω̇`` is formed the same way from ``ω``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .._compiled import select
from ..control import STAGES, TsidController
from ..dmp import Dmp
from ..dmp.orientation import matrices_to_quats, matrix_to_quat, quat_conj, quat_mul
from ..robot import Plant, Robot
from ..tracking import FrontEndConfig, TrackerFrontEnd
from .loop_inputs import (  # noqa: F401 (re-exported)
    MIN_DEADLINE,
    PLAUSIBLE_REACH,
    _check_demo_placement,
    _check_sensor,
    _check_type,
    _deadline_profile,
    _safe_deadline,
)
from .tick_log import RunLog, qp_failures  # noqa: F401 (re-exported)

#: the feedforward acceleration handed to the controller (module docstring): the reference's mean
#: acceleration over the tick, or its instantaneous acceleration at the tick (the loop before)
FEEDFORWARDS = ("tick", "sampled")


class ClosedLoop:
    """Runs a DMP on the simulated UR5.

    Parameters
    ----------
    robot : Robot
    dmp : Dmp
        A 3-D DMP in the robot base frame (tool0 position), or a full-pose one (position and
        unit quaternion). A full-pose demonstration is placed at the tool's start pose: the
        DMP starts at the tool's position and orientation ``q_tool(0)``; its goal orientation is
        the demonstration's final one carried over with the same world-frame rotation,
        ``g = (q_d(T) ⊗ q̄_d(0)) ⊗ q_tool(0)`` (positions: the start is the tool's, the goal
        is the target's, the path between them the demonstration's by (8)). The controller
        then tracks its orientation reference (q, ω, ω̇) with the orientation PID.
        The loop uses the demonstration's own coordinates in one place only: its end point is the
        goal handed to the DMP until the tracker's first valid sample (the DMP itself is invariant
        to the demonstration's scale and position, by (8); :func:`~wbc_dmp.sim.experiments.make_loop`'s
        simulated hand moves about that end point too). A demonstration whose start or end lies farther
        than :data:`PLAUSIBLE_REACH` times the arm's reach from its shoulder is refused (a ValueError:
        likely millimetres).
    controller : TsidController
        Its ``dt`` is the control period.
    sensor : TrackerSensor
        Target sensor: ``poll(t) -> (t_sample, x) | None``, ``reset()``, ``period`` (s) and
        ``target`` (``position(t)``, the true target, logged).
    plant : Plant, optional
        Default: a new plant at ``robot.q0``.
    frontend : FrontEndConfig or TrackerFrontEnd, optional
        The tracker front-end (estimate, (22), workspace, governor); default
        ``FrontEndConfig()`` with the robot's reachable ball (:func:`~wbc_dmp.robot.workspace.reach_shell`).
        The DMP is run with ``goal_estimate="external"``: (22) is the front-end's.
    use_goal_velocity : bool
        Feed the estimated goal velocity to the DMP (eqs. 21-22); False sets the front-end's
        ``feedback="none"``.
    supervisor : DeadlineSupervisor, optional
        Decides at each deadline change which deadline the DMP is handed
        (:mod:`wbc_dmp.sim.feasibility`); None: the requested one, unchecked.
    feedforward : {"tick", "sampled"}
        The acceleration handed to the controller with the reference (module docstring): the
        reference's mean acceleration over the tick (default), or the DMP's at the tick.

    Raises
    ------
    TypeError
        An argument of the wrong kind (named, with what was given), e.g. an array as ``sensor``.
    ValueError
        A value out of range (a DMP that is not 3-D, an unknown feedforward, a plant step that does not
        divide the control period).
    """

    def __init__(
        self,
        robot: Robot,
        dmp: Dmp,
        controller: TsidController,
        sensor,
        plant: Plant | None = None,
        frontend: FrontEndConfig | TrackerFrontEnd | None = None,
        use_goal_velocity: bool = True,
        supervisor=None,
        feedforward: str = "tick",
    ):
        _check_type("robot", robot, Robot, "a wbc_dmp.robot.Robot (e.g. load_ur5())")
        _check_type("dmp", dmp, Dmp, "a wbc_dmp.dmp.Dmp (e.g. Dmp.fit(t, Y))")
        _check_type("controller", controller, TsidController, "a wbc_dmp.control.TsidController")
        _check_sensor(sensor)
        if plant is not None:
            _check_type("plant", plant, Plant, "a wbc_dmp.robot.Plant or None")
        if supervisor is not None:
            for m in ("reset", "deadline"):
                if not callable(getattr(supervisor, m, None)):
                    raise TypeError(
                        f"supervisor must be a DeadlineSupervisor (reset(q), deadline(t, T_hat, execution, q)) "
                        f"or None, got {type(supervisor).__name__} without {m}()"
                    )
        if not isinstance(use_goal_velocity, (bool, np.bool_)):
            raise TypeError(f"use_goal_velocity must be True or False, got {use_goal_velocity!r}")
        if dmp.n_dims != 3:
            raise ValueError(f"dmp must be 3-D (tool position), got n_dims={dmp.n_dims}")
        if feedforward not in FEEDFORWARDS:
            raise ValueError(f"feedforward must be one of {FEEDFORWARDS}, got {feedforward!r}")
        self.feedforward = feedforward
        from ..robot.workspace import reach_shell

        shell = reach_shell(robot)
        _check_demo_placement(dmp, shell)
        self.robot = robot
        if dmp.config.goal_estimate != "external":
            dmp = dmp.with_config(goal_estimate="external")
        self.dmp = dmp
        self.ctrl = controller
        self.plant = plant or Plant(robot)
        self.sensor = sensor
        if isinstance(frontend, TrackerFrontEnd):
            if not use_goal_velocity and frontend.config.feedback != "none":
                raise ValueError(
                    "use_goal_velocity=False needs a front-end with feedback='none', got "
                    f"feedback={frontend.config.feedback!r} (or pass a FrontEndConfig)"
                )
            if (frontend.K, frontend.D) != (dmp.config.K, dmp.config.damping):
                raise ValueError(
                    f"frontend: its K, D = {frontend.K!r}, {frontend.D!r} must be the DMP's "
                    f"({dmp.config.K!r}, {dmp.config.damping!r}): the governor's bound uses them"
                )
        else:
            cfg = frontend or FrontEndConfig()
            if not isinstance(cfg, FrontEndConfig):
                raise TypeError(
                    f"frontend must be a FrontEndConfig, a TrackerFrontEnd or None, got {type(frontend).__name__}"
                )
            if not use_goal_velocity:
                cfg = replace(cfg, feedback="none")
            frontend = TrackerFrontEnd(3, cfg, dmp.config.K, dmp.config.damping, shell)
        self.frontend = frontend
        self.use_goal_velocity = bool(use_goal_velocity)
        self.supervisor = supervisor
        #: the tick's command from the two DMP references (:mod:`wbc_dmp.sim.loop_command`, compiled as the
        #: controller's arithmetic is)
        self.command = select("wbc_dmp.sim.loop_command", controller.accelerated).LoopCommand().step
        self.q_start = self.plant.q
        if abs(round(controller.dt / self.plant.dt) * self.plant.dt - controller.dt) > 1e-9:
            raise ValueError(
                f"plant: its step {self.plant.dt!r} s must divide the control period "
                f"{controller.dt!r} s (see physics_step)"
            )

    def run(
        self,
        deadline,
        t_end: float,
        on_tick=None,
        profile: bool = False,
        faults=None,
        checker=None,
        record: str = "full",
    ) -> RunLog:
        """Run until ``t_end`` (s); ``deadline``: the desired execution time T̂ (s), a number (constant, as
        :meth:`Dmp.rollout <wbc_dmp.dmp.Dmp.rollout>` takes it) or a callable ``t -> T_hat``.

        ``on_tick(k, log)`` is called after each tick (for a live viewer); it is outside the
        timed section. ``profile`` records the time of each stage of each tick in
        ``log.stage_us`` (sense, DMP, then the controller's own stages when it was built with
        ``profile=True``).

        ``faults``: a :class:`~wbc_dmp.sim.faults.FaultPlan` whose controller and DMP faults are injected
        (its sensor and target faults belong to the sensor given to the loop); a fault starting after
        ``t_end`` is a ValueError (it would never fire). ``checker``: a
        :class:`~wbc_dmp.sim.checker.StepChecker` fed every physics step and every tick.
        ``record="last"`` keeps only the last tick's row in the log (memory independent of ``t_end``,
        for long runs; ``on_tick`` still sees each row as row 0), ``"full"`` one row per tick.

        Each tick runs the stages, in this order (the timed section is *goal* to *control*):

        ========  =====================================================================================
        sense     the deadline asked for (a bad one held, counted), the joint state, the tracker's new
                  samples (simulated hardware, not timed)
        goal      the deadline supervisor (at a change), the front-end: estimate, (22), workspace, governor
        DMP       the DMP's step to the next tick's reference, from the goal known now (module docstring)
        command   this tick's command ``[x; ẋ; a_ff]`` from the two references; a non-finite reference is
                  replaced by the last valid position at rest (``log.reference_faults``)
        control   PID + QP -> torque (:meth:`TsidController.compute_stacked`)
        log       the tick's row of the :class:`RunLog`, the step checker, ``on_tick``
        plant     the plant integrated over the control period under the held torque
        ========  =====================================================================================

        The stages are delimited blocks of one loop rather than methods: the timed tick is a few tens of µs
        (``wbc-dmp bench tick``: at most 1.4x its library floors, Pinocchio's kinematics and ProxQP's solve),
        and a Python call per timed stage, with its arguments and results, costs about 0.2 µs each, a few per
        cent of it. The set-up and the wrap-up of a run are :meth:`_begin` and :meth:`_finish`.
        """
        profile_fn = _deadline_profile(deadline)
        ctrl, plant, fe, sensor = self.ctrl, self.plant, self.frontend, self.sensor
        dt = ctrl.config.dt if ctrl.dt is None else ctrl.dt
        if record not in ("full", "last"):
            raise ValueError(f"record must be 'full' or 'last', got {record!r}")
        if isinstance(t_end, bool) or not (
            isinstance(t_end, (int, float, np.integer, np.floating)) and math.isfinite(t_end) and t_end >= 0.0
        ):
            raise ValueError(f"t_end must be a finite time >= 0 (s), got {t_end!r}")
        if faults is not None:
            faults.check_start_times(float(t_end))
        n = int(math.floor(t_end / dt + 1e-9)) + 1
        full = record == "full"
        if full and n > MAX_LOGGED_TICKS:
            raise ValueError(
                f"t_end: {t_end!r} s is {n} ticks of {dt:g} s; a full log holds at most {MAX_LOGGED_TICKS} "
                "(record='last' for longer runs)"
            )
        st = self._begin(profile_fn, dt, n if full else 1, profile)
        log, ex, ref, nxt, cmd = st.log, st.ex, st.ref, st.nxt, st.cmd
        tool_R, ref_q, ref_w, tool_w = st.tool_R, st.ref_q, st.ref_w, st.tool_w
        ori_block, ori_cmd, sup = st.ori_block, st.ori_cmd, st.sup
        tick_ff, inv_dt, gvel, tau = st.tick_ff, 1.0 / dt, st.gvel, st.tau
        perf = time.perf_counter
        samples: list = [None] * (int(math.ceil(dt / sensor.period)) + 2)
        # the true target is logged in one pass after the run when the model allows it,
        # unless a live viewer needs it tick by tick
        batch_target = on_tick is None and full and hasattr(sensor.target, "positions")
        if faults is not None:
            faults.attach(ctrl)
        if checker is not None:
            checker.reset()
            plant.observer = checker.physics
        command = self.command
        # bound once: the methods the tick calls, the front-end's goal buffer (written in place)
        fe_sample, fe_tick, ex_step, fe_goal = fe.sample, fe.tick, ex.step, fe.goal
        safe = ref.x.copy()  # the last valid reference position; at rest there: the fallback of a bad one
        T_last = st.T0
        n_deadline_faults = 0
        n_ref_faults = 0
        r = 0  # the log row of tick k
        wall0 = perf()
        for k in range(n):
            t = k * dt
            if full:
                r = k
            # ------------------------------------------------------------------ sense (not timed)
            if faults is not None:
                faults.tick(k)  # arms this tick's controller faults
            q, v = plant.q, plant.v
            T_hat = profile_fn(t)
            try:
                ok = 0.0 < T_hat < math.inf
            except (TypeError, ValueError):  # complex, an array, None: a fault too
                ok = False
            if not ok:  # a run-time input: survived, not raised on
                T_hat = _safe_deadline(T_hat, T_last)
                n_deadline_faults += 1
            T_last = T_hat
            if sup is not None:
                log.deadline_requested[r] = T_hat  # type: ignore[index]  # allocated with a supervisor
            n_smp = 0  # the tracker's samples due since the last tick (simulated hardware)
            while True:
                smp = sensor.poll(t)
                if smp is None:
                    break
                samples[n_smp] = smp
                n_smp += 1
            # the reference this tick tracks was made by the last one: log it before the clock starts
            log.ref_x[r] = ref.x
            log.ref_xd[r] = ref.xd
            log.ref_xdd[r] = ref.xdd
            log.s[r] = ex.s
            log.tau_dmp[r] = ex.tau
            if ori_block is not None:
                ref_q[r] = ori_block[:4]
                ref_w[r] = ori_block[4:7]
                ori_cmd[:] = ori_block  # type: ignore[index]  # this tick's, before the step moves it on
            c0 = perf()
            # ------------------------------------------------------------------ goal
            if sup is not None:  # the feasibility check, at a deadline change (a long tick then)
                T_hat = sup.deadline(t, T_hat, ex, q)
            for j in range(n_smp):  # estimate, (22), workspace, governor
                t_smp, x_smp = samples[j]
                fe_sample(t_smp, x_smp)
            fresh = fe_tick(t, dt, T_hat, ex.tau, ex.taudot)
            ca = perf()
            # ------------------------------------------------------------------ DMP: the next tick's reference
            if fresh:
                ex_step(dt, T_hat, fe_goal, gvel, nxt)
            else:
                ex_step(dt, T_hat, None, None, nxt)
            if faults is not None and faults.spoils_reference(k + 1):
                nxt.block[:] = math.nan
            nb: np.ndarray = nxt.block  # Reference.zeros: always a block
            # ------------------------------------------------------------------ command: [x; xd; a_ff] now
            # (a non-finite next reference replaced by the last valid position at rest; the orientation's
            # feedforward too: wbc_dmp.sim.loop_command)
            if not (
                command(ref.block, nb, inv_dt, cmd, safe, tick_ff)
                if ori_cmd is None
                else command(ref.block, nb, inv_dt, cmd, safe, tick_ff, ori_cmd, ori_block)
            ):
                n_ref_faults += 1
            cb = perf()
            # ------------------------------------------------------------------ control: PID + QP -> torque
            if ori_cmd is not None:
                ctrl.set_orientation_target(ori_cmd)
            ctrl.compute_stacked(q, v, cmd, dt, out=tau)
            c1 = perf()
            # ------------------------------------------------------------------ log (not timed)
            log.tick_us[r] = (c1 - c0) * 1e6
            if profile:
                row = log.stage_us[r]  # type: ignore[index]  # allocated when profile
                row[0] = (ca - c0) * 1e6
                row[1] = (cb - ca) * 1e6
                if ctrl.profile:
                    row[2:] = ctrl.stage_ns * 1e-3
                else:
                    row[2] = (c1 - cb) * 1e6
            log.ff_xdd[r] = cmd[6:9]  # type: ignore[index]  # allocated by RunLog.empty
            log.t[r] = t
            log.q[r] = q
            log.v[r] = v
            log.tau[r] = tau
            log.tool[r] = ctrl.tool_position
            tool_R[r] = ctrl.tool_rotation
            tool_w[r] = ctrl.twist[3:]
            if not batch_target:
                log.target[r] = sensor.target.position(t)
            log.goal_meas[r] = fe.position
            log.goal_used[r] = ex.goal
            log.goal_vel[r] = fe.goal_velocity  # type: ignore[index]  # allocated by RunLog.empty
            log.deadline[r] = T_hat
            log.status[r] = int(ctrl.status)
            if checker is not None:
                checker.tick(t, tau, cmd)
            if on_tick is not None:
                on_tick(k, log)
            # ------------------------------------------------------------------ plant
            plant.step_to(t + dt, tau)
            ref, nxt = nxt, ref
        if batch_target:
            log.target[:] = sensor.target.positions(log.t)
        log.wall_s = perf() - wall0
        plant.observer = None
        log.reference_faults = n_ref_faults
        log.deadline_faults = n_deadline_faults
        log.ticks = n
        self._finish(st)
        return log

    def _begin(self, deadline, dt: float, n_rows: int, profile: bool) -> _RunStart:
        """Everything a run sets up before its first tick: the plant, sensor, front-end and controller
        reset to the start state, the log allocated, the DMP started at the tool's pose towards the
        first sample's goal, the references and the command buffers."""
        ctrl, plant, fe, sensor = self.ctrl, self.plant, self.frontend, self.sensor
        log = RunLog.empty(n_rows)
        log.control_rate_hz = round(1.0 / dt, 6)
        # every run starts from the same state: robot at rest at its start pose, a fresh sensor
        plant.reset(self.q_start)
        sensor.reset()
        fe.reset()
        q0 = plant.q
        ctrl.reset(q0)
        x0 = self.robot.tool_position(q0)
        log.x0 = x0.copy()
        R0 = self.robot.tool_placement(q0).rotation.copy()
        q0_tool = matrix_to_quat(R0)
        full_pose = self.dmp.has_orientation
        if full_pose:
            om = self.dmp.orientation
            assert om is not None
            goal_q = np.array(quat_mul(quat_mul(om.goal_demo, quat_conj(om.q0_demo)), q0_tool))
        else:
            goal_q = q0_tool.copy()
        log.goal_orientation = goal_q
        log.q0_tool = q0_tool
        # the goal before any sample: the first sample, taken at t = 0 (the demonstration's end without one)
        T0 = deadline(0.0)
        goal0 = fe.start(sensor.poll(0.0), T0, dt, self.dmp.goal_demo)
        if full_pose:
            ex = self.dmp.start(T0, x0=x0, goal=goal0, q0=q0_tool, goal_orientation=goal_q)
            assert ex.orientation_reference is not None
            ori_block = ex.orientation_reference.block  # written in place by every step
        else:
            ex = self.dmp.start(T0, x0=x0, goal=goal0)
            ori_block = None
        sup = self.supervisor
        if sup is not None:
            sup.reset(q0)
            log.deadline_requested = np.full(n_rows, np.nan)
        ref = ex.reference()  # the reference at t = 0; each tick then uses the one for its own time
        nxt = ex.reference()  # the next tick's, stepped before the controller runs (module docstring)
        log.feedforward = self.feedforward
        if profile:
            ctrl_stages = STAGES if ctrl.profile else ("controller",)
            log.stage_names = ("sense", "dmp", *ctrl_stages)
            log.stage_us = np.zeros((n_rows, len(log.stage_names)))
        return _RunStart(
            log=log,
            ex=ex,
            ref=ref,
            nxt=nxt,
            # rows x, xd, a_ff: the controller reads them in one piece
            cmd=ref.block.reshape(9).copy(),  # type: ignore[union-attr]
            ori_block=ori_block,
            ori_cmd=None if ori_block is None else ori_block.copy(),
            sup=sup,
            tick_ff=self.feedforward == "tick",
            gvel=fe.feed_velocity if fe.config.feedback != "none" else None,
            tau=np.zeros(6),
            tool_R=np.empty((n_rows, 3, 3)),
            ref_q=np.empty((n_rows, 4)),
            ref_w=np.zeros((n_rows, 3)),
            tool_w=np.empty((n_rows, 3)),
            R0=R0,
            q0_tool=q0_tool,
            full_pose=full_pose,
            T0=float(T0),
        )

    def _finish(self, st: _RunStart) -> None:
        """After the last tick: the DMP's, plant's, front-end's and supervisor's records into the log, and
        the orientation columns computed from the logged tool rotations in one pass."""
        log, ex, ctrl, fe, sup = st.log, st.ex, self.ctrl, self.frontend, st.sup
        log.dmp_final_time = ex.final_time
        log.deadline_missed = ex.deadline_missed
        log.plant_record = self.plant.record.summary()
        ev = fe.events
        f = ev.faults
        log.sensor_faults = dict(
            nonfinite=f.nonfinite,
            missing=f.missing,
            jumps=f.jumps,
            dropouts=ev.lost_count,
            bad_time=f.bad_time,
            reacquisitions=ev.reacquisitions,
        )
        log.frontend = ev
        if sup is not None:
            log.feasibility = list(sup.checks)
            log.deadline_feasible = sup.deadline_feasible
            log.earliest_feasible_time = sup.earliest_feasible_time
            log.flag_time = sup.flag_time
        # angle of R0^T R: acos((trace - 1) / 2), clipped against round-off
        tool_R, ref_q = st.tool_R, st.ref_q
        tr = np.einsum("ij,nij->n", st.R0, tool_R)
        log.orientation_error_deg = np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))
        if not st.full_pose:
            ref_q[:] = st.q0_tool
        tool_q = matrices_to_quats(tool_R)
        tool_q *= np.where(np.einsum("ij,ij->i", tool_q, ref_q) < 0.0, -1.0, 1.0)[:, None]
        dots = np.abs(np.einsum("ij,ij->i", tool_q, ref_q)) / np.linalg.norm(ref_q, axis=1)
        log.orientation_tracking_error_deg = np.degrees(2.0 * np.arccos(np.clip(dots, 0.0, 1.0)))
        log.ref_q, log.ref_w, log.tool_q = ref_q, st.ref_w, tool_q
        # the tool's angular velocity is the orientation task's twist (zeros when the task is off)
        log.tool_w = st.tool_w if ctrl.uses_orientation else np.zeros((len(tool_R), 3))


@dataclass
class _RunStart:
    """What :meth:`ClosedLoop._begin` sets up for one run (the loop reads it into locals)."""

    log: RunLog
    ex: Any  # the DMP's Execution
    ref: Any  # this tick's Reference
    nxt: Any  # the next tick's Reference
    cmd: np.ndarray  # (9,) [x; xd; a_ff], what the controller reads
    ori_block: np.ndarray | None  # (10,) the orientation reference, written in place by each DMP step
    ori_cmd: np.ndarray | None  # (10,) this tick's orientation command
    sup: Any
    tick_ff: bool
    gvel: np.ndarray | None  # the velocity fed to (21), the front-end's buffer
    tau: np.ndarray  # (6,) N·m, written by the controller
    tool_R: np.ndarray  # (n, 3, 3) logged tool rotations
    ref_q: np.ndarray  # (n, 4)
    ref_w: np.ndarray  # (n, 3)
    tool_w: np.ndarray  # (n, 3)
    R0: np.ndarray  # (3, 3) tool rotation at t = 0
    q0_tool: np.ndarray  # (4,)
    full_pose: bool
    T0: float  # the deadline asked for at t = 0 (s)


#: Ticks a ``record="full"`` run logs at most (~8 h at 60 Hz, 1 h at 500 Hz is 1.8e6: use record="last")
MAX_LOGGED_TICKS = 2_000_000


def tick_mean_acceleration(xd_now: np.ndarray, xd_next: np.ndarray, inv_dt: float, out: np.ndarray) -> np.ndarray:
    """The reference's mean acceleration over the tick, ``(ẋ_r(t + dt) − ẋ_r(t)) / dt``, into ``out``.

    ``xd_now``, ``xd_next``: (3,) velocities (m/s or rad/s) at the tick and at the next one; ``inv_dt``
    = 1 / dt (1/s). The acceleration a zero-order hold must apply for the tick to carry the velocity
    from one to the other exactly (module docstring)."""
    np.subtract(xd_next, xd_now, out=out)
    out *= inv_dt
    return out


def physics_step(control_dt: float, nominal: float = 0.001) -> float:
    """The physics step closest to ``nominal`` that divides the control period exactly
    (1 ms at 125 and 500 Hz, 16.67 ms / 17 = 0.98 ms at 60 Hz), so every command is held
    for exactly one period."""
    return control_dt / max(1, round(control_dt / nominal))
