"""An independent check of every physics step and every control tick of a closed-loop run.

It reads the limits from the Pinocchio model itself (the URDF's ``lowerPositionLimit``,
``upperPositionLimit``, ``velocityLimit``, ``effortLimit``), not from the controller's configuration
or its margins, and it counts on its own, not through the plant's or the controller's counters:

- after each physics step: joint positions inside their limits, speeds below theirs, the applied torque
  below the effort limit, and all of it finite;
- at each control tick: the commanded torque (before the plant's drive saturation) below the effort
  limit and finite, and the reference handed to the controller finite.

A value equal to a limit is inside it; ``tol`` (relative) absorbs round-off.
"""

from __future__ import annotations

import math

import numpy as np


class StepChecker:
    """Counts limit violations and non-finite values; tracks the largest fraction of each limit used.

    Parameters
    ----------
    model : pinocchio.Model
        The robot model the plant integrates (``robot.model``).
    tol : float
        Relative tolerance on every limit (default 1e-9).

    Attributes
    ----------
    limit_violations : int
        Physics steps with a position or velocity outside the URDF's limits, plus physics steps and
        ticks with a torque above the effort limit.
    nonfinite : int
        Physics steps with a non-finite state or applied torque, plus ticks with a non-finite commanded
        torque or reference.
    max_velocity_ratio, max_torque_ratio, max_position_ratio : float
        Largest ``|v_j| / v_max_j``, ``|tau_j| / tau_max_j`` (commanded) and
        ``|q_j - mid_j| / half-range_j`` seen.
    first_violation : float
        Simulated time (s) of the first violation or non-finite value (nan: none).
    steps, ticks : int
        Physics steps and ticks checked.
    """

    def __init__(self, model, tol: float = 1e-9):
        lo = np.array(model.lowerPositionLimit, float)
        hi = np.array(model.upperPositionLimit, float)
        self.n = n = lo.size
        self.q_lo, self.q_hi = lo, hi
        self.v_max = np.array(model.velocityLimit, float)
        self.tau_max = np.array(model.effortLimit, float)
        if not (np.all(hi > lo) and np.all(self.v_max > 0) and np.all(self.tau_max > 0)):
            raise ValueError("model: its URDF limits must have upper > lower, velocity > 0 and effort > 0")
        # |zt - mid| * inv <= 1 inside every limit, zt = [q; v; tau]
        self._mid = np.concatenate([0.5 * (hi + lo), np.zeros(2 * n)])
        self._inv = np.concatenate([2.0 / (hi - lo), 1.0 / self.v_max, 1.0 / self.tau_max])
        self._inv_tau = 1.0 / self.tau_max
        self._w = np.empty(3 * n)
        self._wmax = np.zeros(3 * n)  # the largest fraction of each limit seen
        self._wt = np.empty(n)
        self._lim = 1.0 + tol
        self.reset()

    def reset(self) -> None:
        """Forget everything counted."""
        self.limit_violations = 0
        self.nonfinite = 0
        self.max_torque_ratio = 0.0
        self.first_violation = math.nan
        self.steps = 0
        self.ticks = 0
        self._wmax[:] = 0.0

    @property
    def max_position_ratio(self) -> float:
        return float(self._wmax[: self.n].max())

    @property
    def max_velocity_ratio(self) -> float:
        return float(self._wmax[self.n : 2 * self.n].max())

    @property
    def max_applied_torque_ratio(self) -> float:
        return float(self._wmax[2 * self.n :].max())

    def _flag(self, t: float) -> None:
        if math.isnan(self.first_violation):
            self.first_violation = t

    def physics(self, t: float, zt: np.ndarray) -> None:
        """One physics step: ``zt = [q; v; tau]`` (3n,), the state after it and the torque it applied."""
        w = self._w
        np.subtract(zt, self._mid, out=w)
        np.abs(w, out=w)
        w *= self._inv
        m = float(w.max())  # nan if anything is
        self.steps += 1
        if m <= 1.0:  # the common case: inside every limit
            np.maximum(self._wmax, w, out=self._wmax)
            return
        if not math.isfinite(m) or not np.all(np.isfinite(zt)):
            self.nonfinite += 1
            self._flag(t)
            return
        np.maximum(self._wmax, w, out=self._wmax)
        if m > self._lim:
            self.limit_violations += 1
            self._flag(t)

    def tick(self, t: float, tau_cmd: np.ndarray, ref: np.ndarray) -> None:
        """One control tick: the commanded torque (n,) and the reference handed to the controller."""
        wt = self._wt
        np.abs(tau_cmd, out=wt)
        wt *= self._inv_tau
        tr = float(wt.max())
        self.ticks += 1
        bad = not math.isfinite(tr)
        if not math.isfinite(float(np.dot(ref, ref))) and not np.all(np.isfinite(ref)):
            bad = True
        if bad:
            self.nonfinite += 1
            self._flag(t)
            return
        if tr > self.max_torque_ratio:
            self.max_torque_ratio = tr
        if tr > self._lim:
            self.limit_violations += 1
            self._flag(t)

    def summary(self) -> dict:
        """Plain-Python counts and ratios."""
        return dict(
            limit_violations=self.limit_violations,
            nonfinite=self.nonfinite,
            max_torque_ratio=self.max_torque_ratio,
            max_applied_torque_ratio=self.max_applied_torque_ratio,
            max_velocity_ratio=self.max_velocity_ratio,
            max_position_ratio=self.max_position_ratio,
            first_violation=self.first_violation,
            steps=self.steps,
            ticks=self.ticks,
        )
