"""Workspace projection of the goal: a goal outside the reachable region is moved onto its boundary
and its velocity's outward component dropped (a recorded outcome, never an exception).

``workspace`` is any object with ``project(x: list) -> (list, bool)`` and ``tangential(x, v) -> list``,
such as :class:`wbc_dmp.robot.workspace.ReachShell`; None: no projection.
"""

from __future__ import annotations

__all__ = ["project_goal"]


def project_goal(workspace, g: list, gd: list) -> tuple[list, list, bool]:
    """``(g, gd, projected)``: goal ``g`` (m) and its velocity ``gd`` (m/s) on ``workspace``."""
    if workspace is None:
        return g, gd, False
    gp, projected = workspace.project(g)
    if not projected:
        return g, gd, False
    return gp, workspace.tangential(gp, gd), True
