"""Side by side with what a practitioner would use instead: Ruckig, movement_primitives, pydmps.

Every method runs on the same tasks with the same demonstration, the same goal measurements and
the same deadline profiles, stepped in lockstep (one step of each in turn, the order rotated every
window of 20 steps) so that the per-step cost of all methods is measured interleaved in one run.

Tasks
-----
``S-<k>-stationary`` / ``S-<k>-moving``
    Section IV-A's S-1..S-4 (2-D rotated sinusoid, (0, 0) -> (1, 1) in 2 s, dt = 10 ms); the moving
    target is :func:`~wbc_dmp.sim.scenarios.random_velocity_target` with seed 0 (its position and
    velocity are the measurement at each step).
``fig5-2to1-t<ts>`` / ``fig5-2to3-t<ts>``
    Fig. 5's deadline steps, stationary goal (1, 1).
``E-3``
    Section IV-B's E-3 (T_hat 25 -> 40 s at 15 s) with the stored 3-D demonstration, the hand-moved
    target of :func:`~wbc_dmp.sim.experiments.make_loop` (seed 0), sensed at 60 Hz with 0.25 mm
    noise and filtered by the tracker front-end's printed pairing (:class:`~wbc_dmp.tracking.TrackerFrontEnd`); steps at 125 Hz.

Metrics (``DIR/peers/peers.csv``, one row per method and task)
--------------------------------------------------------------
arrival_error_s
    First time ``|target(t) - x(t)| < mu |target(t) - x0|`` (mu = 0.01, the paper's criterion)
    minus the final deadline; empty when it never happens within the horizon.
settle_error_s
    The same for the time after which the criterion holds to the end of the horizon (a method
    that passes through the ball early and comes back is "arrived" by the paper's criterion but
    settles later).
error_at_deadline_mm
    ``|target(T) - x(T)|`` at the final deadline T.
shape_error_mm
    Mean distance from each executed point to the demonstration's path carried by the
    roto-dilation (8) onto ``x0 -> target(T)``: timing removed, and a method is not penalised
    for going to a moved goal. Points from t = 0 to the later of the deadline and the arrival (to
    the horizon's end without arrival).
max_speed, max_acceleration, max_jerk
    Peaks of ``|xd|``, ``|xdd|`` and ``|d xdd / dt|`` (backward difference) over the same window;
    row 0 of every trace is the start at rest, so a reference whose first acceleration is not zero
    (every DMP's) shows the step from rest as its first jerk.
step_median_us, step_p99_us
    Per-step cost of the method's step, interleaved.

Closed loop (``DIR/peers/closed_loop.csv``): each method's reference ``(x, xd, xdd)`` on E-3 fed
to the same TSID controller (125 Hz) and UR5 plant (1 kHz), as :mod:`wbc_dmp.sim.runner` does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..dmp import Dmp
from ..dmp.spatial import rotodilation
from ..sim.scenarios import paper_scenarios, random_velocity_target, step
from ._common import Progress, StudyResult, study_dir, write_csv
from ._peers_methods import METHODS, make_methods
from .setup import DT, MU, demo, dmp as sim_dmp, fmt

HEADER = [
    "method",
    "task",
    "arrival_error_s",
    "shape_error_mm",
    "max_speed",
    "max_acceleration",
    "max_jerk",
    "step_median_us",
    "step_p99_us",
    "converged",
    "settle_error_s",
    "error_at_deadline_mm",
    "note",
]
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
VARIANT_HEADER = [
    "method",
    "variant",
    "task",
    "arrival_error_s",
    "settle_error_s",
    "error_at_deadline_mm",
    "shape_error_mm",
    "max_jerk",
    "converged",
]
#: variants of each peer tried; the study keeps the one with the best arrival score
VARIANTS = {
    "ruckig": [
        dict(limits=lim, goal_mode=g, target_velocity=v)
        for lim in ("deadline", "deadline-floor")
        for g in ("predicted", "measured")
        for v in ("measured", "zero")
    ],
    "movement_primitives": [
        dict(dmp="DMP", mode=m, goal_mode=g, final_velocity=f)
        for m in ("execution_time", "restart")
        for g in ("predicted", "measured")
        for f in (False, True)
    ]
    + [
        dict(dmp="DMPWithFinalVelocity", mode=m, goal_mode=g)
        for m in ("execution_time", "restart")
        for g in ("predicted", "measured")
    ],
    "pydmps": [
        dict(mode=m, goal_mode=g, ax=a)
        for m in ("remaining", "nominal")
        for g in ("predicted", "measured")
        for a in (1.0, 4.0)
    ],
}
#: the quick run's subset (two of each)
VARIANTS_QUICK = {
    "ruckig": [
        dict(limits="deadline", goal_mode="predicted", target_velocity="measured"),
        dict(limits="deadline-floor", goal_mode="predicted", target_velocity="measured"),
    ],
    "movement_primitives": [
        dict(dmp="DMP", mode="restart", goal_mode="predicted", final_velocity=False),
        dict(dmp="DMPWithFinalVelocity", mode="restart", goal_mode="predicted"),
    ],
    "pydmps": [
        dict(mode="remaining", goal_mode="predicted", ax=1.0),
        dict(mode="nominal", goal_mode="predicted", ax=1.0),
    ],
}
CL_RATE = 125.0
WINDOW = 20
#: quick mode: E-3's horizon (s) for the reference-level runs, and for the closed loop
QUICK_E3_S, QUICK_CL_S = 4.0, 0.5


@dataclass
class Task:
    """One task: deadline profile, goal measurements and the true target, per step.

    Attributes
    ----------
    name, family : str
    dt : float
        Step (s).
    deadline : callable t -> T_hat (s)
    final : float
        The final deadline (s).
    demo : str
        "sim" (2-D, section IV-A) or "e3" (3-D, section IV-B).
    goal, goal_vel : array, shape (n, d)
        Measurement handed to every method at step k (``goal_vel`` None: stationary target).
    target : array, shape (n, d)
        True target at t = k dt.
    """

    name: str
    family: str
    dt: float
    deadline: Callable[[float], float]
    final: float
    demo: str
    goal: np.ndarray
    goal_vel: np.ndarray | None
    target: np.ndarray

    @property
    def n(self) -> int:
        return self.goal.shape[0]


def fig5_steps(quick: bool = False):
    """(before, after, t_step) of the Fig. 5 tasks."""
    if quick:
        return [(2.0, 1.0, 0.75), (2.0, 3.0, 1.75)]
    return [(2.0, 1.0, ts) for ts in (0.25, 0.5, 0.75, 0.9)] + [(2.0, 3.0, ts) for ts in (1.45, 1.75, 1.9)]


def sim_tasks(quick: bool = False) -> list[Task]:
    """S-k stationary/moving and the Fig. 5 steps (2-D demonstration, dt = 10 ms)."""
    _, Y = demo()
    g0 = Y[-1]
    tasks = []
    scen = paper_scenarios()
    names = ["S-2", "S-3"] if quick else list(scen)
    for name in names:
        sc = scen[name]
        n = int(round((sc.final + 2.0) / DT)) + 1
        tasks.append(
            Task(
                f"{name}-stationary",
                "S-stationary",
                DT,
                sc,
                sc.final,
                "sim",
                np.tile(g0, (n, 1)),
                None,
                np.tile(g0, (n, 1)),
            )
        )
        pos, vel = random_velocity_target(g0, DT, n, seed=0)
        tasks.append(Task(f"{name}-moving", "S-moving", DT, sc, sc.final, "sim", pos, vel, pos))
    for before, after, ts in fig5_steps(quick):
        n = int(round((after + 2.0) / DT)) + 1
        tasks.append(
            Task(
                f"fig5-{before:.0f}to{after:.0f}-t{ts:g}",
                f"fig5-{before:.0f}to{after:.0f}",
                DT,
                step(before, after, ts),
                after,
                "sim",
                np.tile(g0, (n, 1)),
                None,
                np.tile(g0, (n, 1)),
            )
        )
    return tasks


def e3_task(t_end: float | None = None, rate_hz: float = CL_RATE) -> Task:
    """E-3 as the closed loop senses it: samples at 60 Hz, estimated by the tracker front-end's printed pairing
    (:meth:`FrontEndConfig.paper() <wbc_dmp.tracking.FrontEndConfig.paper>`: 1 Hz low-pass velocity, no
    governor), its position and velocity estimate (before (22)) held between samples."""
    from ..sim.experiments import experiment_dmp, experiments
    from ..sim.target import HandTarget, TrackerSensor
    from ..tracking import FrontEndConfig, TrackerFrontEnd

    e = experiments()["E-3"]
    t_end = e.t_end if t_end is None else t_end
    dmp = experiment_dmp()
    target = HandTarget(dmp.goal_demo, extent=(0.3, 1.0, 0.3), seed=0, speed_max=0.02)
    sensor = TrackerSensor(target, 60.0, 0.00025, seed=0)
    fe = TrackerFrontEnd(3, FrontEndConfig.paper(), dmp.config.K, dmp.config.damping)
    dt = 1.0 / rate_hz
    n = int(math.floor(t_end / dt + 1e-9)) + 1
    goal, vel = np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        t = k * dt
        while (smp := sensor.poll(t)) is not None:
            fe.sample(*smp)
        fe.tick(t, dt, float(e.deadline(t)))
        goal[k] = fe.position if fe.valid else dmp.goal_demo
        vel[k] = fe.velocity
    return Task("E-3", "E-3", dt, e.deadline, e.desired, "e3", goal, vel, target.positions(np.arange(n) * dt))


def demos_and_dmps():
    """{"sim": (t, Y, dmps), "e3": (t, Y, dmps)}: each demonstration and wbc-dmp's two systems on it.

    E-3's exponential DMP is not in the paper: the experiments' configuration (K = 800, N = 100)
    with the exponential system and section IV-A's alpha = 4 (tau = T_d for the demonstration).
    """
    from ..sim.demos import load_demo
    from ..sim.experiments import experiment_dmp

    t_s, Y_s = demo()
    e3 = experiment_dmp()
    t_e, Y_e = load_demo()
    e3_exp = Dmp.fit(t_e, Y_e, config=replace(e3.config, system="exponential", alpha=4.0))
    return {
        "sim": (t_s, Y_s, {"wbc-dmp-polynomial": sim_dmp("polynomial"), "wbc-dmp-exponential": sim_dmp("exponential")}),
        "e3": (t_e - t_e[0], Y_e, {"wbc-dmp-polynomial": e3, "wbc-dmp-exponential": e3_exp}),
    }


# ------------------------------------------------------------------------------ running
def run_task(task: Task, methods: dict, start: np.ndarray) -> dict:
    """Step every method through the task in lockstep; return name -> trace dict.

    Each trace: ``x, xd, xdd`` (n, d) with row 0 the start at rest, ``step_s`` (n - 1,) the cost
    of each step (s), ``error`` (str or None) when the method raised.
    """
    n, d, dt = task.n, task.goal.shape[1], task.dt
    live = {k: m for k, m in methods.items() if not isinstance(m, Exception)}
    tr: dict[str, dict[str, Any]] = {}
    for name, m in live.items():
        m.reset(start, task.goal[0], task.deadline(0.0))
        X = np.full((n, 3, d), np.nan)
        X[0, 0] = start
        X[0, 1:] = 0.0
        tr[name] = dict(X=X, step_s=np.full(n - 1, np.nan), error=None)
    order = list(live)
    perf = time.perf_counter
    for k in range(n - 1):
        if k % WINDOW == 0 and order:
            order.append(order.pop(0))  # rotate who goes first
        T = float(task.deadline(k * dt))
        g = task.goal[k]
        gv = None if task.goal_vel is None else task.goal_vel[k]
        for name in order:
            rec = tr[name]
            if rec["error"] is not None:
                continue
            m = live[name]
            try:
                t0 = perf()
                x, xd, xdd = m.step(dt, T, g, gv)
                rec["step_s"][k] = perf() - t0
            except Exception as exc:  # a peer failing mid-run is a finding, not a crash of the study
                rec["error"] = f"{type(exc).__name__} at t = {k * dt:.2f} s: {exc}"
                continue
            row = rec["X"][k + 1]
            row[0], row[1], row[2] = x, xd, xdd
    for rec in tr.values():
        X = rec.pop("X")
        rec["x"], rec["xd"], rec["xdd"] = X[:, 0], X[:, 1], X[:, 2]
    return tr


def arrival_times(t, x, target, x0, mu: float = MU):
    """(first entry, settle) times (s) of ``|target - x| < mu |target - x0|``, None when absent.

    Parameters
    ----------
    t : (n,) ; x, target : (n, d) ; x0 : (d,)
    """
    err = np.linalg.norm(target - x, axis=1)
    inside = err < mu * np.linalg.norm(target - x0, axis=1)
    if not inside.any():
        return None, None
    first = float(t[np.argmax(inside)])
    if not inside[-1]:
        return first, None
    out = np.nonzero(~inside)[0]
    settle = float(t[out[-1] + 1]) if out.size else float(t[0])
    return first, settle


def path_distance(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (same unit) from each point (m, d) to the polyline ``path`` (p, d), shape (m,)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("sd,sd->s", ab, ab), 1e-300)
    out = np.empty(len(points))
    for i0 in range(0, len(points), 256):
        P = points[i0 : i0 + 256]
        ap = P[:, None, :] - a[None]
        u = np.clip(np.einsum("msd,sd->ms", ap, ab) / L2, 0.0, 1.0)
        diff = ap - u[..., None] * ab[None]
        out[i0 : i0 + 256] = np.sqrt(np.min(np.einsum("msd,msd->ms", diff, diff), axis=1))
    return out


def demo_path_to(Y_demo: np.ndarray, x0: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The demonstration's path carried onto ``x0 -> goal`` by the roto-dilation (8), (n, d)."""
    S = rotodilation(Y_demo[-1] - Y_demo[0], goal - x0)
    return x0 + (Y_demo - Y_demo[0]) @ S.T


