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
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .orientation import UNIT_NORM_TOL, continuous_hemisphere

__all__ = ["POSITION_COLUMNS", "POSE_COLUMNS", "MIN_SAMPLES", "MIN_DISPLACEMENT", "read_demo", "write_demo"]

POSITION_COLUMNS = ("t", "x", "y", "z")
POSE_COLUMNS = POSITION_COLUMNS + ("qw", "qx", "qy", "qz")
#: Fewest samples a demonstration may have (the fit differentiates twice, second order).
MIN_SAMPLES = 5
#: Smallest start-to-end distance (m) of a demonstration.
MIN_DISPLACEMENT = 1e-3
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


def read_demo(path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Read and validate a demonstration file.

    Parameters
    ----------
    path : str or Path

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
        if dist < MIN_DISPLACEMENT:
            problems.append(
                f"start and end are {dist:.3g} m apart; at least {MIN_DISPLACEMENT} m is needed to "
                "scale the movement to a new start and goal (eq. 8)"
            )
    if problems:
        raise ValueError(f"{name}: " + "; ".join(problems))
    if Q is not None:
        Q = continuous_hemisphere(Q / np.linalg.norm(Q, axis=1)[:, None])
    return t, np.ascontiguousarray(Y), Q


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
