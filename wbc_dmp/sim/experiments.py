"""Experiments E-1..E-4 of section IV-B, simulated, and a stress run beyond the paper.

Setup: the 3-D demonstration ``models/demo_reach_10s.csv`` (T_d = 10 s), polynomial system,
K = 800, D = 2 sqrt(K), N = 100, k_tau = 1, delta = 0.01, mu = 0.01. "alpha = 1/2T_d" is read
as *the alpha that makes tau = 1 s for the demonstration*: with the printed (16),
``tau_0 = 2 alpha T_d = 1`` gives exactly alpha = 1/(2 T_d); with the consistent (16) used here,
``tau_0 = 2 T_d / alpha = 1`` gives alpha = 2 T_d (= 20 for T_d = 10 s). Both readings then run
the transformation system at the same speed as the simulations of IV-A (tau_0 = 1 s there too).

The target is moved "by hand": :class:`~wbc_dmp.sim.target.HandTarget`, smooth seeded random
motion within 0.3 x 1.0 x 0.3 m (the paper's 1.0 m axis is the lateral one in front of the
robot), sensed at 60 Hz with 0.25 mm noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np

from .._resources import data_path
from ..control import TsidController, load_tsid_config
from ..dmp import Dmp, DmpConfig
from ..robot import Plant, load_ur5
from ..tracking import FrontEndConfig
from .demos import REACH_CSV, load_demo, load_pose_demo
from .runner import ClosedLoop, RunLog, _deadline_profile, physics_step, qp_failures
from .scenarios import ramp, step
from .target import HandTarget, StaticTarget, TrackerSensor

RATES_HZ = (60.0, 125.0, 500.0)
SUMMARY_HEADER = [
    "experiment",
    "control_rate_hz",
    "desired_time",
    "final_time",
    "max_tracking_error_m",
    "max_torque_ratio",
    "max_velocity_ratio",
    "limit_violations",
    "qp_failures",
    "tick_median_us",
    "tick_p99_us",
    # added with the tracker front-end (issue 10): the three final times, the seed, the faults
    "seed",
    "phase_end_time",
    "ideal_final_time",
    "arrival_error",
    "max_orientation_error_deg",
    "tracker_lost",
    "target_unreachable",
    # added with the deadline feasibility check (issue 13)
    "deadline_feasible",
    "earliest_feasible_time",
    "flag_time",
    # added with the full pose (issue 11): tool vs goal orientation at the final time,
    # tool vs the orientation reference over the run (the start orientation without one)
    "final_orientation_error_deg",
    "max_orientation_tracking_error_deg",
    # added with the user's own data: the turn the goal orientation asks for and the tool's largest turn from its
    # start (max_orientation_error_deg is the latter under a misleading name: kept one release, then dropped),
    # the run's end and the deadline profile the row refers to ("" for the experiment's own)
    "goal_turn_deg",
    "max_tool_turn_deg",
    "t_end_s",
    "deadline_profile",
]
#: columns that are kept one release for old readers, each with the column that replaces it
DEPRECATED_COLUMNS = {"max_orientation_error_deg": "max_tool_turn_deg"}

#: the deadline policy of :func:`make_loop` / :func:`run_experiment` (:mod:`wbc_dmp.sim.feasibility`)
DEFAULT_DEADLINE_POLICY = "feasible"


@dataclass(frozen=True)
class Experiment:
    name: str
    deadline: Callable[[float], float]
    desired: float
    description: str
    t_end: float


def experiments() -> dict[str, Experiment]:
    """E-1..E-4 and the stress run. The paper does not say over which interval the gradual
    changes of E-1/E-2 happen; here T_hat moves linearly over t in [5, 20] s."""
    return {
        "E-1": Experiment("E-1", ramp(35.0, 50.0, 5.0, 20.0), 50.0, "T_hat 35 -> 50 s over [5, 20] s", 53.0),
        "E-2": Experiment("E-2", ramp(50.0, 35.0, 5.0, 20.0), 35.0, "T_hat 50 -> 35 s over [5, 20] s", 38.0),
        "E-3": Experiment("E-3", step(25.0, 40.0, 15.0), 40.0, "T_hat 25 -> 40 s at t = 15 s", 43.0),
        "E-4": Experiment("E-4", step(50.0, 40.0, 20.0), 40.0, "T_hat 50 -> 40 s at t = 20 s", 43.0),
        "stress": Experiment(
            "stress",
            step(40.0, 3.0, 15.0),
            15.0,
            "T_hat 40 -> 3 s at t = 15 s: already past, finish as fast as the limits allow",
            20.0,
        ),
    }


@cache
def experiment_dmp(path: str = str(REACH_CSV)) -> Dmp:
    """The DMP of section IV-B learned from the stored demonstration, or from another
    demonstration file at ``path``: ``t,x,y,z`` (position) or ``t,x,y,z,qw,qx,qy,qz`` (full pose:
    the quaternion system runs on the same clock), see :mod:`wbc_dmp.dmp.demo_file`."""
    t, Y, Q = load_pose_demo(Path(path))
    T_d = float(t[-1] - t[0])
    cfg = DmpConfig(system="polynomial", K=800.0, alpha=2.0 * T_d, n_kernels=100, k_tau=1.0, delta=0.01, mu=0.01)
    return Dmp.fit(t, Y, config=cfg, orientation=Q)


def controller_config(rate_hz: float):
    """Shipped controller file for a control rate: controllers/tsid.toml (500 Hz) or tsid_<rate>hz.toml."""
    name = "tsid.toml" if abs(rate_hz - 500.0) < 1e-9 else f"tsid_{int(round(rate_hz))}hz.toml"
    try:
        path = data_path("controllers", name)
    except ValueError as exc:
        raise ValueError(f"rate_hz: no controller file for {rate_hz!r} Hz ({exc})") from None
    return load_tsid_config(path)


def make_loop(
    rate_hz: float = 125.0,
    seed: int = 0,
    target=None,
    robot=None,
    sensor_kwargs=None,
    profile: bool = False,
    accelerated: bool | None = None,
    demo: str | Path | None = None,
    frontend: FrontEndConfig | None = None,
    deadline_policy: str | None = DEFAULT_DEADLINE_POLICY,
    supervisor_config=None,
    faults=None,
    feedforward: str = "tick",
) -> ClosedLoop:
    """A closed loop with the experiments' DMP, a hand-moved target and the controller for the rate.

    ``target``: the target (e.g. a :class:`~wbc_dmp.sim.target.StaticTarget` or
    :class:`~wbc_dmp.sim.target.RecordedTarget`); default: the simulated hand, moving about the
    demonstration's end point in the robot base frame (a demonstration is taken as recorded where the
    object was: this, and the goal before the tracker's first sample, are the only places the loop uses
    the demonstration's raw coordinates; the DMP is invariant to its scale and position by (8)).

    ``deadline_policy``: ``"feasible"`` or ``"strict"`` (:mod:`wbc_dmp.sim.feasibility`; both check each
    deadline change and record it), or None: no check at all (the loop as it was before the check);
    ``supervisor_config`` (a :class:`~wbc_dmp.sim.feasibility.SupervisorConfig`) overrides the check's settings
    (its policy is replaced by ``deadline_policy``).

    ``accelerated`` is passed to :class:`~wbc_dmp.control.TsidController` (None: its default);
    ``demo``: a demonstration CSV to learn the DMP from instead of the shipped one (None);
    ``frontend`` configures the tracker front-end (default :class:`FrontEndConfig`;
    ``FrontEndConfig.paper()`` is the printed pairing of (21) with (22));
    ``faults``: a resolved :class:`~wbc_dmp.sim.faults.FaultPlan` whose sensor and target faults are built in
    (pass it to :meth:`ClosedLoop.run` too, for the controller and DMP ones);
    ``feedforward``: the acceleration handed to the controller, ``"tick"`` (the reference's mean over the
    tick) or ``"sampled"`` (the DMP's at the tick; the loop before), see :mod:`wbc_dmp.sim.runner`."""
    robot = robot or load_ur5()
    dmp = experiment_dmp() if demo is None else experiment_dmp(str(demo))
    if target is None:
        target = HandTarget(dmp.goal_demo, extent=(0.3, 1.0, 0.3), seed=seed, speed_max=0.02)
    skw = dict(noise_std=0.00025, seed=seed, **(sensor_kwargs or {}))
    if faults is not None:
        target = faults.target(target)
        skw = faults.sensor_kwargs(skw)
    sensor = TrackerSensor(target, 60.0, **skw)
    cfg = controller_config(rate_hz)
    ctrl = TsidController(robot, cfg, profile=profile, accelerated=accelerated)
    plant_cfg = replace(robot.config.plant, dt=physics_step(cfg.dt, robot.config.plant.dt))
    sup = None
    if deadline_policy is not None:
        from .feasibility import DeadlineSupervisor, SupervisorConfig

        sup = DeadlineSupervisor(robot, replace(supervisor_config or SupervisorConfig(), policy=deadline_policy))
    return ClosedLoop(
        robot,
        dmp,
        ctrl,
        sensor,
        Plant(robot, plant_cfg),
        frontend or FrontEndConfig(),
        supervisor=sup,
        feedforward=feedforward,
    )


def run_experiment(
    name: str,
    rate_hz: float = 125.0,
    seed: int = 0,
    on_tick=None,
    target=None,
    demo: str | Path | None = None,
    frontend: FrontEndConfig | None = None,
    deadline_policy: str | None = DEFAULT_DEADLINE_POLICY,
    deadline=None,
    supervisor_config=None,
    faults=None,
    checker=None,
    feedforward: str = "tick",
    t_end: float | None = None,
) -> RunLog:
    """Run one experiment; ``name`` in :func:`experiments`; ``demo``, ``frontend``, ``deadline_policy``,
    ``supervisor_config`` and ``feedforward`` as in :func:`make_loop`; ``deadline``: a profile ``t -> T_hat`` (s)
    overriding the experiment's (e.g. :func:`parse_deadline_profile`); ``faults``: :class:`~wbc_dmp.sim.faults.Fault` s
    or ``"KIND[:ARG][@T]"`` strings (injected, start times defaulting to half the first deadline);
    ``checker``: a :class:`~wbc_dmp.sim.checker.StepChecker` fed every physics step; ``t_end``: the run's end (s;
    default: the experiment's). ``deadline`` may also be a number (a constant deadline, s)."""
    exps = experiments()
    if name not in exps:
        raise ValueError(f"experiment must be one of {sorted(exps)}, got {name!r}")
    e = exps[name]
    profile = e.deadline if deadline is None else _deadline_profile(deadline)
    t_end = e.t_end if t_end is None else float(t_end)
    plan = None
    if faults:
        from .faults import FaultPlan

        plan = FaultPlan(faults).resolve(profile(0.0))
        plan.check_start_times(t_end)
    loop = make_loop(
        rate_hz,
        seed,
        target,
        demo=demo,
        frontend=frontend,
        deadline_policy=deadline_policy,
        supervisor_config=supervisor_config,
        faults=plan,
        feedforward=feedforward,
    )
    return loop.run(profile, t_end, on_tick=on_tick, faults=plan, checker=checker)


def parse_deadline_profile(text: str):
    """A piecewise-constant deadline profile from ``"t0:T0,t1:T1,..."`` (s since the start: from time
    ``t_i`` on, the deadline is ``T_i``). Times strictly increasing and >= 0, deadlines > 0; before ``t0``
    the first deadline holds. Returns a callable ``t -> T_hat``. Raises ``ValueError`` naming each problem
    (one line per problem)."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"deadline profile must be 'time:deadline' pairs separated by commas, got {text!r}")
    problems: list[str] = []
    pairs: list[tuple[float, float]] = []
    for i, item in enumerate(text.split(",")):
        parts = item.strip().split(":")
        if len(parts) != 2:
            problems.append(f"pair {i + 1} {item.strip()!r}: expected 'time:deadline'")
            continue
        try:
            tt, T = float(parts[0]), float(parts[1])
        except ValueError:
            problems.append(f"pair {i + 1} {item.strip()!r}: time and deadline must be numbers")
            continue
        if not (math.isfinite(tt) and math.isfinite(T)):
            problems.append(f"pair {i + 1} {item.strip()!r}: time and deadline must be finite")
            continue
        if tt < 0.0:
            problems.append(f"pair {i + 1} {item.strip()!r}: time {tt:g} s is negative")
        if T <= 0.0:
            problems.append(f"pair {i + 1} {item.strip()!r}: deadline {T:g} s must be > 0")
        if pairs and tt <= pairs[-1][0]:
            problems.append(
                f"pair {i + 1} {item.strip()!r}: time {tt:g} s does not follow {pairs[-1][0]:g} s "
                f"(times must be strictly increasing)"
            )
        pairs.append((tt, T))
    if problems:
        raise ValueError("deadline profile: " + "; ".join(problems))
    times = [p[0] for p in pairs]
    values = [p[1] for p in pairs]

    def profile(t: float) -> float:
        k = 0
        for j, tj in enumerate(times):
            if t >= tj - 1e-9:
                k = j
        return values[k]

    profile.pairs = tuple(pairs)  # type: ignore[attr-defined]  # the parsed pairs, for the report
    return profile


def write_summary_csv(path, row: dict) -> Path:
    """The one-row summary of a run (columns :data:`SUMMARY_HEADER`) as a CSV file at ``path``."""
    import csv

    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(SUMMARY_HEADER)
        w.writerow([row[k] for k in SUMMARY_HEADER])
    return path


def phase_end_time(log: RunLog, delta: float = 0.01) -> float:
    """First tick time with s <= delta (s), NaN if the phase never got there (what Fig. 10 plots)."""
    k = np.nonzero(log.s <= delta)[0]
    return float(log.t[k[0]]) if k.size else math.nan


def desired_time(deadline, t_end: float, dt: float) -> float:
    """The desired time of a deadline profile ``t -> T_hat`` over a run of ``t_end`` s sampled every ``dt`` s:
    the deadline the profile ends on, or, when that deadline was already past when it was asked for (the
    stress run: 3 s asked at t = 15 s), the time it was asked for (s). For E-1..E-4 and the stress run it is
    their :attr:`Experiment.desired` (a test keeps them equal)."""
    t = np.arange(int(math.floor(t_end / dt + 1e-9)) + 1) * dt
    T = np.array([float(deadline(float(tk))) for tk in t])
    final = T[-1]
    changed = np.nonzero(np.abs(T - final) > 1e-9 * max(1.0, abs(final)))[0]
    t_asked = float(t[changed[-1] + 1]) if changed.size else 0.0
    return float(max(final, t_asked))


def ideal_final_time(
    name: str, log: RunLog, dmp: Dmp | None = None, desired: float | None = None, t_end: float | None = None
) -> float:
    """When the *ideal DMP profile* enters the mu ball (s): the paper's dashed lines of Figs. 3-4,
    the same DMP run from the same start with the final deadline and the target's true position
    at that deadline known at t = 0, no velocity feedback, at the run's control period.

    ``desired``, ``t_end`` (s): the desired time and the run's end when the run followed a deadline profile
    other than the experiment's (:func:`desired_time`); default: the experiment's."""
    e = experiments()[name]
    dmp = dmp or experiment_dmp()
    desired = e.desired if desired is None else float(desired)
    t_end = e.t_end if t_end is None else float(t_end)
    dt = 1.0 / log.control_rate_hz
    k = min(int(round(desired / dt)), len(log.t) - 1)
    goal = log.target[k]
    # the desired time is the final deadline of E-1..E-4; for the stress run (a deadline already
    # past) it is when the DMP is asked to be done
    kw = dict(q0=log.q0_tool, goal_orientation=log.goal_orientation) if dmp.has_orientation else {}
    run = dmp.rollout(
        dt, deadline=float(desired), goal=goal, x0=log.x0, t_end=max(t_end, dt), stop_on_convergence=True, **kw
    )
    return math.nan if run.final_time is None else float(run.final_time)


def summary_row(name: str, log: RunLog, robot, seed: int | None = None, dmp: Dmp | None = None, deadline=None) -> dict:
    """One row of experiments/summary.csv (columns :data:`SUMMARY_HEADER`); ``dmp``: the DMP the
    run used, for its ideal profile (default: the shipped demonstration's); ``deadline``: the deadline
    profile ``t -> T_hat`` the run followed when it was not the experiment's (e.g. ``wbc-dmp run
    --deadline``): ``desired_time``, ``ideal_final_time`` and ``arrival_error`` then refer to it
    (:func:`desired_time`), and ``deadline_profile`` names it.

    Columns with units in their names are in those units (``_m``, ``_deg``, ``_us``, ``_s``, ``_hz``); the
    times ``desired_time``, ``final_time``, ``phase_end_time``, ``ideal_final_time``, ``arrival_error``
    (final − ideal), ``earliest_feasible_time`` and ``flag_time`` are in s; the ratios are of the URDF limits.
    ``goal_turn_deg`` is the angle from the tool's start orientation to the goal orientation (0 for a
    position-only DMP), ``max_tool_turn_deg`` the tool's largest angle from its start orientation over the run.
    ``max_orientation_error_deg`` is deprecated: the same value as ``max_tool_turn_deg`` under a name that
    calls a turn an error; it is kept one release for old readers (:data:`DEPRECATED_COLUMNS`)."""
    e = experiments()[name]
    t_end = float(log.t[-1]) if len(log.t) else e.t_end
    if deadline is None:
        desired = e.desired
        profile_text = ""
    else:
        desired = desired_time(deadline, t_end, 1.0 / log.control_rate_hz)
        pairs = getattr(deadline, "pairs", None)
        profile_text = ",".join(f"{a:g}:{b:g}" for a, b in pairs) if pairs else "custom"
    hard = robot.hard_limits
    rec = log.plant_record
    viol = int(sum(rec["position_violations"]) + sum(rec["velocity_violations"]) + rec["nonfinite_commands"])
    te = log.tracking_error()
    final = log.dmp_final_time if log.dmp_final_time is not None else math.nan
    ideal = ideal_final_time(name, log, dmp, desired=desired, t_end=None if deadline is None else t_end)
    ev = log.frontend
    tool_turn = float(np.max(log.orientation_error_deg))  # type: ignore[arg-type]
    goal_turn = math.nan
    if log.goal_orientation is not None and log.q0_tool is not None:
        d = abs(float(np.dot(log.goal_orientation, log.q0_tool)))
        goal_turn = math.degrees(2.0 * math.acos(min(d, 1.0)))
    lost = ev.tracker_lost if ev is not None else None
    unreach = ev.target_unreachable if ev is not None else None
    return dict(
        experiment=name,
        control_rate_hz=log.control_rate_hz,
        desired_time=desired,
        final_time=final,
        max_tracking_error_m=float(np.nanmax(te)),
        max_torque_ratio=float(np.max(np.abs(log.tau) / np.asarray(hard.tau_max))),
        max_velocity_ratio=float(np.max(np.abs(log.v) / np.asarray(hard.v_max))),
        limit_violations=viol,
        qp_failures=qp_failures(log),
        tick_median_us=float(np.median(log.tick_us)),
        tick_p99_us=float(np.percentile(log.tick_us, 99)),
        seed=seed if seed is not None else "",
        phase_end_time=phase_end_time(log),
        ideal_final_time=ideal,
        arrival_error=final - ideal,
        max_orientation_error_deg=tool_turn,  # deprecated: max_tool_turn_deg
        tracker_lost=math.nan if lost is None else float(lost),
        target_unreachable=math.nan if unreach is None else float(unreach),
        deadline_feasible="" if log.deadline_feasible is None else bool(log.deadline_feasible),
        earliest_feasible_time=float(log.earliest_feasible_time),
        flag_time=float(log.flag_time),
        final_orientation_error_deg=log.final_orientation_error_deg(),
        max_orientation_tracking_error_deg=float(np.max(np.asarray(log.orientation_tracking_error_deg))),
        goal_turn_deg=goal_turn,
        max_tool_turn_deg=tool_turn,
        t_end_s=t_end,
        deadline_profile=profile_text,
    )


def _cell(v) -> str:
    """A summary value as printed: floats to 4 significant digits (whole numbers from 1e4 on), NaN as ``nan``."""
    if isinstance(v, bool) or not isinstance(v, float):
        return str(v)
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else str(v)
    return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}"


def format_summary(row: dict, header=SUMMARY_HEADER) -> str:
    """Rows of :func:`summary_row` as a rounded, aligned table (two lines per row set: the header
    line, then one line per row), the columns of ``summary.csv``: 4 significant digits, NaN as
    ``nan``, integers as they are."""
    rows = [row] if isinstance(row, dict) else list(row)

    cells = [[_cell(r[k]) for k in header] for r in rows]
    width = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(header)]
    lines = ["  ".join(k.rjust(w) for k, w in zip(header, width, strict=True))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(c, width, strict=True)) for c in cells]
    return "\n".join(lines)


# ---------------------------------------------------------------- metrics of the goal front-end
def goal_jitter_mm(log: RunLog, t0: float, t1: float, window: float = 0.25) -> float:
    """Goal jitter over ``[t0, t1]`` (mm rms): the goal used by the DMP minus its centred moving
    average over ``window`` s (a high-pass: what noise adds, not where the goal goes). NaN when
    the interval holds fewer than two windows."""
    m = (log.t >= t0) & (log.t <= t1)
    g = log.goal_used[m]
    w = max(int(round(window * log.control_rate_hz)), 1)
    if len(g) < 2 * w:
        return math.nan
    ker = np.ones(w) / w
    smooth = np.stack([np.convolve(g[:, i], ker, "valid") for i in range(g.shape[1])], 1)
    off = (w - 1) // 2
    return float(1000.0 * np.sqrt(np.mean(np.sum((g[off : off + len(smooth)] - smooth) ** 2, axis=1))))


def velocity_reversals_per_s(log: RunLog, t0: float, t1: float, robot, deadband: float = 0.01) -> float:
    """Joint-velocity sign reversals per second over ``[t0, t1]``, summed over joints: a reversal
    is counted when a joint's velocity goes from below ``-deadband v_max`` to above
    ``+deadband v_max`` or back (so a joint at rest, whose velocity dithers at round-off level,
    counts none; the chatter of an arm stretched at its reach, at ~3 rad/s, counts every one)."""
    m = (log.t >= t0) & (log.t <= t1)
    v = log.v[m] / (deadband * np.asarray(robot.hard_limits.v_max))
    n = 0
    for j in range(v.shape[1]):
        side = np.where(v[:, j] > 1.0, 1, np.where(v[:, j] < -1.0, -1, 0))
        side = side[side != 0]
        n += int(np.count_nonzero(np.diff(side)))
    return n / max(t1 - t0, 1e-9)


def rest_demo():
    """The shipped demonstration's path traversed with minimum-jerk progress, so that it ends at
    rest the way a human demonstration does: ``(t (n,), Y (n, 3))``."""
    t, Y = load_demo(REACH_CSV)
    u = (t - t[0]) / (t[-1] - t[0])
    p_new = u**3 * (10 - 15 * u + 6 * u * u)
    # the shipped progress p(u): uniform acceleration over the first 15 %, then constant speed
    ramp = 0.15
    v = 1.0 / (1.0 - ramp / 2.0)
    p_old = np.where(u < ramp, v * u * u / (2 * ramp), v * (u - ramp / 2.0))
    return t, np.stack([np.interp(p_new, p_old, Y[:, i]) for i in range(Y.shape[1])], 1)


def dmp_replay(
    name: str,
    seed: int = 0,
    rate_hz: float = 125.0,
    frontend: FrontEndConfig | None = None,
    still: bool = False,
    dmp: Dmp | None = None,
    robot=None,
) -> tuple[float, float]:
    """The experiment's DMP and goal path without the robot (the robot plays no part in the final
    time): the same sensor, front-end and DMP step at ``rate_hz``. ``still``: the target held at
    its position at the desired time. Returns ``(final_time, ideal_final_time)`` (s, NaN if never)."""
    from ..dmp import Reference
    from ..robot.workspace import reach_shell
    from ..tracking import TrackerFrontEnd

    e = experiments()[name]
    robot = robot or load_ur5()
    base = dmp or experiment_dmp()
    run_dmp = base.with_config(goal_estimate="external")
    target: HandTarget | StaticTarget = HandTarget(
        experiment_dmp().goal_demo, extent=(0.3, 1.0, 0.3), seed=seed, speed_max=0.02
    )
    if still:
        target = StaticTarget(target.position(e.desired))
    sensor = TrackerSensor(target, 60.0, 0.00025, seed=seed)
    fe = TrackerFrontEnd(3, frontend or FrontEndConfig(), run_dmp.config.K, run_dmp.config.damping, reach_shell(robot))
    dt = 1.0 / rate_hz
    x0 = robot.tool_position(robot.q0)
    goal0 = fe.start(sensor.poll(0.0), e.deadline(0.0), dt, run_dmp.goal_demo)
    ex = run_dmp.start(e.deadline(0.0), x0=x0, goal=goal0)
    ref = Reference.zeros(3)
    gv = fe.feed_velocity if fe.config.feedback != "none" else None
    for k in range(int(math.floor(e.t_end / dt + 1e-9)) + 1):
        t = k * dt
        T = e.deadline(t)
        while (smp := sensor.poll(t)) is not None:
            fe.sample(*smp)
        if fe.tick(t, dt, T, ex.tau, ex.taudot):
            ex.step(dt, T, fe.goal, gv, out=ref)
        else:
            ex.step(dt, T, out=ref)
    goal = target.position(round(e.desired / dt) * dt)
    ideal = base.rollout(dt, deadline=float(e.desired), goal=goal, x0=x0, t_end=e.t_end, stop_on_convergence=True)
    nan = math.nan
    return (
        nan if ex.final_time is None else float(ex.final_time),
        nan if ideal.final_time is None else float(ideal.final_time),
    )


def fault_cases() -> dict:
    """Closed-loop runs of the tracker's faults on E-3 (125 Hz, seed 0): name -> (make_loop
    keyword arguments, deadline, t_end, description)."""
    from .scenarios import step as _step
    from .target import JumpTarget

    e = experiments()["E-3"]
    base = HandTarget(experiment_dmp().goal_demo, extent=(0.3, 1.0, 0.3), seed=0, speed_max=0.02)
    return {
        "jump-1m": (
            dict(target=JumpTarget(base, 20.0, [0.0, 1.0, 0.0])),
            e.deadline,
            e.t_end,
            "the object teleports 1 m sideways at t = 20 s (out of reach: projected)",
        ),
        "reappear": (
            dict(target=JumpTarget(base, 20.0, [0.0, -0.5, 0.1]), sensor_kwargs=dict(blackouts=[(19.0, 21.0)])),
            e.deadline,
            e.t_end,
            "occluded over [19, 21] s, reappears 0.51 m away",
        ),
        "lost": (
            dict(sensor_kwargs=dict(blackouts=[(20.0, math.inf)])),
            e.deadline,
            e.t_end,
            "the tracker goes silent for good at t = 20 s",
        ),
        "unreachable": (
            dict(target=StaticTarget([1.5, 0.0, 0.3])),
            _step(6.0, 6.0, 0.0),
            10.0,
            "a still target 1.5 m from the base, T = 6 s",
        ),
    }
