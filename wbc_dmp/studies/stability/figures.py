"""The stability study's figures: ``fig_V.png`` (V along the rollouts), ``fig_speed_limit.png`` (the goal
speed limits of (21)) and ``fig_contraction.png`` (contraction pairs, tau models, the stress run)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...sim.scenarios import paper_scenarios
from ..paper_setup import DT
from .measured import Measured
from .parameters import DS, DS_REJECT, K_SIM, PERTURB_AT, PERTURB_SCENARIO, STRESS_RATE_HZ, damping
from .rollouts import Checks


def draw_check_figures(d: Path, ch: Checks) -> list[Path]:
    """Parts 2-3: V(t) and dV(t) per scenario, and the goal speed limits against real rollouts."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scen, checks, limits, speed_runs = ch.scen, ch.checks, ch.limits, ch.speed_runs
    files: list[Path] = []
    # ---------------------------------------------------------------- figure: V(t)
    fig = Figure(figsize=(15, 6.5))
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 4, sharey="row")
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.08, top=0.95, wspace=0.08, hspace=0.25)
    styles = {"stationary": "-", "moving": ":", "moving-const": "--"}
    colors = {"exponential": "tab:red", "polynomial": "tab:blue"}
    for j, name in enumerate(scen):
        a, b = axs[0, j], axs[1, j]
        for c in checks:
            if c["scenario"] != name or c["seed"] not in ("", 0):
                continue
            dc = c["decay"]
            t = c["rollout"].t
            a.semilogy(
                t,
                np.where(dc.V > 1e-20, dc.V, np.nan),
                styles[c["target"]],
                color=colors[c["system"]],
                lw=1.0,
                label=f"{c['system'][:4]}, {c['target']}",
            )
            if c["target"] == "stationary" and dc.start_index is not None:
                a.axvline(dc.t_start, color=colors[c["system"]], lw=0.6, alpha=0.5)
            if c["target"] == "moving" and "incremental" in c:
                ic = c["incremental"]
                b.semilogy(
                    t[: ic.V.size],
                    np.where(ic.V > 1e-20, ic.V, np.nan),
                    "-",
                    color=colors[c["system"]],
                    lw=1.0,
                    label=f"{c['system']}: dV",
                )
                b.semilogy(
                    t[: ic.V.size],
                    np.where(ic.V_bound > 1e-20, ic.V_bound, np.nan),
                    "--",
                    color=colors[c["system"]],
                    lw=0.7,
                    alpha=0.7,
                    label=f"{c['system']}: bound",
                )
                if ic.start_index is not None:
                    b.axvline(ic.t_start, color=colors[c["system"]], lw=0.6, alpha=0.5)
        a.set_title(f"{name}: V = z^T P z, z = [x - x_g, v - tau xdot_g]", fontsize=8)
        b.set_title(f"{name}, moving target: dV between two starts 7 cm apart", fontsize=8)
        b.set_xlabel("t (s)")
        for ax in (a, b):
            ax.grid(True, which="both", alpha=0.3)
            ax.set_ylim(1e-16, 1.0)
    axs[0, 0].set_ylabel("V (m^2)")
    axs[1, 0].set_ylabel("dV (m^2)")
    axs[0, 0].legend(fontsize=6, loc="lower left")
    axs[1, 0].legend(fontsize=6, loc="lower left")
    fig.savefig(d / "fig_V.png", dpi=110)
    files.append(d / "fig_V.png")

    # ---------------------------------------------------------------- figure: speed limits
    fig = Figure(figsize=(12, 4.2))
    FigureCanvasAgg(fig)
    a, b = fig.subplots(1, 2)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.12, top=0.92, wspace=0.2)
    tt = np.array([r["tau"] for r in limits])
    tau_fine = np.linspace(0.2, 4.2, 400)
    tau_fine = tau_fine[np.abs(tau_fine - 1.0) > 1e-3]
    mu_d = limits[0]["mu_distance"]
    D = damping(K_SIM)
    a.semilogy(tau_fine, mu_d * K_SIM / (D * np.abs(tau_fine - 1.0)), "k", label="printed (21), continuous")
    a.semilogy(
        tau_fine, mu_d / np.abs(D * (tau_fine - 1.0) / K_SIM + DT / 2), "k--", label="printed, goal held over dt"
    )
    a.axhline(mu_d / (DT / 2), color="g", ls="--", label="consistent, goal held over dt")
    a.semilogy(tau_fine, mu_d * math.e * math.sqrt(K_SIM) / tau_fine, "g:", label="consistent, transient peak")
    a.axhline(0.5 * math.sqrt(2.0), color="orange", lw=1.0, label="paper: up to 0.5 m/s per DOF")
    a.semilogy(tt, [r["printed_simulated"] for r in limits], "ko", ms=3, mfc="none", label="printed, simulated (exact)")
    for r in speed_runs:
        mk = ("D" if r["reading"] == "consistent" else "o") if r["within"] else "x"
        col = "tab:green" if r["within"] else "tab:red"
        a.plot([r["tau"]], [r["speed"]], mk, color=col, ms=6, mfc="none" if mk == "D" else col)
    a.plot([], [], "o", color="tab:green", label="real rollout (printed): within mu")
    a.plot([], [], "x", color="tab:red", label="real rollout (printed): not within")
    a.plot([], [], "D", color="tab:green", mfc="none", label="real rollout (consistent): within mu")
    a.set_xlabel("tau (s)")
    a.set_ylabel("goal speed |c| (m/s)")
    a.set_ylim(0.03, 200)
    a.set_title("Goal speed above which |g - x| > mu |g0 - x0| (K = 1000)", fontsize=9)
    a.legend(fontsize=6)
    a.grid(True, which="both", alpha=0.3)
    for r in speed_runs:
        if r["kind"] == "paper-speed":
            continue
        col = {0.5: "tab:purple", 2.0: "tab:blue", 3.0: "tab:cyan"}.get(round(r["tau"], 1), "tab:red")
        mk = "s" if r["system"] == "exponential" else ("^" if r["kind"] == "sampled" else "o")
        b.plot(
            [r["speed"] / r["limit_analytic"]],
            [r["steady_error"] / r["mu_distance"]],
            mk,
            color=col,
            label=f"{r['system'][:4]} tau={r['tau']:.2f} ({r['kind']})",
        )
    xs = np.array([0.85, 1.3])
    b.plot(xs, xs, "k", lw=0.8, label="continuous prediction")
    for tau_c, col in ((0.5, "tab:purple"), (2.0, "tab:blue"), (3.0, "tab:cyan")):
        gain = abs(1.0 + DT * K_SIM / (2.0 * D * (tau_c - 1.0)))
        b.plot(xs, gain * xs, color=col, lw=0.8, ls="--", label=f"sampled prediction, tau = {tau_c:g}")
    b.axhline(1.0, color="0.4", ls="--", lw=0.8)
    b.axvline(1.0, color="0.4", ls="--", lw=0.8)
    b.set_xlabel("c / c*  (analytic printed limit)")
    b.set_ylabel("steady |g - x| / (mu |g0 - x0|)")
    b.set_title("Real DMP rollouts, goal_feedback='printed'", fontsize=9)
    handles, labels = b.get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=True))
    b.legend(uniq.values(), uniq.keys(), fontsize=6)
    b.grid(alpha=0.3)
    fig.savefig(d / "fig_speed_limit.png", dpi=110)
    files.append(d / "fig_speed_limit.png")
    return files


