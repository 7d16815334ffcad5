"""Glue between a closed-loop :class:`~wbc_dmp.sim.runner.RunLog` and the viewers."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from .replay import write_replay_html
from .viewer import LiveView


def replay_from_log(path, robot, log, fps: float = 30.0, title: str | None = None) -> Path:
    """Write the offline HTML replay of a logged run (robot, target, goal estimate, DMP and tool paths,
    the tool frame's triad and the DMP's orientation reference turning; ``title`` over the view, and the
    run's time and deadline beside it).

    ``robot`` is the :class:`~wbc_dmp.robot.Robot` that ran (its pinocchio model is drawn with
    the UR5 meshes of example-robot-data).
    """
    path = Path(path)
    write_replay_html(
        path,
        None,
        None,
        None,
        log.t,
        log.q,
        target=log.target,
        goal_est=log.goal_used,
        reference=log.ref_x,
        tool=log.tool,
        tool_q=getattr(log, "tool_q", None),
        reference_q=getattr(log, "ref_q", None),
        fps=fps,
        title=title,
        deadline=getattr(log, "deadline", None),
    )
    return path


def live_run_callback(
    robot,
    rate_hz: float = 30.0,
    realtime_factor: float | None = 1.0,
    t_end: float | None = None,
    progress: bool = True,
    stream=None,
):
    """A LiveView on a fresh 127.0.0.1 server and the ``on_tick(k, log)`` that feeds it.

    With ``realtime_factor=1.0`` the run is slowed to wall-clock time so it can be watched.
    ``progress``: a line ``view: t = 12.0 / 53.0 s`` on ``stream`` (default stderr), updated in
    place once a wall-clock second on a terminal, a new line every 10 s of simulated time
    otherwise (``t_end``: the run's end, for the "/ 53.0 s" part).
    Returns ``(view, on_tick)``; call ``view.close()`` when done (it ends the server).
    """
    view = LiveView(rate_hz=rate_hz, realtime_factor=realtime_factor, print_url=False)
    out = stream if stream is not None else sys.stderr
    tty = bool(getattr(out, "isatty", lambda: False)())
    total = f" / {t_end:.1f}" if t_end is not None else ""
    state = {"wall": -math.inf, "sim": -math.inf}

    def report(t: float, dt: float) -> None:
        last = t_end is not None and t + dt > t_end - 1e-9
        now = time.monotonic()
        if tty and (last or now - state["wall"] >= 1.0):
            out.write(f"\rview: t = {t:5.1f}{total} s" + ("\n" if last else ""))
        elif not tty and (last or t - state["sim"] >= 10.0):
            out.write(f"view: t = {t:5.1f}{total} s\n")
            state["sim"] = t
        else:
            return
        state["wall"] = now
        out.flush()

    from ..dmp.orientation import matrix_to_quat

    def on_tick(k, log):
        t = float(log.t[k])
        # the tool frame's triad: its orientation from the tick's joint positions
        tool_q = matrix_to_quat(robot.tool_placement(log.q[k]).rotation)
        view.display(log.q[k], log.target[k], log.goal_used[k], log.ref_x[k], log.tool[k], t=t, tool_q=tool_q)
        if progress:
            report(t, 1.0 / log.control_rate_hz)

    return view, on_tick


def plot_run(path, log, title: str | None = None, delta: float = 0.01) -> Path:
    """Draw a logged run (:func:`run_figure`) to a figure file at ``path`` (any matplotlib format, e.g.
    ``.png``). Returns ``path``."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fig = run_figure(log, title, delta)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_figure(log, title: str | None = None, delta: float = 0.01):
    """The figure of a logged run (a matplotlib Figure, 2 x 3 panels): the paths from above and from the side
    (target, the DMP's goal, its reference and the tool, m), the deadline the DMP was handed (and the one
    asked for, when a supervisor changed it) with the final time, the phase ``s`` with its end ``delta``, the
    tracking error ``|reference − tool|`` and the tool's distance to the target with the 1 % ball (mm), each
    against time (s). Every axis is named with its unit."""
    import matplotlib.pyplot as plt
    import numpy as np

    t = log.t
    fig, axs = plt.subplots(2, 3, figsize=(14, 7.5))
    paths = (
        ("target", log.target, "tab:red", "-", "true target (wide line)"),
        ("goal", log.goal_used, "tab:orange", "--", "goal used by the DMP (estimated, (22), projected)"),
        ("reference", log.ref_x, "tab:blue", "-", "DMP reference"),
        ("tool", log.tool, "k", ":", "tool0 (executed)"),
    )
    for ax, (i, j, view) in zip(axs[0, :2], ((0, 1, "from above"), (0, 2, "from the side")), strict=True):
        for name, xyz, c, ls, lab in paths:
            wide = name == "target"  # under the others, which follow it once arrived
            ax.plot(
                xyz[:, i], xyz[:, j], color=c, ls=ls, lw=4.0 if wide else 1.4, alpha=0.45 if wide else 1.0, label=lab
            )
        ax.plot(*log.tool[0, [i, j]], "o", color="k", ms=6, label="tool at t = 0")
        ax.plot(*log.tool[-1, [i, j]], "s", color="k", ms=6, label=f"tool at t = {t[-1]:.4g} s (end)")
        ax.set_xlabel(f"{'xyz'[i]} [m] (robot base frame)")
        ax.set_ylabel(f"{'xyz'[j]} [m]")
        ax.set_title(f"paths, {view}")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    for ax in axs[0, :2]:
        ax.legend(fontsize=6.5, loc="best")
    final = log.dmp_final_time
    ax = axs[0, 2]
    req = getattr(log, "deadline_requested", None)
    if req is not None and np.any(np.abs(req - log.deadline) > 1e-9):
        ax.plot(t, req, color="0.6", lw=1.2, label="deadline asked for")
    ax.plot(t, log.deadline, color="tab:blue", lw=1.4, label="deadline handed to the DMP")
    ax.plot(t, t, color="0.7", ls=":", lw=1, label="T = t (a deadline below is past)")
    if final is not None:
        ax.axvline(final, color="tab:green", ls="--", lw=1.2, label=f"final time {final:.4g} s (in the 1 % ball)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("deadline T̂ [s]")
    ax.set_title("deadline")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    ax = axs[1, 0]
    ax.plot(t, log.s, color="tab:purple", lw=1.4, label="phase s")
    ax.axhline(delta, color="0.5", ls="--", lw=1, label=f"δ = {delta:g} (phase end)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("phase s [1]")
    ax.set_title("phase")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    ax = axs[1, 1]
    ax.plot(t, 1000.0 * log.tracking_error(), color="tab:blue", lw=1.2, label="|reference − tool|")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error [mm]")
    ax.set_title("tracking error")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    ax = axs[1, 2]
    dist = 1000.0 * np.linalg.norm(log.target - log.tool, axis=1)
    ax.semilogy(t, np.maximum(dist, 1e-3), color="tab:red", lw=1.2, label="|target − tool|")
    ball = 1000.0 * 0.01 * np.linalg.norm(log.target - log.tool[0], axis=1)
    ax.semilogy(t, ball, color="0.5", ls="--", lw=1, label="1 % ball (μ |target − tool(0)|)")
    if final is not None:
        ax.axvline(final, color="tab:green", ls="--", lw=1.2, label="final time")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance to the target [mm]")
    ax.set_title("arrival")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3, which="both")
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig
