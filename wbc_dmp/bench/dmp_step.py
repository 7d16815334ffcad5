"""Cost of one DMP control step (``wbc-dmp bench dmp``, the cost study): the proposed laws against the forward-simulation baseline (9).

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
import math
import time

import numpy as np

from ..dmp import Dmp, Reference, compiled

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


def _window(
    ex, out: np.ndarray, r: int, reps: int, deadline: float, window: int, dt: float, ref, ramp: float = 0.0
) -> int:
    """Time one window of up to ``window`` consecutive steps into ``out[r:]``; return the new r.

    Each window runs from a fresh copy of ``ex`` after one untimed step (so it measures a running
    control loop, not a freshly copied object); every window starts at the same time of the run.
    ``ramp`` (s/s): the deadline moves by ``ramp dt`` every step (the law recomputes tau each step).
    """
    c = copy.deepcopy(ex, memo={id(ex.dmp): ex.dmp})
    c.step(dt, deadline, out=ref)
    n = min(window, reps - r)
    deadlines = (deadline + ramp * dt * np.arange(1, n + 1)).tolist()
    perf = time.perf_counter
    for k in range(n):
        T = deadlines[k]
        t0 = perf()
        c.step(dt, T, out=ref)
        out[r] = perf() - t0
        r += 1
    return r


def time_interleaved(jobs: list[dict], deadline: float) -> list[np.ndarray]:
    """Step times (s) of each job (keys ex, reps, window, dt), interleaved by progress: the next
    window is always the one of the job least far along, so all jobs advance together and finish
    together whatever their sizes."""
    outs = [np.empty(j["reps"]) for j in jobs]
    pos = [0] * len(jobs)
    refs = [Reference.zeros(j["ex"].d) if "ex" in j else None for j in jobs]
    while True:
        i = min(range(len(jobs)), key=lambda k: pos[k] / jobs[k]["reps"])
        j = jobs[i]
        if pos[i] >= j["reps"]:
            return outs
        if "peer" in j:  # a peer library: its own window of steps
            pos[i] = j["peer"].window(outs[i], pos[i], min(j["window"], j["reps"] - pos[i]))
            continue
        pos[i] = _window(
            j["ex"], outs[i], pos[i], j["reps"], deadline, j["window"], j["dt"], refs[i], j.get("ramp", 0.0)
        )


def _advance(dmp, t_at: float, deadline: float):
    ex = dmp.start(deadline)
    while ex.t < t_at - 1e-9:
        ex.step(DT, deadline)
    return ex


def measure(
    reps: int = 5000, baseline_reps: int = 200, fractions=(0.0, 0.5, 0.9), n_kernels: int = 100, with_targets=True
) -> list[dict]:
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
    if with_targets:
        jobs += _target_jobs(t, Y, tq, Yq, Qq, T, reps, n_kernels)
    rows = []
    for j, ts in zip(jobs, time_interleaved(jobs, T), strict=True):
        ts = ts * 1e6
        rows.append(_timing_row(j["method"], j["t"], T - j["t"], ts))
    rows.append(_peer_movement_primitives(t, Y, reps, n_kernels))
    rows.append(_peer_cartesian(tq, Yq, Qq, reps, n_kernels))
    return rows


#: the deadline's rate in the "deadline changing" rows (s/s): below ``max_deadline_rate``, so every
#: step is a change that (16) follows with its tau-dot term, not a jump
RAMP = 0.5
FAST = 0.002  # the robot's control period of the target rows (500 Hz)


def _start(dmp, deadline: float, accelerated: bool = True):
    """``dmp.start(deadline)`` on the compiled step (when built) or on the same step run as Python."""
    if accelerated:
        return dmp.start(deadline)
    with compiled.python_step():
        return dmp.start(deadline)


def _target_jobs(t, Y, tq, Yq, Qq, T, reps, n_kernels) -> list[dict]:
    """The rows the targets of :func:`targets` compare, all at 500 Hz, timed interleaved with the rest:
    the 3-D polynomial and the 6-D full-pose step with the deadline changing every step, on the
    compiled step and on the same step run as Python, against Ruckig's ``update`` on 3 and 6 DOF and
    pydmps' step."""
    poly = Dmp.fit(t, Y, system="polynomial", n_kernels=n_kernels)
    pose = Dmp.fit(tq, Yq, orientation=Qq, system="polynomial", n_kernels=n_kernels)
    jobs = []
    for acc in (True, False):
        tag = "" if acc else " [the step run as Python]"
        for name, dmp in ((POLY_RAMP, poly), (POSE_RAMP, pose)):
            jobs.append(
                dict(method=name + tag, t=0.0, ex=_start(dmp, T, acc), reps=reps, window=20, dt=FAST, ramp=RAMP)
            )
    from ..dmp.orientation import quat_error

    rot = np.array([quat_error(q, Qq[0]) for q in Qq])  # the turn as a rotation vector (rad)
    for label, P in ((RUCKIG_3, Y), (RUCKIG_6, np.hstack([Yq, rot]))):
        peer = _RuckigPeer(t, P, FAST)
        if peer.ok:  # a peer not installed has no row
            jobs.append(dict(method=label, t=0.0, peer=peer, reps=reps, window=20, dt=FAST))
    dp = _PydmpsPeer(t, Y, FAST, n_kernels)
    if dp.ok:
        jobs.append(dict(method=PYDMPS_3, t=0.0, peer=dp, reps=reps, window=20, dt=FAST))
    return jobs


