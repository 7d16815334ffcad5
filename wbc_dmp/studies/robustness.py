"""Robustness campaign: randomised, fault-injected closed-loop episodes on Dask, each checked independently.

``wbc-dmp study robustness --episodes N --seed S [--scheduler ADDRESS] [--workers K] [--hours H]``

Each episode (:mod:`wbc_dmp.sim.campaign`) draws a demonstration, a deadline profile, a target motion, a
control rate and zero or more faults (:mod:`wbc_dmp.sim.faults`) from its seed and runs on the simulated
UR5 under a :class:`~wbc_dmp.sim.checker.StepChecker`. The episodes run on **Dask distributed**: a
``LocalCluster`` on this machine (K worker processes, one thread each, everything on 127.0.0.1), or the
cluster whose scheduler is at ADDRESS. With ``--hours H`` the study also runs the soak: H hours simulated
at 1 kHz physics / 500 Hz control with a continuously moving target and a deadline changed every 20 s
(:func:`soak`), memory and tick time sampled each simulated minute.

Writes ``DIR/robustness/episodes.csv``, ``summary.json``, ``robustness.png`` (and ``soak.csv``,
``soak.png``), and its REPORT.md section.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import math
import os
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from ..sim.campaign import EPISODE_COLUMNS, OUTCOMES, episode_seed, run_batch
from ..sim.faults import FAULT_KINDS
from ._common import Progress, StudyResult, study_dir, write_csv
from .limits import MAX_CAMPAIGN_SEED, MAX_EPISODES, MAX_SOAK_HOURS, MAX_WORKERS, SCHEDULER_TIMEOUT_S, check_count

DEFAULT_EPISODES = 100
QUICK_EPISODES = 12
BATCH = 5  # episodes per Dask task
#: the figure's y axes reach this multiple of their tallest bar (room for the legend)
HEADROOM = 1.25
#: the controller's velocity and torque limits are this fraction of the URDF's (controllers/*.toml margins)
CONTROLLER_FRACTION = 0.9
#: seconds to wait for a --scheduler's first worker (for the scheduler itself: SCHEDULER_TIMEOUT_S)
WORKER_TIMEOUT_S = 120.0
#: batches in flight per worker (the rest are drawn lazily as batches finish)
IN_FLIGHT_PER_WORKER = 4


class SchedulerUnreachable(ConnectionError):
    """The Dask scheduler given does not answer, or has no worker (one line: the address and what failed)."""


def _client(scheduler: str | None, workers: int | None):
    """``(client, cluster or None)``: a client of the scheduler at ``scheduler``, or of a new LocalCluster.

    An unreachable scheduler raises :class:`SchedulerUnreachable` after :data:`SCHEDULER_TIMEOUT_S`."""
    from distributed import Client, LocalCluster

    if scheduler:
        return _connect(Client, scheduler), None
    n = workers or max(1, min(os.cpu_count() or 1, 8))
    with warnings.catch_warnings():
        # the scheduler's HTTP routes (on 127.0.0.1, no dashboard) move to a free port when 8787 is taken
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            # the workers' own log lines stay below CRITICAL: an episode records its exception in its row, a
            # lost worker reaches this process as the future's exception, and the shutdown's heartbeat noise
            # ("Failed to communicate with scheduler") is hidden
            silence_logs=logging.CRITICAL,
        )
    return Client(cluster), cluster


def _connect(Client, scheduler: str):
    """A client of ``scheduler``, or :class:`SchedulerUnreachable` after :data:`SCHEDULER_TIMEOUT_S` (+2 s).

    The client's own ``timeout`` covers the TCP connection but not Dask's handshake: a port that accepts
    and never answers would hold it for minutes. So it connects in a daemon thread, waited for here."""
    import threading

    box: dict = {}

    def connect() -> None:
        try:
            box["client"] = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S:g}s")
        except BaseException as exc:  # handed to the waiting thread
            box["error"] = exc

    th = threading.Thread(target=connect, name="wbc-dmp-dask-connect", daemon=True)
    th.start()
    th.join(SCHEDULER_TIMEOUT_S + 2.0)
    if "client" in box:
        return box["client"]
    exc = box.get("error")
    if exc is not None and not isinstance(exc, (OSError, TimeoutError, ValueError)):
        raise exc
    why = (str(exc).splitlines() or [type(exc).__name__])[0] if exc is not None else "no handshake"
    raise SchedulerUnreachable(
        f"--scheduler {scheduler}: no Dask scheduler answered within {SCHEDULER_TIMEOUT_S:g} s ({why})"
    )


@contextlib.contextmanager
def _quiet_distributed():
    """Hold the ``distributed`` loggers of this process at CRITICAL (the shutdown's "failed to communicate
    with scheduler" lines and their tracebacks are expected there, not errors)."""
    loggers = [logging.getLogger(n) for n in ("distributed", "tornado")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, levels, strict=True):
            lg.setLevel(lv)


def _close(client, cluster) -> None:
    """End the client, then the LocalCluster (an existing cluster given by --scheduler is left running)."""
    with _quiet_distributed():
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()


def episode_batches(n_episodes: int, seed: int, batch: int = BATCH):
    """The campaign's Dask tasks, drawn lazily: lists of ``(episode seed, episode index)``, ``batch`` each."""
    for start in range(0, n_episodes, batch):
        yield [(episode_seed(seed, i), i) for i in range(start, min(start + batch, n_episodes))]


def campaign(
    n_episodes: int,
    seed: int = 0,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> tuple[list[dict], dict]:
    """Run ``n_episodes`` (1 to :data:`MAX_EPISODES`) episodes of campaign ``seed`` on Dask; return
    ``(rows, info)`` with the rows in episode order and ``info``: engine, n_workers, wall time, episodes
    per second. The batches are submitted a few per worker at a time, drawn lazily as they finish."""
    from distributed import as_completed

    check_count("n_episodes", n_episodes, 1, MAX_EPISODES)
    check_count("seed", seed, 0, MAX_CAMPAIGN_SEED)
    if workers is not None:
        check_count("workers", workers, 1, MAX_WORKERS)
    t0 = time.perf_counter()
    client, cluster = _client(scheduler, workers)
    try:
        if scheduler:
            try:  # an existing cluster: at least one worker to run on
                client.wait_for_workers(1, timeout=WORKER_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise SchedulerUnreachable(
                    f"--scheduler {scheduler}: no worker joined within {WORKER_TIMEOUT_S:g} s "
                    f"({type(exc).__name__}); start one with 'dask worker {scheduler}'"
                ) from None
        n_workers = len(client.scheduler_info()["workers"])
        batches = episode_batches(n_episodes, seed)
        t_start = time.perf_counter()
        first = list(itertools.islice(batches, IN_FLIGHT_PER_WORKER * max(n_workers, 1)))
        pending = as_completed(client.map(run_batch, first, pure=False))
        bar = Progress(n_episodes, "robustness", progress)
        rows: list[dict] = []
        for fut in pending:
            got = fut.result()
            fut.release()
            for nxt in itertools.islice(batches, 1):
                pending.add(client.submit(run_batch, nxt, pure=False))
            rows.extend(got)
            bar.update(len(got))
        wall = time.perf_counter() - t_start
        n_workers = max(n_workers, len(client.scheduler_info()["workers"]))
    finally:
        _close(client, cluster)
    rows.sort(key=lambda r: r["episode"])
    info = dict(
        engine="dask.distributed",
        scheduler=scheduler or "LocalCluster (127.0.0.1)",
        n_workers=n_workers,
        episodes=n_episodes,
        campaign_seed=seed,
        wall_s=wall,
        setup_s=t_start - t0,
        episodes_per_s=n_episodes / wall if wall > 0 else math.nan,
        simulated_s=float(sum(r["t_end"] for r in rows if isinstance(r["t_end"], float))),
    )
    return rows, info


def fault_kinds(row: dict) -> set[str]:
    """The fault kinds of an episode row (its ``faults`` cell: ``KIND[:ARG]@T`` joined by ``;``)."""
    return {f.split("@")[0].split(":")[0] for f in str(row["faults"]).split(";") if f}


def _largest(rows: list[dict], key: str) -> float:
    """The largest finite value of column ``key`` (nan: none)."""
    return max((float(r[key]) for r in rows if isinstance(r[key], float) and math.isfinite(r[key])), default=math.nan)


def summarise(rows: list[dict], info: dict) -> dict:
    """Counts per outcome and per fault kind (how often drawn, and the outcomes it ended in)."""
    outcomes = Counter(r["outcome"] for r in rows)
    per_fault: dict = {}
    for k in FAULT_KINDS:
        rr = [r for r in rows if k in fault_kinds(r)]
        per_fault[k] = dict(drawn=len(rr), outcomes=dict(Counter(r["outcome"] for r in rr)))
    n_rate = Counter(str(int(r["rate_hz"])) for r in rows if isinstance(r["rate_hz"], float))
    by_rate = {}
    for rate in sorted({r["rate_hz"] for r in rows if isinstance(r["rate_hz"], float)}):
        rr = [r for r in rows if r["rate_hz"] == rate]
        v = _largest(rr, "max_velocity_ratio")
        by_rate[f"{rate:g}"] = dict(
            episodes=len(rr),
            max_velocity_ratio=v,
            max_torque_ratio=_largest(rr, "max_torque_ratio"),
            # the controller keeps 10 % of the URDF limits in reserve: how much of it the worst episode used
            velocity_reserve_used=(v - CONTROLLER_FRACTION) / (1.0 - CONTROLLER_FRACTION),
            tick_us_max=_largest(rr, "tick_us_max"),
        )
    return dict(
        info,
        limit_violations=int(sum(int(r["limit_violations"]) for r in rows)),
        nonfinite=int(sum(int(r["nonfinite"]) for r in rows)),
        exceptions=int(sum(int(r["exception"]) for r in rows)),
        episodes_violating=[int(r["seed"]) for r in rows if _violates(r)],
        outcomes={o: outcomes.get(o, 0) for o in OUTCOMES},
        faults=per_fault,
        episodes_without_fault=sum(1 for r in rows if not r["faults"]),
        rates=dict(n_rate),
        by_rate=by_rate,
        max_velocity_ratio=_largest(rows, "max_velocity_ratio"),
        max_torque_ratio=_largest(rows, "max_torque_ratio"),
        physics_steps=int(sum(int(r["physics_steps"]) for r in rows if isinstance(r["physics_steps"], int))),
    )


def _violates(r: dict) -> bool:
    return bool(int(r["limit_violations"]) or int(r["nonfinite"]) or int(r["exception"]))


# ---------------------------------------------------------------------------------------------- soak
def _rss_mb() -> float:
    """Resident set size of this process (MB), from /proc (nan where there is none)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return math.nan


def soak(hours: float, seed: int = 0, progress: bool = True, minute: float = 60.0) -> tuple[list[dict], dict]:
    """One run of ``hours`` simulated hours at 500 Hz control / 1 kHz physics, logging nothing per tick
    (``record="last"``): a hand-moved target that never stops and a deadline set anew every 20 s to
    1-5 s ahead. Returns one row per simulated ``minute`` (tick-time median / p99 / max, RSS, the
    checker's counts so far) and a summary."""
    from ..robot import load_ur5
    from ..sim.checker import StepChecker
    from ..sim.experiments import experiment_dmp, make_loop
    from ..sim.target import HandTarget

    robot = load_ur5()
    t_end = float(hours) * 3600.0
    rng = np.random.default_rng(seed)
    changes = rng.uniform(1.0, 5.0, size=int(t_end / 20.0) + 2)

    def deadline(t: float) -> float:
        i = int(t // 20.0)
        return 20.0 * i + changes[i] + (4.0 if i == 0 else 0.0)

    base = experiment_dmp().goal_demo
    target = HandTarget(base, extent=(0.3, 0.6, 0.3), seed=seed, speed_max=0.05, f_min=0.005, f_max=0.05)
    loop = make_loop(500.0, seed, target=target, robot=robot)
    checker = StepChecker(robot.model)
    per_min = int(round(minute * 500.0))
    buf = np.empty(per_min)
    rows: list[dict] = []
    state: dict = dict(i=0, wall=time.perf_counter())
    bar = Progress(max(int(t_end / minute), 1), "soak", progress)

    def on_tick(k: int, log) -> None:
        i = state["i"]
        buf[i] = log.tick_us[0]
        i += 1
        if i == per_min:
            now = time.perf_counter()
            rows.append(
                dict(
                    minute=len(rows) + 1,
                    tick_us_p50=float(np.median(buf)),
                    tick_us_p99=float(np.percentile(buf, 99)),
                    tick_us_max=float(buf.max()),
                    rss_mb=_rss_mb(),
                    limit_violations=checker.limit_violations,
                    nonfinite=checker.nonfinite,
                    qp_status=int(log.status[0]),
                    wall_s=now - state["wall"],
                )
            )
            state["wall"] = now
            bar.update()
            i = 0
        state["i"] = i

    w0 = time.perf_counter()
    log = loop.run(deadline, t_end, on_tick=on_tick, faults=None, checker=checker, record="last")
    wall = time.perf_counter() - w0
    p50 = np.array([r["tick_us_p50"] for r in rows])
    rss = np.array([r["rss_mb"] for r in rows])
    half = max(len(rows) // 2, 1)
    summary = dict(
        hours=hours,
        simulated_s=t_end,
        wall_s=wall,
        real_time_factor=t_end / wall if wall > 0 else math.nan,
        ticks=log.ticks,
        physics_steps=checker.steps,
        limit_violations=checker.limit_violations,
        nonfinite=checker.nonfinite,
        max_velocity_ratio=checker.max_velocity_ratio,
        max_torque_ratio=checker.max_torque_ratio,
        rss_first_mb=float(rss[0]) if rss.size else math.nan,
        rss_last_mb=float(rss[-1]) if rss.size else math.nan,
        rss_growth_mb=float(rss[-1] - rss[min(1, rss.size - 1)]) if rss.size else math.nan,
        tick_p50_first_half_us=float(np.median(p50[:half])) if p50.size else math.nan,
        tick_p50_second_half_us=float(np.median(p50[half:])) if p50.size > 1 else math.nan,
        reference_faults=log.reference_faults,
        deadline_changes=int(t_end // 20.0),
    )
    return rows, summary


SOAK_COLUMNS = [
    "minute",
    "tick_us_p50",
    "tick_us_p99",
    "tick_us_max",
    "rss_mb",
    "limit_violations",
    "nonfinite",
    "qp_status",
    "wall_s",
]


def _soak_figure(path: Path, rows: list[dict], s: dict) -> Path:
    import matplotlib.pyplot as plt

    m = np.array([r["minute"] for r in rows])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    a.plot(m, [r["tick_us_p50"] for r in rows], label="median")
    a.plot(m, [r["tick_us_p99"] for r in rows], label="p99")
    a.set(xlabel="simulated minute", ylabel="tick (µs)", title="tick time per simulated minute (500 Hz)")
    a.legend()
    b.plot(m, [r["rss_mb"] for r in rows], color="tab:green")
    b.set(
        xlabel="simulated minute",
        ylabel="RSS (MB)",
        title=f"memory: {s['rss_growth_mb']:+.1f} MB after minute 1",
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------- figure
def _figure(path: Path, rows: list[dict], s: dict) -> Path:
    robustness_figure(rows, s).savefig(path, dpi=110)
    return path


def robustness_figure(rows: list[dict], s: dict):
    """The campaign's figure (a matplotlib Figure, Agg canvas): outcomes by fault kind, the limits used,
    the cost per episode; every y axis reaches :data:`HEADROOM` times its tallest bar."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    a = axes[0]
    kinds = ["(none)", *FAULT_KINDS]
    bottom = np.zeros(len(kinds))
    counts = {o: np.zeros(len(kinds)) for o in OUTCOMES}
    for r in rows:
        ks = fault_kinds(r) or {"(none)"}
        for k in ks:
            counts[r["outcome"]][kinds.index(k)] += 1
    for o in OUTCOMES:
        if counts[o].any():
            a.bar(range(len(kinds)), counts[o], bottom=bottom, label=o)
            bottom += counts[o]
    a.set_xticks(range(len(kinds)), kinds, rotation=60, ha="right", fontsize=8)
    a.set(ylabel="episodes", title="outcome by fault drawn (an episode may draw several)")
    a.legend(fontsize=7, loc="upper right")
    # headroom: the legend sits above the tallest stack, not on it
    a.set_ylim(0.0, HEADROOM * max(float(bottom.max()), 1.0) + 0.5 * len([o for o in OUTCOMES if counts[o].any()]))
    b = axes[1]
    for key, lab in (("max_velocity_ratio", "|v| / v_max"), ("max_torque_ratio", "|τ| / τ_max")):
        v = [float(r[key]) for r in rows if isinstance(r[key], float) and math.isfinite(r[key])]
        b.hist(v, bins=40, range=(0.0, 1.05), alpha=0.6, label=lab)
    b.axvline(1.0, color="k", lw=0.8, label="URDF limit")
    b.set(xlabel="largest fraction of the URDF limit in the episode", ylabel="episodes", title="limit used")
    b.legend()
    c = axes[2]
    for rate in (60.0, 125.0, 500.0):
        w = [r["wall_s"] / r["t_end"] for r in rows if r["rate_hz"] == rate and isinstance(r["t_end"], float)]
        if w:
            c.hist(w, bins=30, alpha=0.6, label=f"{rate:g} Hz")
    c.set(xlabel="wall time / simulated time", ylabel="episodes", title="episode cost")
    c.legend()
    for ax in (b, c):  # histograms: headroom above the tallest bar for the legend
        top = max((p.get_height() for p in ax.patches), default=1.0)
        ax.set_ylim(0.0, HEADROOM * max(top, 1.0) + 1.0)
    fig.suptitle(
        f"{s['episodes']} episodes, {s['n_workers']} Dask workers: {s['limit_violations']} limit violations, "
        f"{s['nonfinite']} non-finite, {s['exceptions']} exceptions"
    )
    return fig


def replay_command(seed: int) -> str:
    """The command that re-runs the episode of ``seed`` alone."""
    return f"wbc-dmp study robustness --episode {seed}"


def run(
    out: Path,
    quick: bool = False,
    progress: bool = True,
    episodes: int | None = None,
    seed: int = 0,
    scheduler: str | None = None,
    workers: int | None = None,
    hours: float | None = None,
) -> StudyResult:
    """The study (see the module docstring); ``episodes`` default :data:`DEFAULT_EPISODES` (quick: 12),
    at most :data:`MAX_EPISODES`; ``hours`` at most :data:`MAX_SOAK_HOURS` (checked before any work)."""
    n = episodes if episodes is not None else (QUICK_EPISODES if quick else DEFAULT_EPISODES)
    check_count("episodes", n, 1, MAX_EPISODES)
    if hours is not None and not (math.isfinite(hours) and 0.0 <= hours <= MAX_SOAK_HOURS):
        raise ValueError(f"hours must be in [0, {MAX_SOAK_HOURS:g}], got {hours!r}")
    d = study_dir(out, "robustness")
    rows, info = campaign(n, seed, scheduler, workers, progress)
    s = summarise(rows, info)
    files = [write_csv(d / "episodes.csv", EPISODE_COLUMNS, [[r.get(k, "") for k in EPISODE_COLUMNS] for r in rows])]
    soak_rows: list[dict] = []
    soak_s: dict | None = None
    if hours:
        soak_rows, soak_s = soak(hours, seed, progress)
        s["soak"] = soak_s
        files.append(write_csv(d / "soak.csv", SOAK_COLUMNS, [[r[k] for k in SOAK_COLUMNS] for r in soak_rows]))
        files.append(_soak_figure(d / "soak.png", soak_rows, soak_s))
    (d / "summary.json").write_text(json.dumps(s, indent=1, default=float) + "\n")
    files.append(d / "summary.json")
    files.append(_figure(d / "robustness.png", rows, s))

    drawn = {k: v["drawn"] for k, v in s["faults"].items()}
    bad = [r for r in rows if _violates(r)]
    lines = [
        "## Robustness campaign (fault-injected closed-loop episodes on Dask)",
        "",
        f"{n} episodes of campaign seed {seed} on {s['engine']} ({s['scheduler']}, {s['n_workers']} workers): "
        f"{s['wall_s']:.0f} s, **{s['episodes_per_s']:.2f} episodes/s** ({s['simulated_s']:.0f} s simulated, "
        f"{s['physics_steps']:,} physics steps each checked against the URDF's limits by an independent checker).",
        "",
        "| limit violations | non-finite values | exceptions | largest speed / URDF limit | largest torque / URDF limit |",
        "|---|---|---|---|---|",
        f"| {s['limit_violations']} | {s['nonfinite']} | {s['exceptions']} | {s['max_velocity_ratio']:.3f} | "
        f"{s['max_torque_ratio']:.3f} |",
        "",
        "Outcomes: " + ", ".join(f"{o} {c}" for o, c in s["outcomes"].items() if c) + ".",
        "",
        "Fault kinds drawn (episodes): " + ", ".join(f"{k} {v}" for k, v in drawn.items()) + f"; "
        f"{s['episodes_without_fault']} episodes without a fault.",
        "",
        "The controller keeps a 10 % reserve on the URDF's velocity and torque limits (its margins); the "
        "ratios above are to the URDF values, so 0.9 is the reserve reached, not crossed. By rate:",
        "",
        "| rate | episodes | largest speed / URDF limit | velocity reserve used | largest torque / URDF limit | longest tick |",
        "|---|---|---|---|---|---|",
        *(
            f"| {k} Hz | {b['episodes']} | {b['max_velocity_ratio']:.3f} | {100 * max(b['velocity_reserve_used'], 0):.0f} % "
            f"| {b['max_torque_ratio']:.3f} | {b['tick_us_max'] / 1000:.0f} ms |"
            for k, b in s["by_rate"].items()
        ),
        "",
        "(The longest ticks are those that run a synchronous deadline-feasibility check, at the start and at a "
        "shortened deadline: see the feasibility study.)",
        "",
    ]
    if bad:
        lines += ["Episodes that violated something (reproduce each with its command):", ""]
        lines += [f"- `{replay_command(int(r['seed']))}`: {r['outcome']} {r['error']}" for r in bad[:50]]
    else:
        lines.append(
            "No episode violated anything; any row of episodes.csv re-runs alone with `" + replay_command(0) + "`"
            " (its seed in place of 0)."
        )
    lines += ["", "![robustness](robustness/robustness.png)", ""]
    if soak_s is not None:
        lines += [
            f"**Soak:** {hours:g} h simulated at 500 Hz control / 1 kHz physics in {soak_s['wall_s']:.0f} s "
            f"({soak_s['real_time_factor']:.1f}x real time): {soak_s['limit_violations']} limit violations, "
            f"{soak_s['nonfinite']} non-finite; RSS {soak_s['rss_first_mb']:.0f} -> {soak_s['rss_last_mb']:.0f} MB "
            f"({soak_s['rss_growth_mb']:+.1f} MB after minute 1); tick median {soak_s['tick_p50_first_half_us']:.1f} µs "
            f"(first half) vs {soak_s['tick_p50_second_half_us']:.1f} µs (second half).",
            "",
            "![soak](robustness/soak.png)",
            "",
        ]
    claims = [
        dict(claim=f"{what} over the campaign", paper="-", measured=s[key], holds=s[key] == 0, tolerance="= 0")
        for key, what in (
            ("limit_violations", "limit violations"),
            ("nonfinite", "non-finite values"),
            ("exceptions", "exceptions"),
        )
    ]
    return StudyResult("robustness", "\n".join(lines), files, claims)


def replay(seed: int) -> dict:
    """Run the episode of ``seed`` here (no Dask) and return its row."""
    from ..sim.campaign import run_episode

    return run_episode(int(seed))
