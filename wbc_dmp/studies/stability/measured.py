r"""Parts 4-6 of the stability study, computed: contraction measured on the real step (displaced pairs,
test doubles), both tau models of the polynomial law (phase contraction, phase-error rejection, cost per
step), the loop under active limits and the paper's 60 Hz position-servo loop. :func:`compute_measured`
runs them all and returns a :class:`Measured`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...analysis.stability import (
    TAU_MODELS,
    LinearStep,
    measure_contraction,
    measure_phase_contraction,
    perturb_execution,
    run_ensemble,
)
from ...dmp import Dmp
from ...sim.scenarios import paper_scenarios
from ..paper_setup import BASE, DT, demo
from .parameters import (
    DOUBLE_CASES,
    DS_REJECT,
    DX,
    GOAL_SPEED,
    PERTURB_AT,
    PERTURB_SCENARIO,
    REAL_CASES,
    SERVO_RATE_HZ,
    SERVO_T,
    SERVO_T_RANGE,
    STRESS_RATE_HZ,
    TAU_UPDATE,
)

if TYPE_CHECKING:
    from ...analysis.loop import LoopAnalysis
    from ...analysis.loop_limits import LimitedLoop
    from ...sim.runner import RunLog


_FITTED: dict = {}


def tau_model_dmp(tau_model: str, goal_feedback: str = "scaled") -> Dmp:
    """The section IV-A polynomial DMP with the tau model ``"held"`` or ``"feedback"``."""
    key = ("polynomial", goal_feedback, tau_model)
    if key not in _FITTED:
        t, Y = demo()
        _FITTED[key] = Dmp.fit(
            t, Y, config=BASE, system="polynomial", goal_feedback=goal_feedback, tau_update=TAU_UPDATE[tau_model]
        )
    return _FITTED[key]


def _goal_inputs(target: str):
    """(goal, goal_velocity) inputs of :func:`run_ensemble` for ``"stationary"`` or ``"moving-const"``."""
    if target == "stationary":
        return None, None
    g0, c = demo()[1][-1], np.asarray(GOAL_SPEED, float)
    return (lambda t: g0 + c * t), c


def run_pair(
    tau_model: str,
    perturbation: dict,
    target: str = "stationary",
    goal_feedback: str = "scaled",
    t_at: float = PERTURB_AT,
    scenario: str = PERTURB_SCENARIO,
):
    """Run the nominal execution to ``t_at``, then it and a displaced copy side by side.

    Returns ``(EnsembleRun, Dmp)``; member 0 is the undisplaced copy.
    """
    m = tau_model_dmp(tau_model, goal_feedback)
    sc = paper_scenarios()[scenario]
    goal, gv = _goal_inputs(target)
    ex = m.start(sc(0.0))
    while ex.t < t_at - 1e-9:
        t = ex.t
        ex.step(DT, sc(t), None if goal is None else goal(t), gv)
    pair = [perturb_execution(ex), perturb_execution(ex, **perturbation)]
    return run_ensemble(pair, DT, sc.final + 1.5, sc, goal, gv), m


def _pair_row(case: str, tau_model: str, mc, run, **extra) -> dict:
    """One row of contraction.csv (plus the result and the run, for the figure) from a measured pair."""
    return dict(
        case=case,
        tau_model=tau_model,
        predicted_rate=mc.predicted_rate,
        measured_rate=mc.measured_rate,
        contracting=mc.contracting,
        certificate_rate=mc.certificate_rate,
        agrees=mc.agrees,
        quantity="e, w in P",
        t_start=mc.t_start,
        t_stop=mc.t_stop,
        detail=_detail(mc),
        result=mc,
        run=run,
        **extra,
    )


def _detail(mc) -> str:
    return mc.reason or (f"window [{mc.t_start:.2f}, {mc.t_stop:.2f}] s, {mc.n_samples} samples")


def contraction_rows(quick: bool = False) -> list[dict]:
    """Measured against predicted contraction: every real case under both tau models, the phase
    above delta under both, and the test doubles (exact, negative damping, explicit Euler)."""
    rows = []
    K, D = BASE.K, BASE.damping
    for case, (pert, target, fb) in REAL_CASES.items():
        if quick and case.startswith("velocity"):
            continue
        for tm in TAU_MODELS:
            run, m = run_pair(tm, pert, target, fb)
            mc = measure_contraction(run, K, D, t_from=PERTURB_AT)
            rows.append(_pair_row(case, tm, mc, run, tau_pair=(float(run.tau[0, -1]), float(run.tau[1, -1]))))
            if case == "phase":
                pc = measure_phase_contraction(run, m.config.alpha, m.config.delta, tm, PERTURB_AT)
                rows.append(
                    dict(
                        case="phase above delta",
                        tau_model=tm,
                        predicted_rate=pc.predicted_rate,
                        measured_rate=pc.measured_rate,
                        contracting=pc.contracting,
                        certificate_rate=float("nan"),
                        agrees=pc.agrees,
                        quantity="|s_a - s_b|",
                        t_start=pc.t_start,
                        t_stop=pc.t_stop,
                        detail=pc.reason or f"window [{pc.t_start:.2f}, {pc.t_stop:.2f}] s (s > delta)",
                        result=pc,
                        run=run,
                    )
                )
    for case, (D_step, tau, scheme) in DOUBLE_CASES.items():
        x0, g = np.zeros(2), np.ones(2)
        pair = [
            LinearStep(K, D_step * D, tau, x0, g, scheme=scheme),
            LinearStep(K, D_step * D, tau, x0 + np.asarray(DX), g, scheme=scheme),
        ]
        run = run_ensemble(pair, DT, 4.0 * tau, 1.0)
        mc = measure_contraction(run, K, D)  # the analysis assumes the shipped gains
        rows.append(_pair_row(case, "held", mc, run))
    return rows


def rejection_rows() -> list[dict]:
    """Phase-disturbance rejection: a phase error injected at PERTURB_AT under each tau model."""
    rows = []
    sc = paper_scenarios()[PERTURB_SCENARIO]
    for tm in TAU_MODELS:
        for ds in (0.0, *DS_REJECT):
            run, m = run_pair(tm, dict(ds=ds))
            s = run.s[1]
            k = np.nonzero(s <= m.config.delta)[0]
            rows.append(
                dict(
                    tau_model=tm,
                    ds=ds,
                    deadline=sc.final,
                    final_time=run.final_time[1],
                    phase_end=float(run.t[k[0]]) if k.size else float("nan"),
                    deadline_missed=run.deadline_missed[1],
                    tau_after=float(run.tau[1, -1]),
                    run=run,
                )
            )
    return rows


def step_cost(quick: bool = False) -> dict:
    """Per-step cost [µs] of the polynomial law under each tau model, 3-D demo, 100 kernels.

    Timed interleaved (windows of each in turn, :func:`wbc_dmp.bench.dmp_step.time_interleaved`) at t = 0.5 s of a
    2 s run with a constant deadline, so both see the same host noise.
    """
    from ...bench.dmp_step import demo_3d, time_interleaved

    t, Y = demo_3d()
    reps = 2000 if quick else 20000
    jobs, names = [], []
    for tm in TAU_MODELS:
        m = Dmp.fit(t, Y, config=BASE, system="polynomial", tau_update=TAU_UPDATE[tm])
        ex = m.start(2.0)
        while ex.t < 0.5 - 1e-9:
            ex.step(DT, 2.0)
        jobs.append(dict(ex=ex, reps=reps, window=500, dt=DT))
        names.append(tm)
    times = time_interleaved(jobs, 2.0)
    return {
        n: dict(median_us=float(np.median(ts) * 1e6), p99_us=float(np.percentile(ts, 99) * 1e6), reps=reps)
        for n, ts in zip(names, times, strict=True)
    }


def loop_under_limits():
    """The stress run at STRESS_RATE_HZ against the linear loop model (:func:`compare_under_limits`)."""
    from ...analysis.loop_limits import compare_under_limits
    from ...robot import load_ur5
    from ...sim.experiments import controller_config, run_experiment

    robot = load_ur5()
    log = run_experiment("stress", rate_hz=STRESS_RATE_HZ, deadline_policy="strict")
    return compare_under_limits(log, robot, controller_config(STRESS_RATE_HZ).pid), log


def servo_rows() -> tuple[LoopAnalysis, list[dict]]:
    """The torque-level loop at 60 Hz and the paper's position-servo loop on paper.

    Returns ``(torque_loop, rows)``: the 60 Hz torque-level LoopAnalysis (gains of
    ``controllers/tsid_60hz.toml``, one period of delay) and one dict per servo-loop variant.
    """
    from ...analysis.loop import PIDGains, analyse_loop
    from ...analysis.loop_limits import design_servo_gain, servo_loop
    from ...sim.experiments import controller_config

    pid = controller_config(SERVO_RATE_HZ).pid
    tq = analyse_loop(PIDGains(pid.kp[0], pid.kd[0], pid.ki[0]), dt=1.0 / SERVO_RATE_HZ, delay_steps=1)
    same_wc = design_servo_gain(SERVO_RATE_HZ, SERVO_T, w_crossover=tq.w_gain_cross)
    pm45 = design_servo_gain(SERVO_RATE_HZ, SERVO_T, pm_target=45.0)
    rows: list[dict] = [
        dict(
            variant=f"PI for the torque loop's crossover ({tq.w_gain_cross:.1f} rad/s)", T_servo=SERVO_T, loop=same_wc
        ),
        dict(variant="PI for 45 deg phase margin", T_servo=SERVO_T, loop=pm45),
        dict(
            variant="first design, the hold's sample as the only tick (no computational delay)",
            T_servo=SERVO_T,
            loop=servo_loop(SERVO_RATE_HZ, SERVO_T, same_wc.Kp, same_wc.Ki, delay_steps=0),
        ),
    ]
    for T in SERVO_T_RANGE:
        if T != SERVO_T:
            rows.append(
                dict(
                    variant=f"first design, servo actually T = {1000 * T:g} ms",
                    T_servo=T,
                    loop=servo_loop(SERVO_RATE_HZ, T, same_wc.Kp, same_wc.Ki),
                )
            )
    return tq, rows


@dataclass
class Measured:
    """The results of parts 4-6.

    Attributes
    ----------
    rows : list of dict
        Part 4, :func:`contraction_rows` (with each pair's result and run).
    rej : list of dict
        Part 5, :func:`rejection_rows`.
    cost : dict
        Part 5, :func:`step_cost` (tau model -> median / p99 µs).
    lim : LimitedLoop
        Part 6, :func:`loop_under_limits`: the closed loop against the linear loop model.
    log : RunLog
        The stress run's log.
    tq : LoopAnalysis
        Part 6, the 60 Hz torque-level loop (:func:`servo_rows`).
    srv : list of dict
        Part 6, the servo-loop variants (:func:`servo_rows`).
    srv_all : list of dict
        The torque-level loop and every servo variant as the rows of ``servo_loop.csv`` (:func:`servo_table`).
    """

    rows: list
    rej: list
    cost: dict
    lim: LimitedLoop
    log: RunLog
    tq: LoopAnalysis
    srv: list
    srv_all: list


def servo_table(tq: LoopAnalysis, srv: list[dict]) -> list[dict]:
    """The torque-level loop and every servo-loop variant, one flat dict each (gains, margins, crossover)."""
    srv_all: list[dict] = [
        dict(
            variant="torque-level PID (tsid_60hz.toml), double integrator",
            T_servo=float("nan"),
            Kp=tq.gains.Kp,
            Ki=tq.gains.Ki,
            Kd=tq.gains.Kd,
            gm=tq.gain_margin,
            pm=tq.phase_margin_deg,
            wc=tq.w_gain_cross,
            bw=tq.bandwidth_fb,
            stable=tq.stable,
        )
    ]
    srv_all += [
        dict(
            variant=r["variant"],
            T_servo=r["T_servo"],
            Kp=r["loop"].Kp,
            Ki=r["loop"].Ki,
            Kd=r["loop"].Kd,
            gm=r["loop"].gain_margin,
            pm=r["loop"].phase_margin_deg,
            wc=r["loop"].w_gain_cross,
            bw=r["loop"].bandwidth_fb,
            stable=r["loop"].stable,
        )
        for r in srv
    ]
    return srv_all


def compute_measured(quick: bool = False) -> Measured:
    """Parts 4-6: contraction pairs, phase rejection, step cost, the loop under limits and the servo loop."""
    rows = contraction_rows(quick)
    rej = rejection_rows()
    cost = step_cost(quick)
    lim, log = loop_under_limits()
    tq, srv = servo_rows()
    return Measured(rows=rows, rej=rej, cost=cost, lim=lim, log=log, tq=tq, srv=srv, srv_all=servo_table(tq, srv))
