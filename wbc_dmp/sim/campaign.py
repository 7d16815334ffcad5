"""Randomised, fault-injected closed-loop episodes, each checked independently (the robustness campaign).

An episode is a pure function of its seed: :func:`draw_episode` turns the seed into an
:class:`EpisodeSpec` (a demonstration, a deadline profile, a target motion, a control rate, faults),
:func:`run_spec` runs it on the simulated UR5 with a :class:`~wbc_dmp.sim.checker.StepChecker` and returns
one row of ``episodes.csv``. Nothing is shared between episodes but read-only caches (the robot model and
its reachable shell), so :func:`run_episode` runs unchanged on any Dask worker.

Episode seeds: episode ``i`` of a campaign with seed ``S`` has seed ``S * 1_000_000 + i``
(:func:`episode_seed`); ``wbc-dmp study robustness --episode SEED`` replays one.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from .faults import FAULT_KINDS, TICK_KINDS, Fault, FaultPlan

#: columns of episodes.csv: the issue's contract first, then what helps reading a row
EPISODE_COLUMNS = [
    "episode",
    "seed",
    "rate_hz",
    "faults",
    "limit_violations",
    "nonfinite",
    "exception",
    "outcome",
    "final_time_error",
    "max_torque_ratio",
    "max_velocity_ratio",
    "wall_s",
    "target",
    "deadline_kind",
    "system",
    "policy",
    "t_end",
    "final_deadline",
    "arrival_time",
    "final_distance_m",
    "max_position_ratio",
    "brake_ticks",
    "relaxed_ticks",
    "reference_faults",
    "sensor_rejected",
    "tick_us_p50",
    "tick_us_max",
    "physics_steps",
    "error",
]
OUTCOMES = (
    "converged",
    "deadline_missed",
    "not_converged",
    "tracker_lost",
    "target_unreachable",
    "braked",
    "exception",
)
TARGETS = ("static", "hand", "accelerating", "teleporting", "out_of_reach")
DEADLINES = ("constant", "step", "ramp", "late_cut", "past")
RATES_HZ = (60.0, 125.0, 500.0)
#: probability that an episode draws each fault kind (independently): 11 kinds x 0.12 -> ~1,200 each in 10,000
FAULT_PROBABILITY = 0.12
#: a tool within this distance (m) of the true target counts as arrived
ARRIVAL_TOL = 0.01
SEEDS_PER_CAMPAIGN = 1_000_000


def episode_seed(campaign_seed: int, i: int) -> int:
    """Seed of episode ``i`` (0 <= i < 1e6) of the campaign with seed ``campaign_seed``."""
    if not 0 <= i < SEEDS_PER_CAMPAIGN:
        raise ValueError(f"episode index must be in [0, {SEEDS_PER_CAMPAIGN}), got {i!r}")
    return int(campaign_seed) * SEEDS_PER_CAMPAIGN + int(i)


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything one episode is made of (plain data, picklable).

    Attributes
    ----------
    seed : int
    rate_hz : float                     control rate (60, 125 or 500)
    demo_t : tuple of floats (s)        demonstration sample times, shape (n,)
    demo_y : tuple of 3-tuples (m)      demonstration positions, shape (n, 3) (relative: only its shape matters)
    system : str                        "polynomial" or "exponential"
    policy : str                        deadline policy, "feasible" or "strict"
    target : str                        one of :data:`TARGETS`
    target_point : 3-tuple (m)          where the target starts (base frame)
    target_args : tuple                 the motion's parameters (see :func:`make_target`)
    deadline_kind : str                 one of :data:`DEADLINES`
    deadline_args : tuple               the profile's parameters (see :func:`make_deadline`)
    t_end : float (s)
    faults : tuple of Fault
    """

    seed: int
    rate_hz: float
    demo_t: tuple
    demo_y: tuple
    system: str
    policy: str
    target: str
    target_point: tuple
    target_args: tuple
    deadline_kind: str
    deadline_args: tuple
    t_end: float
    faults: tuple = field(default_factory=tuple)


