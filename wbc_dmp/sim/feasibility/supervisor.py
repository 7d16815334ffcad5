"""The deadline supervisor the closed-loop runner calls once per tick: the decision ladder of
:mod:`wbc_dmp.sim.feasibility` (:class:`DeadlineSupervisor`)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import JointLimitSet, SupervisorConfig
from .earliest import check


@dataclass
class DeadlineSupervisor:
    """Decides, each tick, which deadline the DMP is handed (the ladder of the module docstring).

    Parameters
    ----------
    robot : Robot
    config : SupervisorConfig

    Attributes
    ----------
    checks : deque of FeasibilityCheck  the checks of the run, in order (the last 10,000: a long run stays bounded)
    flag_time : float                   first time a requested deadline was found infeasible (nan: never)
    """

    robot: Any
    config: SupervisorConfig = field(default_factory=SupervisorConfig)
    checks: deque = field(default_factory=lambda: deque(maxlen=10_000))
    flag_time: float = math.nan

    def __post_init__(self):
        if not isinstance(self.config, SupervisorConfig):
            raise ValueError(f"config must be a SupervisorConfig, got {self.config!r}")
        self._limits = JointLimitSet.of_robot(self.robot, self.config.a_max)
        import toppra  # noqa: F401  (imported here, not in the first check: ~0.5 s the loop must not pay)

        self.reset(np.array(self.robot.q0))

    def reset(self, q0: np.ndarray) -> None:
        """A new run from ``q0`` (6,): the orientation held is the tool's there (as the controller's)."""
        self._R_ref = self.robot.tool_placement(q0).rotation.copy()
        self.checks = deque(maxlen=10_000)
        self.flag_time = math.nan
        self._requested = math.nan  # requested deadline last decided on
        self._adopted = math.nan  # deadline handed to the DMP for it
        self._last = None  # (t, earliest_uniform, phase time left) of the last check
        self._adopted_ok = False  # the deadline handed to the DMP was found feasible
        self._pending = None  # (time the result is known, check) of a check beside the loop
        self._hold = math.nan  # deadline held while it runs
        self._handed = math.nan  # deadline handed to the DMP at the last tick
        self._theta_at_check = 0.0  # phase time left at the last check

    def deadline(self, t: float, requested: float, ex, q: np.ndarray) -> float:
        """The deadline (s) to hand the DMP this tick, for the requested one, execution ``ex``, joints ``q``."""
        if (
            self._pending is None
            and abs(requested - self._requested) <= self.config.tol
            and not math.isnan(self._adopted)
        ):
            # rung 0 of _decide, the every-tick case, without the call: what was decided holds
            h = self._adopted if self._adopted != self._requested else requested
        else:
            h = self._decide(t, requested, ex, q)
        self._handed = h
        return h

    def _decide(self, t, requested, ex, q):
        if self._pending is not None:  # a check beside the loop
            t_ready, res = self._pending
            if t < t_ready - 1e-9:
                return self._hold
            self._pending = None
            return self._apply(t, res, ex)
        if abs(requested - self._requested) <= self.config.tol and not math.isnan(self._adopted):
            # rung 0: the DMP keeps what was decided: the requested deadline as it moves, or the adopted one
            return self._adopted if self._adopted != self._requested else requested
        if self._known_feasible(t, requested, ex):
            self._requested, self._adopted = requested, requested  # rung 1
            self._adopted_ok = True
            return requested
        res = check(ex, self.robot, q, self._R_ref, requested, self.config, self._limits)
        self.checks.append(res)
        self._requested = requested
        self._theta_at_check = ex.phase.theta_to(ex.s, ex.phase.delta)
        if self.config.latency > 0.0:
            # the result arrives `latency` later; meanwhile the DMP keeps the deadline it had
            self._pending = (t + self.config.latency, res)
            self._hold = self._handed if not math.isnan(self._handed) else requested
            return self._hold
        return self._apply(t, res, ex)

    def _apply(self, t, res, ex):
        """Rungs 2-4 for the check ``res`` (made at ``res.t``), known at time ``t``."""
        requested = res.requested
        if res.failed:
            self._adopted, self._adopted_ok = requested, False  # rung 4
            return requested
        if math.isfinite(res.earliest_uniform):
            self._last = (res.t, res.earliest_uniform, self._theta_at_check)
        if not res.feasible and math.isnan(self.flag_time):
            self.flag_time = t  # rung 3
        self._adopted = res.adopted
        self._adopted_ok = res.feasible or res.adopted > requested
        return res.adopted

    def _known_feasible(self, t: float, requested: float, ex) -> bool:
        """Rung 1, no check needed: (a) the requested deadline is later than the one the DMP is on, which
        was found feasible (a slower stretch of a feasible plan); or (b) its remaining time is at least
        ``skip_factor`` times the last check's earliest remaining time, shrunk with the phase time left
        since (the remaining path is a suffix of the checked one; the factor covers what a check at the
        change itself would add: the change's own step bends the path, which moved the stress run's
        earliest remaining time from 0.75 to 1.51 s, and a moving goal moves the path)."""
        if self._last is None:
            return False
        if not math.isnan(self._adopted) and requested >= self._adopted and self._adopted_ok:
            return True
        t_c, E, theta_c = self._last
        if theta_c <= 0.0:
            return False
        left = (E - t_c) * ex.phase.theta_to(ex.s, ex.phase.delta) / theta_c
        return requested - t >= self.config.skip_factor * left

    # ---------------------------------------------------------------- summary of a run
    @property
    def deadline_feasible(self) -> bool:
        """No requested deadline of the run was found infeasible."""
        return math.isnan(self.flag_time)

    @property
    def earliest_feasible_time(self) -> float:
        """earliest_uniform of the last check that ran (s since the start; nan: none)."""
        ok = [c for c in self.checks if not c.failed]
        return ok[-1].earliest_uniform if ok else math.nan