def metrics(task: Task, rec: dict, Y_demo: np.ndarray) -> dict:
    """The peers.csv metrics of one trace (see the module docstring)."""
    n, dt = task.n, task.dt
    t = np.arange(n) * dt
    x, xd, xdd = rec["x"], rec["xd"], rec["xdd"]
    x0 = x[0]
    ok = np.all(np.isfinite(x), axis=1)
    n_ok = int(np.argmin(ok)) if not ok.all() else n
    first, settle = arrival_times(t[:n_ok], x[:n_ok], task.target[:n_ok], x0)
    kT = min(int(round(task.final / dt)), n - 1)
    if first is None:
        k_stop = n_ok - 1
    else:
        k_stop = max(kT, int(round(first / dt)))
    k_stop = min(k_stop, n_ok - 1)
    win = slice(0, k_stop + 1)
    path = demo_path_to(Y_demo, x0, task.target[kT])
    pts = x[win]
    if len(pts) > 2000:
        pts = pts[np.linspace(0, len(pts) - 1, 2000).round().astype(int)]
    jerk = np.linalg.norm(np.diff(xdd[win], axis=0), axis=1) / dt
    sec = lambda v: (v - task.final) if v is not None else math.nan  # noqa: E731
    step_us = rec["step_s"][np.isfinite(rec["step_s"])] * 1e6
    return dict(
        arrival_error_s=sec(first),
        settle_error_s=sec(settle),
        error_at_deadline_mm=float(np.linalg.norm(task.target[kT] - x[kT]) * 1e3) if kT < n_ok else math.nan,
        shape_error_mm=float(np.mean(path_distance(pts, path)) * 1e3),
        max_speed=float(np.max(np.linalg.norm(xd[win], axis=1))),
        max_acceleration=float(np.max(np.linalg.norm(xdd[win], axis=1))),
        max_jerk=float(np.max(jerk)) if jerk.size else math.nan,
        step_median_us=float(np.median(step_us)) if step_us.size else math.nan,
        step_p99_us=float(np.percentile(step_us, 99)) if step_us.size else math.nan,
        converged=first is not None,
        _step_us=step_us,
    )


