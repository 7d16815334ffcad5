"""Figs. 2-4: scenarios S-1..S-4, stationary and moving targets, both phase systems.

The moving target's velocity is drawn uniformly in [0, 0.5] per DOF at every step (seeded); the
DMP is given the target's position and velocity each step and uses the estimate (22) and the
feedback (21). The ideal profile (dashed) is the run with the final T_hat and the final target
position known at t = 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sim.scenarios import paper_scenarios, random_velocity_target
from ._common import Progress, StudyResult, study_dir, write_csv
from .paper_setup import DT, demo, dmp, final_time_to_target, fmt

HEADER = ["scenario", "target", "seed", "system", "reading", "desired_time", "final_time"]
SYSTEMS = [("exponential", "literal"), ("exponential", "direct-tau"), ("polynomial", "consistent")]
#: Fig. 4's axes: the two DOFs of the demonstration, in its own (unit-free) coordinates
FIG4_AXES = ("x_1 (DOF 1, demonstration units)", "x_2 (DOF 2, demonstration units)")


def simulate(system, reading, scenario, target, seed, keep=False):
    """One run; returns (row dict, rollout or None, target path or None, ideal rollout or None)."""
    m = dmp(system, reading)
    t_demo, Y = demo()
    x0, g0 = Y[0], Y[-1]
    T_end = scenario.final + 2.0
    n = int(round(T_end / DT)) + 1
    if target == "moving":
        goal, vel = random_velocity_target(g0, DT, n, seed)
        run = m.rollout(DT, deadline=scenario, goal=goal, goal_velocity=vel, t_end=T_end)
    else:
        goal = np.tile(g0, (n, 1))
        run = m.rollout(DT, deadline=scenario, t_end=T_end)
    ft = final_time_to_target(run, goal, x0)
    row = dict(
        scenario=scenario.name,
        target=target,
        seed=seed,
        system=system,
        reading=reading,
        desired_time=scenario.final,
        final_time=ft if ft is not None else float("nan"),
    )
    if not keep:
        return row, None, None, None
    k_final = min(int(round(scenario.final / DT)), n - 1)
    ideal = m.rollout(DT, deadline=scenario.final, goal=goal[k_final], t_end=T_end)
    return row, run, goal, ideal


def phase_and_path_figures(scen):
    """Figs. 3 and 4 (moving target, seed 0): the phase s(t) and the 2-D paths of both systems, each
    with its ideal profile dashed, the target's path and where it is at the desired time (the star).
    Returns ``(fig3, fig4)``, matplotlib Figures on an Agg canvas (pyplot is not touched)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig3, fig4 = Figure(figsize=(13, 3.0), layout="constrained"), Figure(figsize=(13, 4.0), layout="constrained")
    for f in (fig3, fig4):
        FigureCanvasAgg(f)
    ax3, ax4 = fig3.subplots(1, 4, sharey=True), fig4.subplots(1, 4)
    for j, sc in enumerate(scen.values()):
        for (s, r), c in zip([("exponential", "literal"), ("polynomial", "consistent")], "rb", strict=True):
            row, run_, goal, ideal = simulate(s, r, sc, "moving", 0, keep=True)
            ax3[j].plot(run_.t, run_.s, c, label=f"{s}")
            ax3[j].plot(ideal.t, ideal.s, c + "--", lw=0.8)
            ax4[j].plot(
                run_.x[:, 0],
                run_.x[:, 1],
                c,
                lw=1.2,
                label=f"{s} (final {fmt(row['final_time'])} s)"
                if np.isfinite(row["final_time"])
                else f"{s} (never within mu)",
            )
            ax4[j].plot(ideal.x[:, 0], ideal.x[:, 1], c + "--", lw=0.8)
        ax4[j].plot([], [], "k--", lw=0.8, label="ideal profile (dashed)")
        ax4[j].plot(goal[:, 0], goal[:, 1], "g:", lw=1, label="moving target")
        kf = min(int(round(sc.final / DT)), len(goal) - 1)
        ax4[j].plot(goal[kf, 0], goal[kf, 1], "g*", ms=10, label="target at the desired time")
        ax3[j].set_title(sc.name)
        ax3[j].set_xlabel("t (s)")
        ax4[j].set_title(f"{sc.name} (desired {sc.final} s)")
        ax4[j].set_xlabel(FIG4_AXES[0])
        ax4[j].set_ylabel(FIG4_AXES[1])
        ax4[j].legend(fontsize=6, loc="upper left")
        ax4[j].set_aspect("equal")
        for a in (ax3[j], ax4[j]):
            a.grid(alpha=0.3)
    ax3[0].set_ylabel("phase s")
    ax3[0].plot([], [], "k--", lw=0.8, label="ideal profile")
    ax3[0].legend(fontsize=7)
    return fig3, fig4


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    import matplotlib.pyplot as plt

    d = study_dir(out, "scenarios")
    scen = paper_scenarios()
    seeds = [0, 1] if quick else list(range(5))
    jobs = [
        (s, r, sc, tg, sd)
        for (s, r) in SYSTEMS
        for sc in scen.values()
        for tg, sds in (("stationary", [0]), ("moving", seeds))
        for sd in sds
    ]
    bar = Progress(len(jobs), "scenarios", progress)
    rows = []
    for s, r, sc, tg, sd in jobs:
        rows.append(simulate(s, r, sc, tg, sd)[0])
        bar.update()
    files = [write_csv(d / "results.csv", HEADER, [[row[k] for k in HEADER] for row in rows])]

    # Fig. 2: deadline profiles
    tt = np.arange(0.0, 4.0, DT)
    fig, ax = plt.subplots(1, 4, figsize=(13, 2.8), sharey=True)
    for a, sc in zip(ax, scen.values(), strict=True):
        a.plot(tt, [sc(x) for x in tt], "k")
        a.set_title(f"{sc.name}: {sc.description}", fontsize=8)
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
    ax[0].set_ylabel("T_hat (s)")
    fig.tight_layout()
    fig.savefig(d / "fig2_deadlines.png", dpi=110)
    plt.close(fig)
    # Figs. 3-4: phase and trajectories, moving target seed 0
    fig3, fig4 = phase_and_path_figures(scen)
    for f, name in ((fig3, "fig3_phase.png"), (fig4, "fig4_trajectories.png")):
        f.savefig(d / name, dpi=110)
    files += [d / "fig2_deadlines.png", d / "fig3_phase.png", d / "fig4_trajectories.png"]

    def stats(sc, tg, s, r):
        v = np.array(
            [
                x["final_time"]
                for x in rows
                if x["scenario"] == sc and x["target"] == tg and x["system"] == s and x["reading"] == r
            ]
        )
        return v

    paper = {"S-1": (3.6, 3.6), "S-2": (1.5, 1.5), "S-3": (2.98, 3.00), "S-4": (1.5, 1.5)}
    lines = [
        "| scenario | desired | paper exp / poly | target | exp literal | exp direct-tau | poly |",
        "|---|---|---|---|---|---|---|",
    ]
    claims = []
    for name, sc in scen.items():
        for tg in ("stationary", "moving"):
            cells = []
            for s, r in SYSTEMS:
                v = stats(name, tg, s, r)
                ok = v[np.isfinite(v)]
                if len(v) == 1:
                    cells.append(fmt(float(v[0])))
                elif ok.size == 0:
                    cells.append(f"not within 2 s ({len(v)} seeds)")
                else:
                    miss = f", {len(v) - ok.size} of {len(v)} not within 2 s" if ok.size < len(v) else ""
                    cells.append(f"{ok.mean():.2f} ± {ok.std():.2f}{miss}")
            pe, pp = paper[name]
            lines.append(f"| {name} | {sc.final} | {pe} / {pp} | {tg} | " + " | ".join(cells) + " |")
        vp = np.concatenate([stats(name, tg, "polynomial", "consistent") for tg in ("stationary", "moving")])
        ve = stats(name, "stationary", "exponential", "literal")
        claims.append(
            dict(
                claim=f"{name}: polynomial final time",
                paper=f"{paper[name][1]} s",
                measured=f"{np.nanmin(vp):.2f}..{np.nanmax(vp):.2f} s over targets/seeds",
                holds=bool(np.all(np.abs(vp - sc.final) <= 0.02)),
                tolerance="|final - desired| <= 0.02 s (two 10 ms steps) on every run: stationary and moving target, every seed",
            )
        )
        claims.append(
            dict(
                claim=f"{name}: exponential final time (stationary)",
                paper=f"{paper[name][0]} s",
                measured=f"{fmt(float(ve[0]))} s literal",
                holds=bool(abs(ve[0] - paper[name][0]) <= 0.02),
                tolerance="|final - paper| <= 0.02 s (two 10 ms steps)",
            )
        )
    md = "\n".join(
        [
            "## scenarios: Figs. 2-4",
            "",
            "Final time against the true target: first t with `|x_g(t) - x(t)| < 0.01 |x_g(t) - x0|`. "
            f"Moving target: {len(seeds)} seeds, mean ± std.",
            "",
            *lines,
            "",
            "With a stationary goal the polynomial system meets every final deadline within one step; the "
            "exponential system's first-order tau law lags (S-2 and S-4 end 0.2-0.3 s late with the literal "
            "law, 0.02-0.04 s with tau = u). With the moving target (velocity redrawn in [0, 0.5] m/s per DOF "
            "every 10 ms) the polynomial system is 0.04-0.07 s late on the growing deadlines S-1 and S-3: the "
            "estimate (22) comes to a stop at the deadline ((T - t) t / T has slope -1 there) while the "
            "feedback (21) still assumes the goal's speed, so the DMP overshoots the estimate and settles a "
            "little later (see `stability`). The exponential system with the literal law lets tau grow past "
            "its target when the goal runs away (the spatial ratio of (11) rises), so its transformation "
            "system is too slow to catch a goal moving at ~0.35 m/s: it does not converge within 2 s after "
            "the deadline.",
            "",
            "![Fig. 2](scenarios/fig2_deadlines.png)",
            "",
            "![Fig. 3](scenarios/fig3_phase.png)",
            "",
            "![Fig. 4](scenarios/fig4_trajectories.png)",
            "",
        ]
    )
    return StudyResult("scenarios", md, files, claims)
