"""Figs. 8-10 and the summary table: experiments E-1..E-4 and the stress run in closed loop.

Every experiment runs at 60 Hz (the paper's rate), 125 Hz (UR CB3) and 500 Hz (UR e-Series)
control, 1 kHz physics, target sensed at 60 Hz. Runs go to two worker processes.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..sim.experiments import RATES_HZ, SUMMARY_HEADER, experiments, run_experiment, summary_row
from ._common import Progress, StudyResult, study_dir, write_csv

FIG_RATE = 60.0


def _job(args):
    name, rate, seed, keep, keep_log = args
    from ..robot import load_ur5

    log = run_experiment(name, rate, seed)
    row = summary_row(name, log, load_ur5())
    row["robot_final_time"] = log.robot_final_time()
    row["phase_end_time"] = float(log.t[np.argmax(log.s <= 0.01)]) if np.any(log.s <= 0.01) else float("nan")
    row["wall_s"] = log.wall_s
    row["sim_s"] = float(log.t[-1])
    if not keep:
        return row, None
    k = slice(None, None, max(1, int(round(rate / 30))))
    trace = {f: getattr(log, f)[k].copy() for f in ("t", "ref_x", "tool", "target", "s", "deadline", "tau", "v")}
    if keep_log:
        trace["log"] = log
    return row, trace


def _time_series(traces, names, key, ylabel, path, title=None, mark=None):
    """One panel per experiment of ``traces[n][key]`` against time, written to ``path``."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, len(names), figsize=(3.2 * len(names), 2.8), squeeze=False)
    for a, n in zip(ax[0], names):
        a.plot(traces[n]["t"], traces[n][key], "k" if mark is None else "b")
        if mark is not None:
            a.axvline(mark(n), color="g", ls="--", lw=0.8)
        a.set_title(title(n) if title else n, fontsize=7 if title else 10)
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
    ax[0][0].set_ylabel(ylabel)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(out: Path, quick: bool = False, progress: bool = True, html: Path | None = None,
        rates=None, names=None) -> StudyResult:
    import matplotlib.pyplot as plt

    d = study_dir(out, "experiments")
    exps = experiments()
    names = list(names or (["E-3", "stress"] if quick else exps))
    rates = tuple(rates or ((125.0,) if quick else RATES_HZ))
    fig_rate = FIG_RATE if FIG_RATE in rates else rates[0]
    jobs = [(n, r, 0, r == fig_rate, html is not None and n == names[0] and r == fig_rate)
            for n in names for r in rates]
    bar = Progress(len(jobs), "experiments", progress)
    results = {}
    workers = 1 if quick else min(2, os.cpu_count() or 1)
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            for job, res in zip(jobs, pool.map(_job, jobs)):
                results[job[:2]] = res
                bar.update()
    else:
        for job in jobs:
            results[job[:2]] = _job(job)
            bar.update()
    rows = [results[(n, r)][0] for n in names for r in rates]
    files = [write_csv(d / "summary.csv", SUMMARY_HEADER, [[row[k] for k in SUMMARY_HEADER] for row in rows])]
    extra = ["experiment", "control_rate_hz", "final_time", "robot_final_time", "phase_end_time", "wall_s", "sim_s"]
    files.append(write_csv(d / "runs.csv", extra, [[row[k] for k in extra] for row in rows]))

    traces = {n: results[(n, fig_rate)][1] for n in names}
    # Fig. 8: deadline profiles
    _time_series(traces, names, "deadline", "T_hat (s)", d / "fig8_deadlines.png",
                 title=lambda n: f"{n}: {exps[n].description}")
    # Fig. 9: 3-D paths
    fig = plt.figure(figsize=(3.6 * len(names), 3.6))
    for j, n in enumerate(names):
        tr = traces[n]
        a = fig.add_subplot(1, len(names), j + 1, projection="3d")
        a.plot(*tr["ref_x"].T, "r", lw=1.5, label="DMP")
        a.plot(*tr["tool"].T, "b", lw=0.8, label="UR5 tool0")
        a.plot(*tr["target"].T, "g:", lw=1, label="target")
        a.plot(*tr["target"][-1], "g*", ms=10)
        a.set_title(n, fontsize=9)
        a.tick_params(labelsize=6)
        if j == 0:
            a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(d / "fig9_paths.png", dpi=110)
    plt.close(fig)
    # Fig. 10: phase
    _time_series(traces, names, "s", "s (polynomial)", d / "fig10_phase.png", mark=lambda n: exps[n].desired)
    files += [d / "fig8_deadlines.png", d / "fig9_paths.png", d / "fig10_phase.png"]
    if html is not None:
        from ..robot import load_ur5
        from ..viz import replay_from_log

        files.append(replay_from_log(Path(html), load_ur5(), traces[names[0]]["log"]))

    paper_rows = [r for r in rows if r["experiment"] != "stress"]
    worst = max(abs(r["final_time"] - r["desired_time"]) for r in paper_rows) if paper_rows else float("nan")
    viol = sum(r["limit_violations"] for r in rows)
    claims = [
        dict(claim="E-1..E-4 final time within ±0.1 s of the desired", paper="±0.1 s",
             measured=f"worst {worst:.2f} s over {len(paper_rows)} runs", holds=bool(worst <= 0.1)),
        dict(claim="no joint limit exceeded by the plant (stress included)", paper="-",
             measured=f"{viol} violations", holds=viol == 0),
        dict(claim="robot and DMP paths overlap", paper="approximately overlap (Fig. 9)",
             measured=f"max tracking error {1000 * max(r['max_tracking_error_m'] for r in paper_rows):.1f} mm"
             if paper_rows else "-", holds=bool(paper_rows) and max(r["max_tracking_error_m"] for r in paper_rows) < 0.01),
    ]
    lines = ["| experiment | rate (Hz) | desired (s) | final (s) | robot final (s) | phase end (s) | max track err (mm) | "
             "max |tau|/limit | max |v|/limit | violations | QP fallbacks | tick median / p99 (µs) | sim / wall |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rf = r["robot_final_time"]
        lines.append(f"| {r['experiment']} | {r['control_rate_hz']:.0f} | {r['desired_time']:.1f} | {r['final_time']:.2f} | "
                     f"{'—' if rf is None else f'{rf:.2f}'} | {r['phase_end_time']:.2f} | {1000 * r['max_tracking_error_m']:.2f} | "
                     f"{r['max_torque_ratio']:.2f} | {r['max_velocity_ratio']:.2f} | {r['limit_violations']} | {r['qp_failures']} | "
                     f"{r['tick_median_us']:.0f} / {r['tick_p99_us']:.0f} | {r['sim_s'] / r['wall_s']:.0f}x |")
    md = "\n".join(["## experiments: Figs. 8-10 (simulated UR5)", "",
                    "Final time: first tick with `|g - x| < 0.01 |g - x0|` for the DMP (the paper's criterion); "
                    "robot final: the same for tool0 against the true target; phase end: first tick with s <= delta. "
                    "QP fallbacks: ticks not solved by the warm-started QP at the first attempt. The runs share "
                    "the 2 cores two at a time, so their tick columns are contended figures; `wbc-dmp bench tick` "
                    "measures the tick alone.", "",
                    *lines, "", "![Fig. 8](experiments/fig8_deadlines.png)", "",
                    "![Fig. 9](experiments/fig9_paths.png)", "", "![Fig. 10](experiments/fig10_phase.png)", ""])
    return StudyResult("experiments", md, files, claims)