POLY_RAMP = "polynomial, deadline changing, dt = 2 ms"
POSE_RAMP = "polynomial, 6-D (position + quaternion), deadline changing, dt = 2 ms"
RUCKIG_3 = "Ruckig update, 3 DOF, target moved every cycle, dt = 2 ms"
RUCKIG_6 = "Ruckig update, 6 DOF, target moved every cycle, dt = 2 ms"
PYDMPS_3 = "pydmps step, 3-D, 100 basis functions (no adaptation), dt = 2 ms"


class _RuckigPeer:
    """Ruckig's online ``update`` (community version) re-planning every cycle towards a target that
    moves every cycle, with the demonstration's peak speed, acceleration and jerk as limits and the
    remaining time as its minimum duration: what a practitioner would use instead of a DMP."""

    def __init__(self, t, P, dt):
        try:
            import ruckig
        except ImportError:  # pragma: no cover - ruckig is a bench extra
            self.ok = False
            return
        self.ok = True
        d = P.shape[1]
        T = float(t[-1])
        self.otg = ruckig.Ruckig(d, dt)
        self.inp, self.out = ruckig.InputParameter(d), ruckig.OutputParameter(d)
        V = np.gradient(P, t, axis=0)
        A = np.gradient(V, t, axis=0)
        J = np.gradient(A, t, axis=0)
        self.inp.max_velocity = (np.abs(V).max(0) * 1.2 + 1e-3).tolist()
        self.inp.max_acceleration = (np.abs(A).max(0) * 1.2 + 1e-3).tolist()
        self.inp.max_jerk = (np.abs(J).max(0) * 1.2 + 1e-3).tolist()
        self.x0, self.goal, self.dt, self.T = P[0].tolist(), P[-1], dt, T
        # the target drifts by 0.1 mm (or mrad) per cycle, a tracked target's motion at 500 Hz
        self.targets = [(P[-1] + 1e-4 * k).tolist() for k in range(64)]

    def window(self, out: np.ndarray, r: int, n: int) -> int:
        inp, otg, res = self.inp, self.otg, self.out
        d = len(self.x0)
        inp.current_position, inp.current_velocity, inp.current_acceleration = self.x0, [0.0] * d, [0.0] * d
        inp.target_position = self.targets[0]
        inp.minimum_duration = self.T
        otg.update(inp, res)
        res.pass_to_input(inp)
        perf, targets = time.perf_counter, self.targets
        for k in range(n):
            t0 = perf()
            inp.target_position = targets[k % 64]
            inp.minimum_duration = self.T - (k + 1) * self.dt
            otg.update(inp, res)
            res.pass_to_input(inp)
            out[r] = perf() - t0
            r += 1
        return r


