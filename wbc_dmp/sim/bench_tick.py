"""Benchmark of the whole control tick (estimate -> DMP -> PID -> QP -> torque), split by stage,
and the speed of the closed-loop simulation against real time (500 Hz control, 1 kHz physics).

The baseline, measured in the same run on the same experiment, is the same controller with its
per-tick arithmetic in numpy instead of the compiled ``wbc_dmp.control._glue``.
"""
from __future__ import annotations

import numpy as np

from ..control import tsid
from .experiments import experiments, make_loop


def _stats(x) -> tuple[float, float]:
    return float(np.median(x)), float(np.percentile(x, 99))


def measure(n_ticks: int = 10000, rate_hz: float = 500.0, seed: int = 0) -> dict:
    """Run E-3 (moving target) in closed loop for at least ``n_ticks`` ticks.

    One run with per-stage timers gives the stage split; runs without them give the whole
    tick and the real-time factor of the whole loop (plant and logging included), for the
    default controller and, as the baseline, for its pure-numpy variant.

    Returns
    -------
    dict
        ``stages``: name -> (median µs, p99 µs); ``tick``: (median, p99) without stage timers;
        ``realtime``: simulated seconds per wall second; ``baseline``: the same for the numpy
        path (None if the default already is the numpy path); ``accelerated``: bool.
    """
    e = experiments()["E-3"]
    t_end = min(max(n_ticks / rate_hz, 1.0), e.t_end)
    log = make_loop(rate_hz, seed, profile=True).run(e.deadline, t_end, profile=True)
    stages = {n: _stats(log.stage_us[:, i]) for i, n in enumerate(log.stage_names)}
    stages["tick"] = _stats(log.tick_us)
    plain = make_loop(rate_hz, seed).run(e.deadline, t_end)
    res = dict(stages=stages, n=len(log.t), rate_hz=rate_hz, realtime=t_end / plain.wall_s, wall_s=plain.wall_s,
               t_sim=t_end, tick=_stats(plain.tick_us), accelerated=tsid.ACCELERATED, baseline=None)
    if tsid.ACCELERATED:
        base = make_loop(rate_hz, seed, accelerated=False).run(e.deadline, t_end)
        res["baseline"] = dict(tick=_stats(base.tick_us), realtime=t_end / base.wall_s)
    return res


def format_table(res: dict) -> str:
    path = "compiled glue (wbc_dmp.control._glue)" if res["accelerated"] else "numpy glue (_glue not built)"
    lines = [f"Control tick at {res['rate_hz']:.0f} Hz, E-3 with a moving target, {res['n']} ticks, {path}:", "",
             "| stage | median (µs) | p99 (µs) |", "|---|---|---|"]
    for n, (m, p) in res["stages"].items():
        lines.append(f"| {'**whole tick** (stage timers on)' if n == 'tick' else n} | {m:.1f} | {p:.1f} |")
    m, p = res["tick"]
    lines.append(f"| **whole tick** (no stage timers) | {m:.1f} | {p:.1f} |")
    b = res["baseline"]
    if b is not None:
        bm, bp = b["tick"]
        lines.append(f"| baseline: the same tick, numpy glue | {bm:.1f} | {bp:.1f} |")
        lines.append(f"| ratio baseline / compiled | {bm / m:.2f} | {bp / p:.2f} |")
    lines += ["", f"Closed loop (1 kHz physics, logging included): {res['t_sim']:.0f} s simulated in "
              f"{res['wall_s']:.2f} s = **{res['realtime']:.1f}x real time**"
              + (f" (numpy glue: {b['realtime']:.1f}x)." if b is not None else ".")]
    return "\n".join(lines)
