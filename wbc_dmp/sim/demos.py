"""Synthesised demonstrations (stored as CSV under models/) and their loader."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .._resources import data_path
from ..dmp._validate import finite_array, positive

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


def save_demo(path: Path, t: np.ndarray, Y: np.ndarray) -> Path:
    """Write ``t, x, y, z`` columns with a header."""
    path = Path(path)
    np.savetxt(path, np.column_stack([t, Y]), delimiter=",", header="t,x,y,z", comments="", fmt="%.9g")
    return path


def load_demo(path: Path = REACH_CSV):
    """Read a demonstration CSV (header ``t,x,y,...``) -> ``(t (n,), Y (n, d))``."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"path: no demonstration file at {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": reported below
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path.name}: not a CSV of numbers below a header line ({exc})") from None
    data = finite_array(f"demonstration {path.name}", data, 2)
    if data.shape[1] < 2:
        raise ValueError(f"{path.name}: needs a time column and at least one position column")
    if data.shape[0] < 2 or not np.all(np.diff(data[:, 0]) > 0):
        raise ValueError(f"{path.name}: needs two or more rows with strictly increasing times (column t)")
    return data[:, 0], data[:, 1:]
