"""Synthesised demonstrations (stored as CSV under models/) and their loader."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .._resources import data_path
from ..dmp._validate import positive
from ..dmp.demo_file import read_demo, write_demo

REACH_CSV = data_path("models", "demo_reach_10s.csv")


def reach_demo(start=(0.583, 0.109, 0.300), goal=(0.35, -0.10, 0.15), duration: float = 10.0,
               rate_hz: float = 60.0, lift: float = 0.08, bulge: float = 0.05, ramp: float = 0.15):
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
    u = t / duration
    v = 1.0 / (1.0 - ramp / 2.0)
    p = np.where(u < ramp, v * u * u / (2 * ramp), v * (u - ramp / 2.0))
    a, b = np.asarray(start, float), np.asarray(goal, float)
    seg = b - a
    horiz = np.array([-seg[1], seg[0], 0.0])
    horiz /= np.linalg.norm(horiz)
    bump = np.sin(np.pi * p)[:, None]
    Y = a + p[:, None] * seg + bump * (lift * np.array([0.0, 0.0, 1.0]) + bulge * horiz)
    return t, Y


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