class _PydmpsPeer:
    """pydmps' ``DMPs_discrete.step`` (no temporal adaptation, no moving goal) on the same 3-D demo."""

    def __init__(self, t, Y, dt, n_kernels):
        try:
            from pydmps.dmp_discrete import DMPs_discrete
        except ImportError:  # pragma: no cover - pydmps is a bench extra
            self.ok = False
            return
        self.ok = True
        self.dmp = DMPs_discrete(n_dmps=Y.shape[1], n_bfs=n_kernels, dt=dt / float(t[-1]))
        self.dmp.imitate_path(y_des=np.ascontiguousarray(Y.T))

    def window(self, out: np.ndarray, r: int, n: int) -> int:
        dmp = self.dmp
        dmp.reset_state()
        dmp.step()
        perf = time.perf_counter
        for _ in range(n):
            t0 = perf()
            dmp.step()
            out[r] = perf() - t0
            r += 1
        return r


def targets(rows) -> list[tuple[str, float, float]]:
    """The per-step targets of #16 as ``(what, measured ratio of medians, bound)``, from one run."""
    by = {r["method"]: r for r in rows if r["n"]}
    poly2 = next((r for r in rows if r["method"] == "polynomial, dt = 2 ms"), None)
    pairs = [
        ("3-D polynomial, deadline changing / Ruckig 3 DOF", POLY_RAMP, RUCKIG_3, 1.0),
        ("6-D full pose, deadline changing / Ruckig 6 DOF", POSE_RAMP, RUCKIG_6, 1.0),
        ("exponential + adaptive / polynomial (3-D, static deadline)", "exponential+adaptive, dt = 2 ms", None, 1.2),
        ("the step run as Python / compiled, 3-D polynomial", POLY_RAMP + " [the step run as Python]", POLY_RAMP, None),
        ("the step run as Python / compiled, 6-D full pose", POSE_RAMP + " [the step run as Python]", POSE_RAMP, None),
    ]
    out = []
    for label, a, b, bound in pairs:
        ra, rb = by.get(a), (by.get(b) if b is not None else poly2)
        if ra is None or rb is None or not rb["n"]:
            continue
        out.append((label, ra["median_us"] / rb["median_us"], math.nan if bound is None else bound))
    return out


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
    return _timing_row("movement_primitives CartesianDMP.step (6-D, no adaptation)", 0.0, float(t[-1]), ts)


def _timing_row(method: str, t: float, remaining: float, ts_us) -> dict:
    """One row of the step table: ``method``, ``t`` and ``remaining`` (s), median and p99 of ``ts_us`` (µs), n."""
    ts_us = np.asarray(ts_us)
    return dict(
        method=method,
        t=t,
        remaining=remaining,
        median_us=float(np.median(ts_us)),
        p99_us=float(np.percentile(ts_us, 99)),
        n=len(ts_us),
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
    return _timing_row("movement_primitives DMP.step (rk4-cython, no adaptation)", 0.0, float(t[-1]), ts)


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
    tg = targets(rows)
    if tg:
        path = "compiled step (wbc_dmp.dmp.core)" if compiled.ACCELERATED else "wbc_dmp.dmp.core run as Python"
        lines += ["", f"| target (same run, 500 Hz, {path}) | ratio of medians | bound | holds |", "|---|---|---|---|"]
        for label, ratio, bound in tg:
            if math.isnan(bound):
                lines.append(f"| {label} | {ratio:.2f}x | - | - |")
            else:
                lines.append(f"| {label} | {ratio:.2f}x | <= {bound:.1f}x | {'yes' if ratio <= bound else 'no'} |")
    return "\n".join(lines)
