"""The peers study's figure: ``paths.png`` (paths to the deadline, and the closed loop's tool paths)."""

from __future__ import annotations

from pathlib import Path

from .metrics import demo_path_to
from .tasks import CL_RATE

COLORS = {
    "wbc-dmp-polynomial": "b",
    "wbc-dmp-exponential": "r",
    "ruckig": "k",
    "movement_primitives": "m",
    "pydmps": "c",
}


def paths_figure(path: Path, traces, cl) -> Path:
    """The paths to the deadline of S-3 (moving target) and E-3, and E-3's closed-loop tool paths (PNG)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    for a, key, (i, j) in ((ax[0], "S-3-moving", (0, 1)), (ax[1], "E-3", (1, 0))):
        if key not in traces:
            a.set_visible(False)
            continue
        task, recs, Y_demo = traces[key]
        kT = min(int(round(task.final / task.dt)), task.n - 1)
        for name, rec in recs.items():
            a.plot(rec["x"][: kT + 1, i], rec["x"][: kT + 1, j], COLORS[name], lw=1.2, label=name)
        x0 = next(iter(recs.values()))["x"][0]
        p = demo_path_to(Y_demo, x0, task.target[kT])
        a.plot(p[:, i], p[:, j], color="0.6", ls="--", lw=1.0, label="demonstration, roto-dilated onto x0 -> target(T)")
        a.plot(task.target[: kT + 1, i], task.target[: kT + 1, j], "g:", lw=1.0, label="target")
        a.plot(task.target[kT, i], task.target[kT, j], "g*", ms=10)
        a.set_title(f"{key}: paths to the deadline (T = {task.final:g} s)")
        a.set_xlabel("xyz"[i] + " (m)")
        a.set_ylabel("xyz"[j] + " (m)")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(alpha=0.3)
    if ax[0].get_legend_handles_labels()[0]:
        ax[0].legend(fontsize=6, loc="upper left")
    a = ax[2]
    for name, r in cl.items():
        if "tool" in r:
            a.plot(r["tool"][:, 1], r["tool"][:, 0], COLORS[name], lw=1.2, label=name)
    if "E-3" in traces:
        task = traces["E-3"][0]
        kT = min(int(round(task.final / task.dt)), task.n - 1)
        a.plot(task.target[:, 1], task.target[:, 0], "g:", lw=1.0, label="target")
        a.plot(task.target[kT, 1], task.target[kT, 0], "g*", ms=10)
    a.set_title(f"E-3 closed loop: UR5 tool paths ({CL_RATE:g} Hz)")
    a.set_xlabel("y (m)")
    a.set_ylabel("x (m)")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