def task_rows(task: Task, methods: dict, recs: dict, Y_demo: np.ndarray, best: dict | None = None) -> list[dict]:
    """One peers.csv row per method of :data:`METHODS` for one task: its metrics, or
    ``converged = "unsupported"`` with the reason when the method could not be built."""
    rows = []
    for name in METHODS:
        m = methods.get(name, None)
        if m is None or isinstance(m, Exception):
            rows.append(
                dict(
                    method=name, task=task.name, converged="unsupported", note=str(m) if m is not None else "not built"
                )
            )
            continue
        rec = recs[name]
        mt = metrics(task, rec, Y_demo)
        note = []
        if rec["error"]:
            note.append(rec["error"])
        if not m.gives_acceleration:
            note.append("xdd by backward difference")
        if best and name in best:
            note.append(_variant_name(best[name]))
        if getattr(m, "errors", 0):
            t_e, msg = m.first_error or (math.nan, "")
            note.append(
                f"{m.errors} failed Ruckig calculations (the last trajectory followed), first at t = {t_e:.2f} s: {msg}"
            )
        rows.append(dict(method=name, task=task.name, **mt, note="; ".join(note)))
    return rows


def arrival_score(rows) -> float:
    """Mean |arrival error| (s) over rows, a row without arrival counting as 2 s (the horizon)."""
    v = [abs(r["arrival_error_s"]) if r["converged"] else 2.0 for r in rows]
    return float(np.mean(v)) if v else math.inf


