"""The experiments study's figures (Figs. 8-10, the goal near the deadline, the orientation runs).

Each function draws on a fresh :class:`matplotlib.figure.Figure` (Agg canvas; pyplot and the
global backend are not touched), writes it to ``path`` when given and returns it, so a test can
look at its axes, labels, legends and title extents.

``traces[name]`` is one experiment's subsampled log: arrays ``t`` (n,) s, ``ref_x`` / ``tool`` /
``target`` / ``goal_used`` (n, 3) m, ``s`` (n,), ``deadline`` (n,) s.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

__all__ = ["deadlines_figure", "paths_figure", "phase_figure", "goal_near_deadline_figure", "pose_figure"]

#: the line styles of the paths figure, shared by every panel and its one legend
PATH_STYLES: dict[str, dict[str, Any]] = {
    "ref_x": dict(color="r", lw=1.5, label="DMP reference x_r"),
    "tool": dict(color="b", lw=0.8, label="UR5 tool0 (executed)"),
    "target": dict(color="g", ls=":", lw=1, label="target (true path)"),
}
STAR_LABEL = "target at the run's end"
START_LABEL = "tool start"


def _figure(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path) -> Figure:
    if path is not None:
        fig.savefig(Path(path), dpi=110)
    return fig


def _wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.wrap(text, width)) or text


def _time_series(traces, names, key, ylabel, title=None, mark=None, mark_label=None) -> Figure:
    """One panel per experiment of ``traces[n][key]`` against time; titles wrapped to the panel."""
    fig = _figure((3.2 * len(names), 3.0))
    ax = fig.subplots(1, len(names), squeeze=False)[0]
    for a, n in zip(ax, names, strict=True):
        a.plot(traces[n]["t"], traces[n][key], "k" if mark is None else "b")
        if mark is not None:
            a.axvline(mark(n), color="g", ls="--", lw=0.8, label=mark_label)
        a.set_title(_wrap(title(n), 44) if title else n, fontsize=7 if title else 10)
        a.set_xlabel("t (s)")
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
    if mark_label:
        ax[0].legend(fontsize=7)
    return fig


def deadlines_figure(traces, names, exps, path=None) -> Figure:
    """Fig. 8: the desired deadline T_hat(t) of each experiment (its description as the title)."""
    fig = _time_series(traces, names, "deadline", "T_hat (s)", title=lambda n: f"{n}: {exps[n].description}")
    return _save(fig, path)


def phase_figure(traces, names, exps, path=None) -> Figure:
    """Fig. 10: the polynomial phase s(t), the experiment's desired time dashed."""
    fig = _time_series(
        traces,
        names,
        "s",
        "phase s (polynomial, 1 -> 0)",
        mark=lambda n: exps[n].desired,
        mark_label="desired time",
    )
    return _save(fig, path)


def paths_figure(traces, names, path=None) -> Figure:
    """Fig. 9: the 3-D paths (m, base frame) of each experiment, one legend for all panels."""
    fig = _figure((3.8 * len(names), 4.2))
    for j, n in enumerate(names):
        tr = traces[n]
        a = fig.add_subplot(1, len(names), j + 1, projection="3d")
        for key, style in PATH_STYLES.items():
            a.plot(*tr[key].T, **style)
        a.plot(*tr["tool"][0], "ko", ms=4, label=START_LABEL)
        a.plot(*tr["target"][-1], "g*", ms=10, label=STAR_LABEL)
        a.set_title(n, fontsize=9)
        a.set_xlabel("x (m)", fontsize=7, labelpad=-2)
        a.set_ylabel("y (m)", fontsize=7, labelpad=-2)
        a.set_zlabel("z (m)", fontsize=7, labelpad=-2)
        a.tick_params(labelsize=6, pad=0)
        a.set_box_aspect(None, zoom=0.82)  # room inside the panel for the z label
    handles = [Line2D([], [], **s) for s in PATH_STYLES.values()]
    handles += [
        Line2D([], [], color="k", marker="o", ls="", ms=4, label=START_LABEL),
        Line2D([], [], color="g", marker="*", ls="", ms=10, label=STAR_LABEL),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    return _save(fig, path)


def goal_near_deadline_figure(traces, names, exps, path=None) -> Figure:
    """The last 4 s before each desired time: distance of the target, the goal used and the DMP
    to where the target is at the desired time (mm)."""
    fig = _figure((3.2 * len(names), 3.0))
    ax = fig.subplots(1, len(names), squeeze=False)[0]
    for a, n in zip(ax, names, strict=True):
        tr, T = traces[n], exps[n].desired
        m = (tr["t"] > T - 4.0) & (tr["t"] < T + 1.0)
        gT = tr["target"][np.argmin(np.abs(tr["t"] - T))]
        for key, style, lab in (("target", "g:", "target"), ("goal_used", "k", "goal used"), ("ref_x", "r", "DMP")):
            a.plot(tr["t"][m], 1000 * np.linalg.norm(tr[key][m] - gT, axis=1), style, lw=1, label=lab)
        a.axvline(T, color="g", ls="--", lw=0.8, label="desired time T")
        a.set_title(n, fontsize=9)
        a.set_xlabel("t (s)")
        a.set_ylabel("distance to target at T (mm)")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=6)
    return _save(fig, path)


def pose_figure(pose, path=None) -> Figure:
    """Orientation over time, DMP reference vs tool: angle to the goal orientation, angular
    velocity, and the tracking error, one column per full-pose run (``pose[label] = (row, trace)``)."""
    fig = _figure((4.2 * len(pose), 7.0))
    ax = fig.subplots(3, len(pose), squeeze=False, sharex=True)
    for j, (label, (row, tr)) in enumerate(pose.items()):
        a = ax[0][j]
        a.plot(tr["t"], tr["ref_to_goal"], "r", lw=1.5, label="DMP reference")
        a.plot(tr["t"], tr["tool_to_goal"], "b--", lw=1, label="UR5 tool0")
        a.axvline(40.0, color="g", ls="--", lw=0.8, label="desired time")
        a.set_title(f"E-3, {label}: final {row['final_orientation_error_deg']:.2f} deg", fontsize=9)
        a.set_ylabel("angle to goal orientation (deg)")
        a = ax[1][j]
        for i, c in enumerate("xyz"):
            a.plot(tr["t"], tr["ref_w"][:, i], "rgb"[i], lw=1.5, label=f"DMP w_{c}")
            a.plot(tr["t"], tr["tool_w"][:, i], "k:", lw=0.8)
        a.set_ylabel("angular velocity (rad/s; dotted: tool)")
        a = ax[2][j]
        a.plot(tr["t"], tr["track"], "k", lw=1)
        a.set_ylabel("tool vs reference (deg)")
        a.set_xlabel("t (s)")
        for r in range(3):
            ax[r][j].grid(alpha=0.3)
        ax[0][j].legend(fontsize=7)
        ax[1][j].legend(fontsize=6, ncol=3)
    return _save(fig, path)
