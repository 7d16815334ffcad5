"""The gate: which tracker samples the estimator may use.

A sample is read (:func:`read_sample`: a finite time, a finite d-vector, never an exception), then
tested against the estimate's prediction: further than ``max_speed dt + jump_floor`` (m) from it is a
*jump* (:func:`is_jump`), ignored but kept as a candidate of a new track (:class:`CandidateTrack`);
``reacquire_samples`` consecutive candidates consistent with each other re-acquire. Rejections are
counted in :class:`GoalFaults`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

__all__ = ["CandidateTrack", "GoalFaults", "is_jump", "read_sample"]


def read_sample(t, sample, d: int):
    """``(t, x, fault)`` of one tracker sample: t as a float, x as a list of d finite floats
    (None when unusable) and the fault kind (None, "bad_time", "missing" or "nonfinite").
    Never raises; a sample whose norm overflows counts as non-finite."""
    if type(t) is not float:
        try:
            t = float(t)
        except (TypeError, ValueError):
            t = math.nan
    if not math.isfinite(t):
        return t, None, "bad_time"
    if sample is None:
        return t, None, "missing"
    if type(sample) is np.ndarray and sample.shape == (d,) and sample.dtype.kind == "f":
        x = sample.tolist()
    else:
        try:
            a = np.asarray(sample, dtype=float)
            x = a.tolist() if a.shape == (d,) else None
        except (TypeError, ValueError):
            x = None
    if x is None or not all(map(math.isfinite, x)) or not math.isfinite(math.hypot(*x)):
        return t, None, "nonfinite"
    return t, x, None


def is_jump(x: list, predicted: list, dt: float, max_speed: float, jump_floor: float) -> bool:
    """Whether sample ``x`` (m, d floats) is further than ``max_speed dt + jump_floor`` from
    ``predicted`` (the estimate brought to the sample's time, ``dt`` s after the last accepted one)."""
    return math.dist(x, predicted) > max_speed * dt + jump_floor


class CandidateTrack:
    """The jump candidates since the last accepted sample: ``(t, x)`` pairs, each consistent with
    the one before (within ``max_speed`` and ``jump_floor``)."""

    def __init__(self):
        self.samples: list = []

    def clear(self) -> None:
        self.samples.clear()

    def __len__(self) -> int:
        return len(self.samples)

    def add(self, t: float, x: list, max_speed: float, jump_floor: float) -> int:
        """Add candidate ``(t, x)``; return how many consecutive consistent candidates there are now
        (0: the same frame as the last one, no evidence of a new track; nothing added)."""
        cand = self.samples
        if cand and t <= cand[-1][0]:
            return 0
        if cand and is_jump(x, cand[-1][1], t - cand[-1][0], max_speed, jump_floor):
            cand.clear()  # not the same new track
        cand.append((t, x))
        return len(cand)


@dataclass
class GoalFaults:
    """Counts of rejected sensor samples; ``events`` keeps the last 256 ``(t, kind)``."""

    nonfinite: int = 0
    missing: int = 0
    jumps: int = 0
    dropouts: int = 0
    bad_time: int = 0
    events: deque = field(default_factory=lambda: deque(maxlen=256))

    @property
    def total(self) -> int:
        return self.nonfinite + self.missing + self.jumps + self.dropouts + self.bad_time