def choose_variants(tasks, demos, variants=None):
    """Run each peer's variants on every task; return (best kwargs per peer, variant rows).

    The best variant has the lowest :func:`arrival_score`; ties go to the lower mean shape error.
    """
    rows, best = [], {}
    for peer, options in (variants or VARIANTS).items():
        scores = []
        for opt in options:
            rr = []
            for task in tasks:
                t_demo, Y_demo, _ = demos[task.demo]
                m = make_methods(t_demo, Y_demo, {}, {peer: opt}, only=(peer,))[peer]
                if isinstance(m, Exception):
                    break
                rec = run_task(task, {peer: m}, Y_demo[0])[peer]
                mt = metrics(task, rec, Y_demo)
                mt.update(method=peer, variant=_variant_name(opt), task=task.name)
                rr.append(mt)
            if not rr:
                break
            rows += rr
            scores.append((arrival_score(rr), float(np.mean([r["shape_error_mm"] for r in rr])), opt))
        if scores:
            best[peer] = min(scores, key=lambda s: s[:2])[2]
    return best, rows


def _variant_name(opt: dict) -> str:
    return " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in opt.items())


# ------------------------------------------------------------------------------ closed loop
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
    from ..control import TickStatus, TsidController
    from ..robot import Plant, load_ur5
    from ..sim.experiments import controller_config
    from ..sim.runner import FEEDFORWARDS, physics_step, tick_mean_acceleration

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


