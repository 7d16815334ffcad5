"""Moving-goal estimate (eq. 22) and goal velocity from noisy, intermittent position samples."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..validation import positive

_TWO_PI = 2.0 * math.pi


def goal_estimate(
    x_g: np.ndarray, xd_g: np.ndarray, t: float, deadline: float, out: np.ndarray | None = None
) -> np.ndarray:
    """Estimated final goal ``x_g + xd_g (T_hat - t) t / T_hat`` (eq. 22).

    Parameters
    ----------
    x_g, xd_g : array, shape (d,)
        Measured goal position (m) and velocity (m/s).
    t : float
        Elapsed time (s).
    deadline : float
        Current desired execution time T_hat (s), > 0.
    out : array, shape (d,), optional

    Notes
    -----
    The remaining time ``T_hat - t`` is clamped at zero: past the deadline the printed formula
    would extrapolate backwards along the goal's path (NOTES.md).
    """
    k = goal_estimate_gain(t, deadline)
    if out is None:
        return x_g + k * xd_g
    np.multiply(xd_g, k, out=out)
    out += x_g
    return out


def goal_estimate_gain(t: float, deadline: float) -> float:
    """The factor ``max(T_hat - t, 0) t / T_hat`` (s) of eq. (22): ``x_g + gain xd_g``."""
    return max(deadline - t, 0.0) * t / deadline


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


class GoalEstimator:
    """Goal position and velocity from a position sensor (an optical tracker at ~60 Hz).

    Position is low-passed lightly; velocity is a first-order filtered finite difference. Bad
    samples never raise: a NaN/inf sample or one that implies a speed above ``max_speed`` is
    rejected (the last valid estimate is held) and counted in :attr:`faults`; after
    ``hold_timeout`` seconds without a valid sample, the velocity estimate decays to zero.

    Parameters
    ----------
    d : int
        Number of coordinates.
    velocity_cutoff_hz : float
        Cut-off of the velocity filter (Hz).
    position_cutoff_hz : float
        Cut-off of the position filter (Hz); ``inf`` passes samples through.
    max_speed : float
        Samples implying a faster motion than this (m/s) are rejected as jumps.
    hold_timeout : float
        Time (s) after which a silent sensor is a dropout and the velocity is zeroed.
    """

    def __init__(
        self,
        d: int,
        velocity_cutoff_hz: float = 3.0,
        position_cutoff_hz: float = math.inf,
        max_speed: float = 3.0,
        hold_timeout: float = 0.25,
    ):
        if int(d) < 1:
            raise ValueError(f"d must be >= 1, got {d!r}")
        self.d = int(d)
        self.velocity_cutoff_hz = (
            positive("velocity_cutoff_hz", velocity_cutoff_hz) if math.isfinite(velocity_cutoff_hz) else math.inf
        )
        self.position_cutoff_hz = (
            math.inf if position_cutoff_hz == math.inf else positive("position_cutoff_hz", position_cutoff_hz)
        )
        self.max_speed = positive("max_speed", max_speed)
        self.hold_timeout = positive("hold_timeout", hold_timeout)
        self.position = np.full(self.d, np.nan)
        """Goal position estimate (m), shape (d,); NaN until the first valid sample. An output:
        writing it does not change the filter (its state is kept separately)."""
        self.velocity = np.zeros(self.d)
        """Goal velocity estimate (m/s), shape (d,). An output, like :attr:`position`."""
        self.reset()

    @property
    def valid(self) -> bool:
        """True once one valid sample has been received."""
        return self._valid

    def reset(self) -> None:
        """Forget every sample (a new run)."""
        self.position[:] = np.nan
        self.velocity[:] = 0.0
        self.faults = GoalFaults()
        # the filter state as lists of floats: for a handful of coordinates scalar arithmetic
        # costs less than numpy's calls (this runs once per sensor sample, inside the tick)
        self._valid = False
        self._pos = [math.nan] * self.d
        self._vel = [0.0] * self.d
        self._raw = [math.nan] * self.d
        self._t_last = -math.inf
        self._dropout = False

    def _fault(self, t: float, kind: str) -> bool:
        setattr(self.faults, kind, getattr(self.faults, kind) + 1)
        self.faults.events.append((t, "jump" if kind == "jumps" else kind))
        self.check_timeout(t)
        return False

    def update(self, t: float, sample) -> bool:
        """Feed one sample taken at time ``t``; return whether it was accepted.

        Never raises: a sample that is missing (None), malformed, not finite or stamped with a
        non-finite time is counted in :attr:`faults` and ignored.
        """
        t, x, kind = read_sample(t, sample, self.d)
        if kind == "bad_time":
            self.faults.bad_time += 1
            self.faults.events.append((t, "bad_time"))
            return False
        if kind is not None:
            return self._fault(t, kind)
        if not self._valid:
            self._valid = True
            self._pos = list(x)
            self._raw = x
            self.position[:] = x
            self._t_last = t
            return True
        dt = t - self._t_last
        if dt <= 0.0:
            return False
        raw = self._raw
        if math.dist(x, raw) > self.max_speed * dt + 1e-3:
            return self._fault(t, "jumps")
        a_v = 1.0 - math.exp(-_TWO_PI * self.velocity_cutoff_hz * dt)  # 1 for an infinite cut-off
        vel = self._vel
        if self._dropout:
            vel = [0.0] * self.d
            a_v = 1.0 if dt < 2 * self.hold_timeout else 0.0
            self._dropout = False
        self._vel = vel = [v + a_v * ((xi - r) / dt - v) for xi, r, v in zip(x, raw, vel, strict=True)]
        self.velocity[:] = vel
        if self.position_cutoff_hz == math.inf:
            pos = x  # passed through exactly
        else:
            a_p = 1.0 - math.exp(-_TWO_PI * self.position_cutoff_hz * dt)
            pos = [p + a_p * (xi - p) for xi, p in zip(x, self._pos, strict=True)]
        self._pos = pos
        self.position[:] = pos
        self._raw = x
        self._t_last = t
        return True

    def check_timeout(self, t: float) -> None:
        """Declare a dropout (velocity zeroed, position held) when the sensor has been silent."""
        if self.valid and not self._dropout and t - self._t_last > self.hold_timeout:
            self._dropout = True
            self.velocity[:] = 0.0
            self._vel = [0.0] * self.d
            self.faults.dropouts += 1
            self.faults.events.append((t, "dropout"))
