"""Deadline feasibility: requested against achieved arrival, for E-3 and the stress run, both policies.

At the experiment's change time (15 s for both) the deadline steps to a requested value swept from well
below to above the earliest feasible one (:mod:`wbc_dmp.sim.feasibility`); each run is done under the
``"strict"`` and the ``"feasible"`` policy, at 125 Hz, with TOPP-RA computed at each check. The earliest
feasible deadline of the sweep's grid is found first by one probe run that requests "now".
Times in the CSV are seconds since the start, like the deadlines.

Beside the sweep, the stress run itself (40 -> 3 s at 15 s) at every control rate (:data:`RATES`), under
both policies, and under the feasible policy with the feedforward the loop had before
(``feedforward="sampled"``, :mod:`wbc_dmp.sim.runner`): ``feasibility_rates.csv`` (:data:`RATE_HEADER`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._common import Progress, StudyResult, study_dir, write_csv

HEADER = [
    "case",
    "policy",
    "change_time",
    "requested_deadline",
    "earliest_uniform",
    "earliest_topp",
    "flagged",
    "flag_time",
    "final_time",
    "robot_final_time",
    "max_tracking_error_m",
    "limit_violations",
]
RATE_HZ = 125.0
#: requested remaining time after the change, as multiples of the earliest feasible one
FACTORS = (0.1, 0.5, 0.8, 1.0, 1.25, 2.0, 5.0)
FACTORS_QUICK = (0.1, 1.0, 2.0)
CASES = {"E-3": (25.0, 15.0), "stress": (40.0, 15.0)}  # case -> (deadline before, change time)
#: control rates of the stress-run table (the quick study: the paper's 60 Hz only)
RATES = (60.0, 125.0, 500.0)
RATES_QUICK = (60.0,)
#: (policy, feedforward) of each row of the stress-run table
RATE_RUNS = (("strict", "tick"), ("feasible", "tick"), ("feasible", "sampled"))
RATE_HEADER = [
    "rate_hz",
    "policy",
    "feedforward",
    "earliest_uniform",
    "predicted_arrival",
    "final_time",
    "robot_final_time",
    "arrival_minus_earliest",
    "max_tracking_error_m",
    "limit_violations",
]
#: the issue's acceptance point for the feasible policy on the stress run
MAX_ERROR_M = 0.010
MAX_LATE_S = 0.1


def _run(case: str, policy: str, requested: float, rate_hz: float = RATE_HZ, feedforward: str = "tick"):
    from ..robot import load_ur5
    from ..sim.experiments import run_experiment
    from ..sim.feasibility import SupervisorConfig
    from ..sim.scenarios import step

    before, t_c = CASES[case]
    log = run_experiment(
        case,
        rate_hz,
        deadline_policy=policy,
        deadline=step(before, requested, t_c),
        supervisor_config=SupervisorConfig(topp=True),
        feedforward=feedforward,
    )
    robot = load_ur5()
    rec = log.plant_record
    viol = int(sum(rec["position_violations"]) + sum(rec["velocity_violations"]) + rec["nonfinite_commands"])
    at = [c for c in log.feasibility if abs(c.t - t_c) < 0.05]
    c = at[0] if at else None
    nan = math.nan
    row = dict(
        case=case,
        policy=policy,
        change_time=t_c,
        requested_deadline=requested,
        earliest_uniform=c.earliest_uniform if c else nan,
        earliest_topp=c.earliest_topp if c else nan,
        flagged=bool(c is not None and not c.feasible),
        flag_time=float(log.flag_time),
        final_time=nan if log.dmp_final_time is None else float(log.dmp_final_time),
        robot_final_time=nan if (rft := log.robot_final_time()) is None else float(rft),
        max_tracking_error_m=float(np.nanmax(log.tracking_error())),
        limit_violations=viol,
        check_ms=c.wall_ms if c else nan,
        topp_ms=c.topp_ms if c else nan,
        max_torque_ratio=float(np.max(np.abs(log.tau) / np.asarray(robot.hard_limits.tau_max))),
        max_velocity_ratio=float(np.max(np.abs(log.v) / np.asarray(robot.hard_limits.v_max))),
        predicted_arrival=c.predicted_arrival if c else nan,
    )
    return row


def rate_rows(quick: bool = False, progress: bool = False) -> list[dict]:
    """Rows of ``feasibility_rates.csv``: the stress run at each rate of :data:`RATES` (quick:
    :data:`RATES_QUICK`), each (policy, feedforward) of :data:`RATE_RUNS`."""
    from ..sim.experiments import experiments

    rates = RATES_QUICK if quick else RATES
    requested = experiments()["stress"].deadline(CASES["stress"][1])
    bar = Progress(len(rates) * len(RATE_RUNS), "feasibility rates", progress)
    rows = []
    for rate in rates:
        for policy, ff in RATE_RUNS:
            r = _run("stress", policy, requested, rate, ff)
            r.update(
                rate_hz=rate,
                feedforward=ff,
                arrival_minus_earliest=r["robot_final_time"] - r["earliest_uniform"],
            )
            rows.append(r)
            bar.update()
    return rows


def sweep(quick: bool = False, progress: bool = False, cases=None) -> list[dict]:
    """Rows of ``feasibility.csv`` (plus ``check_ms``, ``topp_ms`` and the limit ratios)."""
    cases = list(cases or CASES)
    factors = FACTORS_QUICK if quick else FACTORS
    bar = Progress(len(cases) * (1 + 2 * len(factors)), "feasibility", progress)
    rows = []
    for case in cases:
        _, t_c = CASES[case]
        probe = _run(case, "strict", t_c + 0.01)  # "now": always infeasible, gives the earliest deadline
        bar.update()
        E = probe["earliest_uniform"]
        for f in factors:
            req = round(t_c + f * (E - t_c), 3)
            for policy in ("strict", "feasible"):
                rows.append(_run(case, policy, req))
                bar.update()
    return rows


def _fmt(x, nd=2):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def run(out: Path, quick: bool = False, progress: bool = True, cases=None) -> StudyResult:
    """The study: ``DIR/feasibility/feasibility.csv``, ``feasibility.png`` and the REPORT.md section;
    ``cases``: a subset of :data:`CASES` (default both)."""
    import matplotlib.pyplot as plt

    d = study_dir(out, "feasibility")
    rows = sweep(quick, progress, cases)
    files = [write_csv(d / "feasibility.csv", HEADER, [[r[k] for k in HEADER] for r in rows])]
    by_rate = rate_rows(quick, progress) if cases is None or "stress" in cases else []
    if by_rate:
        files.append(
            write_csv(d / "feasibility_rates.csv", RATE_HEADER, [[r[k] for k in RATE_HEADER] for r in by_rate])
        )

    shown = [c for c in CASES if any(r["case"] == c for r in rows)]
    fig, axes = plt.subplots(1, len(shown), figsize=(5.2 * len(shown), 4.0), squeeze=False)
    for ax, case in zip(axes[0], shown, strict=False):
        rr = [r for r in rows if r["case"] == case]
        if not rr:
            continue
        t_c = rr[0]["change_time"]
        at = [r for r in rr if r["flagged"]] or rr  # the bounds of the checks that flagged the cut
        eu = float(np.nanmedian([r["earliest_uniform"] for r in at]))
        et = float(np.nanmedian([r["earliest_topp"] for r in at]))
        req = np.array(sorted({r["requested_deadline"] for r in rr}))
        ax.plot(req - t_c, req - t_c, "k:", lw=0.8, label="achieved = requested")
        ax.axhline(eu - t_c, color="tab:green", ls="--", lw=1, label=f"earliest_uniform {eu:.2f} s")
        if math.isfinite(et):
            ax.axhline(et - t_c, color="tab:purple", ls="--", lw=1, label=f"earliest_topp {et:.2f} s")
        for policy, col in (("strict", "tab:red"), ("feasible", "tab:blue")):
            pr = sorted((r for r in rr if r["policy"] == policy), key=lambda r: r["requested_deadline"])
            x = np.array([r["requested_deadline"] for r in pr]) - t_c
            ax.plot(
                x,
                np.array([r["final_time"] for r in pr]) - t_c,
                "o-",
                color=col,
                ms=3,
                lw=1,
                label=f"{policy}: DMP final time",
            )
            ax.plot(
                x,
                np.array([r["robot_final_time"] for r in pr]) - t_c,
                "s--",
                color=col,
                ms=3,
                lw=0.8,
                mfc="none",
                label=f"{policy}: tool final time",
            )
        ax.set_xscale("log")
        ax.set_xlabel(f"requested deadline − change time {t_c:g} s (s)")
        ax.set_ylabel("arrival − change time (s)")
        ax.set_title(f"{case}: deadline cut at {t_c:g} s ({RATE_HZ:.0f} Hz)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(d / "feasibility.png", dpi=120)
    plt.close(fig)
    files.append(d / "feasibility.png")

    lines = [
        "| case | policy | requested | earliest uniform / TOPP-RA | flagged at | DMP final | tool final | "
        "max tracking error (mm) | torque / speed ratio | violations |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['policy']} | {_fmt(r['requested_deadline'])} | {_fmt(r['earliest_uniform'])} / "
            f"{_fmt(r['earliest_topp'])} | {_fmt(r['flag_time'])} | {_fmt(r['final_time'])} | "
            f"{_fmt(r['robot_final_time'])} | {1000 * r['max_tracking_error_m']:.1f} | "
            f"{r['max_torque_ratio']:.2f} / {r['max_velocity_ratio']:.2f} | {r['limit_violations']} |"
        )
    checks = [r["check_ms"] for r in rows if math.isfinite(r["check_ms"])]
    topps = [r["topp_ms"] for r in rows if math.isfinite(r["topp_ms"])]
    topp_ok = [r for r in rows if math.isfinite(r["earliest_topp"]) and math.isfinite(r["earliest_uniform"])]
    order = all(r["earliest_topp"] <= r["earliest_uniform"] + 1e-6 for r in topp_ok)
    flagged_in_time = all(
        abs(r["flag_time"] - r["change_time"]) <= 0.05
        for r in rows
        if r["requested_deadline"] < r["earliest_uniform"] - 1e-6
    )
    feas = [r for r in rows if r["policy"] == "feasible" and r["flagged"]]
    ok_rows = [r for r in by_rate if r["policy"] == "feasible" and r["feedforward"] == "tick"]
    rate_claims = [
        dict(
            claim=f"feasible policy, stress run at {r['rate_hz']:g} Hz: tool within {1000 * MAX_ERROR_M:g} mm of "
            f"the DMP's path, at the goal within {MAX_LATE_S:g} s of earliest_uniform",
            paper="-",
            measured=f"{1000 * r['max_tracking_error_m']:.1f} mm, {r['arrival_minus_earliest']:+.3f} s",
            holds=bool(
                r["max_tracking_error_m"] <= MAX_ERROR_M
                and abs(r["arrival_minus_earliest"]) <= MAX_LATE_S
                and r["limit_violations"] == 0
            ),
        )
        for r in ok_rows
    ]
    claims = [
        dict(
            claim="earliest_topp <= earliest_uniform at every check",
            paper="-",
            measured=f"{len(topp_ok)} checks with both bounds",
            holds=order,
        ),
        dict(
            claim="an infeasible deadline is flagged within 50 ms of the change",
            paper="-",
            measured="at the change tick" if flagged_in_time else "late",
            holds=flagged_in_time,
        ),
        dict(
            claim="no joint limit exceeded, either policy",
            paper="-",
            measured=f"{sum(r['limit_violations'] for r in rows)} violations",
            holds=sum(r["limit_violations"] for r in rows) == 0,
        ),
        *rate_claims,
    ]
    md = [
        "## feasibility: can the arm make the new deadline?",
        "",
        f"At t = 15 s the deadline of E-3 (from 25 s) and of the stress run (from 40 s) steps to a requested value "
        f"swept around the earliest feasible one; {RATE_HZ:.0f} Hz, seed 0, each run under both policies "
        "(`strict`: the DMP tries anyway; `feasible`: it adopts max(requested, earliest_uniform)). "
        "earliest_uniform: the DMP's remaining path (IK with the orientation held) uniformly stretched until "
        "every margined joint velocity (with the viability bound) and torque limit holds (closed form); "
        "earliest_topp: TOPP-RA along the same spline path, same limits (the time-optimal lower bound). "
        "Both let the path speed jump at the change, as the DMP's own reference does. Times: s since the start.",
        "",
        *lines,
        "",
        f"Cost per check (rollout, IK of 50 points, spline, 100 rnea; TOPP-RA included): median "
        f"{_fmt(float(np.median(checks)) if checks else math.nan, 1)} ms; TOPP-RA alone "
        f"{_fmt(float(np.median(topps)) if topps else math.nan, 1)} ms (median), synchronous in the tick of the change.",
        "",
        "![feasibility](feasibility/feasibility.png)",
        "",
        *_rate_section(by_rate),
    ]
    if feas:
        worst = max(r["max_tracking_error_m"] for r in feas)
        md.insert(
            md.index("![feasibility](feasibility/feasibility.png)") - 1,
            f"With the feasible policy, over the infeasible requests: max tracking error "
            f"{1000 * worst:.1f} mm, tool arrival − earliest_uniform "
            f"{min(r['robot_final_time'] - r['earliest_uniform'] for r in feas):+.2f} .. "
            f"{max(r['robot_final_time'] - r['earliest_uniform'] for r in feas):+.2f} s.\n",
        )
    return StudyResult("feasibility", "\n".join(md), files, list(claims))  # type: ignore[arg-type]


def _rate_section(rows: list[dict]) -> list[str]:
    """The REPORT.md lines of the stress-run table by control rate (none without rows)."""
    if not rows:
        return []
    lines = [
        "The stress run itself (40 -> 3 s at 15 s, seed 0) at each control rate "
        "(`feasibility/feasibility_rates.csv`). `feedforward`: the acceleration handed to the controller with the "
        "reference, `tick` (the default: the reference's mean acceleration over the coming tick, "
        "(xd_r(t + dt) - xd_r(t)) / dt, the one a zero-order hold must apply) or `sampled` (the DMP's acceleration "
        "at the tick, held for it: the loop before). After the cut the DMP's spring runs at sqrt(K)/tau = 107 rad/s "
        "and answers the governed goal's per-tick steps within a tick, so the sampled acceleration is not the "
        "tick's: at 60 Hz it left the tool 25 mm off the path with no limit active (the linear loop with exact "
        "inverse dynamics on the same reference gives the same error; `wbc_dmp/sim/runner.py`).",
        "",
        "| rate | policy | feedforward | earliest_uniform | DMP final | tool final | tool final - earliest | "
        "max tracking error | torque / speed ratio | violations |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['rate_hz']:g} Hz | {r['policy']} | {r['feedforward']} | {_fmt(r['earliest_uniform'], 3)} s | "
            f"{_fmt(r['final_time'], 3)} s | {_fmt(r['robot_final_time'], 3)} s | {r['arrival_minus_earliest']:+.3f} s | "
            f"{1000 * r['max_tracking_error_m']:.1f} mm | {r['max_torque_ratio']:.2f} / {r['max_velocity_ratio']:.2f} | "
            f"{r['limit_violations']} |"
        )
    return [*lines, ""]