# ------------------------------------------------------------------------------ the study
def _cell(v):
    """A CSV cell: booleans as words, non-finite floats empty."""
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return "" if not math.isfinite(v) else v
    return v


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    """The peers study: ``DIR/peers/peers.csv``, ``variants.csv``, ``closed_loop.csv``, a figure."""
    d = study_dir(out, "peers")
    demos = demos_and_dmps()
    tasks = sim_tasks(quick)
    e3 = e3_task(t_end=QUICK_E3_S if quick else None)
    tasks.append(e3)
    variants = VARIANTS_QUICK if quick else VARIANTS
    best, variant_rows = choose_variants(tasks, demos, variants)
    bar = Progress(len(tasks), "peers", progress)
    rows, traces = [], {}
    for task in tasks:
        t_demo, Y_demo, dmps = demos[task.demo]
        methods = make_methods(t_demo, Y_demo, dmps, best)
        recs = run_task(task, methods, Y_demo[0])
        rows += task_rows(task, methods, recs, Y_demo, best)
        if task.name in ("S-3-moving", "E-3"):
            traces[task.name] = (task, recs, Y_demo)
        bar.update()
    files = [write_csv(d / "peers.csv", HEADER, [[_cell(r.get(k, "")) for k in HEADER] for r in rows])]
    files.append(
        write_csv(
            d / "variants.csv", VARIANT_HEADER, [[_cell(r.get(k, "")) for k in VARIANT_HEADER] for r in variant_rows]
        )
    )
    # closed loop on E-3
    t_cl = QUICK_CL_S if quick else None
    t_e, Y_e, dmps_e = demos["e3"]
    cl = closed_loop(e3, make_methods(t_e, Y_e, dmps_e, best), t_end=t_cl)
    files.append(
        write_csv(d / "closed_loop.csv", CL_HEADER, [[_cell(r.get(k, "")) for k in CL_HEADER] for r in cl.values()])
    )
    files.append(_figure(d / "paths.png", traces, cl))
    md = _report(rows, variant_rows, best, variants, cl, quick)
    claims = _claims(rows)
    return StudyResult("peers", md, files, claims)


COLORS = {
    "wbc-dmp-polynomial": "b",
    "wbc-dmp-exponential": "r",
    "ruckig": "k",
    "movement_primitives": "m",
    "pydmps": "c",
}


def _figure(path: Path, traces, cl) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    for a, key, (i, j) in ((ax[0], "S-3-moving", (0, 1)), (ax[1], "E-3", (1, 0))):
        if key not in traces:
            a.set_visible(False)
            continue
        task, recs, Y_demo = traces[key]
        kT = min(int(round(task.final / task.dt)), task.n - 1)
        for name, rec in recs.items():
            a.plot(rec["x"][: kT + 1, i], rec["x"][: kT + 1, j], COLORS[name], lw=1.2, label=name)
        x0 = next(iter(recs.values()))["x"][0]
        p = demo_path_to(Y_demo, x0, task.target[kT])
        a.plot(p[:, i], p[:, j], color="0.6", ls="--", lw=1.0, label="demonstration, roto-dilated onto x0 -> target(T)")
        a.plot(task.target[: kT + 1, i], task.target[: kT + 1, j], "g:", lw=1.0, label="target")
        a.plot(task.target[kT, i], task.target[kT, j], "g*", ms=10)
        a.set_title(f"{key}: paths to the deadline (T = {task.final:g} s)")
        a.set_xlabel("xyz"[i] + " (m)")
        a.set_ylabel("xyz"[j] + " (m)")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(alpha=0.3)
    if ax[0].get_legend_handles_labels()[0]:
        ax[0].legend(fontsize=6, loc="upper left")
    a = ax[2]
    for name, r in cl.items():
        if "tool" in r:
            a.plot(r["tool"][:, 1], r["tool"][:, 0], COLORS[name], lw=1.2, label=name)
    if "E-3" in traces:
        task = traces["E-3"][0]
        kT = min(int(round(task.final / task.dt)), task.n - 1)
        a.plot(task.target[:, 1], task.target[:, 0], "g:", lw=1.0, label="target")
        a.plot(task.target[kT, 1], task.target[kT, 0], "g*", ms=10)
    a.set_title(f"E-3 closed loop: UR5 tool paths ({CL_RATE:g} Hz)")
    a.set_xlabel("y (m)")
    a.set_ylabel("x (m)")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def family_of(task_name: str) -> str:
    if task_name.startswith("fig5-"):
        return task_name.rsplit("-t", 1)[0]
    if task_name.startswith("S-"):
        return "S-" + task_name.split("-", 2)[2]
    return task_name


