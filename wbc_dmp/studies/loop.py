"""The Cartesian PID tracking loop: python-control model against the simulated UR5.

Per axis, after inverse dynamics the task sees a double integrator driven by
``a* = xdd_r + Kd e_dot + Kp e + Ki int e``. The model is analysed continuous and discretised at
the three control periods with a one-period computational delay (what a real UR controller adds);
the simulation applies each torque within its own tick, so its step response is compared with the
model *without* that delay, and the report gives both.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..analysis.figures import plot_bode_nyquist, plot_pole_map
from ..analysis.loop import PIDGains, analyse_loop
from ..analysis.responses import compare_step, reference_bandwidth
from ._common import StudyResult, study_dir, write_csv

STEP = 0.005  # m, the task-reference step
RATES = (60.0, 125.0, 500.0)


def gains_for(rate_hz: float) -> PIDGains:
    """The x-axis PID gains of the controller file for a control rate."""
    from ..sim.experiments import controller_config

    pid = controller_config(rate_hz).pid
    return PIDGains(Kp=pid.kp[0], Kd=pid.kd[0], Ki=pid.ki[0])


def measure_step(rate_hz: float, step: float = STEP, settle: float = 0.5, duration: float = 1.5, axis: int = 0):
    """Step the UR5 task reference by ``step`` m along ``axis``; return (t from the step, tool coordinate)."""
    from ..control import TsidController
    from ..robot import Plant, load_ur5
    from ..sim.experiments import controller_config
    from ..sim.runner import physics_step

    robot = load_ur5()
    cfg = controller_config(rate_hz)
    ctrl = TsidController(robot, cfg)
    plant = Plant(robot, replace(robot.config.plant, dt=physics_step(cfg.dt, robot.config.plant.dt)))
    ctrl.reset(plant.q)
    x_ref = robot.tool_position(plant.q).copy()
    zero = np.zeros(3)
    tau = np.zeros(6)
    dt = cfg.dt
    n_settle, n = int(round(settle / dt)), int(round((settle + duration) / dt))
    ts, ys = [], []
    for k in range(n + 1):
        if k == n_settle:
            x_ref = x_ref.copy()
            x_ref[axis] += step
        q, v = plant.q, plant.v
        ctrl.compute(q, v, x_ref, zero, zero, dt, out=tau)
        if k >= n_settle:
            ts.append((k - n_settle) * dt)
            ys.append(ctrl.tool_position[axis])
        plant.step_to((k + 1) * dt, tau)
    return np.array(ts), np.array(ys)


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    d = study_dir(out, "loop")
    rows, claims, model = [], [], {}
    table = [
        "| loop | Kp, Kd, Ki | max |z| | gain margin | phase margin (°) | bandwidth (rad/s) | rise (s) | overshoot (%) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    cmp_lines = [
        "| rate (Hz) | UR5 rise (s) | model rise, no delay (s) | overshoot UR5 / model (%) | agrees (15 %, 3 pp) |",
        "|---|---|---|---|---|",
    ]
    for rate in RATES:
        g = gains_for(rate)
        for delay in (1, 0):
            a = analyse_loop(g, dt=1.0 / rate, delay_steps=delay)
            model[(rate, delay)] = a
            label = f"{rate:.0f} Hz" + (", 1-period delay" if delay else ", no delay")
            table.append(
                f"| {label} | {g.Kp:g}, {g.Kd:g}, {g.Ki:g} | {a.max_abs_z:.3f} | {a.gain_margin:.2f} | "
                f"{a.phase_margin_deg:.1f} | {a.bandwidth_fb:.1f} | {a.rise_time:.3f} | {a.overshoot:.1f} |"
            )
            rows.append(
                [
                    rate,
                    delay,
                    g.Kp,
                    g.Kd,
                    g.Ki,
                    a.max_abs_z,
                    a.gain_margin,
                    a.phase_margin_deg,
                    a.bandwidth_fb,
                    a.rise_time,
                    a.overshoot,
                    "",
                    "",
                    "",
                ]
            )
        claims.append(
            dict(
                claim=f"discrete PID loop stable at {rate:.0f} Hz with 1-period delay",
                paper="-",
                measured=f"max |z| = {model[(rate, 1)].max_abs_z:.3f}, PM {model[(rate, 1)].phase_margin_deg:.0f}°",
                holds=bool(model[(rate, 1)].stable),
                tolerance="every closed-loop pole inside the unit circle (max |z| < 1)",
            )
        )
        rates_to_measure = (125.0,) if quick else RATES
        if rate in rates_to_measure:
            t, y = measure_step(rate)
            c = compare_step(t, y, model[(rate, 0)], rel_tol=0.15, overshoot_atol=3.0, y0=y[0], y_final=y[0] + STEP)
            rows.append(
                [
                    rate,
                    "measured",
                    g.Kp,
                    g.Kd,
                    g.Ki,
                    "",
                    "",
                    "",
                    "",
                    c.rise_time_meas,
                    c.overshoot_meas,
                    c.rise_time_model,
                    c.overshoot_model,
                    c.holds,
                ]
            )
            cmp_lines.append(
                f"| {rate:.0f} | {c.rise_time_meas:.3f} | {c.rise_time_model:.3f} | "
                f"{c.overshoot_meas:.1f} / {c.overshoot_model:.1f} | {'yes' if c.holds else 'no: ' + c.reason} |"
            )
            claims.append(
                dict(
                    claim=f"UR5 step response matches the loop model at {rate:.0f} Hz",
                    paper="-",
                    measured=f"rise {c.rise_time_meas:.3f} s vs {c.rise_time_model:.3f} s",
                    holds=bool(c.holds),
                    tolerance="rise time within 15 % of the model, overshoot within 3 percentage points",
                )
            )
    # reference content against loop bandwidth: the experiments' DMP reference
    from ..robot import load_ur5
    from ..sim.experiments import experiment_dmp, experiments

    robot = load_ur5()
    e = experiments()["E-3"]
    ref = experiment_dmp().rollout(1 / 500, deadline=e.deadline, t_end=e.t_end, x0=robot.tool_position(robot.q0))
    rb = [reference_bandwidth(ref.t, ref.x[:, j]) for j in range(3)]
    w_ref = max(r.omega for r in rb)
    w_loop = min(model[(r, 1)].bandwidth_fb for r in RATES)
    claims.append(
        dict(
            claim="loop bandwidth far above the DMP reference's content",
            paper="-",
            measured=f"99 % of reference energy below {w_ref:.2f} rad/s; loop >= {w_loop:.1f} rad/s",
            holds=bool(w_loop > 10 * w_ref),
            tolerance="slowest loop's bandwidth > 10x the frequency below which 99 % of the reference's energy lies",
        )
    )
    files = [
        write_csv(
            d / "results.csv",
            [
                "rate_hz",
                "delay_steps",
                "kp",
                "kd",
                "ki",
                "max_abs_z",
                "gain_margin",
                "phase_margin_deg",
                "bandwidth_rad_s",
                "rise_time_s",
                "overshoot_pct",
                "model_rise_time_s",
                "model_overshoot_pct",
                "agrees",
            ],
            rows,
        )
    ]
    with_delay = {f"{r:.0f} Hz": model[(r, 1)] for r in RATES}
    plot_bode_nyquist(with_delay, path=d / "bode_nyquist.png")
    plot_pole_map(with_delay, path=d / "poles.png")
    files += [d / "bode_nyquist.png", d / "poles.png"]
    md = "\n".join(
        [
            "## loop: the PID tracking loop (python-control)",
            "",
            "Gains per rate from `controllers/tsid_60hz.toml`, `tsid_125hz.toml`, `tsid.toml` (500 Hz), chosen "
            "for >= 45° phase margin with one period of delay.",
            "",
            *table,
            "",
            f"Step of {1000 * STEP:.0f} mm on the x task reference of the simulated UR5 (tool0), against the "
            "discrete model without the computational delay (the simulator applies each torque in its own tick):",
            "",
            *cmp_lines,
            "",
            f"The DMP reference of E-3 has 99 % of its energy below {w_ref:.2f} rad/s; the slowest loop's "
            f"bandwidth is {w_loop:.1f} rad/s.",
            "",
            "![Bode / Nyquist](loop/bode_nyquist.png)",
            "",
            "![poles](loop/poles.png)",
            "",
        ]
    )
    return StudyResult("loop", md, files, claims)
