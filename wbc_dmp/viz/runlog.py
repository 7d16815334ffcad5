"""Glue between a closed-loop :class:`~wbc_dmp.sim.runner.RunLog` and the viewers."""
from __future__ import annotations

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
    write_replay_html(path, None, None, None, log.t, log.q, target=log.target, goal_est=log.goal_used,
                      reference=log.ref_x, tool=log.tool, tool_q=getattr(log, "tool_q", None),
                      reference_q=getattr(log, "ref_q", None), fps=fps)
    return path


def live_run_callback(robot, rate_hz: float = 30.0, realtime_factor: float | None = 1.0):
    """A LiveView on a fresh 127.0.0.1 server and the ``on_tick(k, log)`` that feeds it.

    With ``realtime_factor=1.0`` the run is slowed to wall-clock time so it can be watched.
    Returns ``(view, on_tick)``; call ``view.close()`` when done (it ends the server).
    """
    view = LiveView(rate_hz=rate_hz, realtime_factor=realtime_factor, print_url=False)

    from ..dmp.orientation import matrix_to_quat

    def on_tick(k, log):
        # the tool frame's triad: its orientation from the tick's joint positions
        tool_q = matrix_to_quat(robot.tool_placement(log.q[k]).rotation)
        view.display(log.q[k], log.target[k], log.goal_used[k], log.ref_x[k], log.tool[k], t=float(log.t[k]),
                     tool_q=tool_q)

    return view, on_tick