def summarise(rows) -> list[dict]:
    """Per (method, task family): arrival (mean |error|, worst, arrived/total), shape, peaks, cost."""
    fams = []
    for r in rows:
        f = family_of(r["task"])
        if f not in fams:
            fams.append(f)
    out = []
    for f in fams:
        for name in METHODS:
            rr = [r for r in rows if r["method"] == name and family_of(r["task"]) == f]
            if not rr:
                continue
            if any(r["converged"] == "unsupported" for r in rr):
                out.append(dict(method=name, family=f, unsupported=rr[0]["note"]))
                continue
            arr = [r["arrival_error_s"] for r in rr if r["converged"]]

            def mx(k, rr=rr):
                v = [r[k] for r in rr if isinstance(r.get(k), float) and math.isfinite(r[k])]
                return max(v) if v else math.nan

            def mean(k, rr=rr):
                v = [r[k] for r in rr if isinstance(r.get(k), float) and math.isfinite(r[k])]
                return float(np.mean(v)) if v else math.nan

            pool = np.concatenate([r["_step_us"] for r in rr])
            out.append(
                dict(
                    method=name,
                    family=f,
                    n=len(rr),
                    arrived=len(arr),
                    arr_mean=float(np.mean(np.abs(arr))) if arr else math.nan,
                    arr_min=min(arr) if arr else math.nan,
                    arr_max=max(arr) if arr else math.nan,
                    err_T=mean("error_at_deadline_mm"),
                    shape=mean("shape_error_mm"),
                    v=mx("max_speed"),
                    a=mx("max_acceleration"),
                    j=mx("max_jerk"),
                    med=float(np.median(pool)) if pool.size else math.nan,
                    p99=float(np.percentile(pool, 99)) if pool.size else math.nan,
                )
            )
    return out


