"""Cost of one DMP control step: the proposed laws against the forward-simulation baseline (9).

Median and p99 over many steps, 3-D, 100 kernels, stationary goal, measured in one process so
that the ratios compare like with like; movement_primitives' own step on the same demonstration
as the peer. The full pose (position + unit quaternion, 100 kernels each, one clock) is timed in
the same run beside the 3-D step, with movement_primitives' ``CartesianDMP.step`` as its peer. "At t" means windows of consecutive steps starting at t (the proposed laws cost the
same at any t; the baseline's forward simulation costs in proportion to the remaining horizon).

The methods are measured interleaved, one window of each in turn, so that a burst of noise from
the host (this is a shared machine) slows them alike instead of moving one ratio.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from ..dmp import Dmp, Reference
from ._common import StudyResult, study_dir, write_csv

DT = 0.01


def demo_3d(duration: float = 2.0, dt: float = DT):
    """A 3-D rotated sinusoid from (0, 0, 0) to (1, 1, 0.5), linear progress, ``duration`` s."""
    t = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    p = t / duration
    Y = np.stack(
        [p - 0.15 * np.sin(2 * np.pi * p), p + 0.15 * np.sin(2 * np.pi * p), 0.5 * p + 0.1 * np.sin(np.pi * p)], axis=1
    )
    return t, Y


def demo_pose(duration: float = 2.0, dt: float = DT, turn_deg: float = 90.0):
    """:func:`demo_3d` with the orientation turning by ``turn_deg`` about a tilted axis, plus a
    sideways wobble (the axis is not fixed): ``(t, Y (n, 3), Q (n, 4) w, x, y, z)``."""
    from ..dmp.orientation import quat_exp

    t, Y = demo_3d(duration, dt)
    p = t / duration
    a = np.array([0.3, -0.5, 1.0]) / np.linalg.norm([0.3, -0.5, 1.0])
    side = np.cross(a, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    half = 0.5 * np.radians(turn_deg)
    Q = np.array([quat_exp(tuple(half * pk * a + 0.15 * np.sin(np.pi * pk) ** 2 * side)) for pk in p])
    return t, Y, Q


def _window(ex, out: np.ndarray, r: int, reps: int, deadline: float, window: int, dt: float, ref) -> int:
    """Time one window of up to ``window`` consecutive steps into ``out[r:]``; return the new r.

    Each window runs from a fresh copy of ``ex`` after one untimed step (so it measures a running
    control loop, not a freshly copied object); every window starts at the same time of the run.
    """
    c = copy.deepcopy(ex, memo={id(ex.dmp): ex.dmp})
    c.step(dt, deadline, out=ref)
    perf = time.perf_counter
    for _ in range(min(window, reps - r)):
        t0 = perf()
        c.step(dt, deadline, out=ref)
        out[r] = perf() - t0
        r += 1
    return r


def _time_interleaved(jobs: list[dict], deadline: float) -> list[np.ndarray]:
    """Step times (s) of each job (keys ex, reps, window, dt), interleaved by progress: the next
    window is always the one of the job least far along, so all jobs advance together and finish
    together whatever their sizes."""
    outs = [np.empty(j["reps"]) for j in jobs]
    pos = [0] * len(jobs)
    refs = [Reference.zeros(j["ex"].d) for j in jobs]
    while True:
        i = min(range(len(jobs)), key=lambda k: pos[k] / jobs[k]["reps"])
        j = jobs[i]
        if pos[i] >= j["reps"]:
            return outs
        pos[i] = _window(j["ex"], outs[i], pos[i], j["reps"], deadline, j["window"], j["dt"], refs[i])


def _advance(dmp, t_at: float, deadline: float):
    ex = dmp.start(deadline)
    while ex.t < t_at - 1e-9:
        ex.step(DT, deadline)
    return ex


def measure(reps: int = 5000, baseline_reps: int = 200, fractions=(0.0, 0.5, 0.9), n_kernels: int = 100) -> list[dict]:
    """Per-step cost of each method at each fraction of the run (µs).

    Returns
    -------
    list of dict
        Keys: method, t, remaining, median_us, p99_us, n.
    """
    t, Y = demo_3d()
    T = float(t[-1])
    methods = {
        "exponential+adaptive": Dmp.fit(t, Y, system="exponential", n_kernels=n_kernels),
        "polynomial": Dmp.fit(t, Y, system="polynomial", n_kernels=n_kernels),
        "exponential+exact (beyond the paper)": Dmp.fit(
            t, Y, system="exponential", law="exponential_exact", n_kernels=n_kernels
        ),
        "baseline (9)": Dmp.fit(t, Y, system="exponential", law="forward_simulation", n_kernels=n_kernels),
    }
    jobs = []
    for name, dmp in methods.items():
        base = name.startswith("baseline")
        for frac in fractions:
            jobs.append(
                dict(
                    method=name,
                    t=frac * T,
                    ex=_advance(dmp, frac * T, T),
                    reps=baseline_reps if base else reps,
                    window=5 if base else 20,
                    dt=DT,
                )
            )
    # the same at a robot's control rate (500 Hz): the baseline simulates 5x more steps
    for name, dmp in methods.items():
        base = name.startswith("baseline")
        jobs.append(
            dict(
                method=f"{name}, dt = 2 ms",
                t=0.0,
                ex=dmp.start(T),
                reps=max(baseline_reps // 4, 10) if base else reps,
                window=5 if base else 20,
                dt=0.002,
            )
        )
    # the full pose: position + unit quaternion on one clock, 100 kernels each, same law and demo
    tq, Yq, Qq = demo_pose()
    pose = Dmp.fit(tq, Yq, orientation=Qq, system="polynomial", n_kernels=n_kernels)
    for dt in (DT, 0.002):
        label = "polynomial, 6-D (position + quaternion)" + ("" if dt == DT else ", dt = 2 ms")
        jobs.append(dict(method=label, t=0.0, ex=pose.start(T), reps=reps, window=20, dt=dt))
    rows = []
    for j, ts in zip(jobs, _time_interleaved(jobs, T), strict=True):
        ts = ts * 1e6
        rows.append(
            dict(
                method=j["method"],
                t=j["t"],
                remaining=T - j["t"],
                median_us=float(np.median(ts)),
                p99_us=float(np.percentile(ts, 99)),
                n=len(ts),
            )
        )
    rows.append(_peer_movement_primitives(t, Y, reps, n_kernels))
    rows.append(_peer_cartesian(tq, Yq, Qq, reps, n_kernels))
    return rows


def _time_peer(peer, y0, n_vel, period, reps) -> np.ndarray:
    """µs per ``peer.step(y, yd)`` over ``reps`` steps, restarting from ``y0`` every ``period``."""
    ts = np.empty(reps)
    y, yd = y0.copy(), np.zeros(n_vel)
    for r in range(reps):
        if r % period == 0:
            peer.reset()
            y, yd = y0.copy(), np.zeros(n_vel)
        t0 = time.perf_counter()
        y, yd = peer.step(y, yd)
        ts[r] = time.perf_counter() - t0
    return ts * 1e6


def _peer_cartesian(t, Y, Q, reps, n_kernels):
    """movement_primitives' ``CartesianDMP.step`` (position + quaternion, no temporal adaptation)
    on the same full-pose demonstration."""
    try:
        from movement_primitives.dmp import CartesianDMP
    except ImportError:  # pragma: no cover - the peer is a test extra
        return dict(
            method="movement_primitives CartesianDMP (not installed)",
            t=0.0,
            remaining=float(t[-1]),
            median_us=float("nan"),
            p99_us=float("nan"),
            n=0,
        )
    P = np.hstack([Y, Q])
    peer = CartesianDMP(execution_time=float(t[-1]), dt=DT, n_weights_per_dim=n_kernels)
    peer.imitate(t, P)
    peer.configure(start_y=P[0], goal_y=P[-1])
    ts = _time_peer(peer, P[0], 6, len(t) - 1, reps)
    return dict(
        method="movement_primitives CartesianDMP.step (6-D, no adaptation)",
        t=0.0,
        remaining=float(t[-1]),
        median_us=float(np.median(ts)),
        p99_us=float(np.percentile(ts, 99)),
        n=reps,
    )


def pose_ratios(rows) -> list[tuple[str, float, float]]:
    """(label, 6-D median / 3-D median, 6-D p99 / 3-D p99) of the polynomial step, per dt."""
    by = {r["method"]: r for r in rows}
    out = []
    for suffix, label in (("", "dt = 10 ms"), (", dt = 2 ms", "dt = 2 ms")):
        a = by.get("polynomial, 6-D (position + quaternion)" + suffix)
        b = by.get("polynomial" + suffix if suffix else "polynomial")
        if a is None or b is None:
            continue
        if not suffix:  # the 3-D row at t = 0
            b = next(r for r in rows if r["method"] == "polynomial" and r["t"] == 0.0)
        out.append((label, a["median_us"] / b["median_us"], a["p99_us"] / b["p99_us"]))
    return out


def _peer_movement_primitives(t, Y, reps, n_kernels):
    try:
        from movement_primitives.dmp import DMP
    except ImportError:  # pragma: no cover - the peer is a test extra
        return dict(
            method="movement_primitives (not installed)",
            t=0.0,
            remaining=float(t[-1]),
            median_us=float("nan"),
            p99_us=float("nan"),
            n=0,
        )
    peer = DMP(n_dims=Y.shape[1], execution_time=float(t[-1]), dt=DT, n_weights_per_dim=n_kernels)
    peer.imitate(t, Y)
    peer.configure(start_y=Y[0], goal_y=Y[-1])
    ts = _time_peer(peer, Y[0], Y.shape[1], len(t) - 1, reps)
    return dict(
        method="movement_primitives DMP.step (rk4-cython, no adaptation)",
        t=0.0,
        remaining=float(t[-1]),
        median_us=float(np.median(ts)),
        p99_us=float(np.percentile(ts, 99)),
        n=reps,
    )


def ratios(rows) -> list[tuple[str, float, float]]:
    """(t, baseline median / exponential median, baseline median / polynomial median) per t."""
    by = {(r["method"], round(r["t"], 6)): r for r in rows}
    out = []
    for suffix, label in (("", ""), (", dt = 2 ms", " (dt = 2 ms)")):
        for r in rows:
            if r["method"] == "baseline (9)" + suffix:
                k = round(r["t"], 6)
                out.append(
                    (
                        f"{r['t']:.1f}{label}",
                        r["median_us"] / by[("exponential+adaptive" + suffix, k)]["median_us"],
                        r["median_us"] / by[("polynomial" + suffix, k)]["median_us"],
                    )
                )
    return out


def format_table(rows) -> str:
    lines = ["| method | t (s) | median (µs) | p99 (µs) | steps |", "|---|---|---|---|---|"]
    for r in rows:
        if not r["n"]:  # a peer that is not installed
            name = r["method"].replace(" (not installed)", "")
            lines.append(f"| {name} | — | not installed | not installed | — |")
            continue
        lines.append(f"| {r['method']} | {r['t']:.1f} | {r['median_us']:.1f} | {r['p99_us']:.1f} | {r['n']} |")
    lines.append("")
    lines.append("| t (s) | baseline / exponential | baseline / polynomial |")
    lines.append("|---|---|---|")
    for t, a, b in ratios(rows):
        lines.append(f"| {t} | {a:.0f}x | {b:.0f}x |")
    pr = pose_ratios(rows)
    if pr:
        lines += ["", "| full pose, polynomial | 6-D / 3-D median | 6-D / 3-D p99 |", "|---|---|---|"]
        lines += [f"| {label} | {a:.2f}x | {b:.2f}x |" for label, a, b in pr]
    return "\n".join(lines)


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    """The cost study: table, CSV and a plot of cost against remaining horizon."""
    import matplotlib.pyplot as plt

    d = study_dir(out, "cost")
    reps, breps = (500, 20) if quick else (5000, 200)
    rows = measure(reps, breps)
    sweep = measure(reps // 5, max(breps // 4, 10), fractions=tuple(np.linspace(0.0, 0.95, 8)))
    files = [
        write_csv(
            d / "results.csv",
            ["method", "t", "remaining", "median_us", "p99_us", "n"],
            [[r[k] for k in ("method", "t", "remaining", "median_us", "p99_us", "n")] for r in rows],
        )
    ]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name in ("exponential+adaptive", "polynomial", "baseline (9)"):
        rr = [r for r in sweep if r["method"] == name]
        ax.semilogy([r["remaining"] for r in rr], [r["median_us"] for r in rr], "o-", label=name)
    peer = [r for r in rows if r["method"].startswith("movement_primitives")][0]
    if peer["n"]:
        ax.axhline(peer["median_us"], color="gray", ls="--", label="movement_primitives step")
    ax.set_xlabel("remaining horizon T - t (s)")
    ax.set_ylabel("median step cost (µs)")
    ax.set_title("One DMP control step, 3-D, 100 kernels")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(d / "cost_vs_horizon.png", dpi=120)
    plt.close(fig)
    files.append(d / "cost_vs_horizon.png")
    r0 = ratios(rows)[0]
    prop = max(r["median_us"] for r in rows if r["method"] in ("exponential+adaptive", "polynomial"))
    r_fast = ratios(rows)[-1]
    pr = pose_ratios(rows)
    worst = max(a for _, a, _ in pr)
    claims = [
        dict(
            claim="proposed step median <= 15 µs",
            paper="-",
            measured=f"{prop:.1f} µs",
            holds=prop <= 15.0,
            tolerance="the slower of the two proposed laws' medians <= 15 µs",
            machine_dependent=True,
        ),
        dict(
            claim="6-D step (position + quaternion) median <= 2x the 3-D step, same run",
            paper="-",
            measured=", ".join(f"{a:.2f}x ({label})" for label, a, _ in pr),
            holds=worst <= 2.0,
            tolerance="6-D median / 3-D median <= 2 for every law, measured interleaved in one run",
        ),
        dict(
            claim="baseline (9) >= 100x the proposed at t = 0, dt = 10 ms",
            paper="computationally expensive",
            measured=f"{r0[1]:.0f}x exponential, {r0[2]:.0f}x polynomial",
            holds=min(r0[1], r0[2]) >= 100.0,
            tolerance="both ratios of medians >= 100",
            machine_dependent=True,
        ),
        dict(
            claim="baseline (9) >= 100x the proposed at t = 0, dt = 2 ms (500 Hz)",
            paper="less desirable for higher control frequencies",
            measured=f"{r_fast[1]:.0f}x exponential, {r_fast[2]:.0f}x polynomial",
            holds=min(r_fast[1], r_fast[2]) >= 100.0,
            tolerance="both ratios of medians >= 100",
            machine_dependent=True,
        ),
    ]
    md = "\n".join(
        [
            "## cost: one DMP control step",
            "",
            f"Median and p99 of one control step (µs), 3-D, 100 kernels, stationary goal, {rows[0]['n']} steps per proposed "
            "method, measured interleaved in one process (a window of each method in turn) so that a burst of host noise "
            "slows them alike. The proposed laws cost the same at every t; the baseline (9) forward-simulates the rest of "
            "the run at every step, so its cost falls with the remaining horizon (figure) and grows with the control rate. "
            "These are timings: they move with the machine and its load (10-30 % between runs on a shared 2-core VM; the "
            "ratios move less than the absolute figures). The claims table names the machine.",
            "",
            format_table(rows),
            "",
            "![cost](cost/cost_vs_horizon.png)",
            "",
        ]
    )
    return StudyResult("cost", md, files, claims)
