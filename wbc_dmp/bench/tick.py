"""Benchmark of the whole control tick (estimate -> DMP -> PID -> QP -> torque), split by stage,
and the speed of the closed-loop simulation against real time (500 Hz control, 1 kHz physics).

The baselines, measured in the same run on the same experiment: the single-source modules of the
controller, the loop's command and the plant run as Python (their ``.py``, uncompiled; the DMP compiled),
and everything as Python / numpy (no compiled module). The full-pose tick
(the shipped full-pose demonstration: quaternion DMP step, orientation target, orientation PID) is
measured in the same run too.
"""

from __future__ import annotations

import numpy as np

from ..control import tsid
from ..dmp import compiled
from ..robot import plant as plant_mod
from ..sim.experiments import experiments, make_loop


def _stats(x) -> tuple[float, float]:
    return float(np.median(x)), float(np.percentile(x, 99))


def measure(n_ticks: int = 10000, rate_hz: float = 500.0, seed: int = 0, rounds: int = 3) -> dict:
    """Run E-3 (moving target) in closed loop for at least ``n_ticks`` ticks.

    One run with per-stage timers gives the stage split; runs without them give the whole
    tick and the real-time factor of the whole loop (plant and logging included), for the
    default build and for the baselines (the controller, command and plant as Python; everything as Python), in
    ``rounds`` interleaved rounds (default, baseline, all-numpy, default, ...): the tick
    statistics pool the rounds' ticks, the real-time factor is that of the median round.

    Returns
    -------
    dict
        ``stages``: name -> (median µs, p99 µs); ``tick``: (median, p99) without stage timers;
        ``realtime``: simulated seconds per wall second; ``baseline``: the same with the controller,
        command and plant modules run as Python (None if the default already is that path),
        ``all_numpy`` for no compiled module, ``numpy_plant`` for the default build with the plant's
        step run as Python;
        ``accelerated``: bool.
    """
    e = experiments()["E-3"]
    t_end = min(max(n_ticks / rate_hz, 1.0), e.t_end)
    log = make_loop(rate_hz, seed, profile=True).run(e.deadline, t_end, profile=True)
    stages = {n: _stats(log.stage_us[:, i]) for i, n in enumerate(log.stage_names)}  # type: ignore[index]
    stages["tick"] = _stats(log.tick_us)
    runs: dict = {"plain": (make_loop(rate_hz, seed), False)}
    if tsid.ACCELERATED or compiled.ACCELERATED:
        # the controller's arithmetic, the loop's command and the plant's step run as Python (their single
        # source uncompiled), the DMP compiled; and everything as Python / numpy
        before = make_loop(rate_hz, seed, accelerated=False)
        before.plant = plant_mod.Plant(before.robot, accelerated=False)
        flat = make_loop(rate_hz, seed, accelerated=False)
        flat.plant = plant_mod.Plant(flat.robot, accelerated=False)
        runs["baseline"] = (before, False)
        runs["all_numpy"] = (flat, True)
    if plant_mod.ACCELERATED:
        # the default build with the plant's step run as Python: what the compiled plant adds to the real-time factor
        slow_plant = make_loop(rate_hz, seed)
        slow_plant.plant = plant_mod.Plant(slow_plant.robot, accelerated=False)
        runs["numpy_plant"] = (slow_plant, False)
    walls: dict = {k: [] for k in runs}
    ticks: dict = {k: [] for k in runs}
    fresh: dict = {k: [] for k in runs}
    for _ in range(max(1, int(rounds))):
        for k, (loop, numpy_dmp) in runs.items():
            if numpy_dmp:
                with compiled.python_step():  # read when a run starts its execution and resets its front-end
                    lg = loop.run(e.deadline, t_end)
            else:
                lg = loop.run(e.deadline, t_end)
            walls[k].append(lg.wall_s)
            ticks[k].append(lg.tick_us)
            fresh[k].append(_fresh(lg))

    def summary(k):
        t, f = np.concatenate(ticks[k]), np.concatenate(fresh[k])
        wall = float(np.median(walls[k]))
        return dict(
            tick=_stats(t),
            realtime=t_end / wall,
            wall_s=wall,
            tick_us=t,
            fresh=f,
            fresh_split=dict(with_sample=_stats(t[f]), without=_stats(t[~f])),
        )

    pl = summary("plain")
    res = dict(
        stages=stages,
        n=len(log.t),
        rounds=max(1, int(rounds)),
        rate_hz=rate_hz,
        realtime=pl["realtime"],
        wall_s=pl["wall_s"],
        t_sim=t_end,
        tick=pl["tick"],
        accelerated=tsid.ACCELERATED,
        dmp_compiled=compiled.ACCELERATED,
        baseline=summary("baseline") if "baseline" in runs else None,
        tick_us=pl["tick_us"],
        fresh=pl["fresh"],
        fresh_split=pl["fresh_split"],
    )
    for k in ("all_numpy", "numpy_plant"):
        if k in runs:
            res[k] = summary(k)
    # the library floors inside the tick (Pinocchio's kinematics, ProxQP's warm-started solve)
    res["floors"] = stages["kinematics"][0] + stages["solve"][0]
    plain = runs["plain"][0].run(e.deadline, t_end)
    # the deadline feasibility check (default policy, one check at t = 0 here) against no check at all
    bare = make_loop(rate_hz, seed, deadline_policy=None).run(e.deadline, t_end)
    res["feasibility"] = dict(
        with_check=(*_stats(plain.tick_us), float(np.max(plain.tick_us))),
        without=(*_stats(bare.tick_us), float(np.max(bare.tick_us))),
        checks=[c.wall_ms for c in plain.feasibility],
    )
    # the full pose: the shipped full-pose demonstration, its orientation tracked by the QP
    from ..sim.demos import REACH_POSE_CSV

    pose = make_loop(rate_hz, seed, demo=REACH_POSE_CSV).run(e.deadline, t_end)
    res["full_pose"] = dict(tick=_stats(pose.tick_us), realtime=t_end / pose.wall_s)
    return res


