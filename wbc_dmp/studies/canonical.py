"""Fig. 1: the two canonical systems, and the two DMPs learned from the same demonstration."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import StudyResult, study_dir, write_csv
from .paper_setup import DT, demo, dmp, fmt


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    import matplotlib.pyplot as plt

    d = study_dir(out, "canonical")
    t, Y = demo()
    T = float(t[-1])
    tt = np.linspace(0.0, T, 401)
    exp_dmp, poly_dmp = dmp("exponential"), dmp("polynomial")
    s_exp = exp_dmp.phase.analytical_solution(tt, exp_dmp.tau_demo)
    s_poly = poly_dmp.phase.analytical_solution(tt, poly_dmp.tau_demo)
    s_17 = poly_dmp.phase.paper_solution(tt, T)
    runs = {
        name: m.rollout(DT, deadline=T, t_end=T) for name, m in (("exponential", exp_dmp), ("polynomial", poly_dmp))
    }
    rmse = {k: float(np.sqrt(np.mean(np.sum((r.x - Y) ** 2, axis=1)))) for k, r in runs.items()}
    # integrated phase against the analytic one (dmpbbo's check)
    phase_err = {
        k: float(np.max(np.abs(r.s - m.phase.analytical_solution(r.t, m.tau_demo))))
        for (k, r), m in zip(runs.items(), (exp_dmp, poly_dmp), strict=True)
    }

    files = [
        write_csv(
            d / "results.csv",
            ["t", "s_exponential", "s_polynomial", "s_eq17_printed"],
            zip(tt, s_exp, s_poly, s_17, strict=True),
        )
    ]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    ax[0].plot(tt, s_exp, "r", label="exponential (2), tau = T")
    ax[0].plot(tt, s_poly, "b", label="polynomial (15)-(16), consistent")
    ax[0].plot(tt, s_17, "b:", label="printed (17), alpha = 4")
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("phase s")
    ax[0].set_title("(a) canonical systems")
    ax[0].legend(fontsize=7)
    ax[1].plot(Y[:, 0], Y[:, 1], "k", lw=3, alpha=0.3, label="demonstration")
    for (k, r), c in zip(runs.items(), "rb", strict=True):
        ax[1].plot(r.x[:, 0], r.x[:, 1], c + "--", lw=1, label=f"{k} DMP (RMSE {1000 * rmse[k]:.1f} mm)")
    ax[1].set_aspect("equal")
    ax[1].set_title("(b) learned DMPs")
    ax[1].legend(fontsize=7)
    for j in range(2):
        ax[2].plot(t, Y[:, j], "k", lw=3, alpha=0.3)
        for (_k, r), c in zip(runs.items(), "rb", strict=True):
            ax[2].plot(r.t, r.x[:, j], c + "--", lw=1)
    ax[2].set_xlabel("t (s)")
    ax[2].set_title("(b) against time (grey: demo)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(d / "fig1_canonical.png", dpi=120)
    plt.close(fig)
    files.append(d / "fig1_canonical.png")
    claims = [
        dict(
            claim=f"{k} DMP reproduces the demonstration",
            paper="both overlap (Fig. 1b)",
            measured=f"RMSE {1000 * v:.1f} mm",
            holds=v < 0.01,
            tolerance="RMSE to the demonstration < 10 mm",
        )
        for k, v in rmse.items()
    ]
    md = "\n".join(
        [
            "## canonical: Fig. 1",
            "",
            "| system | tau for the demo (s) | RMSE to the demo (mm) | final time (s) | max |s_integrated - s_analytic| |",
            "|---|---|---|---|---|",
            *[
                f"| {k} | {m.tau_demo:.2f} | {1000 * rmse[k]:.2f} | {fmt(runs[k].final_time)} | {phase_err[k]:.1e} |"
                for k, m in (("exponential", exp_dmp), ("polynomial", poly_dmp))
            ],
            "",
            "The printed (17) with alpha = 4 (dotted) stays above 0.8 until 0.1 s before the end; the "
            "consistent reading of (16) gives s = sqrt((T - t)/T), the shape Fig. 1a describes "
            "(slow decay, then a fast one to 0 at T).",
            "",
            "![Fig. 1](canonical/fig1_canonical.png)",
            "",
        ]
    )
    return StudyResult("canonical", md, files, claims)