def draw_measured_figure(d: Path, m: Measured) -> list[Path]:
    """Parts 4-6: measured against predicted contraction, the phase under both tau models, the stress run."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows, rej, lim, log = m.rows, m.rej, m.lim, m.log
    files: list[Path] = []
    # ---------------------------------------------------------------- figure: contraction
    fig = Figure(figsize=(15, 8))
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 3)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.07, top=0.95, wspace=0.22, hspace=0.3)
    by = {(r["case"], r["tau_model"]): r for r in rows}
    for ax, case in zip(axs[0], ("position", "moving goal: phase", "printed (21): phase"), strict=True):
        for tm, col in (("held", "tab:red"), ("feedback", "tab:blue")):
            r = by.get((case, tm))
            if r is None:
                continue
            res, run = r["result"], r["run"]
            ax.semilogy(
                run.t,
                np.where(res.dist > 1e-16, res.dist, np.nan),
                color=col,
                lw=1.0,
                label=f"{tm}: measured ({res.measured_rate:.3g} 1/s)",
            )
            ax.semilogy(
                run.t,
                res.dist_pred,
                "--",
                color=col,
                lw=0.8,
                label=f"{tm}: (20) predicts ({res.predicted_rate:.3g} 1/s)",
            )
        ax.set_title(f"{case}: |z_a - z_b|_P, displaced at t = {PERTURB_AT} s ({PERTURB_SCENARIO})", fontsize=8)
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=6)
        ax.grid(True, which="both", alpha=0.3)
    axs[0, 0].set_ylabel("distance in P (m)")
    a = axs[1, 0]
    for tm, col in (("held", "tab:red"), ("feedback", "tab:blue")):
        r = by[("phase above delta", tm)]
        res, run = r["result"], r["run"]
        a.semilogy(run.t, res.dist, color=col, label=f"{tm}: measured ({res.measured_rate:+.3g} 1/s)")
        a.semilogy(run.t, res.dist_pred, "--", color=col, lw=0.8, label=f"{tm}: model ({res.predicted_rate:+.3g} 1/s)")
    a.set_title(f"phase distance |s_a - s_b| above delta (ds = {DS} at t = {PERTURB_AT} s)", fontsize=8)
    a.set_xlabel("t (s)")
    a.legend(fontsize=6)
    a.grid(True, which="both", alpha=0.3)
    b = axs[1, 1]
    for r in rej:
        if r["ds"] == 0.0 and r["tau_model"] == "feedback":
            continue
        col = "tab:red" if r["tau_model"] == "held" else "tab:blue"
        ls = {0.0: "-", DS_REJECT[0]: ":", DS_REJECT[1]: "--"}[r["ds"]]
        b.plot(
            r["run"].t,
            r["run"].s[1],
            ls,
            color=col,
            lw=1.0,
            label=f"{r['tau_model']}, ds = {r['ds']:+g}: phase ends {r['phase_end']:.2f} s",
        )
    b.axvline(paper_scenarios()[PERTURB_SCENARIO].final, color="k", lw=0.7)
    b.set_title(
        f"phase error injected at t = {PERTURB_AT} s, deadline {paper_scenarios()[PERTURB_SCENARIO].final:g} s",
        fontsize=8,
    )
    b.set_xlabel("t (s)")
    b.set_ylabel("s")
    b.set_xlim(PERTURB_AT - 0.2, paper_scenarios()[PERTURB_SCENARIO].final + 0.2)
    b.legend(fontsize=6)
    b.grid(alpha=0.3)
    c = axs[1, 2]
    w = (log.t >= lim.t_active[0] - 0.05) & (log.t <= lim.t_active[0] + 1.5)
    c.semilogy(log.t[w], 1000 * lim.err_sim[w], "k", lw=1.0, label="UR5 (limits, clamp)")
    c.semilogy(log.t[w], 1000 * lim.err_model[w], "tab:orange", lw=1.0, label="linear loop model, same reference")
    c.axvspan(*lim.t_active, color="tab:red", alpha=0.15, label="torque / velocity limit active")
    c.axhline(1000 * lim.plateau_predicted, color="tab:green", ls="--", lw=0.8, label="Ki |I(release)| / Kp")
    c.set_title(f"stress run at {STRESS_RATE_HZ:g} Hz: tracking error", fontsize=8)
    c.set_xlabel("t (s)")
    c.set_ylabel("|x_r - x| (mm)")
    c.legend(fontsize=6)
    c.grid(True, which="both", alpha=0.3)
    fig.savefig(d / "fig_contraction.png", dpi=110)
    files.append(d / "fig_contraction.png")
    return files
