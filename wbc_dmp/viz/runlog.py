"""Glue between a closed-loop :class:`~wbc_dmp.sim.runner.RunLog` and the viewers."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from .replay import write_replay_html
from .viewer import LiveView


def replay_from_log(path, robot, log, fps: float = 30.0) -> Path:
    """Write the offline HTML replay of a logged run (robot, target, goal estimate, DMP and tool paths,
    the tool frame's triad and the DMP's orientation reference turning).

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