def _demo(rng, T_d: float):
    """A random smooth path: a minimum-jerk line of 0.1-0.4 m plus 1-3 sine bumps across it."""
    n = max(int(round(T_d * 100.0)), 20) + 1
    t = np.linspace(0.0, T_d, n)
    u = t / T_d
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    d = rng.normal(size=3)
    d *= rng.uniform(0.1, 0.4) / np.linalg.norm(d)
    y = mj[:, None] * d[None, :]
    for _ in range(int(rng.integers(1, 4))):
        side = np.cross(d, rng.normal(size=3))
        side *= rng.uniform(0.0, 0.3) * np.linalg.norm(d) / max(np.linalg.norm(side), 1e-12)
        y += np.sin(np.pi * int(rng.integers(1, 4)) * mj)[:, None] * side[None, :]
    return t, y


def draw_episode(seed: int) -> EpisodeSpec:
    """The episode of ``seed`` (deterministic)."""
    from ..robot import load_ur5
    from ..robot.workspace import reach_shell

    rng = np.random.default_rng(int(seed))
    rate = float(rng.choice(RATES_HZ))
    T_d = float(rng.uniform(1.0, 3.0))
    demo_t, demo_y = _demo(rng, T_d)
    system = "exponential" if rng.random() < 0.3 else "polynomial"
    policy = "strict" if rng.random() < 0.5 else "feasible"
    # the target: around the reachable shell, in front of the arm's start (some near its edge)
    robot = load_ur5()
    shell = reach_shell(robot)
    x0 = robot.tool_position(robot.q0)
    c = np.array(shell.centre)
    az0 = math.atan2(x0[1] - c[1], x0[0] - c[0])
    az = az0 + rng.uniform(-1.2, 1.2)
    el = rng.uniform(-0.4, 0.8)
    edge = rng.random() < 0.3
    target = str(rng.choice(TARGETS))
    frac = rng.uniform(0.9, 1.0) if edge else rng.uniform(0.4, 0.8)
    r = frac * shell.radius_at(el)
    if target == "out_of_reach":
        r = rng.uniform(1.1, 2.5) * shell.radius_at(el)
    point = c + r * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    T0 = float(rng.uniform(1.0, 4.0))
    if target == "hand":
        args: tuple = (int(rng.integers(1 << 31)), float(rng.uniform(0.02, 0.1)))
    elif target == "accelerating":
        a = rng.normal(size=3)
        a *= rng.uniform(0.05, 0.5) / np.linalg.norm(a)
        args = tuple(float(x) for x in a)
    elif target == "teleporting":
        off = rng.normal(size=3)
        off *= rng.uniform(0.2, 1.0) / np.linalg.norm(off)
        args = (float(rng.uniform(0.2, 0.9) * T0), *(float(x) for x in off))
    else:
        args = ()
    kind = str(rng.choice(DEADLINES))
    if kind == "constant":
        dargs: tuple = (T0,)
    elif kind == "step":
        dargs = (T0, float(rng.uniform(0.3, 2.5) * T0), float(rng.uniform(0.1, 0.8) * T0))
    elif kind == "ramp":
        ta = float(rng.uniform(0.0, 0.5) * T0)
        dargs = (T0, float(rng.uniform(0.4, 2.5) * T0), ta, ta + float(rng.uniform(0.2, 0.5) * T0))
    elif kind == "late_cut":  # e.g. 2 s before the end the deadline is cut to 0.05 s from then
        before = float(rng.uniform(0.2, min(2.0, 0.9 * T0)))
        dargs = (T0, T0 - before, float(rng.uniform(0.02, 0.2)))
    else:  # past: at t_c the deadline becomes one already gone
        t_c = float(rng.uniform(0.2, 0.8) * T0)
        dargs = (T0, t_c, float(rng.uniform(0.05, 1.0)))
    faults = []
    for k in FAULT_KINDS:
        if rng.random() >= FAULT_PROBABILITY:
            continue
        t_f = float(rng.uniform(0.05, 0.8) * T0)
        arg: float | None
        if k == "dropout":
            arg = float(rng.uniform(1.0, 3.0))
        elif k in TICK_KINDS:
            arg = int(rng.choice([1, 50, 2000]))
        elif k == "lost":
            arg = None
        else:
            arg = FAULT_KINDS[k][1]
        faults.append(Fault(k, arg, round(t_f, 4)))
    last = dargs[1] if kind in ("step", "ramp") else T0  # the deadline the profile ends on
    t_end = min(max(T0, last) + 1.5, 8.0)
    return EpisodeSpec(
        int(seed),
        rate,
        tuple(float(x) for x in demo_t),
        tuple(tuple(float(v) for v in row) for row in demo_y),
        system,
        policy,
        target,
        tuple(float(x) for x in point),
        args,
        kind,
        dargs,
        float(t_end),
        tuple(faults),
    )


