"""Benchmark of the whole control tick (estimate -> DMP -> PID -> QP -> torque), split by stage,
and the speed of the closed-loop simulation against real time (500 Hz control, 1 kHz physics)."""
from __future__ import annotations

import numpy as np

from .experiments import experiments, make_loop


def measure(n_ticks: int = 10000, rate_hz: float = 500.0, seed: int = 0) -> dict:
    """Run E-3 (moving target) in closed loop for at least ``n_ticks`` ticks.

    One run with per-stage timers gives the stage split and the whole tick; a second run
    without them gives the real-time factor of the whole loop (plant and logging included).

    Returns
    -------
    dict
        ``stages``: name -> (median µs, p99 µs), ``tick`` included; ``realtime``: simulated
        seconds per wall second.
    """
    e = experiments()["E-3"]
    t_end = min(max(n_ticks / rate_hz, 1.0), e.t_end)
    log = make_loop(rate_hz, seed, profile=True).run(e.deadline, t_end, profile=True)
    stages = {n: (float(np.median(log.stage_us[:, i])), float(np.percentile(log.stage_us[:, i], 99)))
              for i, n in enumerate(log.stage_names)}
    stages["tick"] = (float(np.median(log.tick_us)), float(np.percentile(log.tick_us, 99)))
    plain = make_loop(rate_hz, seed).run(e.deadline, t_end)
    return dict(stages=stages, n=len(log.t), rate_hz=rate_hz, realtime=t_end / plain.wall_s,
                wall_s=plain.wall_s, t_sim=t_end,
                tick_unprofiled=(float(np.median(plain.tick_us)), float(np.percentile(plain.tick_us, 99))))


def format_table(res: dict) -> str:
    lines = [f"Control tick at {res['rate_hz']:.0f} Hz, E-3 with a moving target, {res['n']} ticks:", "",
             "| stage | median (µs) | p99 (µs) |", "|---|---|---|"]
    for n, (m, p) in res["stages"].items():
        lines.append(f"| {'**whole tick** (stage timers on)' if n == 'tick' else n} | {m:.1f} | {p:.1f} |")
    m, p = res["tick_unprofiled"]
    lines.append(f"| **whole tick** (no stage timers) | {m:.1f} | {p:.1f} |")
    lines += ["", f"Closed loop (1 kHz physics, logging included): {res['t_sim']:.0f} s simulated in "
              f"{res['wall_s']:.2f} s = **{res['realtime']:.1f}x real time**."]
    return "\n".join(lines)
