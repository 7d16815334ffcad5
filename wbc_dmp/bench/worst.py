"""The worst-case control tick: how long one tick can take, whatever its inputs (``wbc-dmp bench worst``).

One tick's time is bounded by two things (:mod:`wbc_dmp.control`):

- the reference bound (:data:`wbc_dmp.control.pid.REF_BOUND`): a reference beyond it is a fault and the tick
  brakes at once, so ProxQP only ever sees a well-scaled problem;
- the solver's iteration caps (``[solver] max_iter``, ``max_iter_in``): the slowest tick runs the warm
  solve, the cold retry and the relaxed solve each to its cap, then brakes.

Measured in one run, at the rate's shipped controller: (a) a normal tick (E-3's reference at rest); (b)
adversarial ticks, random states over 90 % of the joint range and up to the speed limits with
random references up to the bound, half of them from a cold solver; (c) the budget-exhausting tick, with
both solvers made unable to converge (tolerance 0) so that each runs to its cap. Every figure is also given
as a fraction of the control period.
"""

from __future__ import annotations

import time

import numpy as np


def measure(n: int = 2000, rate_hz: float = 500.0, seed: int = 0) -> dict:
    """Tick times (µs) of the three cases above; ``n`` adversarial ticks (>= 20)."""
    from ..control import TsidController
    from ..control.pid import REF_BOUND
    from ..robot import load_ur5
    from ..sim.experiments import controller_config

    robot = load_ur5()
    m = robot.model
    cfg = controller_config(rate_hz)
    rng = np.random.default_rng(seed)
    out = np.zeros(6)

    def timed(ctrl, q, v, ref) -> float:
        t0 = time.perf_counter()
        ctrl.compute_stacked(q, v, ref, out=out)
        return (time.perf_counter() - t0) * 1e6

    q0 = np.asarray(robot.q0, float)
    ref0 = np.zeros(9)
    ref0[:3] = robot.tool_position(q0)
    ctrl = TsidController(robot, cfg)
    normal = [timed(ctrl, q0, np.zeros(6), ref0) for _ in range(max(n // 4, 20))][5:]
    adv: list[float] = []
    statuses: dict[str, int] = {}
    for i in range(max(n, 20)):
        q = rng.uniform(0.9 * m.lowerPositionLimit, 0.9 * m.upperPositionLimit)
        v = rng.uniform(-1.0, 1.0, 6) * m.velocityLimit * rng.choice([0.1, 0.9, 1.0])
        ref = np.zeros(9)
        for j in range(3):
            ref[3 * j : 3 * j + 3] = rng.uniform(-1.0, 1.0, 3) * REF_BOUND[j] * rng.choice([1e-3, 0.1, 1.0])
        ref[:3] += robot.tool_position(q)
        if i % 2:
            ctrl.reset(q)  # a cold solver
        adv.append(timed(ctrl, q, v, ref))
        statuses[ctrl.status.name] = statuses.get(ctrl.status.name, 0) + 1
    stuck = TsidController(robot, cfg)
    for qp in (stuck._qp, stuck._qp_relaxed):
        qp.settings.eps_abs = 0.0  # never converges: every solve runs to its cap
    ref1 = ref0.copy()
    ref1[:3] += 0.01
    exhausted = [timed(stuck, q0, np.zeros(6), ref1) for _ in range(max(n // 20, 20))]
    period_us = 1e6 / rate_hz
    stats = lambda x: dict(  # noqa: E731
        median=float(np.median(x)), p99=float(np.percentile(x, 99)), max=float(np.max(x))
    )
    return dict(
        rate_hz=rate_hz,
        period_us=period_us,
        max_iter=cfg.solver.max_iter,
        max_iter_in=cfg.solver.max_iter_in,
        normal=stats(normal),
        adversarial=stats(adv),
        adversarial_statuses=statuses,
        exhausted=stats(exhausted),
        exhausted_status=stuck.status.name,
    )


def format_table(r: dict) -> str:
    p = r["period_us"]
    lines = [
        f"worst-case control tick at {r['rate_hz']:g} Hz (period {p:.0f} µs), solver caps max_iter = {r['max_iter']}, "
        f"max_iter_in = {r['max_iter_in']}",
        f"{'case':<44}{'median µs':>11}{'p99 µs':>10}{'max µs':>10}{'max / period':>14}",
    ]
    for key, what in (
        ("normal", "normal tick (E-3 start, warm)"),
        ("adversarial", "random states and references up to the bound"),
        ("exhausted", f"every solve runs to its cap (-> {r['exhausted_status']})"),
    ):
        s = r[key]
        lines.append(f"{what:<44}{s['median']:>11.1f}{s['p99']:>10.1f}{s['max']:>10.1f}{s['max'] / p:>14.2f}")
    lines.append("adversarial statuses: " + ", ".join(f"{k} {v}" for k, v in sorted(r["adversarial_statuses"].items())))
    return "\n".join(lines)