def make_target(spec: EpisodeSpec):
    """The target motion of ``spec``."""
    from .target import AcceleratingTarget, HandTarget, JumpTarget, StaticTarget

    p = spec.target_point
    a = spec.target_args
    if spec.target == "hand":
        return HandTarget(p, extent=(0.3, 0.5, 0.3), seed=a[0], speed_max=a[1], f_min=0.05, f_max=0.4)
    if spec.target == "accelerating":
        return AcceleratingTarget(p, a)
    if spec.target == "teleporting":
        return JumpTarget(StaticTarget(p), a[0], a[1:4])
    return StaticTarget(p)


def make_deadline(spec: EpisodeSpec):
    """The deadline profile ``t -> T_hat`` (s) of ``spec``."""
    from .scenarios import ramp, step

    a = spec.deadline_args
    if spec.deadline_kind == "step":
        return step(a[0], a[1], a[2])
    if spec.deadline_kind == "ramp":
        return ramp(a[0], a[1], a[2], a[3])
    if spec.deadline_kind == "late_cut":
        T0, t_c, left = a
        return lambda t: T0 if t < t_c else t_c + left
    if spec.deadline_kind == "past":
        T0, t_c, ago = a
        return lambda t: T0 if t < t_c else t_c - ago
    T0 = a[0]
    return lambda t: T0


def build_loop(spec: EpisodeSpec, accelerated: bool | None = None):
    """``(loop, deadline, plan)`` for ``spec``: the DMP learnt from its demonstration, the controller of its rate."""
    from dataclasses import replace

    from ..control import TsidController
    from ..dmp import Dmp, DmpConfig
    from ..robot import Plant, load_ur5
    from ..tracking import FrontEndConfig
    from .experiments import controller_config
    from .feasibility import DeadlineSupervisor, SupervisorConfig
    from .runner import ClosedLoop, physics_step
    from .target import TrackerSensor

    robot = load_ur5()
    t = np.array(spec.demo_t)
    y = np.array(spec.demo_y)
    T_d = float(t[-1] - t[0])
    cfg = DmpConfig(system=spec.system, K=800.0, alpha=2.0 * T_d if spec.system == "polynomial" else 4.0, mu=0.01)
    dmp = Dmp.fit(t, y, config=cfg)
    deadline = make_deadline(spec)
    plan = FaultPlan(spec.faults).resolve(deadline(0.0))
    target = plan.target(make_target(spec))
    sensor = TrackerSensor(target, 60.0, **plan.sensor_kwargs(dict(noise_std=0.00025, seed=spec.seed)))
    ccfg = controller_config(spec.rate_hz)
    ctrl = TsidController(robot, ccfg, accelerated=accelerated)
    plant = Plant(robot, replace(robot.config.plant, dt=physics_step(ccfg.dt, robot.config.plant.dt)))
    sup = DeadlineSupervisor(robot, SupervisorConfig(policy=spec.policy))
    loop = ClosedLoop(robot, dmp, ctrl, sensor, plant, FrontEndConfig(), supervisor=sup)
    return loop, deadline, plan


def _outcome(log, arrived: bool, arrival: float, final_deadline: float, reachable: bool) -> str:
    """The row's outcome, first that applies: the tracker lost for good, arrived (by the last deadline
    + 0.25 s or not), the target outside the reachable shell at the end, the controller braking at the
    end, else not converged."""
    from ..control import TickStatus

    ev = log.frontend
    if ev is not None and ev.tracker_lost is not None and ev.lost_count > ev.reacquisitions:
        return "tracker_lost"
    if arrived:
        return "converged" if arrival <= max(final_deadline, log.t[0]) + 0.25 else "deadline_missed"
    if not reachable:
        return "target_unreachable"
    if int(log.status[-1]) >= int(TickStatus.BRAKE):
        return "braked"
    return "not_converged"


