"""``wbc-dmp run``: a run checked and set up from the command line's options (:func:`plan_cli_run`), run, and
reported (:func:`cli_run`): the console summary within 100 columns, the notes, and the files asked for."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..robot import load_ur5
from .demos import REACH_CSV, load_demo
from .experiments import (
    DEFAULT_DEADLINE_POLICY,
    DEPRECATED_COLUMNS,
    SUMMARY_HEADER,
    _cell,
    desired_time,
    experiment_dmp,
    experiments,
    make_loop,
    parse_deadline_profile,
    summary_row,
    write_summary_csv,
)
from .runner import MAX_LOGGED_TICKS, ClosedLoop

#: the widest line the console summary of ``wbc-dmp run`` prints (the full row is the CSV's)
CONSOLE_WIDTH = 100
#: time the run goes on after the desired time of a user's deadline profile (s), as E-1..E-4 do
T_END_MARGIN = 3.0


def format_console_summary(row: dict, width: int = CONSOLE_WIDTH) -> str:
    """The console summary of ``wbc-dmp run``: the row's ``name value`` pairs in as many aligned columns as
    fit in ``width`` characters (filled down, then across), every column but the deprecated ones
    (:data:`DEPRECATED_COLUMNS`; the full row, those included, is the CSV's). Numbers as in
    :func:`format_summary`; an empty text as ``-``."""
    keys = [k for k in SUMMARY_HEADER if k not in DEPRECATED_COLUMNS and k in row]
    cells = [(k, _cell(row[k]) or "-") for k in keys]
    sep = "   "
    for n_cols in range(max(1, len(cells)), 0, -1):
        n_rows = -(-len(cells) // n_cols)
        cols = [cells[i * n_rows : (i + 1) * n_rows] for i in range(n_cols)]
        cols = [c for c in cols if c]
        widths = [(max(len(k) for k, _ in c), max(len(v) for _, v in c)) for c in cols]
        if sum(a + 1 + b for a, b in widths) + len(sep) * (len(cols) - 1) <= width or n_cols == 1:
            break
    lines = []
    for i in range(n_rows):
        parts = [f"{c[i][0]:<{a}} {c[i][1]:>{b}}" for c, (a, b) in zip(cols, widths, strict=True) if i < len(c)]
        lines.append(sep.join(parts).rstrip())
    return "\n".join(lines)


def profile_desired_time(name: str, deadline, rate_hz: float) -> float:
    """The desired time (s) of ``deadline`` run as experiment ``name``: from its pairs when it has them
    (:func:`parse_deadline_profile`), else sampled over the experiment's run (:func:`desired_time`)."""
    pairs = getattr(deadline, "pairs", None)
    if pairs:
        t_last, T_last = pairs[-1]
        return float(max(T_last, t_last))
    return desired_time(deadline, experiments()[name].t_end, 1.0 / rate_hz)


def run_end(name: str, deadline=None, rate_hz: float = 125.0) -> float:
    """The run's end (s) for experiment ``name``: the experiment's, or, with a deadline profile of one's own,
    :data:`T_END_MARGIN` after its desired time when that is later (so that the run can arrive)."""
    e = experiments()[name]
    if deadline is None:
        return e.t_end
    return max(e.t_end, profile_desired_time(name, deadline, rate_hz) + T_END_MARGIN)


def max_run_time(rate_hz: float) -> float:
    """The longest run (s) whose per-tick log ``wbc-dmp run`` keeps at ``rate_hz`` (:data:`MAX_LOGGED_TICKS`)."""
    return (MAX_LOGGED_TICKS - 1) / rate_hz


def demo_reaches_rest(t: np.ndarray, Y: np.ndarray, mu: float = 0.01) -> tuple[bool, float, float]:
    """Whether a demonstration ``(t (n,) s, Y (n, 3) m)`` ends at rest, and when it enters its own ``mu`` ball.

    Returns ``(at_rest, end_speed, fraction)``: ``end_speed`` (m/s) over its last 2 % of samples (at least
    two), at rest when below 5 % of its mean speed; ``fraction`` of its duration at which
    ``|Y - Y_end| < mu |Y_end - Y_0|`` first holds (the DMP follows the demonstration's timing, so a run
    enters its ball before the deadline too: E-3 with :func:`rest_demo`, 91 % here, arrives at 34.4 s of 40)."""
    t, Y = np.asarray(t, float), np.asarray(Y, float)
    T = float(t[-1] - t[0])
    m = max(2, int(round(0.02 * len(t))))
    end_speed = float(np.linalg.norm(Y[-1] - Y[-m]) / max(t[-1] - t[-m], 1e-12))
    mean_speed = float(np.sum(np.linalg.norm(np.diff(Y, axis=0), axis=1)) / max(T, 1e-12))
    inside = np.linalg.norm(Y - Y[-1], axis=1) < mu * np.linalg.norm(Y[-1] - Y[0])
    k = int(np.argmax(inside))
    return end_speed < 0.05 * mean_speed, end_speed, float((t[k] - t[0]) / max(T, 1e-12))


def early_arrival_note(row: dict, demo_t, demo_Y, mu: float = 0.01, tolerance: float = 0.1) -> str | None:
    """One line explaining an arrival more than ``tolerance`` s (the paper's ±0.1 s) before the desired
    time by a demonstration that ends at rest (:func:`demo_reaches_rest`), or None."""
    final, desired = row.get("final_time", math.nan), row.get("desired_time", math.nan)
    if not (math.isfinite(final) and math.isfinite(desired)) or final >= desired - tolerance:
        return None
    at_rest, speed, frac = demo_reaches_rest(demo_t, demo_Y, mu)
    if not at_rest:
        return None
    return (
        f"note: arrived {desired - final:.1f} s before the desired time {desired:g} s: the demonstration ends at "
        f"rest ({1000.0 * speed:.1f} mm/s) and enters its own {100 * mu:g} % ball at {100 * frac:.0f} % of its "
        f"duration: the DMP, following it, enters its ball before its phase ends at the deadline (phase_end_time "
        f"{row.get('phase_end_time', math.nan):.4g} s); a demonstration still moving at its end arrives then"
    )


@dataclass
class RunPlan:
    """A ``wbc-dmp run`` checked and set up before any work: the experiment, rate, seed, the deadline profile
    (None: the experiment's), the run's end (s), the target (None: the simulated hand), the faults, the
    demonstration file (None: the shipped one) and the loop built from them."""

    experiment: str
    rate_hz: float
    seed: int
    deadline: Callable[[float], float] | None
    t_end: float
    target: object | None
    faults: list
    demo: Path | None
    loop: ClosedLoop
    plan: object | None


def plan_cli_run(args, robot=None) -> RunPlan:
    """Check a ``wbc-dmp run``'s inputs against each other and build its loop (no simulation yet); a
    ValueError names the option and the value (the CLI prints it as one line, status 2).

    ``args``: ``experiment``, ``rate``, ``seed``, and optionally ``deadline`` (a profile or None), ``t_end``
    (s or None), ``target`` (a target object or None), ``fault`` (a list of Fault), ``demo`` (a path),
    ``deadline_policy``."""
    name, rate = args.experiment, float(args.rate)
    profile = getattr(args, "deadline", None)
    if isinstance(profile, str):
        profile = parse_deadline_profile(profile)
    t_end = getattr(args, "t_end", None)
    limit = max_run_time(rate)
    if t_end is None:
        t_end = run_end(name, profile, rate)
        if t_end > limit:
            raise ValueError(
                f"--deadline: a desired time of {profile_desired_time(name, profile, rate):g} s makes a run of "
                f"{t_end:g} s, longer than the {limit:.0f} s a run logs at {rate:g} Hz (give --t-end S <= {limit:.0f})"
            )
    elif t_end > limit:
        raise ValueError(f"--t-end {t_end:g}: at most {limit:.0f} s at {rate:g} Hz (the per-tick log's size)")
    faults = list(getattr(args, "fault", None) or [])
    plan = None
    if faults:
        from .faults import FaultPlan

        first = (profile or experiments()[name].deadline)(0.0)
        plan = FaultPlan(faults).resolve(first)
        try:
            plan.check_start_times(t_end)
        except ValueError as exc:
            raise ValueError(f"--fault: {exc}") from None
    demo = getattr(args, "demo", None)
    robot = robot or load_ur5()
    try:
        loop = make_loop(
            rate,
            args.seed,
            getattr(args, "target", None),
            robot=robot,
            demo=demo,
            deadline_policy=getattr(args, "deadline_policy", DEFAULT_DEADLINE_POLICY),
            faults=plan,
        )
    except ValueError as exc:
        raise ValueError(f"--demo {demo}: {exc}" if demo is not None else str(exc)) from None
    return RunPlan(
        name, rate, args.seed, profile, float(t_end), getattr(args, "target", None), faults, demo, loop, plan
    )


def cli_run(args, run_plan: RunPlan | None = None) -> int:
    """``wbc-dmp run EXPERIMENT [--rate HZ] [--view] [--html FILE] [--demo FILE] [--deadline PAIRS]
    [--deadline-policy P] [--target X,Y,Z | --target-file FILE] [--t-end S] [--fault F] [--csv FILE]
    [--log FILE] [--plot FILE]``: ``run_plan`` from :func:`plan_cli_run` (made here when not given)."""
    rp = run_plan or plan_cli_run(args)
    loop = rp.loop
    robot = loop.robot
    on_tick, view = None, None
    if args.view:
        from ..viz import live_run_callback

        view, on_tick = live_run_callback(robot, t_end=rp.t_end)
        print(f"viewer: {view.url}", flush=True)
    try:
        checker = None
        if rp.faults:
            from .checker import StepChecker

            checker = StepChecker(robot.model)
        profile = rp.deadline or experiments()[rp.experiment].deadline
        log = loop.run(profile, rp.t_end, on_tick=on_tick, faults=rp.plan, checker=checker)
    finally:
        if view is not None:
            view.close()
    dmp = experiment_dmp(str(rp.demo)) if rp.demo is not None else None
    row = summary_row(rp.experiment, log, robot, rp.seed, dmp, deadline=rp.deadline)
    print(format_console_summary(row))
    t_d, Y_d = load_demo(Path(rp.demo) if rp.demo is not None else REACH_CSV)
    note = early_arrival_note(row, t_d, Y_d)
    if note:
        print(note)
    if checker is not None:
        c = checker.summary()
        print(
            f"faults: {'; '.join(str(f) for f in rp.faults)} | independent check: {c['limit_violations']} limit "
            f"violations, {c['nonfinite']} non-finite over {c['steps']} physics steps; reference faults held: "
            f"{log.reference_faults}; QP ticks braked: {int(np.count_nonzero(log.status >= 3))}"
        )
    if getattr(args, "csv", None) is not None:
        print(f"summary: {write_summary_csv(args.csv, row)}")
    if getattr(args, "log", None) is not None:
        from .logfile import write_run_log

        print(f"log: {write_run_log(args.log, log)}")
    if getattr(args, "plot", None) is not None:
        from ..viz.runlog import plot_run

        print(f"plot: {plot_run(args.plot, log, title=_plot_title(rp, row))}")
    if args.html:
        from ..viz import replay_from_log

        print(f"replay: {replay_from_log(args.html, robot, log, title=_replay_title(rp, log))}")
    return 0


def _replay_title(rp: RunPlan, log) -> str:
    return f"wbc-dmp replay: {rp.experiment} at {rp.rate_hz:g} Hz, seed {rp.seed}, {float(log.t[-1]):.1f} s"


def _plot_title(rp: RunPlan, row: dict) -> str:
    prof = row.get("deadline_profile") or "the experiment's deadline profile"
    tgt = "simulated hand" if rp.target is None else type(rp.target).__name__
    return f"{rp.experiment} at {rp.rate_hz:g} Hz, seed {rp.seed}: deadline {prof}, target: {tgt}"
