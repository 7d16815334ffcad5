"""Fig. 5: final execution time after a deadline step applied at every 0.05 s.

2 -> 1 s at t in {0, 0.05, ..., 0.95} and 2 -> 3 s at t in {1.0, ..., 1.95}, stationary goal
(1, 1), for the exponential system (adaptive law), the polynomial system and the baseline (9),
each under every reading of :data:`.paper_setup.READINGS`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sim.scenarios import step
from ._common import Progress, StudyResult, study_dir, write_csv
from .paper_setup import DEFAULT_READING, DT, READING_NOTES, READINGS, dmp, fmt

HEADER = ["t_step", "deadline_before", "deadline_after", "system", "reading", "final_time"]


def grid(quick: bool = False):
    """(t_step, before, after) triples of the sweep; ``quick`` keeps every third."""
    down = [(round(0.05 * k, 2), 2.0, 1.0) for k in range(20)]
    up = [(round(1.0 + 0.05 * k, 2), 2.0, 3.0) for k in range(20)]
    g = down + up
    return g[::3] + [(0.75, 2.0, 1.0), (1.45, 2.0, 3.0), (1.75, 2.0, 3.0)] if quick else g


def sweep(readings=None, quick: bool = False, progress: bool = False) -> list[dict]:
    """Run the sweep; one dict per (t_step, system, reading) with ``final_time`` (NaN if none)."""
    readings = list(readings or READINGS)
    cells = sorted(set(grid(quick)))
    bar = Progress(len(cells) * len(readings), "step-sweep", progress)
    rows = []
    for system, reading in readings:
        d = dmp(system, reading)
        for t_step, before, after in cells:
            run = d.rollout(DT, deadline=step(before, after, t_step), t_end=after + 2.0, stop_on_convergence=True)
            ft = run.final_time if run.final_time is not None else float("nan")
            rows.append(
                dict(
                    t_step=t_step,
                    deadline_before=before,
                    deadline_after=after,
                    system=system,
                    reading=reading,
                    final_time=ft,
                )
            )
            bar.update()
    return rows


EXACT_HEADER = ["family", "law", "final_min", "final_max", "worst_abs_error", "max_tau_jump", "tau_total_variation"]


def exact_vs_adaptive(quick: bool = False) -> list[dict]:
    """The exponential system's exact law against the adaptive law (10)-(14) (literal and direct-tau) over
    the sweep: final times per family, and how smooth tau is (largest step-to-step change of tau, total
    variation of tau over the run, both in s), medians over the family's step times for the latter."""
    out = []
    fams = {
        "2 -> 1 s": [c for c in sorted(set(grid(quick))) if c[2] == 1.0],
        "2 -> 3 s": [c for c in sorted(set(grid(quick))) if c[2] == 3.0],
    }
    for fam, cells in fams.items():
        for reading in ("literal", "direct-tau", "exact"):
            d = dmp("exponential", reading)
            finals, jumps, tvs = [], [], []
            for t_step, before, after in cells:
                run = d.rollout(DT, deadline=step(before, after, t_step), t_end=after + 2.0, stop_on_convergence=True)
                finals.append(run.final_time if run.final_time is not None else float("nan"))
                dtau = np.abs(np.diff(run.tau))
                jumps.append(float(dtau.max()))
                tvs.append(float(dtau.sum()))
            f = np.array(finals)
            out.append(
                dict(
                    family=fam,
                    law=reading,
                    final_min=float(np.nanmin(f)),
                    final_max=float(np.nanmax(f)),
                    worst_abs_error=float(np.nanmax(np.abs(f - cells[0][2]))),
                    max_tau_jump=float(np.median(jumps)),
                    tau_total_variation=float(np.median(tvs)),
                )
            )
    return out


def lookup(rows, system, reading, t_step):
    for r in rows:
        if r["system"] == system and r["reading"] == reading and abs(r["t_step"] - t_step) < 1e-9:
            return r["final_time"]
    return None


