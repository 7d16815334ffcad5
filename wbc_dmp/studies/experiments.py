"""Figs. 8-10 and the summary table: experiments E-1..E-4 and the stress run in closed loop.

Every experiment runs at 60 Hz (the paper's rate), 125 Hz (UR CB3) and 500 Hz (UR e-Series)
control, 1 kHz physics, target sensed at 60 Hz, over the target seeds asked for (``--seeds A:B``;
default seed 0). Beside the default tracker front-end the printed pairing of (21) with (22)
(``FrontEndConfig.paper()``) runs on the same seeds at 125 Hz, and the tracker's faults run once
each. Runs go to two worker processes.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..sim.experiments import RATES_HZ, SUMMARY_HEADER, experiments, summary_row
from . import _experiments_figures as figs
from ._common import Progress, StudyResult, map_lazily, study_dir, worker_pool, write_csv
from .limits import MAX_SEEDS, SEED_LIMIT

FIG_RATE = 60.0
PAPER_RATE = 125.0
RUNS_HEADER = [
    "experiment",
    "control_rate_hz",
    "final_time",
    "robot_final_time",
    "phase_end_time",
    "wall_s",
    "sim_s",
    "seed",
    "frontend",
    "goal_jitter_mid_mm",
    "goal_jitter_last_mm",
]
FAULT_HEADER = [
    "case",
    "description",
    "reacquisitions",
    "tracker_lost",
    "target_unreachable",
    "max_ref_acc",
    "acc_before",
    "acc_after",
    "acc_bound",
    "goal_outside_workspace_mm",
    "final_goal_to_last_seen_mm",
    "settled_reversals_per_s",
    "max_tracking_error_m",
    "max_torque_ratio",
    "max_velocity_ratio",
    "limit_violations",
    "qp_failures",
]


def parse_seeds(text: str) -> range:
    """``"A:B"`` -> seeds A..B-1, ``"A"`` -> just A, with ``0 <= A < B <= SEED_LIMIT`` and at most
    ``MAX_SEEDS`` seeds; a clear ValueError otherwise (nothing is allocated: a ``range``)."""
    try:
        parts = [int(p) for p in str(text).split(":")]
    except ValueError:
        raise ValueError(f"seeds must be A:B or A with integers, got {text!r}") from None
    if len(parts) == 1:
        parts.append(parts[0] + 1)
    if len(parts) != 2 or parts[0] < 0 or parts[1] <= parts[0] or parts[1] > SEED_LIMIT:
        raise ValueError(f"seeds must be A:B with 0 <= A < B <= {SEED_LIMIT}, got {text!r}")
    if parts[1] - parts[0] > MAX_SEEDS:
        raise ValueError(
            f"seeds {text!r} are {parts[1] - parts[0]} seeds, at most {MAX_SEEDS} (20 take ~5 min on 2 cores)"
        )
    return range(parts[0], parts[1])


def _frontend(label):
    from ..tracking import FrontEndConfig

    return FrontEndConfig.paper() if label == "paper" else FrontEndConfig()


def _job(args):
    name, rate, seed, label, keep, keep_log = args
    from ..robot import load_ur5
    from ..sim.experiments import goal_jitter_mm, run_experiment

    # the stress row shows the limit handling of a cut the arm cannot make: the strict deadline policy
    # (the feasible policy's stress run is in the feasibility study); E-1..E-4 are the same under both
    log = run_experiment(
        name, rate, seed, frontend=_frontend(label), **({"deadline_policy": "strict"} if name == "stress" else {})
    )
    row = summary_row(name, log, load_ur5(), seed)
    desired = experiments()[name].desired
    row.update(
        robot_final_time=log.robot_final_time(),
        wall_s=log.wall_s,
        sim_s=float(log.t[-1]),
        frontend=label,
        goal_jitter_mid_mm=goal_jitter_mm(log, 5.0, desired - 1.0),
        goal_jitter_last_mm=goal_jitter_mm(log, desired - 1.0, desired),
    )
    if not keep:
        return row, None
    k = slice(None, None, max(1, int(round(rate / 30))))
    trace = {
        f: getattr(log, f)[k].copy()
        for f in ("t", "ref_x", "tool", "target", "s", "deadline", "tau", "v", "goal_used", "orientation_error_deg")
    }
    if keep_log:
        trace["log"] = log
    return row, trace


def _fault_job(case):
    from ..robot import load_ur5
    from ..sim.experiments import fault_cases, make_loop, velocity_reversals_per_s

    robot = load_ur5()
    kw, deadline, t_end, desc = fault_cases()[case]
    loop = make_loop(PAPER_RATE, 0, robot=robot, **kw)
    log = loop.run(deadline, t_end)
    row = summary_row("E-3", log, robot, 0)
    ev = log.frontend
    shell = loop.frontend.workspace
    outside = max(math.dist(shell.project(list(g))[0], g) for g in log.goal_used)
    last_seen = float("nan")
    if ev.log and ev.log[-1][1] == "lost":  # still lost at the end: where did the DMP stop?
        k = int(np.searchsorted(log.t, ev.log[-1][0]))
        last_seen = 1000 * float(np.linalg.norm(log.ref_x[-1] - log.goal_meas[k]))
    # the reference's acceleration before the first fault event (the DMP's own motion) and after it
    t_ev = min([t for t, _ in ev.log] or [t_end])
    acc = np.linalg.norm(log.ref_xdd, axis=1)
    before = float(np.max(acc[log.t < t_ev])) if np.any(log.t < t_ev) else 0.0
    after = float(np.max(acc[log.t >= t_ev])) if np.any(log.t >= t_ev) else 0.0
    rev = velocity_reversals_per_s(log, t_end - 3.0, t_end, robot) if case == "unreachable" else float("nan")
    return dict(
        case=case,
        description=desc,
        reacquisitions=ev.reacquisitions,
        tracker_lost=math.nan if ev.tracker_lost is None else ev.tracker_lost,
        target_unreachable=math.nan if ev.target_unreachable is None else ev.target_unreachable,
        max_ref_acc=float(np.max(acc)),
        acc_before=before,
        acc_after=after,
        acc_bound=loop.frontend.acceleration_bound,
        goal_outside_workspace_mm=1000 * outside,
        final_goal_to_last_seen_mm=last_seen,
        settled_reversals_per_s=rev,
        **{
            k: row[k]
            for k in (
                "max_tracking_error_m",
                "max_torque_ratio",
                "max_velocity_ratio",
                "limit_violations",
                "qp_failures",
            )
        },
    )


def _pose_job(args):
    """E-3 with a full-pose demonstration (the shipped 60 deg turn, or another file): summary row
    and the orientation traces of the figure."""
    label, demo = args
    from ..robot import load_ur5
    from ..sim.experiments import experiment_dmp, run_experiment

    log = run_experiment("E-3", PAPER_RATE, 0, demo=demo)
    row = summary_row("E-3", log, load_ur5(), 0, experiment_dmp(str(demo)))
    g = log.goal_orientation

    def to_goal(Q):
        return np.degrees(2.0 * np.arccos(np.clip(np.abs(Q @ g), 0.0, 1.0)))

    k = slice(None, None, 4)
    trace = dict(
        t=log.t[k],
        ref_to_goal=to_goal(log.ref_q)[k],
        tool_to_goal=to_goal(log.tool_q)[k],
        ref_w=log.ref_w[k],
        tool_w=log.tool_w[k],
        track=log.orientation_tracking_error_deg[k],
        turn=float(to_goal(log.q0_tool[None])[0]),
    )
    row.update(label=label)
    return row, trace


def _rest_demo_job(name):
    """The finding on a demonstration that ends at rest (still goal, DMP alone, seed 0)."""
    from ..dmp import Dmp
    from ..sim.experiments import dmp_replay, experiment_dmp, rest_demo

    base = experiment_dmp()
    t, Y = rest_demo()
    rest = Dmp.fit(t, Y, config=base.config)
    out = {}
    for label, dmp in (("full speed (shipped)", base), ("at rest (minimum jerk)", rest)):
        f, i = dmp_replay(name, 0, PAPER_RATE, still=True, dmp=dmp)
        out[label] = (f, i)
    return name, out


def _spread(values):
    """(median, worst by magnitude) of the values; NaN (a run that never got there) is the worst."""
    a = np.asarray([math.nan if v is None else v for v in values], float)
    if a.size == 0 or not np.all(np.isfinite(a)):
        return (float(np.median(a[np.isfinite(a)])) if np.any(np.isfinite(a)) else math.nan), math.nan
    return float(np.median(a)), float(a[np.argmax(np.abs(a))])


def _fmt(x, nd=2, signed=True):
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:+.{nd}f}" if signed else f"{x:.{nd}f}"


def run(
    out: Path, quick: bool = False, progress: bool = True, html: Path | None = None, rates=None, names=None, seeds=None
) -> StudyResult:
    d = study_dir(out, "experiments")
    exps = experiments()
    names = list(names or (["E-3", "stress"] if quick else exps))
    rates = tuple(rates or ((125.0,) if quick else RATES_HZ))
    seeds = seeds if seeds is not None else range(1)
    if not 1 <= len(seeds) <= MAX_SEEDS:
        raise ValueError(f"seeds must hold 1 to {MAX_SEEDS} seeds, got {len(seeds)}")
    fig_rate = FIG_RATE if FIG_RATE in rates else rates[0]
    s0 = seeds[0]
    paper_names = [n for n in names if n != "stress"]

    def jobs():  # drawn lazily, a few at a time (the seed range may be long)
        for n in names:
            for r in rates:
                for sd in seeds:
                    keep = r == fig_rate and sd == s0
                    yield (n, r, sd, "default", keep, html is not None and keep and n == names[0])
        if not quick:
            yield from ((n, PAPER_RATE, sd, "paper", False, False) for n in paper_names for sd in seeds)

    n_jobs = len(names) * len(rates) * len(seeds) + (0 if quick else len(paper_names) * len(seeds))
    faults = [] if quick else ["jump-1m", "reappear", "lost", "unreachable"]
    rest_names = [] if quick else paper_names
    bar = Progress(n_jobs + len(faults) + len(rest_names), "experiments", progress)
    results, fault_rows, rest = {}, [], {}
    with worker_pool(1 if quick else min(2, os.cpu_count() or 1)) as pool:
        for job, res in map_lazily(pool, _job, jobs()):
            results[job[:4]] = res
            bar.update()
        for _, res in map_lazily(pool, _fault_job, faults):
            fault_rows.append(res)
            bar.update()
        for name, (_, res) in map_lazily(pool, _rest_demo_job, rest_names):
            rest[name] = res
            bar.update()
    rows = [results[(n, r, sd, "default")][0] for n in names for r in rates for sd in seeds]
    paper_rows = [results[(n, PAPER_RATE, sd, "paper")][0] for n in paper_names for sd in seeds] if not quick else []
    files = [write_csv(d / "summary.csv", SUMMARY_HEADER, [[row[k] for k in SUMMARY_HEADER] for row in rows])]
    if paper_rows:
        files.append(
            write_csv(
                d / "summary_paper_pairing.csv",
                SUMMARY_HEADER,
                [[row[k] for k in SUMMARY_HEADER] for row in paper_rows],
            )
        )
    files.append(write_csv(d / "runs.csv", RUNS_HEADER, [[row[k] for k in RUNS_HEADER] for row in rows + paper_rows]))
    if fault_rows:
        files.append(write_csv(d / "faults.csv", FAULT_HEADER, [[r[k] for k in FAULT_HEADER] for r in fault_rows]))

    # the full pose: E-3 with the shipped full-pose demonstration (60 deg turn) and a 110 deg turn
    from ..sim.demos import REACH_POSE_CSV, reach_pose_demo, save_demo

    pose_jobs = [("60 deg turn (shipped)", REACH_POSE_CSV)]
    if not quick:
        t110, Y110, Q110 = reach_pose_demo(turn_deg=110.0, axis=(0.4, -0.3, 1.0))
        pose_jobs.append(("110 deg turn", save_demo(d / "demo_turn110.csv", t110, Y110, Q110)))
    pose = {label: _pose_job((label, demo)) for label, demo in pose_jobs}
    pose_rows = [row for row, _ in pose.values()]
    files.append(
        write_csv(
            d / "summary_full_pose.csv",
            ["demonstration", *SUMMARY_HEADER],
            [[row["label"], *[row[k] for k in SUMMARY_HEADER]] for row in pose_rows],
        )
    )
    figs.pose_figure(pose, d / "orientation.png")
    traces = {n: results[(n, fig_rate, s0, "default")][1] for n in names}
    figs.deadlines_figure(traces, names, exps, d / "fig8_deadlines.png")
    figs.paths_figure(traces, names, d / "fig9_paths.png")
    figs.phase_figure(traces, names, exps, d / "fig10_phase.png")
    figs.goal_near_deadline_figure(traces, names, exps, d / "goal_near_deadline.png")
    files += [d / f for f in ("orientation.png", "fig8_deadlines.png", "fig9_paths.png", "fig10_phase.png")]
    files.append(d / "goal_near_deadline.png")
    if html is not None:
        from ..robot import load_ur5
        from ..viz import replay_from_log

        title = f"wbc-dmp replay: {names[0]} at {fig_rate:g} Hz, target seed {s0}"
        files.append(replay_from_log(Path(html), load_ur5(), traces[names[0]]["log"], title=title))
    return StudyResult(
        "experiments",
        _report(rows, paper_rows, fault_rows, rest, names, rates, seeds, pose_rows),
        files,
        _claims(rows, paper_rows, fault_rows, pose_rows),
    )


def _paper(rows):
    return [r for r in rows if r["experiment"] != "stress"]


def _claims(rows, paper_rows, fault_rows, pose_rows=()):
    pr = _paper(rows)
    claims = []

    def worst(values, limit, unit="s", nd=3):
        """(text, holds): the largest |value|; a run that never got there (NaN) fails the claim."""
        a = np.abs(np.asarray(values, float))
        bad = int(np.count_nonzero(~np.isfinite(a)))
        w = float(np.max(a[np.isfinite(a)])) if bad < a.size else math.nan
        text = f"worst {w:.{nd}f} {unit} over {a.size} runs" + (f", {bad} never reached" if bad else "")
        return text, bool(bad == 0 and w <= limit)

    for r in pose_rows:
        claims.append(
            dict(
                claim=f"full pose, E-3, {r['label']}: tool within 1 deg of the goal orientation at the "
                "final time, within 0.5 deg of the DMP's orientation reference throughout",
                paper="-",
                measured=f"{r['final_orientation_error_deg']:.3f} deg at the final time, "
                f"{r['max_orientation_tracking_error_deg']:.3f} deg max tracking",
                holds=bool(r["final_orientation_error_deg"] <= 1.0 and r["max_orientation_tracking_error_deg"] <= 0.5),
            )
        )
    if pr:
        n_arr = worst([r["arrival_error"] for r in pr], 0.1)
        n_ph = worst([r["phase_end_time"] - r["desired_time"] for r in pr], 0.02)
        n_fin = worst([r["final_time"] - r["desired_time"] for r in pr], 0.1)
        n_ori = worst([r["max_orientation_error_deg"] for r in pr], 1.0, "deg")
        claims += [
            dict(
                claim="E-1..E-4: |final - ideal final| <= 0.1 s (arrival_error, tolerance 0.1 s)",
                paper="±0.1 s",
                measured=n_arr[0],
                holds=n_arr[1],
            ),
            dict(
                claim="E-1..E-4: |phase end - desired| <= 0.02 s",
                paper="±0.1 s (Fig. 10)",
                measured=n_ph[0],
                holds=n_ph[1],
            ),
            dict(
                claim="E-1..E-4: |final - desired| <= 0.1 s (mu ball on the DMP, vs the desired time)",
                paper="±0.1 s",
                measured=n_fin[0],
                holds=n_fin[1],
            ),
            dict(claim="E-1..E-4: tool orientation drift <= 1 deg", paper="-", measured=n_ori[0], holds=n_ori[1]),
        ]
    if paper_rows:
        n_arr = worst([r["arrival_error"] for r in paper_rows], 0.1)
        claims.append(
            dict(
                claim="printed pairing of (21)/(22): |arrival_error| <= 0.1 s",
                paper="±0.1 s",
                measured=n_arr[0],
                holds=n_arr[1],
            )
        )
    st = [r for r in rows if r["experiment"] == "stress"]
    if st:
        ori = max(r["max_orientation_error_deg"] for r in st)
        claims.append(
            dict(
                claim="stress run: tool orientation drift <= 2 deg",
                paper="-",
                measured=f"max {ori:.3f} deg",
                holds=bool(ori <= 2.0),
            )
        )
    viol = sum(r["limit_violations"] for r in rows + paper_rows) + sum(r["limit_violations"] for r in fault_rows)
    claims.append(
        dict(
            claim="no joint limit exceeded by the plant (stress and fault runs included)",
            paper="-",
            measured=f"{viol} violations",
            holds=viol == 0,
            tolerance="0 position / velocity violations and 0 non-finite commands over every run",
        )
    )
    if pr:
        te = max(r["max_tracking_error_m"] for r in pr)
        claims.append(
            dict(
                claim="robot and DMP paths overlap",
                paper="approximately overlap (Fig. 9)",
                measured=f"max tracking error {1000 * te:.2f} mm",
                holds=bool(te < 0.01),
                tolerance="max tracking error < 10 mm on every run",
            )
        )
    for f in fault_rows:
        inside = f["goal_outside_workspace_mm"] < 1e-6
        if f["case"] == "unreachable":  # projected from t = 0: the goal never moves, the arm must settle
            ok = inside and f["settled_reversals_per_s"] <= 1.0
            measured = (
                f"goal outside {f['goal_outside_workspace_mm']:.1e} mm, "
                f"{f['settled_reversals_per_s']:.1f} reversals/s settled"
            )
            what = "goal projected into the workspace, arm at rest without chatter (<= 1 reversal/s)"
            tol = "goal < 1e-6 mm outside the workspace and <= 1 joint-velocity reversal/s once settled"
        else:
            ok = inside and f["acc_after"] <= f["acc_before"] + f["acc_bound"]
            measured = (
                f"|xdd_ref| {f['acc_before']:.2f} m/s² before, {f['acc_after']:.2f} after "
                f"(bound: before + {f['acc_bound']:.2f}); goal outside {f['goal_outside_workspace_mm']:.1e} mm"
            )
            what = "goal inside the workspace, |xdd_ref| after the fault within the DMP's own + 1.27 a_max + push_accel"
            tol = "goal < 1e-6 mm outside the workspace and max |xdd_ref| after <= before + 1.27 a_max + push_accel"
        claims.append(
            dict(claim=f"fault '{f['case']}': {what}", paper="-", measured=measured, holds=bool(ok), tolerance=tol)
        )
    return claims


def _report(rows, paper_rows, fault_rows, rest, names, rates, seeds, pose_rows=()) -> str:
    seed_txt = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}..{seeds[-1]} ({len(seeds)})"
    lines = [
        "## experiments: Figs. 8-10 (simulated UR5)",
        "",
        f"E-1..E-4 and the stress run at {', '.join(f'{r:.0f}' for r in rates)} Hz, {seed_txt}; each cell is the "
        "median over seeds / the worst (largest magnitude). Three final times, all from the DMP's reference:",
        "",
        "- **phase end**: first tick with s <= delta (what Fig. 10 plots);",
        "- **final**: first tick with `|g - x| < mu |g - x0|`, g the goal the DMP uses (the paper's criterion);",
        "- **ideal final**: the same criterion for the *ideal DMP profile* (the dashed lines of Figs. 3-4: the same "
        "DMP from the same start with the final deadline and the target's true position at the deadline known at "
        "t = 0); **arrival error** = final - ideal final.",
        "",
        "Which of the three the paper's ±0.1 s refers to: most plausibly the phase end. Section IV-B reports it "
        "beside Fig. 10, which plots the canonical system; and a human demonstration ends at rest, with which the "
        "mu-ball time of a polynomial DMP moves by seconds with the deadline history (table below), so a ±0.1 s "
        "figure could not have been that criterion. The arrival error is the fair test of the moving-goal "
        "pipeline: it removes the lag the shipped demonstration has by itself (it arrives at full speed, and a "
        "forcing term ∝ s cannot hold a final velocity: +0.10..+0.14 s for the ideal profile too).",
        "",
        "| experiment | rate (Hz) | desired (s) | final - desired (s) | ideal - desired (s) | arrival error (s) | "
        "phase end - desired (s) | max track err (mm) | max orient. err (deg) | final orient. err (deg) | "
        "max orient. tracking err (deg) | max |tau|/limit | max |v|/limit | "
        "violations | QP fallbacks | tick median / p99 (µs) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in names:
        for r in rates:
            rr = [x for x in rows if x["experiment"] == n and x["control_rate_hz"] == r]
            if not rr:
                continue
            des = rr[0]["desired_time"]

            def sp(key, sub=0.0, rr=rr):
                med, worst = _spread([x[key] - sub for x in rr])
                return f"{_fmt(med, 3)} / {_fmt(worst, 3)}"

            lines.append(
                f"| {n} | {r:.0f} | {des:.1f} | {sp('final_time', des)} | {sp('ideal_final_time', des)} | "
                f"{sp('arrival_error')} | {sp('phase_end_time', des)} | "
                f"{1000 * max(x['max_tracking_error_m'] for x in rr):.2f} | "
                f"{max(x['max_orientation_error_deg'] for x in rr):.3f} | "
                f"{max(x['final_orientation_error_deg'] for x in rr):.3f} | "
                f"{max(x['max_orientation_tracking_error_deg'] for x in rr):.3f} | {max(x['max_torque_ratio'] for x in rr):.2f} | "
                f"{max(x['max_velocity_ratio'] for x in rr):.2f} | {sum(x['limit_violations'] for x in rr)} | "
                f"{sum(x['qp_failures'] for x in rr)} | {np.median([x['tick_median_us'] for x in rr]):.0f} / "
                f"{np.median([x['tick_p99_us'] for x in rr]):.0f} |"
            )
    lines += [
        "",
        "Tick columns: the runs share the 2 cores two at a time, so they are contended figures; "
        "`wbc-dmp bench tick` measures the tick alone.",
        "",
    ]
    if paper_rows:
        from ..tracking import FrontEndConfig, TrackerFrontEnd

        fe_new = TrackerFrontEnd(3, FrontEndConfig())
        lines += [
            "### The goal pipeline: the printed pairing beside the new default (125 Hz, same seeds)",
            "",
            "Printed pairing: 1 Hz low-pass velocity (the first implementation), (22) as printed, (21) fed the "
            "target's velocity. Default: constant-acceleration Kalman filter (velocity noise gain "
            f"{1000 * fe_new.velocity_noise_std():.2f} mm/s rms at 60 Hz for 0.25 mm of sensor noise), (22) with "
            "the gain smoothed over the last 2 s, (21) fed the derivative of the goal actually used, the goal "
            "governor, the reachable workspace. Jitter: rms of the goal used minus its 0.25 s centred moving "
            "average, mid-run ([5 s, T - 1 s]) and in the last second.",
            "",
            "| experiment | pipeline | final - desired (s) | arrival error (s) | goal jitter mid-run (mm rms) | "
            "goal jitter last second (mm rms) |",
            "|---|---|---|---|---|---|",
        ]
        for n in [x for x in names if x != "stress"]:
            for label, src in (
                ("printed pairing", [x for x in paper_rows if x["experiment"] == n]),
                ("default", [x for x in rows if x["experiment"] == n and x["control_rate_hz"] == PAPER_RATE]),
            ):
                if not src:
                    continue
                des = src[0]["desired_time"]
                f_med, f_w = _spread([x["final_time"] - des for x in src])
                a_med, a_w = _spread([x["arrival_error"] for x in src])
                jm = np.median([x["goal_jitter_mid_mm"] for x in src])
                jl = np.median([x["goal_jitter_last_mm"] for x in src])
                lines.append(
                    f"| {n} | {label} | {_fmt(f_med, 3)} / {_fmt(f_w, 3)} | {_fmt(a_med, 3)} / {_fmt(a_w, 3)} | "
                    f"{jm:.2f} | {jl:.2f} |"
                )
        lines.append("")
    if rest:
        lines += [
            "### A demonstration that ends at rest (DMP alone, target held still at its position at T, seed 0)",
            "",
            "The shipped path traversed with minimum-jerk progress. With the polynomial law the phase still "
            "ends at T, but the position enters the mu ball at the phase where the demonstration did, and after a "
            "deadline change that phase comes at a different time:",
            "",
            "| experiment | demonstration | final (s) | ideal final (s) | arrival error (s) |",
            "|---|---|---|---|---|",
        ]
        for n, res in rest.items():
            for label, (f, i) in res.items():
                lines.append(f"| {n} | {label} | {_fmt(f, 2, False)} | {_fmt(i, 2, False)} | {_fmt(f - i, 2)} |")
        lines.append("")
    if fault_rows:
        lines += [
            "### The tracker's faults in closed loop (E-3 profile, 125 Hz, seed 0)",
            "",
            "| case | what happens | re-acquired | lost at (s) | unreachable at (s) | |xdd_ref| before / after "
            "the fault (m/s²) | goal part bound (m/s²) | goal outside workspace (mm) | DMP end to last seen (mm) | "
            "reversals/s settled | max track err (mm) | max |tau|/limit | max |v|/limit | violations |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for f in fault_rows:
            lines.append(
                f"| {f['case']} | {f['description']} | {f['reacquisitions']} | {_fmt(f['tracker_lost'], 2, False)} | "
                f"{_fmt(f['target_unreachable'], 2, False)} | {f['acc_before']:.2f} / {f['acc_after']:.2f} | "
                f"{f['acc_bound']:.2f} | "
                f"{f['goal_outside_workspace_mm']:.1e} | {_fmt(f['final_goal_to_last_seen_mm'], 2, False)} | "
                f"{_fmt(f['settled_reversals_per_s'], 1, False)} | {1000 * f['max_tracking_error_m']:.2f} | "
                f"{f['max_torque_ratio']:.2f} | {f['max_velocity_ratio']:.2f} | {f['limit_violations']} |"
            )
        lines += [
            "",
            "The bound on the goal's part of the reference acceleration is 1.27 `goal_accel_max` + "
            "`push_accel` (see `wbc_dmp.tracking`); the rest of |xdd_ref| is the DMP's own motion (at most 0.25 m/s² in "
            "E-3 without faults; 2.2 m/s² at t = 0 in the 6 s unreachable run). Reversals: joint-velocity sign "
            "changes beyond 1 % of the speed limit per second over the last 3 s.",
            "",
        ]
    if pose_rows:
        lines += [
            "### The full pose (E-3, 125 Hz, seed 0): a quaternion DMP on the same clock, tracked by the "
            "orientation PID",
            "",
            "The demonstration's orientation is placed at the tool's start pose (its rotation carried over in "
            "world axes); the goal orientation is its final one. Final: tool vs goal orientation at the DMP's "
            "final time; tracking: tool vs the DMP's orientation reference, max over the run.",
            "",
            "| demonstration | final - desired (s) | arrival error (s) | final orient. err (deg) | "
            "max orient. tracking err (deg) | max track err (mm) | violations | QP fallbacks |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in pose_rows:
            lines.append(
                f"| {r['label']} | {_fmt(r['final_time'] - r['desired_time'], 3)} | "
                f"{_fmt(r['arrival_error'], 3)} | {r['final_orientation_error_deg']:.3f} | "
                f"{r['max_orientation_tracking_error_deg']:.3f} | {1000 * r['max_tracking_error_m']:.2f} | "
                f"{r['limit_violations']} | {r['qp_failures']} |"
            )
        lines += ["", "![Orientation over time](experiments/orientation.png)", ""]
    lines += [
        "![Fig. 8](experiments/fig8_deadlines.png)",
        "",
        "![Fig. 9](experiments/fig9_paths.png)",
        "",
        "![Fig. 10](experiments/fig10_phase.png)",
        "",
        "![The goal near the deadline](experiments/goal_near_deadline.png)",
        "",
    ]
    return "\n".join(lines)
