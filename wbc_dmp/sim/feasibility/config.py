"""The feasibility check's settings (:class:`SupervisorConfig`, :data:`POLICIES`), the joint limits it
holds a path to (:class:`JointLimitSet`) and the record of one check (:class:`FeasibilityCheck`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

POLICIES = ("feasible", "strict")


@dataclass(frozen=True)
class SupervisorConfig:
    """Settings of the feasibility check and the deadline policy.

    Attributes
    ----------
    policy : {"feasible", "strict"}
        ``"feasible"``: an infeasible deadline is replaced by ``max(T̂, earliest_uniform)``;
        ``"strict"``: the DMP is handed the requested deadline anyway (checked and recorded only).
    n_points : int
        Cartesian points of the remaining path mapped to joint space, >= 4.
    n_grid : int
        Grid points of both bounds along the spline, >= 4.
    n_roll : int
        DMP steps of the rollout to the deadline (its step is ``(T_r − t_c) / n_roll``), >= 20.
    tol : float
        Deadline changes smaller than this (s) do not trigger a check, > 0.
    min_remaining : float
        A rolled-out deadline closer than this (s) is replaced by the one the DMP was on, > 0.
    topp : bool
        Also compute the TOPP-RA bound at each check (tens of ms; see the module docstring).
    a_max : float or None
        Joint acceleration limit (rad/s²) for both bounds; None: none (the torque limit bounds q̈).
    max_iter : int
        Rollouts per check at most (:func:`check`), >= 1.
    skip_factor : float
        Rung 1 (b) of the ladder: no check when the requested remaining time is at least this many times
        the last check's earliest remaining time (shrunk with the phase), >= 1.
    latency : float
        0 (default): the check's decision applies at the tick of the change (synchronous). > 0 (s): a check
        beside the loop, emulated: its result is known ``latency`` later (the flag time too), and until then
        the DMP keeps the deadline it had (a change is not passed on unchecked).
    """

    policy: str = "feasible"
    n_points: int = 50
    n_grid: int = 100
    n_roll: int = 400
    tol: float = 0.05
    min_remaining: float = 0.2
    topp: bool = False
    a_max: float | None = None
    max_iter: int = 4
    skip_factor: float = 10.0
    latency: float = 0.0

    def __post_init__(self):
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        for name, lo in (("n_points", 4), ("n_grid", 4), ("n_roll", 20), ("max_iter", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        for name in ("tol", "min_remaining"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v < math.inf):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.skip_factor, (int, float)) and 1.0 <= self.skip_factor < math.inf):
            raise ValueError(f"skip_factor must be a finite number >= 1, got {self.skip_factor!r}")
        if not (isinstance(self.latency, (int, float)) and 0.0 <= self.latency < math.inf):
            raise ValueError(f"latency must be a finite number >= 0, got {self.latency!r}")
        if self.a_max is not None and not (0.0 < self.a_max < math.inf):
            raise ValueError(f"a_max must be None or a finite number > 0, got {self.a_max!r}")


@dataclass(frozen=True, eq=False)
class JointLimitSet:
    """The limits both bounds respect, arrays of shape (n,).

    ``q_min, q_max`` (rad), ``v_max`` (rad/s), ``tau_max`` (N·m), ``brake_accel`` (rad/s², the viability
    speed limit; None: no viability term), ``a_max`` (rad/s², or None)."""

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    tau_max: np.ndarray | None = None
    brake_accel: np.ndarray | None = None
    a_max: np.ndarray | None = None

    @classmethod
    def of_robot(cls, robot, a_max: float | None = None) -> JointLimitSet:
        """The controller's margined limits of ``robot`` (and its braking acceleration)."""
        lim = robot.limits
        n = robot.nv
        return cls(
            np.array(lim.q_min),
            np.array(lim.q_max),
            np.array(lim.v_max),
            np.array(lim.tau_max),
            np.array(robot.brake_accel),
            None if a_max is None else np.full(n, float(a_max)),
        )

    def velocity_bounds(self, q: np.ndarray) -> np.ndarray:
        """Speed bounds at ``q`` (n,): shape (n, 2), ``[lower, upper]`` (rad/s), viability included."""
        lo, hi = -self.v_max.copy(), self.v_max.copy()
        if self.brake_accel is not None:
            b = self.brake_accel
            hi = np.minimum(hi, np.sqrt(2.0 * b * np.maximum(self.q_max - q, 0.0)))
            lo = np.maximum(lo, -np.sqrt(2.0 * b * np.maximum(q - self.q_min, 0.0)))
        return np.stack([lo, hi], 1)


@dataclass
class FeasibilityCheck:
    """One check at a deadline change (times in s since the start of the run).

    Attributes
    ----------
    t : float                  time of the check (the change)
    requested : float          deadline requested
    rolled : float             deadline the path was rolled out with (``T_r``)
    earliest_uniform : float   earliest feasible deadline of the uniform stretch (inf: none; nan: failed)
    earliest_topp : float      t + TOPP-RA's minimum duration (nan when not computed or failed)
    scale : float              λ*, the uniform stretch factor relative to the rollout
    feasible : bool            ``earliest_uniform <= requested`` (within 1e-9 s)
    adopted : float            deadline handed to the DMP
    binding : str              the constraint that sets λ* ("velocity", "acceleration", "torque", "none")
    wall_ms, topp_ms : float   wall time of the check (TOPP-RA included) and of TOPP-RA alone (ms)
    predicted_arrival : float  when the stretched rollout converges (the DMP's final time it predicts)
    failed : str               why the check failed ("" when it did not)
    iterations : int           rollouts made (see :func:`check`)
    """

    t: float
    requested: float
    rolled: float = math.nan
    earliest_uniform: float = math.nan
    earliest_topp: float = math.nan
    scale: float = math.nan
    feasible: bool = True
    adopted: float = math.nan
    binding: str = ""
    wall_ms: float = math.nan
    topp_ms: float = math.nan
    predicted_arrival: float = math.nan
    failed: str = ""
    iterations: int = 0
