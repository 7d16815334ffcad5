"""Benchmark of the whole control tick (estimate -> DMP -> PID -> QP -> torque), split by stage,
and the speed of the closed-loop simulation against real time (500 Hz control, 1 kHz physics)."""
from __future__ import annotations

import time

import numpy as np

from ..control import STAGES, TsidController
from ..dmp import Reference
from ..robot import Plant, load_ur5
from .experiments import controller_config, experiment_dmp, experiments, make_loop
from .target import HandTarget, TrackerSensor


def measure(n_ticks: int = 10000, rate_hz: float = 500.0, seed: int = 0) -> dict:
    """Time ``n_ticks`` consecutive ticks of E-3 (moving target) with per-stage timers.

    Returns
    -------
    dict
        ``stages``: name -> (median µs, p99 µs); ``tick``: (median, p99) of the whole tick;
        ``realtime``: simulated seconds per wall second of the full closed loop (plant included).
    """
    robot = load_ur5()
    dmp = experiment_dmp()
    e = experiments()["E-3"]
    target = HandTarget(dmp.goal_demo, extent=(0.3, 1.0, 0.3), seed=seed, speed_max=0.02)
    sensor = TrackerSensor(target, 60.0, 0.00025, seed=seed)
    from ..dmp import GoalEstimator

    est = GoalEstimator(3, velocity_cutoff_hz=1.0)
    ctrl = TsidController(robot, controller_config(rate_hz), profile=True)
    plant = Plant(robot)
    ctrl.reset(plant.q)
    dt = 1.0 / rate_hz
    first = sensor.poll(0.0)
    est.update(*first)
    ex = dmp.start(e.deadline(0.0), x0=robot.tool_position(plant.q), goal=est.position)
    ref = Reference.zeros(3)
    tau = np.zeros(6)
    gvel = np.zeros(3)
    names = ("estimate", "dmp", *STAGES, "tick")
    T = np.zeros((n_ticks, len(names)))
    perf = time.perf_counter_ns
    for k in range(n_ticks):
        t = k * dt
        if ex.t > e.desired + 1.0:  # restart the run so every tick is a live DMP tick
            ex = dmp.start(e.deadline(0.0), x0=robot.tool_position(plant.q), goal=est.position)
        q, v = plant.q, plant.v
        T_hat = e.deadline(ex.t)
        c0 = perf()
        while True:
            smp = sensor.poll(t)
            if smp is None:
                break
            est.update(*smp)
        est.check_timeout(t)
        c1 = perf()
        gvel[:] = est.velocity
        ex.step(dt, T_hat, est.position, gvel, out=ref)
        c2 = perf()
        ctrl.compute(q, v, ref.x, ref.xd, ref.xdd, dt, out=tau)
        c3 = perf()
        T[k, 0] = (c1 - c0) / 1e3
        T[k, 1] = (c2 - c1) / 1e3
        T[k, 2:2 + len(STAGES)] = ctrl.stage_ns / 1e3
        T[k, -1] = (c3 - c0) / 1e3
        plant.step_to(t + dt, tau)
    stages = {n: (float(np.median(T[:, i])), float(np.percentile(T[:, i], 99))) for i, n in enumerate(names)}
    # real-time factor of the whole closed loop, logging included
    loop = make_loop(rate_hz, seed)
    t_sim = 20.0
    w0 = time.perf_counter()
    loop.run(e.deadline, t_sim)
    wall = time.perf_counter() - w0
    return dict(stages=stages, n=n_ticks, rate_hz=rate_hz, realtime=t_sim / wall, wall_s=wall, t_sim=t_sim)


def format_table(res: dict) -> str:
    lines = [f"Control tick at {res['rate_hz']:.0f} Hz, E-3 with a moving target, {res['n']} ticks:", "",
             "| stage | median (µs) | p99 (µs) |", "|---|---|---|"]
    for n, (m, p) in res["stages"].items():
        lines.append(f"| {'**whole tick**' if n == 'tick' else n} | {m:.1f} | {p:.1f} |")
    lines += ["", f"Closed loop (1 kHz physics, logging included): {res['t_sim']:.0f} s simulated in "
              f"{res['wall_s']:.2f} s = **{res['realtime']:.1f}x real time**."]
    return "\n".join(lines)
