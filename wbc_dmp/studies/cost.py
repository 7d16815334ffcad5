"""Cost of one DMP control step: the proposed laws against the forward-simulation baseline (9).

Median and p99 over many steps, 3-D, 100 kernels, stationary goal, measured in one process so
that the ratios compare like with like; movement_primitives' own step on the same demonstration
as the peer. The full pose (position + unit quaternion, 100 kernels each, one clock) is timed in
the same run beside the 3-D step, with movement_primitives' ``CartesianDMP.step`` as its peer. "At t" means windows of consecutive steps starting at t (the proposed laws cost the
same at any t; the baseline's forward simulation costs in proportion to the remaining horizon).

The methods are measured interleaved, one window of each in turn, so that a burst of noise from
the host (this is a shared machine) slows them alike instead of moving one ratio.

The measurement is :mod:`wbc_dmp.bench.dmp_step` (``wbc-dmp bench dmp``); this module writes the study's
CSV, figure and report section from it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..bench.dmp_step import (  # noqa: F401 - demo_3d, demo_pose: still importable from here
    demo_3d,
    demo_pose,
    format_table,
    measure,
    pose_ratios,
    ratios,
)
from ._common import StudyResult, study_dir, write_csv


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    """The cost study: table, CSV and a plot of cost against remaining horizon."""
    import matplotlib.pyplot as plt

    d = study_dir(out, "cost")
    reps, breps = (500, 20) if quick else (5000, 200)
    rows = measure(reps, breps)
    sweep = measure(reps // 5, max(breps // 4, 10), fractions=tuple(np.linspace(0.0, 0.95, 8)), with_targets=False)
    files = [
        write_csv(
            d / "results.csv",
            ["method", "t", "remaining", "median_us", "p99_us", "n"],
            [[r[k] for k in ("method", "t", "remaining", "median_us", "p99_us", "n")] for r in rows],
        )
    ]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name in ("exponential+adaptive", "polynomial", "baseline (9)"):
        rr = [r for r in sweep if r["method"] == name]
        ax.semilogy([r["remaining"] for r in rr], [r["median_us"] for r in rr], "o-", label=name)
    peer = [r for r in rows if r["method"].startswith("movement_primitives")][0]
    if peer["n"]:
        ax.axhline(peer["median_us"], color="gray", ls="--", label="movement_primitives step")
    ax.set_xlabel("remaining horizon T - t (s)")
    ax.set_ylabel("median step cost (µs)")
    ax.set_title("One DMP control step, 3-D, 100 kernels")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(d / "cost_vs_horizon.png", dpi=120)
    plt.close(fig)
    files.append(d / "cost_vs_horizon.png")
    r0 = ratios(rows)[0]
    prop = max(r["median_us"] for r in rows if r["method"] in ("exponential+adaptive", "polynomial"))
    r_fast = ratios(rows)[-1]
    pr = pose_ratios(rows)
    worst = max(a for _, a, _ in pr)
    claims = [
        dict(
            claim="proposed step median <= 15 µs",
            paper="-",
            measured=f"{prop:.1f} µs",
            holds=prop <= 15.0,
            tolerance="the slower of the two proposed laws' medians <= 15 µs",
            machine_dependent=True,
        ),
        dict(
            claim="6-D step (position + quaternion) median <= 2x the 3-D step, same run",
            paper="-",
            measured=", ".join(f"{a:.2f}x ({label})" for label, a, _ in pr),
            holds=worst <= 2.0,
            tolerance="6-D median / 3-D median <= 2 for every law, measured interleaved in one run",
        ),
        dict(
            claim="baseline (9) >= 100x the proposed at t = 0, dt = 10 ms",
            paper="computationally expensive",
            measured=f"{r0[1]:.0f}x exponential, {r0[2]:.0f}x polynomial",
            holds=min(r0[1], r0[2]) >= 100.0,
            tolerance="both ratios of medians >= 100",
            machine_dependent=True,
        ),
        dict(
            claim="baseline (9) >= 100x the proposed at t = 0, dt = 2 ms (500 Hz)",
            paper="less desirable for higher control frequencies",
            measured=f"{r_fast[1]:.0f}x exponential, {r_fast[2]:.0f}x polynomial",
            holds=min(r_fast[1], r_fast[2]) >= 100.0,
            tolerance="both ratios of medians >= 100",
            machine_dependent=True,
        ),
    ]
    md = "\n".join(
        [
            "## cost: one DMP control step",
            "",
            f"Median and p99 of one control step (µs), 3-D, 100 kernels, stationary goal, {rows[0]['n']} steps per proposed "
            "method, measured interleaved in one process (a window of each method in turn) so that a burst of host noise "
            "slows them alike. The proposed laws cost the same at every t; the baseline (9) forward-simulates the rest of "
            "the run at every step, so its cost falls with the remaining horizon (figure) and grows with the control rate. "
            "These are timings: they move with the machine and its load (10-30 % between runs on a shared 2-core VM; the "
            "ratios move less than the absolute figures). The claims table names the machine.",
            "",
            format_table(rows),
            "",
            "![cost](cost/cost_vs_horizon.png)",
            "",
        ]
    )
    return StudyResult("cost", md, files, claims)
