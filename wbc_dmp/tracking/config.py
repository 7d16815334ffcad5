"""The tracker front-end's parameters (:class:`FrontEndConfig`, SI units)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..validation import choice, positive
from .prediction import PREDICTION_HORIZON

__all__ = ["FrontEndConfig"]


@dataclass(frozen=True)
class FrontEndConfig:
    """Parameters of :class:`TrackerFrontEnd` (SI units; defaults: a 60 Hz optical tracker on a
    hand-moved object).

    Attributes
    ----------
    estimator : {"kalman_ca", "kalman_cv", "lowpass"}
    feedback : {"goal_used", "measured", "none"}
        Velocity fed to (21); ``"none"`` also turns (22) off (the goal is the position estimate).
    noise_std : float
        Tracker position noise (m, 1 sigma); the Kalman filter's R = noise_std².
    jerk_psd : float
        Process noise of ``"kalman_ca"``: white jerk of this spectral density (m²/s⁵). The
        default, 1e-6, is a hand moving an object slowly (0.01-0.06 Hz, <= 0.05 m/s: jerks of a
        few mm/s³) with an order of magnitude to spare.
    accel_psd : float
        Process noise of ``"kalman_cv"``: white acceleration (m²/s³).
    speed_prior, accel_prior : float
        Standard deviations of the target's speed (m/s) and acceleration (m/s²) assumed at
        (re-)acquisition: the velocity comes from fresh samples, shrunk towards zero.
    velocity_trust : float
        The Kalman velocity (and acceleration) of a fresh track is used -- by (22), (21) and
        the jump gate -- once its standard deviation has fallen below this (m/s); until then
        they count as zero (the first few samples' differences are noise, tens of mm/s).
    velocity_cutoff_hz : float
        Cut-off of the ``"lowpass"`` velocity filter (Hz).
    max_speed, jump_floor : float
        A sample further than ``max_speed dt + jump_floor`` (m) from the prediction is a jump.
    reacquire_samples : int
        Consecutive, mutually consistent jump candidates that start a new track.
    lost_timeout : float
        Silence (s) after which the tracker is lost: 9 periods at 60 Hz. A sensor losing 20 % of
        its samples at random stays silent that long with probability 0.2^9 ~ 5e-7 per sample.
    velocity_decay : float
        Time constant (s) of the velocity's decay to zero once lost.
    goal_accel_max : float or None
        The governor's bound on the goal's acceleration (m/s²); None switches it off (the goal
        estimate is handed to the DMP as it is, at the sensor's rate). For (21) with
        ``D = 2 sqrt(K)`` the map from the goal's acceleration to the reference's is
        ``(D s + K) / (s² + D s + K)`` (phase time; time scaling leaves an acceleration-to-
        acceleration map unchanged), whose impulse response has L1 norm ``1 + 2 e⁻² = 1.27``: the
        goal's motion adds at most 1.27 ``goal_accel_max`` to ``|ẍ_ref|``, whatever the target
        does (:func:`goal_acceleration_gain`). 1 m/s² -> 1.27 m/s², 4 % of the 34 m/s² that the
        UR5's margined torques guarantee at the tool in every direction at its home pose
        (:func:`wbc_dmp.robot.workspace.tool_acceleration_capability`).
    goal_speed_max : float
        The governor's bound on the goal's speed (m/s).
    goal_filter_hz : float
        Bandwidth of the governor's critically damped goal filter (Hz); with the estimate's
        velocity fed forward it lags a target accelerating at a by ``a / ω²`` only.
    push_accel, push_period : float
        Between estimates the governor's goal is handed to the DMP when holding the last one
        would change the reference's acceleration by more than ``push_accel`` (m/s²:
        ``K |Δg| / τ² + D |Δġ| / τ``), else at most every ``push_period`` (s, the sensor's
        period). A goal update costs the DMP a new forcing evaluation (~10 µs with its goal
        frame); with a hand-moved target and tau ~ 4 s it happens at the sensor's rate, as without
        the governor, and at every tick while the goal slews or tau is small. The bound on the
        goal's part of ``|ẍ_ref|`` becomes ``1.27 goal_accel_max + push_accel``.
    prediction : {"eq22_smooth", "eq22", "none"}
        Gain of (22), see :meth:`TrackerFrontEnd._gain`; ``"none"``: k = 0 (the goal is the
        target's current position, its velocity still fed to (21)).
    goal_accel_feedback : bool
        Also feed the governed goal's acceleration to (21) (module docstring); off without the
        governor (``goal_accel_max=None``) and in :meth:`paper`.
    prediction_horizon : float
        The largest horizon (s) over which (22) extrapolates the velocity estimate; ``math.inf``: (22)
        as printed, whose horizon grows with the deadline (for a deadline much longer than the run it
        is the elapsed time) and, at a long deadline, drove the reference out of reach. The default,
        12.5 s, leaves (22) exactly as printed for every deadline up to 50 s (the paper's longest);
        see :func:`wbc_dmp.dmp.goal.prediction_gain`.
    smooth_time : float
        ``t_b`` of ``"eq22_smooth"`` (s). A DMP following a goal whose speed rises to v over t_b
        lags it by ``τ² v / (K t_b)``: 2 s keeps that below 1 mm for the fastest hand target of
        the experiments (0.035 m/s) at their largest tau (6.25 s).
    """

    estimator: str = "kalman_ca"
    feedback: str = "goal_used"
    noise_std: float = 0.00025
    jerk_psd: float = 1e-6
    accel_psd: float = 1e-5
    speed_prior: float = 0.1
    accel_prior: float = 0.05
    velocity_trust: float = 0.005
    velocity_cutoff_hz: float = 1.0
    max_speed: float = 3.0
    jump_floor: float = 1e-3
    reacquire_samples: int = 3
    lost_timeout: float = 0.15
    velocity_decay: float = 0.2
    goal_accel_max: float | None = 1.0
    goal_speed_max: float = 0.25
    goal_filter_hz: float = 1.0
    push_accel: float = 0.05
    push_period: float = 1.0 / 60.0
    prediction: str = "eq22_smooth"
    prediction_horizon: float = PREDICTION_HORIZON
    smooth_time: float = 2.0
    goal_accel_feedback: bool = True

    def __post_init__(self):
        choice("estimator", self.estimator, {"kalman_ca", "kalman_cv", "lowpass"})
        choice("feedback", self.feedback, {"goal_used", "measured", "none"})
        choice("prediction", self.prediction, {"eq22", "eq22_smooth", "none"})
        if not isinstance(self.goal_accel_feedback, bool):
            raise ValueError(f"goal_accel_feedback must be True or False, got {self.goal_accel_feedback!r}")
        for name in (
            "noise_std",
            "jerk_psd",
            "accel_psd",
            "speed_prior",
            "accel_prior",
            "velocity_trust",
            "velocity_cutoff_hz",
            "max_speed",
            "jump_floor",
            "lost_timeout",
            "velocity_decay",
            "smooth_time",
            "goal_speed_max",
            "goal_filter_hz",
            "push_accel",
            "push_period",
        ):
            positive(name, getattr(self, name))
        r = self.reacquire_samples
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1:
            raise ValueError(f"reacquire_samples must be an integer >= 1, got {r!r}")
        if self.goal_accel_max is not None:
            positive("goal_accel_max", self.goal_accel_max)
        h = self.prediction_horizon
        if isinstance(h, bool) or not isinstance(h, (int, float, np.floating)) or not h > 0.0:
            raise ValueError(f"prediction_horizon must be a number > 0 (math.inf: as printed), got {h!r}")

    @classmethod
    def paper(cls, **overrides) -> FrontEndConfig:
        """The printed pairing of (21) with (22): measured velocity fed back, 1 Hz low-pass
        velocity estimate (the project's first implementation), no governor. (22)'s horizon keeps its
        bound (``prediction_horizon``; the same as printed for deadlines up to 50 s): pass
        ``prediction_horizon=math.inf`` for (22) exactly as printed at every deadline."""
        base: dict[str, Any] = dict(
            estimator="lowpass", feedback="measured", goal_accel_max=None, prediction="eq22", goal_accel_feedback=False
        )
        base.update(overrides)
        return cls(**base)
