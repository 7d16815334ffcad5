"""Demonstration files: ``t,x,y,z`` (position) or ``t,x,y,z,qw,qx,qy,qz`` (full pose), validated.

Format: one header line naming the columns, exactly one of::

    t,x,y,z                      seconds, metres
    t,x,y,z,qw,qx,qy,qz          ... and a unit quaternion, scalar first (w, x, y, z)

then one comma-separated row of numbers per sample; any consistent start time (it is shifted to
0); blank lines are skipped. Every problem found is reported, one clause each, in a single
ValueError: missing or extra columns, rows with the wrong number of fields, text that is not a
number, non-finite values, non-increasing or duplicate times, quaternions further than
:data:`~.orientation.UNIT_NORM_TOL` from unit norm, fewer than :data:`MIN_SAMPLES` samples, and a
start and end closer than :data:`MIN_DISPLACEMENT` (the roto-dilation (8) that places the movement
between a new start and goal divides by that distance). Sign flips between consecutive
quaternions (q and -q are the same rotation) are undone silently; norms within the tolerance are
normalised.

Units: positions are metres in the robot's base frame. A file whose movement spans more than
:data:`MAX_EXTENT` along an axis, or whose start or end lies farther than :data:`MAX_DISTANCE` from
the base, is refused as implausible for an arm in metres (the likely cause named: millimetres). The
DMP itself is invariant to the demonstration's scale and position (the roto-dilation (8) places it
between the run's start and goal); a closed loop uses the raw coordinates of its end point only (the
object's position when it was recorded: the simulated hand moves about it, and it is the goal until
the tracker's first sample), which is why the units matter.

:func:`read_target` reads a recorded target path (``t,x,y,z``) with the same checks, save the
start-to-end distance (a target may stand still).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .orientation import UNIT_NORM_TOL, continuous_hemisphere

__all__ = [
    "POSITION_COLUMNS",
    "POSE_COLUMNS",
    "MIN_SAMPLES",
    "MIN_DISPLACEMENT",
    "MAX_EXTENT",
    "MAX_DISTANCE",
    "read_demo",
    "read_target",
    "write_demo",
]

POSITION_COLUMNS = ("t", "x", "y", "z")
POSE_COLUMNS = POSITION_COLUMNS + ("qw", "qx", "qy", "qz")
#: Fewest samples a demonstration may have (the fit differentiates twice, second order).
MIN_SAMPLES = 5
#: Smallest start-to-end distance (m) of a demonstration.
MIN_DISPLACEMENT = 1e-3
#: Largest span (m) of a demonstration or target path along any axis: more is no arm's movement in metres.
MAX_EXTENT = 2.0
#: Farthest a demonstration's start or end, or a target path's point, may lie from the base origin (m).
MAX_DISTANCE = 3.0
_SHOW = 3  # problems of one kind listed before "and N more"


def _header_problems(cols: list[str]) -> list[str]:
    names = set(cols)
    want = POSE_COLUMNS if names & set(POSE_COLUMNS[4:]) else POSITION_COLUMNS
    missing = [c for c in want if c not in names]
    extra = [c for c in cols if c not in want]
    out = []
    if missing:
        out.append(f"missing column(s) {', '.join(missing)}")
    if extra:
        out.append(f"extra column(s) {', '.join(repr(c) for c in extra)}")
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        out.append(f"column(s) named twice: {', '.join(dup)}")
    if not out and tuple(cols) != want:
        out.append(f"columns must be in the order {','.join(want)}, got {','.join(cols)}")
    if out:
        out[-1] += f" (the header must be {','.join(POSITION_COLUMNS)} or {','.join(POSE_COLUMNS)})"
    return out


def _listed(items: list[str]) -> str:
    more = len(items) - _SHOW
    return ", ".join(items[:_SHOW]) + (f" and {more} more" if more > 0 else "")


def read_demo(
    path, min_displacement: float = MIN_DISPLACEMENT, pose: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Read and validate a demonstration file.

    Parameters
    ----------
    path : str or Path
    min_displacement : float
        Smallest start-to-end distance (m); 0 for a path that may stand still (:func:`read_target`).
    pose : bool
        Whether the full-pose columns are allowed (False: ``t,x,y,z`` only).

    Returns
    -------
    t : array, shape (n,)
        Times (s), as in the file (strictly increasing).
    Y : array, shape (n, 3)
        Positions (m).
    Q : array, shape (n, 4) or None
        Unit quaternions (w, x, y, z), normalised and hemisphere-continuous; None for a
        position-only file.

    Raises
    ------
    ValueError
        ``"<name>: <problem>; <problem>..."``, every problem found (or ``"path: no
        demonstration file at ..."``).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no demonstration file at {path}")
    name = path.name
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{name}: cannot be read as text ({exc})") from None
    lines = [(k + 1, ln.strip()) for k, ln in enumerate(text.splitlines()) if ln.strip()]
    if not lines:
        raise ValueError(
            f"{name}: empty; needs a header line {','.join(POSITION_COLUMNS)} "
            f"or {','.join(POSE_COLUMNS)} and rows of numbers"
        )
    cols = [c.strip() for c in lines[0][1].split(",")]
    problems = _header_problems(cols)
    if not problems and not pose and len(cols) != len(POSITION_COLUMNS):
        problems.append(f"the header must be {','.join(POSITION_COLUMNS)} (no orientation), got {','.join(cols)}")
    if problems:
        raise ValueError(f"{name}: " + "; ".join(problems))
    nc = len(cols)
    rows, bad_count, bad_text, nonfinite = [], [], [], []
    for lineno, ln in lines[1:]:
        fields = [f.strip() for f in ln.split(",")]
        if len(fields) != nc:
            bad_count.append(f"line {lineno} has {len(fields)}")
            continue
        vals = []
        for c, f in zip(cols, fields, strict=False):
            try:
                v = float(f)
            except ValueError:
                bad_text.append(f"line {lineno} column {c}: {f!r}")
                v = math.nan
            else:
                if not math.isfinite(v):
                    nonfinite.append(f"line {lineno} column {c}: {f}")
            vals.append(v)
        rows.append((lineno, vals))
    if bad_count:
        problems.append(f"rows must have {nc} fields like the header: {_listed(bad_count)}")
    if bad_text:
        problems.append(f"not a number: {_listed(bad_text)}")
    if nonfinite:
        problems.append(f"non-finite values (NaN or inf): {_listed(nonfinite)}")
    if len(rows) < MIN_SAMPLES:
        problems.append(f"{len(rows)} sample(s); a demonstration needs at least {MIN_SAMPLES}")
    if not rows:
        raise ValueError(f"{name}: " + "; ".join(problems))
    linenos = [r[0] for r in rows]
    data = np.array([r[1] for r in rows], dtype=float)
    t = data[:, 0].tolist()
    dup, back = [], []
    for k in range(1, len(t)):
        if not (math.isfinite(t[k]) and math.isfinite(t[k - 1])):
            continue
        if t[k] == t[k - 1]:
            dup.append(f"t = {t[k]!r} at lines {linenos[k - 1]} and {linenos[k]}")
        elif t[k] < t[k - 1]:
            back.append(f"line {linenos[k]} (t = {t[k]!r} after {t[k - 1]!r})")
    if dup:
        problems.append(f"duplicate times: {_listed(dup)}")
    if back:
        problems.append(f"times must increase: {_listed(back)}")
    t = data[:, 0]
    Y = data[:, 1:4]
    Q = data[:, 4:8] if nc == 8 else None
    if Q is not None:
        norms = np.linalg.norm(Q, axis=1)
        far = [
            f"line {linenos[k]} (|q| = {norms[k]:.6g})"
            for k in range(len(norms))
            if math.isfinite(norms[k]) and abs(norms[k] - 1.0) > UNIT_NORM_TOL
        ]
        if far:
            problems.append(f"quaternions must have unit norm (within {UNIT_NORM_TOL}): {_listed(far)}")
    if np.all(np.isfinite(Y[[0, -1]])):
        dist = float(np.linalg.norm(Y[-1] - Y[0]))
        if dist < min_displacement:
            problems.append(
                f"start and end are {dist:.3g} m apart; at least {min_displacement} m is needed to "
                "scale the movement to a new start and goal (eq. 8)"
            )
    problems += metre_problems(Y)
    if problems:
        raise ValueError(f"{name}: " + "; ".join(problems))
    if Q is not None:
        Q = continuous_hemisphere(Q / np.linalg.norm(Q, axis=1)[:, None])
    return t, np.ascontiguousarray(Y), Q


def metre_problems(Y) -> list[str]:
    """Why positions ``Y`` (n, 3) are implausible for an arm in metres (:data:`MAX_EXTENT`,
    :data:`MAX_DISTANCE`), one clause each naming millimetres as the likely cause; [] when plausible.
    Non-finite rows are left to the other checks."""
    Y = np.asarray(Y, float)
    fin = Y[np.all(np.isfinite(Y), axis=1)]
    if not len(fin):
        return []
    out = []
    span = np.ptp(fin, axis=0)
    axis = int(np.argmax(span))
    hint = "is the file in millimetres? positions must be in metres (divide by 1000)"
    if span[axis] > MAX_EXTENT:
        out.append(
            f"the movement spans {span[axis]:.4g} m along {'xyz'[axis]}, more than the {MAX_EXTENT:g} m any arm "
            f"reaches: {hint}"
        )
    far = [(k, float(np.linalg.norm(fin[k]))) for k in (0, len(fin) - 1)]
    far = [(k, d) for k, d in far if d > MAX_DISTANCE]
    if far and not out:
        k, d = far[0]
        where = "start" if k == 0 else "end"
        out.append(
            f"its {where} ({', '.join(f'{v:.4g}' for v in fin[k])}) is {d:.4g} m from the robot's base, more than "
            f"{MAX_DISTANCE:g} m: {hint}"
        )
    return out


def read_target(path) -> tuple[np.ndarray, np.ndarray]:
    """Read and validate a recorded target path: a ``t,x,y,z`` file (s, m, robot base frame) with the checks
    of :func:`read_demo` (finite numbers, strictly increasing times, at least :data:`MIN_SAMPLES` rows,
    positions plausible in metres), a path that stands still allowed. Returns ``t (n,)``, ``X (n, 3)``."""
    t, X, _ = read_demo(path, min_displacement=0.0, pose=False)
    return t, X


def write_demo(path, t, Y, Q=None) -> Path:
    """Write a demonstration file (``t,x,y,z`` or, with ``Q`` (n, 4) w-first, the full pose)."""
    path = Path(path)
    cols = [np.asarray(t, float)[:, None], np.asarray(Y, float)]
    header: tuple[str, ...] = POSITION_COLUMNS
    if Q is not None:
        cols.append(np.asarray(Q, float))
        header = POSE_COLUMNS
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    return path
