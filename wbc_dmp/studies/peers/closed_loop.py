"""Each method's reference on E-3 fed to the same TSID controller and UR5 plant as the closed-loop runner
(:func:`closed_loop`, the rows of ``closed_loop.csv``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .metrics import arrival_times
from .tasks import CL_RATE, Task

CL_HEADER = [
    "method",
    "task",
    "control_rate_hz",
    "robot_arrival_error_s",
    "robot_settle_error_s",
    "robot_error_at_deadline_mm",
    "max_tracking_error_mm",
    "mean_tracking_error_mm",
    "max_torque_ratio",
    "max_velocity_ratio",
    "limit_violations",
    "qp_failures",
    "note",
]


def closed_loop(task: Task, methods: dict, t_end: float | None = None, feedforward: str = "tick") -> dict:
    """Each method's reference on the UR5 through the TSID controller (the loop of runner.py).

    The reference the controller tracks at tick k is the one the method produced at tick k - 1
    (at k = 0: the method's ``initial()`` when it has one, else the tool position at rest), as in
    :class:`~wbc_dmp.sim.runner.ClosedLoop`; its feedforward acceleration is the one of the runner's
    ``feedforward`` (``"tick"``: ``(xd_r(t + dt) - xd_r(t)) / dt``, the method stepped before the
    controller; ``"sampled"``: the method's own acceleration at the tick).

    Returns
    -------
    dict
        method -> row dict of :data:`CL_HEADER` plus ``tool`` (n, 3) and ``ref`` (n, 3).
    """
    from ...control import TickStatus, TsidController
    from ...robot import Plant, load_ur5
    from ...sim.experiments import controller_config
    from ...sim.runner import FEEDFORWARDS, physics_step, tick_mean_acceleration

    if feedforward not in FEEDFORWARDS:
        raise ValueError(f"feedforward must be one of {FEEDFORWARDS}, got {feedforward!r}")
    robot = load_ur5()
    cfg = controller_config(CL_RATE)
    dt = cfg.dt
    if abs(dt - task.dt) > 1e-12:
        raise ValueError(f"task dt {task.dt!r} must equal the control period {dt!r}")
    n = task.n if t_end is None else min(task.n, int(math.floor(t_end / dt + 1e-9)) + 1)
    hard = robot.hard_limits
    tau_max, v_max = np.asarray(hard.tau_max), np.asarray(hard.v_max)
    out = {}
    for name, m in methods.items():
        if isinstance(m, Exception):
            out[name] = dict(method=name, note=f"unsupported: {m}")
            continue
        ctrl = TsidController(robot, cfg)
        plant = Plant(robot, replace(robot.config.plant, dt=physics_step(dt, robot.config.plant.dt)))
        q0 = np.asarray(robot.q0)
        plant.reset(q0)
        ctrl.reset(q0)
        x0 = robot.tool_position(q0)
        m.reset(x0, task.goal[0], task.deadline(0.0))
        ref = np.zeros(9)
        ref[:3] = x0
        if hasattr(m, "initial"):  # the first tick tracks the method's own reference at t = 0
            ref[:3], ref[3:6], ref[6:] = m.initial()
        tau = np.zeros(6)
        nxt, cmd = ref.copy(), np.zeros(9)
        tool, refx = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        taus, vs = np.zeros((n, 6)), np.zeros((n, 6))
        fails, note = 0, ""
        for k in range(n):
            t = k * dt
            q, v = plant.q, plant.v
            refx[k] = ref[:3]
            # the method's reference for the next tick, from what is known now (before the controller:
            # the tick's feedforward needs it; the method never depended on the torque)
            gv = None if task.goal_vel is None else task.goal_vel[k]
            try:
                x, xd, xdd = m.step(dt, float(task.deadline(t)), task.goal[k], gv)
                nxt[:3], nxt[3:6], nxt[6:] = x, xd, xdd
            except Exception as exc:
                note = note or f"{type(exc).__name__} at t = {t:.2f} s: {exc} (reference held)"
                nxt[:3] = ref[:3]
                nxt[3:] = 0.0
            cmd[:6] = ref[:6]
            if feedforward == "tick":
                tick_mean_acceleration(ref[3:6], nxt[3:6], 1.0 / dt, cmd[6:])
            else:
                cmd[6:] = ref[6:]
            ctrl.compute_stacked(q, v, cmd, dt, out=tau)
            fails += int(ctrl.status) != int(TickStatus.SOLVED)
            ref, nxt = nxt, ref
            tool[k] = ctrl.tool_position
            taus[k], vs[k] = tau, v
            plant.step_to(t + dt, tau)
        tt = np.arange(n) * dt
        first, settle = arrival_times(tt, tool, task.target[:n], tool[0])
        kT = int(round(task.final / dt))
        te = np.linalg.norm(refx - tool, axis=1)
        rec = plant.record.summary()
        viol = int(sum(rec["position_violations"]) + sum(rec["velocity_violations"]) + rec["nonfinite_commands"])
        sec = lambda v: (v - task.final) if v is not None else math.nan  # noqa: E731
        if getattr(m, "gives_acceleration", True) is False:
            note = (note + "; " if note else "") + "acceleration: backward difference of the velocity"
        out[name] = dict(
            method=name,
            task=task.name,
            control_rate_hz=CL_RATE,
            robot_arrival_error_s=sec(first),
            robot_settle_error_s=sec(settle),
            robot_error_at_deadline_mm=float(np.linalg.norm(task.target[kT] - tool[kT]) * 1e3) if kT < n else math.nan,
            max_tracking_error_mm=float(np.max(te) * 1e3),
            mean_tracking_error_mm=float(np.mean(te) * 1e3),
            max_torque_ratio=float(np.max(np.abs(taus) / tau_max)),
            max_velocity_ratio=float(np.max(np.abs(vs) / v_max)),
            limit_violations=viol,
            qp_failures=fails,
            note=note,
            tool=tool,
            ref=refx,
        )
    return out