PAPER = [  # (t_step, before, after, exponential, polynomial) from section IV-A
    (0.75, 2.0, 1.0, 1.38, 1.00),
    (1.45, 2.0, 3.0, 2.95, 2.99),
    (1.75, 2.0, 3.0, 2.80, 2.95),
]


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    import matplotlib.pyplot as plt

    d = study_dir(out, "step-sweep")
    rows = sweep(quick=quick, progress=progress)
    files = [write_csv(d / "results.csv", HEADER, [[r[k] for k in HEADER] for r in rows])]

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    styles = {"exponential": "r", "polynomial": "b", "baseline": "k"}
    for ax, (before, after) in zip(axes, [(2.0, 1.0), (2.0, 3.0)], strict=True):
        for system, reading in READINGS:
            rr = [r for r in rows if r["system"] == system and r["reading"] == reading and r["deadline_after"] == after]
            if not rr or all(np.isnan(r["final_time"]) for r in rr):
                continue
            default = DEFAULT_READING[system] == reading
            ax.plot(
                [r["t_step"] for r in rr],
                [r["final_time"] for r in rr],
                styles[system] + ("o-" if default else "x:"),
                ms=3,
                lw=1.2 if default else 0.8,
                alpha=1.0 if default else 0.6,
                label=f"{system} ({reading})",
            )
        ax.axhline(after, color="g", lw=0.8, ls="--", label=f"desired {after:.0f} s")
        for tp, _b, a, e, p in PAPER:
            if a == after:
                ax.plot([tp, tp], [e, p], "s", mfc="none", color="orange", ms=7)
        ax.set_xlabel("time of the step (s)")
        ax.set_ylabel("final execution time (s)")
        ax.set_title(f"T_hat: {before:.0f} s -> {after:.0f} s (orange squares: paper)")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(d / "fig5_step_sweep.png", dpi=120)
    plt.close(fig)
    files.append(d / "fig5_step_sweep.png")

    claims, lines = [], []
    lines += [
        "| step | paper exp | exp (literal) | exp (direct-tau) | exp (exact, beyond the paper) | paper poly | poly (consistent) | "
        "poly (literal) | baseline (corrected) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for tp, b, a, e, p in PAPER:
        ex_l = lookup(rows, "exponential", "literal", tp)
        ex_d = lookup(rows, "exponential", "direct-tau", tp)
        ex_x = lookup(rows, "exponential", "exact", tp)
        po = lookup(rows, "polynomial", "consistent", tp)
        po_l = lookup(rows, "polynomial", "literal", tp)
        bl = lookup(rows, "baseline", "corrected", tp)
        lines.append(
            f"| {b:.0f} -> {a:.0f} s at {tp:.2f} s | {e:.2f} | {fmt(ex_l)} | {fmt(ex_d)} | {fmt(ex_x)} | {p:.2f} | {fmt(po)} | "
            f"{fmt(po_l)} | {fmt(bl)} |"
        )
        claims.append(
            dict(
                claim=f"poly final time, {b:.0f}->{a:.0f} s at {tp:.2f} s",
                paper=f"{p:.2f} s",
                measured=f"{fmt(po)} s (printed (16): {fmt(po_l)})",
                holds=po is not None and abs(po - p) <= 0.02 + 1e-9,
                tolerance="|final - paper| <= 0.02 s (two 10 ms steps)",
            )
        )
        claims.append(
            dict(
                claim=f"exp final time, {b:.0f}->{a:.0f} s at {tp:.2f} s",
                paper=f"{e:.2f} s",
                measured=f"{fmt(ex_l)} s literal, {fmt(ex_d)} s direct-tau",
                holds=ex_l is not None and abs(ex_l - e) <= 0.02 + 1e-9,
                tolerance="|final - paper| <= 0.02 s (literal law (10))",
            )
        )
    # polynomial within one step for every step before s < delta; never worse than exponential
    poly = [r for r in rows if r["system"] == "polynomial" and r["reading"] == "consistent"]
    expo = {r["t_step"]: r for r in rows if r["system"] == "exponential" and r["reading"] == "literal"}
    worst = max(abs(r["final_time"] - r["deadline_after"]) for r in poly)
    down = [r for r in poly if r["deadline_after"] == 1.0]
    worst_down = max(abs(r["final_time"] - 1.0) for r in down)
    never_worse = all(
        abs(r["final_time"] - r["deadline_after"]) <= abs(expo[r["t_step"]]["final_time"] - r["deadline_after"]) + 1e-9
        for r in poly
    )
    claims.append(
        dict(
            claim="polynomial meets a 2 -> 1 s cut within one step, every step time",
            paper="exactly 1 s",
            measured=f"worst |error| {worst_down:.3f} s",
            holds=worst_down <= DT + 1e-9,
            tolerance="|final - 1 s| <= one step (0.01 s) at every step time",
        )
    )
    claims.append(
        dict(
            claim="polynomial error never worse than exponential's",
            paper="outperforms",
            measured=f"worst polynomial |error| {worst:.3f} s",
            holds=never_worse,
            tolerance="|error| <= the exponential (literal) |error| at every step time",
        )
    )
    ex_rows = exact_vs_adaptive(quick)
    files.append(write_csv(d / "exact_vs_adaptive.csv", EXACT_HEADER, [[r[k] for k in EXACT_HEADER] for r in ex_rows]))
    ex_lines = [
        "| family | exponential law | final time (s) | worst error (s) | largest tau step (s, median) | "
        "total variation of tau (s, median) |",
        "|---|---|---|---|---|---|",
    ]
    for r in ex_rows:
        ex_lines.append(
            f"| {r['family']} | {r['law']} | {fmt(r['final_min'])} .. {fmt(r['final_max'])} | "
            f"{fmt(r['worst_abs_error'])} | {r['max_tau_jump']:.3f} | {r['tau_total_variation']:.3f} |"
        )
    exact_down = [r for r in ex_rows if r["law"] == "exact" and r["family"] == "2 -> 1 s"][0]
    claims.append(
        dict(
            claim="exponential exact law (beyond the paper) meets a 2 -> 1 s cut within one step",
            paper="-",
            measured=f"worst |error| {exact_down['worst_abs_error']:.3f} s",
            holds=exact_down["worst_abs_error"] <= DT + 1e-9,
            tolerance="worst |final - deadline| <= one 10 ms step",
        )
    )
    md = [
        "## step-sweep: Fig. 5",
        "",
        "A deadline step applied at every 0.05 s, stationary goal (1, 1). Final time = first time "
        "`|g - x| < 0.01 |g - x0|`. Readings: "
        + "; ".join(f"**{s} ({r})**: {READING_NOTES[(s, r)]}" for s, r in READINGS)
        + ".",
        "",
        *lines,
        "",
        "The exponential system's exact law against the adaptive law (`exact_vs_adaptive.csv`):",
        "",
        *ex_lines,
        "",
        "Where this differs from the paper, and why:",
        "",
        "- **Polynomial**: agrees within one or two steps. For a 2 -> 3 s step late in the run it arrives up to "
        "0.15 s early (t_step = 1.95 s): in phase time the run is the nominal one, so the position enters the "
        "1 % ball where the nominal run does, one step before the end of its phase, and that last step of phase "
        "lasts `dt tau / tau_demo` once tau has been stretched (x21 at t_step = 1.95 s). The phase itself reaches "
        "delta within one step of the new deadline for every step time.",
        "- **Printed (16)** (`poly literal`): never converges: s stays near 1 until the deadline (eq. 17 with "
        "alpha = 4), and past it (16) as printed makes tau grow as 1/s^2, which freezes the transformation "
        "system short of the goal: the reason the consistent reading is the default.",
        "- **Exponential**: the paper's figures lie between the literal first-order law (10) with k_tau = 1 s^-1, "
        "which lags tau by about a second (1.58 s for the 2 -> 1 s step at 0.75 s, paper 1.38 s), and the "
        "lag-free reading tau = u (1.06 s). No reading reproduces all three printed numbers; the demonstration's "
        "amplitude and speed profile are not given in the paper either, and they set how far the DMP still has to "
        "go when the deadline moves.",
        '- **Exponential, exact law** (beyond the paper, `law="exponential_exact"`): tau = alpha (T_hat - t) / '
        "ln(s / s_end) brings the phase to the demonstration's end phase exp(-alpha) at T_hat exactly, so every "
        "2 -> 1 s cut ends at 1.00 s, where the literal adaptive law (10) lags (table above); like (16) its tau jumps at "
        "the change (the adaptive law's moves smoothly, by its first-order lag), and a late 2 -> 3 s step "
        "arrives early by the same end-of-phase effect as the polynomial system's (see `exact_vs_adaptive`).",
        "- **Baseline (9)**: with the corrected sign and forward simulation every step it meets nearly every "
        "deadline (its predictor is exact), at 100-1000 times the cost of a step (see `cost`); with the printed "
        "sign lambda runs away and the DMP finishes at ~0.1 s whatever the deadline.",
        "",
        "![Fig. 5](step-sweep/fig5_step_sweep.png)",
        "",
    ]
    return StudyResult("step-sweep", "\n".join(md), files, claims)