def summary_table(rows) -> list[str]:
    lines = [
        "| task family | method | arrived | arrival error (s) | at T (mm) | shape (mm) | peak v / a / jerk | "
        "step median / p99 (µs, pooled) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in summarise(rows):
        if "unsupported" in s:
            lines.append(f"| {s['family']} | {s['method']} | unsupported: {s['unsupported']} | | | | | |")
            continue
        arr = (
            "—"
            if s["arrived"] == 0
            else (f"{s['arr_min']:+.2f}" if s["n"] == 1 else f"{s['arr_min']:+.2f} .. {s['arr_max']:+.2f}")
        )
        lines.append(
            f"| {s['family']} | {s['method']} | {s['arrived']}/{s['n']} | {arr} | {fmt(s['err_T'], 1)} | "
            f"{fmt(s['shape'], 1)} | {s['v']:.2f} / {s['a']:.1f} / {s['j']:.0f} | "
            f"{fmt(s['med'], 1)} / {fmt(s['p99'], 1)} |"
        )
    return lines


def winners_table(rows) -> list[str]:
    """Per task family: the method with the best value of each figure, and the value."""
    crit = [
        ("closest arrival (mean abs. error, s; none = 2 s)", "arr", min),
        ("closest at T (mm)", "err_T", min),
        ("best shape (mm)", "shape", min),
        ("lowest peak jerk (m/s³)", "j", min),
        ("cheapest step (median µs)", "med", min),
    ]
    summ = [x for x in summarise(rows) if "unsupported" not in x]
    for x in summ:
        rr = [r for r in rows if r["method"] == x["method"] and family_of(r["task"]) == x["family"]]
        x["arr"] = arrival_score(rr)
    lines = ["| task family | " + " | ".join(c[0] for c in crit) + " |", "|---" * (len(crit) + 1) + "|"]
    fams = list(dict.fromkeys(x["family"] for x in summ))
    for f in fams:
        cells = []
        for _, key, _pick in crit:
            cand = [x for x in summ if x["family"] == f and math.isfinite(x[key])]
            if not cand:
                cells.append("—")
                continue
            b = min(cand, key=lambda x: x[key])
            nd = 0 if key == "j" else (2 if key == "arr" else 1)
            cells.append(f"{b['method']} ({b[key]:.{nd}f})")
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    return lines


def _report(rows, variant_rows, best, variants, cl, quick) -> str:
    lines = [
        "## peers: Ruckig, movement_primitives and pydmps on the same tasks",
        "",
        "Each method on the same tasks, demonstration, goal measurements and deadline profiles, stepped in "
        "lockstep (per-step cost measured interleaved). Arrival error: first time within the paper's "
        "`mu = 1 %` ball of the true target, minus the final deadline (range over the family's tasks; "
        "'arrived' counts tasks where it happened within 2 s after the deadline). 'At T': distance to the "
        "true target at the deadline (mean). Shape: mean distance of the executed path to the demonstration's "
        "path roto-dilated (8) onto start -> target(T) (mean over tasks). Peaks are the largest over the "
        "family (m/s, m/s², m/s³; units of the task: the S-k and Fig. 5 tasks move 1.4 m in 2 s, E-3 0.3 m in "
        "25-40 s). On E-3 the target moves by up to 0.3 m during the run, so its shape reference (the "
        "demonstration carried onto start -> target(T)) is one the goal estimate reaches only near the end: "
        "E-3's shape figures mix shape and goal-following. Step cost: median and p99 over every step of the "
        "family's tasks, all methods interleaved; on this shared 2-core host the p99 is mostly the host "
        "(a time slice lost inside a step), so compare p99s within one run only. Full rows: "
        "`peers/peers.csv`.",
        "",
        *summary_table(rows),
        "",
        "Who wins what, per family:",
        "",
        *winners_table(rows),
        "",
    ]
    lines += [
        "Closed loop, E-3 at 125 Hz (TSID + UR5 plant; the same loop for every method):",
        "",
        "| method | robot arrival error (s) | settle (s) | at T (mm) | max / mean tracking error (mm) | "
        "max torque / speed ratio | limit violations | QP fallbacks | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in cl.values():
        if "max_tracking_error_mm" not in r:
            lines.append(f"| {r['method']} | {r['note']} | | | | | | | |")
            continue
        lines.append(
            f"| {r['method']} | {fmt(r['robot_arrival_error_s'])} | {fmt(r['robot_settle_error_s'])} | "
            f"{fmt(r['robot_error_at_deadline_mm'], 1)} | {r['max_tracking_error_mm']:.2f} / "
            f"{r['mean_tracking_error_mm']:.2f} | {r['max_torque_ratio']:.2f} / {r['max_velocity_ratio']:.2f} | "
            f"{r['limit_violations']} | {r['qp_failures']} | {r['note']} |"
        )
    if quick:
        lines += [
            "",
            f"_Quick run: reduced grid; E-3 over its first {QUICK_E3_S:g} s only, the closed loop over "
            f"{QUICK_CL_S:g} s._",
        ]
    lines += [
        "",
        "Variants of the peers tried (arrival score: mean |arrival error| over every task, 2 s where "
        "none; ties: lower shape error); the kept one is the one in the tables above:",
        "",
        "| method | variant | arrival score (s) | mean shape (mm) | arrived |",
        "|---|---|---|---|---|",
    ]
    for peer in variants:
        for opt in variants[peer]:
            vn = _variant_name(opt)
            rr = [r for r in variant_rows if r["method"] == peer and r["variant"] == vn]
            if not rr:
                continue
            mark = " **(kept)**" if best.get(peer) == opt else ""
            lines.append(
                f"| {peer} | {vn}{mark} | {arrival_score(rr):.3f} | "
                f"{np.mean([r['shape_error_mm'] for r in rr]):.1f} | "
                f"{sum(bool(r['converged']) for r in rr)}/{len(rr)} |"
            )
    lines += ["", CHOICES, "", "![paths](peers/paths.png)", ""]
    return "\n".join(lines)


CHOICES = """How each method is used (every choice that could be disputed):

- **wbc-dmp**: `Execution.step` with the goal position and velocity (eqs. 21-22; position only for a
  stationary target); polynomial = the default reading, exponential = the literal law (10)-(14). On E-3 the
  exponential DMP (not in the paper) uses K = 800, N = 100 and alpha = 4.
- **Ruckig** 0.19.4 (community): re-plans every cycle from its own last output to the target state
  (goal predicted at the deadline with the measured velocity, `g + v_g (T_hat - t)`; the measured velocity;
  zero acceleration, since no method gets a goal acceleration and a difference of the S-k target's velocity,
  redrawn every 10 ms, is noise of +-50 m/s²). `minimum_duration = T_hat - t`. Limits, the same on every axis:
  the demonstration's peak speed, acceleration and jerk norms scaled to the deadline ((T_d / T_hat)^k) and to
  the distance (|g - x0| / |g_d - x_d0|), or the same never below the demonstration's own peaks (time factor
  >= 1); the target velocity is clipped to 0.99 of the velocity limit; variants with the measured goal instead
  of the prediction, and with a zero target velocity. Without
  waypoints Ruckig knows nothing of the demonstrated shape (its path is the time-synchronised per-axis profile):
  the community version sends intermediate positions to Ruckig's cloud API, a network service. On a failed
  calculation (0.19.4 raised `RuckigError` "error in step 2 ... for t sync" on feasible states at its velocity
  limit) the adapter keeps following the last valid trajectory; the rows say how often.
- **movement_primitives** 0.9.1 `DMP` (rk4-cython, 100 weights per axis, alpha_y = 25, beta_y = 6.25): the only
  ways its API changes the execution time are assigning `execution_time_` (the forcing term is rebuilt with the
  same weights; the phase `exp(-alpha_z t / T)` of the running clock jumps) or restarting the phase
  (`configure(start_y, start_yd)` + `reset()` with the remaining time, at every change of T_hat, so every step
  of a ramp); the goal is set with `configure(goal_y=...)` every step; `DMP` takes no goal velocity, its
  `DMPWithFinalVelocity` (a quintic moving attractor, Euler at 1 ms) is given the measured one
  (`configure(goal_yd=...)`); `imitate(..., allow_final_velocity=...)` both ways (both demonstrations end in
  motion). It returns no acceleration: `xdd` is the backward difference of its velocity.
- **pydmps** 0.2 `DMPs_discrete` (100 basis functions, ay = 25, by = ay / 4; ax = 1 as shipped, or 4): runs on
  numpy 2 unchanged. Its time unit is one demonstration, so it is built with `dt = dt_control / T_d` and its
  outputs converted (`xd = dy / T_d`, `xdd = ddy tau / T_d²`; its `ddy` is per unit of its own time and
  tau). Its per-step `tau` is the remaining phase time over the remaining time, and the nominal `T_d / T_hat`
  once the phase or the deadline is over (variant: always the nominal), within [0.05, 20] (one explicit Euler
  step per call); `dmp.goal` is set every step.
- **Goal of the DMP peers**: with a moving target they get the measured goal or the same constant-velocity
  prediction as Ruckig; both were run and the better (by arrival) kept.
- **Metrics**: all from the references at the control rate, each trace starting from the start at rest; jerk
  is the backward difference of the acceleration, so every DMP's first step (its acceleration jumps from rest to
  the forcing term's) and every deadline step (the acceleration jumps again) show as Delta a / dt; Ruckig starts
  at zero acceleration with bounded jerk. The shape window runs from t = 0 to the later of the deadline and the
  arrival (to the horizon without arrival)."""


def _claims(rows) -> list[dict]:
    by = {(r["method"], r["task"]): r for r in rows}
    claims = []
    found = [by.get(("ruckig", f"{k}-stationary")) for k in ("S-1", "S-3")]
    feasible = [r for r in found if r is not None and r.get("converged") is True]
    if feasible:
        worst = max(r["error_at_deadline_mm"] for r in feasible)
        claims.append(
            dict(
                claim="Ruckig reaches a stationary goal exactly at T when its limits allow (S-1, S-3)",
                paper="-",
                measured=f"worst distance at T {worst:.4f} mm",
                holds=worst < 0.1,
                tolerance="worst distance at T < 0.1 mm",
            )
        )
    cuts = [r for r in rows if r["task"].startswith("fig5-2to1")]
    poly = [r for r in cuts if r["method"] == "wbc-dmp-polynomial"]
    rk = [r for r in cuts if r["method"] == "ruckig"]
    if poly and rk and all(r.get("converged") in (True, False) for r in poly + rk):
        worst_p = max(abs(r["arrival_error_s"]) if r["converged"] else math.inf for r in poly)
        worst_r = max(r["arrival_error_s"] if r["converged"] else math.inf for r in rk)
        claims.append(
            dict(
                claim="2 -> 1 s cuts: the polynomial DMP meets every one; Ruckig with deadline-scaled "
                "limits is late on the later ones",
                paper="-",
                measured=f"worst {worst_p:+.2f} s vs Ruckig {worst_r:+.2f} s",
                holds=worst_p <= DT + 1e-9 and worst_r > DT,
                tolerance="polynomial's worst |error| <= one step (0.01 s) and Ruckig's worst > 0.01 s",
            )
        )
    jerk: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        if isinstance(r.get("max_jerk"), float) and math.isfinite(r["max_jerk"]):
            f = family_of(r["task"])
            jerk.setdefault(f, {}).setdefault(r["method"], []).append(r["max_jerk"])
    lower = [
        f
        for f, by_m in jerk.items()
        if "ruckig" in by_m and max(by_m["ruckig"]) < min(min(v) for m, v in by_m.items() if m != "ruckig")
    ]
    if jerk and all("ruckig" in by_m for by_m in jerk.values()):
        claims.append(
            dict(
                claim="Ruckig's peak jerk is below every DMP's, in every task family",
                paper="-",
                measured=f"{len(lower)} of {len(jerk)} families",
                holds=len(lower) == len(jerk),
                tolerance="Ruckig's highest peak below every other method's lowest, in every family",
            )
        )
    shape = {}
    for name in ("wbc-dmp-polynomial", "ruckig"):
        v = [r["shape_error_mm"] for r in rows if r["method"] == name and isinstance(r.get("shape_error_mm"), float)]
        shape[name] = float(np.mean(v)) if v else math.nan
    if all(math.isfinite(v) for v in shape.values()):
        claims.append(
            dict(
                claim="the DMP keeps the demonstrated shape better than Ruckig (mean over tasks)",
                paper="-",
                measured=f"{shape['wbc-dmp-polynomial']:.1f} mm vs {shape['ruckig']:.1f} mm",
                holds=shape["wbc-dmp-polynomial"] < shape["ruckig"],
                tolerance="the DMP's mean shape error below Ruckig's",
            )
        )
    return claims