def _fresh(log) -> np.ndarray:
    """Ticks that received a new tracker sample (the goal estimate changed), shape (n,) bool."""
    g = log.goal_meas
    return np.r_[True, np.any(g[1:] != g[:-1], axis=1)]


def plot(res: dict, path) -> None:
    """Histogram of the tick durations: compiled controller and as Python, ticks with and without a new
    tracker sample, the targets marked. Writes a PNG to ``path``."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6))
    lo, hi = 15.0, 600.0
    bins = np.geomspace(lo, hi, 70).tolist()  # bin edges (a list, as Axes.hist types them)
    t, fresh = np.clip(res["tick_us"], lo, hi * 0.999), res["fresh"]  # outliers land in the end bins
    if res["baseline"] is not None:
        ax.hist(
            np.clip(res["baseline"]["tick_us"], lo, hi * 0.999),
            bins,
            histtype="step",
            color="gray",
            lw=1.2,
            label=f"controller as Python (median {res['baseline']['tick'][0]:.0f}, p99 {res['baseline']['tick'][1]:.0f} µs)",
        )
    ax.hist(
        [t[~fresh], t[fresh]],
        bins,
        stacked=True,
        color=["tab:blue", "tab:orange"],
        label=[
            f"{'compiled' if res['accelerated'] else 'Python'} controller, no new sample",
            f"... with a new tracker sample ({100 * fresh.mean():.0f} %)",
        ],
    )
    top = ax.get_ylim()[1]
    for x, lab in ((res["tick"][0], "median"), (res["tick"][1], "p99")):
        ax.axvline(x, color="tab:blue", ls=":", lw=1)
        ax.text(x, top * 0.55, f" {lab}\n {x:.0f} µs", color="tab:blue", fontsize=8)
    for x in (50, 150):
        ax.axvline(x, color="tab:red", ls="--", lw=1)
    ax.set_xscale("log")
    ticks = [20, 30, 50, 100, 150, 300, 600]
    ax.set_xticks(ticks)
    ax.set_xticklabels([str(x) for x in ticks])
    ax.minorticks_off()
    ax.set_xlabel(f"control tick (µs; outside {lo:.0f}-{hi:.0f} counted in the end bins), red: targets 50 / 150")
    ax.set_ylabel("ticks")
    ax.set_title(f"Whole tick at {res['rate_hz']:.0f} Hz, E-3 (moving target), {res['n']} ticks")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def format_table(res: dict) -> str:
    path = "compiled controller (wbc_dmp.control.tick_step)" if res["accelerated"] else "controller run as Python"
    path += ", compiled DMP step (wbc_dmp.dmp.core)" if res.get("dmp_compiled") else ", DMP step run as Python"
    lines = [
        f"Control tick at {res['rate_hz']:.0f} Hz, E-3 with a moving target, {res['n']} ticks, {path}:",
        "",
        "| stage | median (µs) | p99 (µs) |",
        "|---|---|---|",
    ]
    for n, (m, p) in res["stages"].items():
        lines.append(f"| {'**whole tick** (stage timers on)' if n == 'tick' else n} | {m:.1f} | {p:.1f} |")
    m, p = res["tick"]
    lines.append(f"| **whole tick** (no stage timers) | {m:.1f} | {p:.1f} |")
    fl = res.get("floors")
    if fl:
        lines.append(f"| library floors: kinematics + solve (stage medians) | {fl:.1f} | |")
        lines.append(f"| **ratio whole tick / floors** (target <= 1.4) | {m / fl:.2f} | |")
    fs = res.get("fresh_split")
    if fs:
        (wm, wp), (om, op) = fs["with_sample"], fs["without"]
        lines.append(f"| ticks with a tracker sample ({100 * res['fresh'].mean():.0f} %) | {wm:.1f} | {wp:.1f} |")
        lines.append(f"| ticks without | {om:.1f} | {op:.1f} |")
        lines.append(f"| **ratio with / without** (target <= 1.3) | {wm / om:.2f} | {wp / op:.2f} |")
    b = res["baseline"]
    if b is not None:
        bm, bp = b["tick"]
        lines.append(
            f"| baseline: the same tick, the controller's arithmetic and the loop's command run as Python "
            f"(their single source uncompiled; the plant's step too, outside the tick) | {bm:.1f} | {bp:.1f} |"
        )
        lines.append(f"| ratio baseline / compiled | {bm / m:.2f} | {bp / p:.2f} |")
        bfs = b.get("fresh_split")
        if bfs:
            (wm, wp), (om, op) = bfs["with_sample"], bfs["without"]
            lines.append(
                f"| baseline: ticks with a tracker sample / without | {wm:.1f} / {om:.1f} | {wp:.1f} / {op:.1f} |"
            )
            lines.append(f"| baseline ratio with / without | {wm / om:.2f} | {wp / op:.2f} |")
        an = res.get("all_numpy")
        if an is not None:
            lines.append(
                f"| the same tick, everything as Python / numpy (no compiled module) | {an['tick'][0]:.1f} | {an['tick'][1]:.1f} |"
            )
    f = res.get("feasibility")
    if f is not None:
        (m1, p1, x1), (m0, p0, x0) = f["with_check"], f["without"]
        lines.append(
            f"| whole tick with the deadline feasibility check (default) / without, median | {m1:.1f} | "
            f"{m0:.1f} (ratio {m1 / m0:.2f}) |"
        )
        lines.append(
            f"| ... p99 / max (the check runs inside the tick of a change: {len(f['checks'])} check(s), "
            f"{', '.join(f'{c:.1f}' for c in f['checks'])} ms) | {p1:.1f} / {x1:.0f} | {p0:.1f} / {x0:.0f} |"
        )
    fp = res.get("full_pose")
    if fp is not None:
        fm, fpp = fp["tick"]
        lines.append(f"| full pose (position + quaternion DMP, orientation PID tracking it) | {fm:.1f} | {fpp:.1f} |")
        lines.append(f"| ratio full pose / 3-D | {fm / m:.2f} | {fpp / p:.2f} |")
    lines += [
        "",
        f"Closed loop (1 kHz physics, logging included): {res['t_sim']:.0f} s simulated in "
        f"{res['wall_s']:.2f} s = **{res['realtime']:.1f}x real time**"
        + (
            f"; the controller, command and plant run as Python {b['realtime']:.1f}x (ratio "
            f"{res['realtime'] / b['realtime']:.2f}), everything as Python / numpy {res['all_numpy']['realtime']:.1f}x"
            if b is not None
            else ""
        )
        + (
            f"; the default build with the plant's step run as Python {res['numpy_plant']['realtime']:.1f}x "
            f"(ratio {res['realtime'] / res['numpy_plant']['realtime']:.2f} of the default to it)."
            if b is not None and "numpy_plant" in res
            else "."
        ),
    ]
    return "\n".join(lines)
