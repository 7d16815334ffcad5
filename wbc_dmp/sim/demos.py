"""Synthesised demonstrations (stored as CSV under models/) and their loader."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._resources import data_path
from ..dmp.demo_file import read_demo, write_demo
from ..validation import positive

REACH_CSV = data_path("models", "demo_reach_10s.csv")


def reach_demo(
    start=(0.583, 0.109, 0.300),
    goal=(0.35, -0.10, 0.15),
    duration: float = 10.0,
    rate_hz: float = 60.0,
    lift: float = 0.08,
    bulge: float = 0.05,
    ramp: float = 0.15,
):
    """A 3-D reaching demonstration like Fig. 7: from the UR5's home tool pose to a static object.

    The path is the straight segment start -> goal, lifted by ``lift * sin(pi p)`` (m) and bent
    sideways by ``bulge * sin(pi p)`` in the horizontal direction normal to it, p in [0, 1] the
    progress. The progress accelerates uniformly over the first ``ramp`` fraction of the
    duration, then moves at constant speed to the goal (a hand reaching for an object it will
    grasp), sampled at ``rate_hz`` (the tracker's 60 Hz).

    Returns
    -------
    t : (n,) s ; Y : (n, 3) m
    """
    duration = positive("duration", duration)
    n = int(round(duration * positive("rate_hz", rate_hz))) + 1
    t = np.linspace(0.0, duration, n)
    p = _progress(t / duration, ramp)
    a, b = np.asarray(start, float), np.asarray(goal, float)
    seg = b - a
    horiz = np.array([-seg[1], seg[0], 0.0])
    horiz /= np.linalg.norm(horiz)
    bump = np.sin(np.pi * p)[:, None]
    Y = a + p[:, None] * seg + bump * (lift * np.array([0.0, 0.0, 1.0]) + bulge * horiz)
    return t, Y


#: The UR5's home tool0 orientation (w, x, y, z): the approach axis points down.
HOME_ORIENTATION = (0.0, -0.7071067812, 0.7071067812, 0.0)
REACH_POSE_CSV = data_path("models", "demo_reach_pose_10s.csv")


def reach_pose_demo(turn_deg: float = 60.0, axis=(0.3, 0.0, 1.0), q_start=HOME_ORIENTATION, **kwargs):
    """The reach of :func:`reach_demo` with the tool turning as it goes (a grasp): the
    orientation rotates by ``turn_deg`` about the world ``axis``, with the same progress as the
    position, from ``q_start`` (w, x, y, z; default the home tool orientation).

    Returns
    -------
    t : (n,) s ; Y : (n, 3) m ; Q : (n, 4) unit quaternions (w, x, y, z)
    """
    from ..dmp.orientation import quat_exp, quat_mul

    t, Y = reach_demo(**kwargs)
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    p = _progress(t / t[-1], kwargs.get("ramp", 0.15))
    half = 0.5 * np.radians(turn_deg)
    q0 = np.asarray(q_start, float) / np.linalg.norm(q_start)
    Q = np.array([quat_mul(quat_exp(tuple(half * pk * a)), q0) for pk in p])
    return t, Y, Q


def _progress(u, ramp):
    """The progress p(u) of :func:`reach_demo`: uniform acceleration over ``ramp``, then constant speed."""
    v = 1.0 / (1.0 - ramp / 2.0)
    return np.where(u < ramp, v * u * u / (2 * ramp), v * (u - ramp / 2.0))


def save_demo(path: Path, t: np.ndarray, Y: np.ndarray, Q: np.ndarray | None = None) -> Path:
    """Write ``t,x,y,z`` columns with a header (``t,x,y,z,qw,qx,qy,qz`` with quaternions ``Q``
    (n, 4), w first), the format :func:`load_demo` reads."""
    return write_demo(path, t, Y, Q)


def load_demo(path: Path = REACH_CSV):
    """Read a demonstration CSV -> ``(t (n,), Y (n, 3))`` (the positions of a full-pose file too).

    The format and its checks: :mod:`wbc_dmp.dmp.demo_file` (``t,x,y,z`` or
    ``t,x,y,z,qw,qx,qy,qz``; every problem in one ValueError)."""
    t, Y, _ = read_demo(path)
    return t, Y


def load_pose_demo(path: Path = REACH_CSV):
    """Read a demonstration CSV -> ``(t (n,), Y (n, 3), Q (n, 4) or None)``, Q unit quaternions
    (w, x, y, z), hemisphere-continuous."""
    return read_demo(path)