def run_spec(spec: EpisodeSpec, episode: int = -1, accelerated: bool | None = None) -> dict:
    """Run one episode and return its row (keys :data:`EPISODE_COLUMNS`). Never raises: an exception
    anywhere is the row's ``exception`` (1), ``outcome`` ("exception") and ``error`` (its last line)."""
    from ..control import TickStatus
    from ..robot import load_ur5
    from ..robot.workspace import reach_shell
    from .checker import StepChecker

    row: dict = dict.fromkeys(EPISODE_COLUMNS, math.nan)
    row.update(
        episode=episode,
        seed=spec.seed,
        rate_hz=spec.rate_hz,
        faults=";".join(str(f) for f in spec.faults),
        target=spec.target,
        deadline_kind=spec.deadline_kind,
        system=spec.system,
        policy=spec.policy,
        t_end=spec.t_end,
        exception=0,
        limit_violations=0,
        nonfinite=0,
        error="",
    )
    w0 = time.perf_counter()
    robot = load_ur5()
    checker = StepChecker(robot.model)
    try:
        loop, deadline, plan = build_loop(spec, accelerated)
        log = loop.run(deadline, spec.t_end, faults=plan, checker=checker)
        dist = np.linalg.norm(log.target - log.tool, axis=1)
        hit = np.nonzero(dist < ARRIVAL_TOL)[0]
        # arrived: within the tolerance at the end, the first time of the last stretch within it
        arrived = bool(dist[-1] < ARRIVAL_TOL)
        arrival = math.nan
        if arrived:
            gaps = np.nonzero(np.diff(hit) > 1)[0]
            arrival = float(log.t[hit[gaps[-1] + 1] if gaps.size else hit[0]])
        final_deadline = float(log.deadline[-1])
        counts = loop.ctrl.counts
        ff = log.frontend.faults if log.frontend is not None else None
        row.update(
            outcome=_outcome(log, arrived, arrival, final_deadline, reach_shell(robot).contains(log.target[-1])),
            final_deadline=final_deadline,
            arrival_time=arrival,
            final_time_error=arrival - final_deadline if arrived else math.nan,
            final_distance_m=float(dist[-1]),
            brake_ticks=int(counts[int(TickStatus.BRAKE)] + counts[int(TickStatus.HOLD)]),
            relaxed_ticks=int(counts[int(TickStatus.RELAXED)]),
            reference_faults=log.reference_faults,
            sensor_rejected=(ff.nonfinite + ff.jumps + ff.bad_time) if ff is not None else 0,
            tick_us_p50=float(np.median(log.tick_us)),
            tick_us_max=float(np.max(log.tick_us)),
        )
    except Exception as exc:  # the campaign records it; it must not end the campaign
        row.update(exception=1, outcome="exception", error=f"{type(exc).__name__}: {exc}"[:300])
        row["traceback"] = traceback.format_exc()
    s = checker.summary()
    row.update(
        limit_violations=s["limit_violations"],
        nonfinite=s["nonfinite"],
        max_torque_ratio=s["max_torque_ratio"],
        max_velocity_ratio=s["max_velocity_ratio"],
        max_position_ratio=s["max_position_ratio"],
        physics_steps=s["steps"],
    )
    row["wall_s"] = time.perf_counter() - w0
    return row


def run_episode(seed: int, episode: int = -1) -> dict:
    """The row of the episode of ``seed`` (pure: the same seed gives the same row, but ``wall_s``)."""
    try:
        spec = draw_episode(seed)
    except Exception as exc:
        row: dict = dict.fromkeys(EPISODE_COLUMNS, math.nan)
        row.update(episode=episode, seed=seed, exception=1, outcome="exception", error=f"draw: {exc}", wall_s=0.0)
        return row
    return run_spec(spec, episode)


def run_batch(seeds_and_indices: list) -> list:
    """Rows of several episodes (one Dask task per batch: fewer round trips than one per episode)."""
    return [run_episode(s, i) for s, i in seeds_and_indices]
