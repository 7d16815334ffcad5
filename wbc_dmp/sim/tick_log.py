"""What one closed-loop run logged, one row per control tick (:class:`RunLog`), and counts read from it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..control import TickStatus
from ..tracking import FrontEndEvents


@dataclass
class RunLog:
    """Everything one closed-loop run logged, one row per control tick.

    Attributes
    ----------
    t : (n,) s             tick time
    q, v : (n, 6)          joint state at the tick (rad, rad/s)
    tau : (n, 6)           torque commanded (N·m)
    tool : (n, 3)          tool0 position at the tick (m)
    ref_x, ref_xd, ref_xdd : (n, 3)   DMP reference (m, m/s, m/s²) at the tick's time
    ff_xdd : (n, 3)        feedforward acceleration handed to the controller (m/s²): the reference's
                           mean acceleration over the tick (``feedforward="tick"``) or ``ref_xdd``
    target : (n, 3)        true target position
    goal_meas : (n, 3)     target position estimated from the sensor (before eq. 22)
    goal_used : (n, 3)     goal used by the DMP (eq. 22, projected, governed)
    goal_vel : (n, 3)      velocity fed to (21) (m/s)
    orientation_error_deg : (n,)   angle between the tool orientation and its start orientation (deg)
    orientation_tracking_error_deg : (n,)   angle between the tool orientation and the orientation
                           reference of the tick (deg): the DMP's for a full-pose DMP, else the start one
    ref_q : (n, 4)         orientation reference (w, x, y, z) (full-pose DMP; else the start orientation)
    ref_w : (n, 3)         reference angular velocity (rad/s, world; zeros without orientation DMP)
    tool_q : (n, 4)        tool0 orientation (w, x, y, z), same hemisphere as ref_q
    tool_w : (n, 3)        tool0 angular velocity (rad/s, world)
    s, tau_dmp, deadline : (n,)
    status : (n,) int      TickStatus of the QP
    tick_us : (n,)         wall time of the control tick (estimate -> DMP -> PID -> QP -> torque), µs;
                           the simulated tracker itself (target motion, noise) is not timed
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    tool: np.ndarray
    ref_x: np.ndarray
    ref_xd: np.ndarray
    ref_xdd: np.ndarray
    target: np.ndarray
    goal_meas: np.ndarray
    goal_used: np.ndarray
    s: np.ndarray
    tau_dmp: np.ndarray
    deadline: np.ndarray
    status: np.ndarray
    tick_us: np.ndarray
    goal_vel: np.ndarray | None = None
    orientation_error_deg: np.ndarray | None = None
    orientation_tracking_error_deg: np.ndarray | None = None
    ref_q: np.ndarray | None = None
    ref_w: np.ndarray | None = None
    tool_q: np.ndarray | None = None
    tool_w: np.ndarray | None = None
    goal_orientation: np.ndarray | None = None
    """Goal orientation (w, x, y, z) of the run: the placed demonstration's final one for a
    full-pose DMP, the start orientation otherwise."""
    q0_tool: np.ndarray | None = None
    """Tool orientation (w, x, y, z) at t = 0."""
    dmp_final_time: float | None = None
    deadline_missed: bool = False
    plant_record: dict = field(default_factory=dict)
    sensor_faults: dict = field(default_factory=dict)
    frontend: FrontEndEvents | None = None
    """What the tracker front-end did (lost, re-acquired, projected; fault counts)."""
    x0: np.ndarray | None = None
    """Tool position at t = 0 (m), shape (3,)."""
    control_rate_hz: float = 0.0
    wall_s: float = 0.0
    stage_us: np.ndarray | None = None
    """With ``profile=True``: (n, len(stage_names)) µs per stage of each tick: ``sense`` (the
    deadline supervisor, the goal from the tracker's new samples), ``dmp`` (the DMP's step and the
    command made of it), then the controller's stages (:data:`wbc_dmp.control.STAGES`)."""
    stage_names: tuple = ()
    deadline_requested: np.ndarray | None = None
    """(n,) s: the deadline asked for at each tick (``deadline`` is the one the DMP was handed)."""
    feasibility: list = field(default_factory=list)
    reference_faults: int = 0
    """Ticks whose DMP reference was not finite (replaced by the last valid position, at rest)."""
    deadline_faults: int = 0
    """Ticks whose requested deadline was not a time > 0: NaN / inf (the last valid one held) or <= 0
    (already past: handed on as ``MIN_DEADLINE``, which the DMP treats as any past deadline)."""
    ticks: int = 0
    """Ticks run (the rows of a full log; a ``record="last"`` log keeps one)."""
    """With a deadline supervisor: its :class:`~wbc_dmp.sim.feasibility.FeasibilityCheck` records."""
    deadline_feasible: bool | None = None
    earliest_feasible_time: float = math.nan
    flag_time: float = math.nan
    """First tick time at which a requested deadline was found infeasible (s; nan: never or not checked)."""
    ff_xdd: np.ndarray | None = None
    """(n, 3) m/s²: the feedforward acceleration the controller was handed (module docstring)."""
    feedforward: str = ""
    """The run's feedforward, one of :data:`FEEDFORWARDS`."""

    @classmethod
    def empty(cls, n: int) -> RunLog:
        a = lambda *shape: np.full((n, *shape), np.nan)  # noqa: E731
        return cls(
            a(),
            a(6),
            a(6),
            a(6),
            a(3),
            a(3),
            a(3),
            a(3),
            a(3),
            a(3),
            a(3),
            a(),
            a(),
            a(),
            np.zeros(n, dtype=np.int8),
            a(),
            a(3),
            a(),
            ff_xdd=a(3),
        )

    #: per-run arrays (not one row per tick), left alone by :meth:`truncate`
    _PER_RUN = ("x0", "goal_orientation", "q0_tool")

    def truncate(self, n: int) -> None:
        for k, v in list(self.__dict__.items()):
            if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] > n and k not in self._PER_RUN:
                setattr(self, k, v[:n])

    # ---------------------------------------------------------------- metrics
    def tracking_error(self) -> np.ndarray:
        """|x_ref(t) - x_tool(t)| at each tick (m): the reference the tick tracked, at its own time."""
        return np.linalg.norm(self.ref_x - self.tool, axis=1)

    def final_orientation_error_deg(self) -> float:
        """Angle (deg) between the tool orientation and the goal orientation at the final time:
        the DMP's final time (its first convergence), or the last tick if it never converged."""
        if self.tool_q is None or self.goal_orientation is None:
            return math.nan
        k = len(self.t) - 1
        if self.dmp_final_time is not None:
            k = min(int(np.searchsorted(self.t, self.dmp_final_time - 1e-9)), k)
        d = abs(float(self.tool_q[k] @ self.goal_orientation))
        return math.degrees(2.0 * math.acos(min(d, 1.0)))

    def robot_final_time(self, mu: float = 0.01) -> float | None:
        """First tick time with ``|target - tool| < mu |target - tool_0|`` (s), or None."""
        err = np.linalg.norm(self.target - self.tool, axis=1)
        ref = mu * np.linalg.norm(self.target - self.tool[0], axis=1)
        k = np.nonzero(err < ref)[0]
        return float(self.t[k[0]]) if k.size else None


def qp_failures(log: RunLog) -> int:
    """Ticks on which the QP did not solve at the first attempt (any fallback)."""
    return int(np.count_nonzero(log.status != int(TickStatus.SOLVED)))
