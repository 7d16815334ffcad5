"""The peers study's tasks: section IV-A's S-1..S-4 (stationary and moving target), Fig. 5's deadline steps
and E-3 as the closed loop senses it, each as the goal measurements and the true target per step (:class:`Task`);
and the demonstrations with wbc-dmp's two systems learned on them (:func:`demos_and_dmps`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ...dmp import Dmp
from ...sim.scenarios import paper_scenarios, random_velocity_target, step
from ..paper_setup import DT, demo, dmp as sim_dmp

#: control rate of E-3's task and of the closed loop (Hz)
CL_RATE = 125.0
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
    from ...sim.experiments import experiment_dmp, experiments
    from ...sim.target import HandTarget, TrackerSensor
    from ...tracking import FrontEndConfig, TrackerFrontEnd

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
    from ...sim.demos import load_demo
    from ...sim.experiments import experiment_dmp

    t_s, Y_s = demo()
    e3 = experiment_dmp()
    t_e, Y_e = load_demo()
    e3_exp = Dmp.fit(t_e, Y_e, config=replace(e3.config, system="exponential", alpha=4.0))
    return {
        "sim": (t_s, Y_s, {"wbc-dmp-polynomial": sim_dmp("polynomial"), "wbc-dmp-exponential": sim_dmp("exponential")}),
        "e3": (t_e - t_e[0], Y_e, {"wbc-dmp-polynomial": e3, "wbc-dmp-exponential": e3_exp}),
    }
