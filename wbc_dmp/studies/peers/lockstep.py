"""Every method stepped through a task in lockstep (one step of each in turn, the order rotated every
:data:`WINDOW` steps, so that their per-step costs are measured interleaved), the peers' variants tried and the
best kept (:func:`choose_variants`), and every task run with the kept variants (:func:`run_tasks`)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .._common import Progress
from .methods import make_methods
from .metrics import _variant_name, arrival_score, metrics, task_rows
from .tasks import Task

WINDOW = 20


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


#: tasks whose traces the figure draws
TRACED = ("S-3-moving", "E-3")


def run_tasks(tasks: list[Task], demos: dict, best: dict, progress: bool = True) -> tuple[list[dict], dict]:
    """Every method (the kept variant of each peer) on every task.

    Returns ``(rows, traces)``: the ``peers.csv`` rows, and ``task name -> (task, traces, demonstration)``
    for the tasks of :data:`TRACED`.
    """
    bar = Progress(len(tasks), "peers", progress)
    rows, traces = [], {}
    for task in tasks:
        t_demo, Y_demo, dmps = demos[task.demo]
        methods = make_methods(t_demo, Y_demo, dmps, best)
        recs = run_task(task, methods, Y_demo[0])
        rows += task_rows(task, methods, recs, Y_demo, best)
        if task.name in TRACED:
            traces[task.name] = (task, recs, Y_demo)
        bar.update()
    return rows, traces
