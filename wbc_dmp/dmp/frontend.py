"""Tracker front-end: from raw tracker samples to the goal and goal velocity a DMP step uses.

One object owns every real-time decision between the target sensor and the DMP:

.. code-block:: text

    sample (t_k, y_k) ──► gate ──► estimator ──► (22) ──► workspace ──► goal governor ──► DMP
                            │      (CA Kalman        x̂ = p + k(t,T̂) v   projection    |g̈| ≤ a_max, |ġ| ≤ v_max
                            │       or 1 Hz LP)      ġ = (1 + k̇) v + k a               (g, ġ) to (21)
                            └─ jump? → candidate track → re-acquire after n consistent samples

Estimator (``estimator="kalman_ca"``, the default): a constant-acceleration Kalman filter per
axis, state (p, v, a), white jerk of spectral density ``jerk_psd`` (m²/s⁵), measurement noise
``noise_std`` (m); ``"kalman_cv"`` is the constant-velocity filter (state (p, v), white
acceleration ``accel_psd``, m²/s³). All axes share one covariance (a sample updates every axis at
once), so the gain is computed once per sample. The noise gain is stated by
:meth:`TrackerFrontEnd.velocity_noise_std`: the steady-state standard deviation of the velocity
estimate that sensor noise alone leaves. It matters twice: (22) multiplies the velocity by
``k(t, T̂) <= T̂ / 4``, and (21)'s feedback turns a velocity error δv into a position offset
``D τ δv / K`` (0.44 s × δv at τ = 6.25 s, K = 800). ``estimator="lowpass"`` is the filter
the project used before (first-order filtered finite difference, cut-off
``velocity_cutoff_hz``), kept to reproduce the printed pairing.

Velocity fed to (21) (``feedback``): ``"goal_used"`` (default) feeds back the time derivative
of the goal actually handed to the DMP, ``ġ = v (1 + dk/dt)`` from (22) (``dk/dt = 1 - 2 t/T̂``
before the deadline, 0 after), so that ``D (v - τ ġ)`` vanishes when the DMP moves with its goal.
``"measured"`` feeds back the estimated target velocity as printed in (21); near the deadline
(22)'s goal slows to zero while that term keeps the target's speed, and the DMP parks
``D τ |v| / K`` ahead of its goal.

Goal acceleration (``goal_accel_feedback``, default on, with the governor): (21) feeds back the goal's
velocity only, so for ``e = x − g`` (τ held) ``τ² ë = −K e − D τ ė + f − τ² g̈``: a goal whose speed
changes drags the DMP ``τ² |g̈| / K`` behind it (the lag ``smooth_time`` was sized for). Fed
``ġ + (τ / D) g̈`` instead of ``ġ`` (so that ``D τ ġ`` becomes ``D τ ġ + τ² g̈``, with the governed goal's
own acceleration, and τ the DMP's at the tick), ``e`` obeys the unforced DMP exactly, whatever the
goal does: the moving-frame form of (21), not tuned. It also removes the lag's growth with τ after
E-3's 25 -> 40 s step (τ 6.25 s instead of 4): E-3's worst arrival error over seeds 0-9 at 60 Hz fell from
0.117 to 0.083 s. The reference's acceleration then carries the goal's ``g̈`` itself (gain 1, within
the 1.27 of :func:`goal_acceleration_gain`). :attr:`TrackerFrontEnd.feed_velocity` is what the DMP is
given; :attr:`TrackerFrontEnd.goal_velocity` stays the goal's velocity.

The fault ladder (each a recorded outcome, never an exception):

- a sample that is missing, not finite or stamped with a bad time: ignored, counted;
- a sample further from the prediction than ``max_speed dt + jump_floor``: a *jump*, ignored,
  but kept as a candidate of a new track; ``reacquire_samples`` consecutive candidates consistent
  with each other *re-acquire*: the estimate restarts at the newest one, velocity 0 with the prior
  ``speed_prior`` (the velocity comes from fresh samples only, never from the jump);
- no valid sample for ``lost_timeout`` s: *lost*; the velocity decays to zero with time constant
  ``velocity_decay`` and the goal rests at the last position seen. The next valid sample
  re-acquires;
- a goal outside the reachable workspace (``workspace.project``): projected onto it, the
  velocity's outward component dropped, ``target_unreachable`` recorded;
- the goal governor: the goal handed to the DMP follows the projected estimate through a
  critically damped second-order filter with the estimate's velocity fed forward, its
  acceleration bounded by ``goal_accel_max`` and its speed by ``goal_speed_max``; (21) is fed the
  filter's own velocity. Since the reference's response to the goal's acceleration has an
  L-infinity gain of ``1 + 2 e⁻²`` (:func:`goal_acceleration_gain`), the goal's motion adds at
  most 1.27 ``goal_accel_max`` to ``|ẍ_ref|`` (plus ``push_accel`` for handing the goal over
  only when holding it would show): after a 1 m jump, a re-acquisition, a deadline jump that
  moves (22), alike, provided the governor starts on the DMP's own goal (:meth:`TrackerFrontEnd.seed`
  when the DMP starts before any valid sample). Not covered: the velocity's outward component
  dropped on the workspace boundary (a step of at most the goal's speed).

Compiled path: the common cases of :meth:`TrackerFrontEnd.sample` (a tracked sample: gate and
Kalman update) and :meth:`TrackerFrontEnd.tick` ((22), governor, hand-over inside the workspace's
inner ball) run in ``wbc_dmp.dmp._goal`` when it is built and selected
(:func:`wbc_dmp.dmp.compiled.goal_kernels`, read at :meth:`TrackerFrontEnd.reset`); every other case,
the whole fault ladder included, runs the Python below, which is their reference
(``tests/test_goal_compiled.py`` holds the two equal tick by tick).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..validation import choice, positive
from . import compiled
from .goal import GoalFaults, read_sample

__all__ = ["FrontEndConfig", "FrontEndEvents", "TrackerFrontEnd", "goal_acceleration_gain"]

_TWO_PI = 2.0 * math.pi
#: deadline changes faster than this (s/s) re-evaluate (22) at once (as DmpConfig.max_deadline_rate)
DEADLINE_JUMP_RATE = 2.0
#: FrontEndConfig.feedback -> its code in ``_goal.governed_tick``
_FEEDBACK = {"none": 0, "goal_used": 1, "measured": 2}
#: FrontEndConfig.prediction -> its code in ``_goal.governed_tick``
_PREDICTION = {"none": 0, "eq22": 1, "eq22_smooth": 2}


def goal_acceleration_gain(K: float, D: float | None = None) -> float:
    """L1 norm of the impulse response of ``(D s + K) / (s² + D s + K)``: the largest factor by
    which a goal acceleration bounded by a can show in the DMP's reference acceleration (the
    L-infinity gain of the map). ``1 + 2 e⁻²`` for ``D = 2 sqrt(K)``; numerically otherwise."""
    K = positive("K", K)
    D = 2.0 * math.sqrt(K) if D is None else positive("D", D)
    if abs(D - 2.0 * math.sqrt(K)) <= 1e-12 * D:
        return 1.0 + 2.0 * math.exp(-2.0)
    from scipy import signal

    t = np.linspace(0.0, 40.0 / min(D / 2.0, K / D), 400001)
    _, h = signal.impulse(([D, K], [1.0, D, K]), T=t)
    return float(np.trapezoid(np.abs(h), t))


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

    @classmethod
    def paper(cls, **overrides) -> FrontEndConfig:
        """The printed pairing of (21) with (22): measured velocity fed back, 1 Hz low-pass
        velocity estimate (the project's first implementation), no governor."""
        base: dict[str, Any] = dict(
            estimator="lowpass", feedback="measured", goal_accel_max=None, prediction="eq22", goal_accel_feedback=False
        )
        base.update(overrides)
        return cls(**base)


@dataclass
class FrontEndEvents:
    """What happened to the goal during a run (times in s, None when it never happened).

    ``faults`` counts the rejected samples (same fields as :class:`~wbc_dmp.dmp.goal.GoalFaults`).
    """

    tracker_lost: float | None = None
    """First time the tracker was declared lost."""
    lost_count: int = 0
    reacquisitions: int = 0
    target_unreachable: float | None = None
    """First time the goal had to be projected onto the reachable workspace."""
    projected_samples: int = 0
    governor_ticks: int = 0
    """Ticks on which the governor limited the goal's motion."""
    faults: GoalFaults = field(default_factory=GoalFaults)
    log: deque = field(default_factory=lambda: deque(maxlen=256))
    """``(t, kind)`` of the last 256 lost / re-acquisition / first-projection events."""


class TrackerFrontEnd:
    """Goal and goal velocity for a DMP step, from a tracker's samples (see the module docstring).

    Call :meth:`sample` for each tracker sample, then :meth:`tick` once per control tick; read
    :attr:`goal` and :attr:`goal_velocity` (shape (d,), m and m/s) when :meth:`tick` returns
    True. Never raises on sensor data.

    Parameters
    ----------
    d : int
        Number of coordinates.
    config : FrontEndConfig
    K, D : float
        The DMP's stiffness and damping (phase time), used by the governor.
    workspace : object with ``project(x: list) -> (list, bool)``, optional
        Reachable-workspace projection (e.g. :class:`wbc_dmp.robot.workspace.ReachShell`).
    """

    def __init__(
        self, d: int, config: FrontEndConfig | None = None, K: float = 800.0, D: float | None = None, workspace=None
    ):
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1:
            raise ValueError(f"d must be an integer >= 1, got {d!r}")
        self.d = int(d)
        self.config = config or FrontEndConfig()
        self.K = positive("K", K)
        self.D = 2.0 * math.sqrt(self.K) if D is None else positive("D", D)
        self.workspace = workspace
        self._omega = _TWO_PI * self.config.goal_filter_hz
        self.goal = np.full(self.d, np.nan)
        """Goal handed to the DMP (m), shape (d,); NaN until the first valid sample."""
        self.goal_velocity = np.zeros(self.d)
        """The goal's velocity (m/s), shape (d,)."""
        self.feed_velocity = np.zeros(self.d)
        """Velocity fed to (21) (m/s), shape (d,): :attr:`goal_velocity`, plus ``(τ / D) g̈`` with
        ``goal_accel_feedback`` (module docstring)."""
        self._gacc = [0.0] * self.d
        self.position = np.full(self.d, np.nan)
        """Estimated target position (m), shape (d,) (before (22))."""
        self.velocity = np.zeros(self.d)
        """Estimated target velocity (m/s), shape (d,)."""
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything (a new run)."""
        d = self.d
        self.events = FrontEndEvents()
        self._valid = False
        self._lost = False
        self._p = [math.nan] * d
        self._v = [0.0] * d
        self._a = [0.0] * d
        # sample() and tick() in _goal.c in their common cases when built and selected
        # (compiled.goal_kernels; read at each reset); the Python below is their reference
        self._cc = d <= 16 and compiled.goal_kernels() is not None
        self._kf = _SharedKalman(self.config) if self.config.estimator != "lowpass" else None
        # tick()'s common case compiled: _goal.governed_tick bound to this front-end and its constants
        consts = self._governed_tick_constants() if self._cc else None
        self._tick_c = None if consts is None else functools.partial(compiled._goal.governed_tick, self, consts)
        kf = self._kf
        # sample()'s common case compiled (a Kalman track only): _goal.tracked_sample bound to this
        # front-end and its constants, a C-level partial (one call)
        self._sample_c = (
            None
            if not self._cc or kf is None
            else functools.partial(
                compiled._goal.tracked_sample,
                self,
                (
                    float(d),
                    self.config.lost_timeout,
                    self.config.max_speed,
                    self.config.jump_floor,
                    self.config.velocity_trust**2,
                    float(kf.ca),
                    kf.q,
                    kf.R,
                ),
            )
        )
        self._raw = [math.nan] * d  # last accepted raw sample (low-pass)
        self._t_last = -math.inf  # time of the last accepted sample
        self._cand: list = []  # jump candidates: [(t, x)]
        self._fresh = False  # a new estimate since the last tick
        self._g = [math.nan] * d  # goal handed to the DMP
        self._gd = [0.0] * d
        self._T_prev = math.nan  # the deadline of the last tick, and its rate (jumps excluded)
        self._Tdot = 0.0
        self._gh = [math.nan] * d  # goal estimate (22), projected, and its velocity
        self._gdh = [0.0] * d
        self._t_gh = 0.0
        self._gc = [math.nan] * d  # the governor's goal and velocity
        self._gcd = [0.0] * d
        self._settled = False
        self._t_push = -math.inf
        self._t_tick = math.inf  # control time of the last tick (inf: none yet, no future check)
        self._t_seen = -math.inf  # control time at which the last accepted sample was used
        self.goal[:] = np.nan
        self.goal_velocity[:] = 0.0
        self.feed_velocity[:] = 0.0
        self._gacc = [0.0] * self.d
        self.position[:] = np.nan
        self.velocity[:] = 0.0

    def _governed_tick_constants(self) -> tuple | None:
        """The constants of ``_goal.governed_tick``: the common case of :meth:`tick` compiled (a valid,
        unlost track, no deadline jump, the governor on, the estimate (22) and the governed goal
        inside the workspace's inner ball), the same arithmetic as :meth:`_estimate_goal`,
        :meth:`_govern` and the hand-over below; every other case (and any input it does not
        recognise) takes the Python path, which stays the reference. None when that path cannot
        apply (no governor; a workspace without ``inner_ball``,
        :meth:`wbc_dmp.robot.workspace.ReachShell.inner_ball`)."""
        c, ws = self.config, self.workspace
        if c.goal_accel_max is None:
            return None
        centre, inner2 = (0.0, 0.0, 0.0), -1.0  # no workspace
        if ws is not None:
            ball = getattr(ws, "inner_ball", None)
            if ball is None or self.d != 3:
                return None
            centre, inner2 = ball()
        w = self._omega
        return (
            float(self.d),
            c.lost_timeout,
            w * w,
            2.0 * w,
            c.goal_accel_max,
            c.goal_speed_max,
            self.K,
            self.D,
            c.push_accel,
            c.push_period,
            float(c.feedback != "none"),
            DEADLINE_JUMP_RATE,
            float(inner2),
            *map(float, centre),
            float(_FEEDBACK[c.feedback]),
            float(_PREDICTION[c.prediction]),
            c.smooth_time,
            float(self._kf is not None),
            float(c.goal_accel_feedback),
        )

    def start(self, first, deadline: float, dt: float, fallback) -> np.ndarray:
        """The goal a run starts its DMP with (m, shape (d,)): from the tracker's sample at t = 0
        (``first``: ``(t, x)`` or None), else ``fallback`` (the demonstration's goal), on which the
        governor is then seeded (:meth:`seed`). A copy."""
        if first is not None:
            self.sample(*first)
        self.tick(0.0, dt, deadline)
        if self.valid:
            return self.goal.copy()
        self.seed(fallback)
        return self.goal.copy()

    @property
    def acceleration_bound(self) -> float:
        """The most the goal's motion adds to the DMP's ``|ẍ_ref|`` (m/s²):
        ``goal_acceleration_gain(K, D) goal_accel_max + push_accel`` (inf without the governor)."""
        c = self.config
        if c.goal_accel_max is None:
            return math.inf
        return goal_acceleration_gain(self.K, self.D) * c.goal_accel_max + c.push_accel

    def seed(self, goal) -> None:
        """Start the governor on ``goal`` (m, shape (d,)): the goal the DMP starts with when no
        valid sample has arrived yet, so that the first estimate is slewed to, not jumped to."""
        g = [float(x) for x in np.asarray(goal, dtype=float).reshape(self.d)]
        if not all(map(math.isfinite, g)):
            raise ValueError(f"goal must be finite, got {goal!r}")
        self._gc, self._gcd = list(g), [0.0] * self.d
        self._g, self._gd = list(g), [0.0] * self.d
        self.goal[:] = g
        self.goal_velocity[:] = 0.0
        self.feed_velocity[:] = 0.0
        self._gacc = [0.0] * self.d

    @property
    def valid(self) -> bool:
        """True once a valid sample has been received."""
        return self._valid

    @property
    def lost(self) -> bool:
        return self._lost

    def velocity_noise_std(self, dt: float = 1 / 60.0) -> float:
        """Steady-state std of the Kalman velocity estimate (m/s) that sensor noise alone leaves
        at sample period ``dt``: the filter's noise gain (NaN for ``"lowpass"``)."""
        if self._kf is None:
            return math.nan
        return self._kf.steady_velocity_std(dt)

    def _gain(self, t: float, deadline: float) -> tuple[float, float, float]:
        """(22)'s gain ``k`` and its partial derivatives: ``x̂ = p + k v``,
        ``dx̂/dt = (1 + ∂k/∂t + ∂k/∂T̂ dT̂/dt) v + k a``. Returns ``(k, ∂k/∂t, ∂k/∂T̂)``.

        ``"eq22"``: ``k = r t / T̂`` with ``r = max(T̂ - t, 0)``, as printed; the goal's velocity
        ``(1 + k̇) v = 2 r v / T̂`` falls to zero at T̂ and jumps back to ``v`` after it.
        ``"eq22_smooth"``: ``r`` replaced by ``h(r) = r (1 - exp(-r / t_b))``, equal to r far from
        the deadline, with ``h(0) = h'(0) = 0``: the goal reaches the target at T̂ already moving
        with it, so the DMP has no velocity step to catch up with after the deadline. Zero for a
        deadline that is past, not finite or not positive.
        """
        r = deadline - t
        if not (0.0 < deadline < math.inf) or not r > 0.0 or self.config.prediction == "none":
            return 0.0, 0.0, 0.0
        w = t / deadline
        if self.config.prediction == "eq22":
            return r * w, 1.0 - 2.0 * w, w * w
        tb = self.config.smooth_time
        e = math.exp(-r / tb)
        h = r * (1.0 - e)
        dh = 1.0 - e + (r / tb) * e  # dh/dr
        return h * w, h / deadline - dh * w, dh * w - h * w / deadline

    # ------------------------------------------------------------------ samples
    def sample(self, t, x) -> bool:
        """Feed one tracker sample taken at time ``t`` (s); return whether it was accepted."""
        fast = self._sample_c
        if fast is not None and fast(t, x) > 0:
            return True  # the common case (a Kalman track, no fault, no jump) in _goal.c; else below
        ev = self.events
        f = ev.faults
        t, xs, kind = read_sample(t, x, self.d)
        if kind is not None:
            setattr(f, kind, getattr(f, kind) + 1)
            f.events.append((t, kind))
            return False
        c = self.config
        if t > self._t_tick + c.lost_timeout:
            # stamped in the future of the control clock (a clock fault): believing it would
            # freeze the track (every later sample would look older); reject it
            f.bad_time += 1
            f.events.append((t, "bad_time"))
            return False
        if not self._valid or self._lost:
            self._acquire(t, xs, "reacquired" if self._valid else None)
            return True
        dt = t - self._t_last
        if dt <= 0.0:
            f.bad_time += 1
            f.events.append((t, "bad_time"))
            return False
        if dt > c.lost_timeout:
            # a gap longer than the lost timeout: nothing to predict over, a fresh track
            self._acquire(t, xs, "reacquired")
            return True
        pred = [p + (v + 0.5 * a * dt) * dt for p, v, a in zip(self._p, self._v, self._a, strict=True)]
        if math.dist(xs, pred) > c.max_speed * dt + c.jump_floor:
            f.jumps += 1
            f.events.append((t, "jump"))
            cand = self._cand
            if cand and t <= cand[-1][0]:
                return False  # the same frame again: no evidence of a new track
            if cand and math.dist(xs, cand[-1][1]) > c.max_speed * (t - cand[-1][0]) + c.jump_floor:
                cand.clear()  # not the same new track
            cand.append((t, xs))
            if len(cand) >= c.reacquire_samples:
                self._acquire(t, xs, "reacquired")
            return False
        self._cand.clear()
        if self._kf is not None:
            self._p, v, a = self._kf.update(dt, xs)
            # a fresh track's velocity is used once the filter trusts it to velocity_trust
            if self._kf.P6[3] <= c.velocity_trust**2:
                self._v, self._a = v, a
        else:
            a_v = 1.0 - math.exp(-_TWO_PI * c.velocity_cutoff_hz * dt)
            self._v = [v + a_v * ((xi - r) / dt - v) for xi, r, v in zip(xs, self._raw, self._v, strict=True)]
            self._p = xs
        self._raw = xs
        self._t_last = t
        self._fresh = True
        return True

    def _acquire(self, t, xs, kind):
        """Start a track at sample ``xs``: velocity 0 (prior ``speed_prior``), never from a jump."""
        self._valid = True
        self._lost = False
        self._p = list(xs)
        self._raw = list(xs)
        self._v = [0.0] * self.d
        self._a = [0.0] * self.d
        if self._kf is not None:
            self._kf.start(xs)
        self._t_last = t
        self._cand.clear()
        self._fresh = True
        if kind is not None:
            self.events.reacquisitions += 1
            self.events.log.append((t, kind))

    # ------------------------------------------------------------------ the tick
    def tick(self, t: float, dt: float, deadline: float, tau: float | None = None) -> bool:
        """Advance to control time ``t`` (s) with tick length ``dt`` (s) and desired time
        ``deadline`` (s); return True when :attr:`goal` / :attr:`goal_velocity` moved enough to
        be handed to the DMP (on a fresh estimate; between estimates see ``push_accel``). ``tau``
        is the DMP's current tau (s), used by that hand-over criterion (None: every tick while
        the goal moves)."""
        fast = self._tick_c
        if fast is not None:  # the common case in _goal.c; -1: not that case, the path below
            done = fast(t, dt, deadline, tau)
            if done >= 0:
                return bool(done)
        if not self._valid:
            return False
        c = self.config
        if not (dt > 0.0 and math.isfinite(dt) and math.isfinite(t) and deadline > 0.0 and math.isfinite(deadline)):
            return False  # a bad clock or deadline from the caller: hold everything (never NaN)
        self._t_tick = t
        changed = self._fresh
        self._fresh = False
        if changed:
            self._t_seen = t  # silence is measured on the control clock (a constant sensor latency is not silence)
        if not self._lost and t - self._t_seen > c.lost_timeout:
            self._lost = True
            ev = self.events
            ev.lost_count += 1
            if ev.tracker_lost is None:
                ev.tracker_lost = t
            ev.log.append((t, "lost"))
            # rest at the last position seen: the estimate stops extrapolating
            self._p = list(self._raw)
            self._a = [0.0] * self.d
            changed = True
        if self._lost and any(self._v):
            a = math.exp(-dt / c.velocity_decay)
            v = [vi * a for vi in self._v]
            if math.hypot(*v) < 1e-6:
                v = [0.0] * self.d
            self._v = v
            changed = True
        step = deadline - self._T_prev
        jump = not abs(step) <= DEADLINE_JUMP_RATE * dt  # (also the first tick: no previous deadline)
        self._Tdot = 0.0 if jump else step / dt
        self._T_prev = deadline
        if jump:
            changed = True  # a jump of the deadline; a smoothly moving one waits for the next sample
        governed = c.goal_accel_max is not None
        if not governed:
            if not changed:
                return False
            self._estimate_goal(t, deadline)
            gh, gd = self._gh, self._gdh
        else:
            if not changed and self._settled:
                return False
            if changed:
                self._estimate_goal(t, deadline)
            gh, gd = self._govern(t, dt)
            if not changed:
                # hand the governed goal over when holding the last one would show in the
                # reference's acceleration: K |Δg| / τ² + D |Δġ| / τ (the DMP's response to a held
                # goal), or at the sensor's period at the latest
                tau_h = tau if tau is not None and tau > 0.0 else 1e-3
                hold = self.K * math.dist(gh, self._g) / (tau_h * tau_h) + self.D * math.dist(gd, self._gd) / tau_h
                if hold < c.push_accel and (
                    t - self._t_push < c.push_period - 1e-9 or (gh == self._g and gd == self._gd)
                ):
                    return False
        self._t_push = t
        self._g = gh
        self._gd = gd
        self.goal[:] = gh
        self.goal_velocity[:] = gd
        if governed and c.goal_accel_feedback and c.feedback != "none" and tau is not None and tau > 0.0:
            kf = tau / self.D
            self.feed_velocity[:] = [v + kf * a for v, a in zip(gd, self._gacc, strict=True)]
        else:
            self.feed_velocity[:] = gd
        return True

    def _estimate_goal(self, t: float, deadline: float) -> None:
        """(22), its velocity and the workspace projection, from the current estimate; the Kalman
        estimate is brought from its sample's time to the tick's (not while lost: the goal rests
        where last seen; the low-pass of the printed pairing is used as it is)."""
        c = self.config
        p, v = self._p, self._v
        h = t - self._t_last
        forward = self._kf is not None and not self._lost and 0.0 < h < c.lost_timeout and any(v)
        k = kdot = 0.0
        if c.feedback != "none":
            k, k_t, k_T = self._gain(t, deadline)
            kdot = k_t + k_T * self._Tdot
        if forward:
            p = [pi + h * (vi + 0.5 * h * ai) for pi, vi, ai in zip(p, v, self._a, strict=True)]
        if c.feedback == "none":
            gh = list(p)
            gd = [0.0] * self.d
        else:
            gh = [pi + k * vi for pi, vi in zip(p, v, strict=True)]
            if c.feedback == "goal_used":  # d/dt (p + k v) = (1 + k') v + k a
                gd = [(1.0 + kdot) * vi + k * ai for vi, ai in zip(v, self._a, strict=True)]
            else:
                gd = list(v)
        self.position[:] = p
        self.velocity[:] = v
        if self.workspace is not None:
            gp, projected = self.workspace.project(gh)
            if projected:
                ev = self.events
                ev.projected_samples += 1
                if ev.target_unreachable is None:
                    ev.target_unreachable = t
                    ev.log.append((t, "unreachable"))
                gd = self.workspace.tangential(gp, gd)
                gh = gp
        self._gh, self._gdh, self._t_gh = gh, gd, t
        self._settled = False

    def _govern(self, t: float, dt: float):
        """One step (of length dt) of the goal filter: ``g̈ = ω² (ĝ - g) + 2 ω (ġ_est - ġ)``,
        ``|g̈| <= a_max``, ``|ġ| <= v_max``, semi-implicit Euler, every tick (ω dt <= 0.11 down
        to a 60 Hz control rate); ĝ is extrapolated from its last evaluation at the estimate's velocity. Returns
        (g, ġ) as lists."""
        c = self.config
        g, gd = self._gc, self._gcd
        tgt_v = self._gdh if c.feedback != "none" else [0.0] * self.d
        if not all(map(math.isfinite, g)):  # first goal: start on it, at its velocity
            self._gc, self._gcd = list(self._gh), list(tgt_v)
            self._gacc = [0.0] * self.d
            return self._gc, self._gcd
        gd0 = gd
        w = self._omega
        w2, w1 = w * w, 2.0 * w
        h = t - self._t_gh
        a_max: float = c.goal_accel_max  # type: ignore[assignment]  # the governor runs only with a bound
        v_max = c.goal_speed_max
        if c.feedback != "none":
            acc = [w2 * (a + h * b - x) + w1 * (b - v) for a, b, x, v in zip(self._gh, tgt_v, g, gd, strict=True)]
        else:
            acc = [w2 * (a - x) - w1 * v for a, x, v in zip(self._gh, g, gd, strict=True)]
        an = math.hypot(*acc)
        limited = an > a_max
        r = dt * (a_max / an) if limited else dt
        gd = [v + r * a for v, a in zip(gd, acc, strict=True)]
        vn = math.hypot(*gd)
        if vn > v_max:
            gd = [v * (v_max / vn) for v in gd]
            limited = True
        g = [x + dt * v for x, v in zip(g, gd, strict=True)]
        if self.workspace is not None:  # the filter may overshoot the boundary by a little
            g2, out = self.workspace.project(g)
            if out:
                g, gd = g2, self.workspace.tangential(g2, gd)
        if limited:
            self.events.governor_ticks += 1
        # the acceleration the goal actually had over the tick (bound, speed clamp and boundary included)
        self._gacc = [(b - a) / dt for a, b in zip(gd0, gd, strict=True)]
        self._gc, self._gcd = g, gd
        # at rest on a still target: nothing left to integrate until the next estimate
        self._settled = not any(tgt_v) and vn < 1e-9 and math.dist(g, self._gh) < 1e-9
        return g, gd


class _SharedKalman:
    """Kalman filter of d independent axes with one covariance: constant velocity (white
    acceleration) or constant acceleration (white jerk), both written as the 3-state (p, v, a)
    model (the velocity model keeps a = 0 and no noise on it). Scalar arithmetic on the six
    entries of the symmetric covariance: for three axes it costs a few µs where numpy's calls on
    3 x 3 arrays cost ~15 µs (this runs once per sensor sample, inside the tick).
    ``tests/test_frontend.py`` holds it equal to filterpy's ``KalmanFilter``."""

    def __init__(self, cfg: FrontEndConfig):
        self.ca = cfg.estimator == "kalman_ca"
        self.q = cfg.jerk_psd if self.ca else cfg.accel_psd
        self.R = cfg.noise_std**2
        self.P0 = [self.R, 0.0, 0.0, cfg.speed_prior**2, 0.0, cfg.accel_prior**2 if self.ca else 0.0]
        self._dt = math.nan
        self._p: list[float] = []  # the state per axis: position, velocity, acceleration (set by start)
        self._v: list[float] = []
        self._a: list[float] = []
        self.P6 = list(self.P0)  # p00 p01 p02 p11 p12 p22

    @property
    def P(self) -> np.ndarray:
        """The shared covariance, shape (3, 3) (the acceleration row is 0 for the velocity model)."""
        a, b, c, d, e, f = self.P6
        return np.array([[a, b, c], [b, d, e], [c, e, f]])

    def _q(self, h):
        if h != self._dt:
            q = self.q
            if self.ca:
                self._Q = (q * h**5 / 20, q * h**4 / 8, q * h**3 / 6, q * h**3 / 3, q * h * h / 2, q * h)
            else:
                self._Q = (q * h**3 / 3, q * h * h / 2, 0.0, q * h, 0.0, 0.0)
            self._dt = h
        return self._Q

    def start(self, x: list) -> None:
        d = len(x)
        self._p, self._v, self._a = list(x), [0.0] * d, [0.0] * d
        self.P6 = list(self.P0)

    def _step_cov(self, P6, h):
        """Predict over h and correct with one position sample: (P6 after, gain (k0, k1, k2))."""
        p00, p01, p02, p11, p12, p22 = P6
        h2 = 0.5 * h * h
        # A = F P (rows), then F P F^T
        a00, a01, a02 = p00 + h * p01 + h2 * p02, p01 + h * p11 + h2 * p12, p02 + h * p12 + h2 * p22
        a11, a12 = p11 + h * p12, p12 + h * p22  # (row 1, column 0 of F P is not needed)
        q00, q01, q02, q11, q12, q22 = self._q(h)
        n00 = a00 + h * a01 + h2 * a02 + q00
        n01 = a01 + h * a02 + q01
        n02 = a02 + q02
        n11 = a11 + h * a12 + q11
        n12 = a12 + q12
        n22 = p22 + q22
        s = n00 + self.R
        k0, k1, k2 = n00 / s, n01 / s, n02 / s
        return [n00 - k0 * n00, n01 - k0 * n01, n02 - k0 * n02, n11 - k1 * n01, n12 - k1 * n02, n22 - k2 * n02], (
            k0,
            k1,
            k2,
        )

    def update(self, dt: float, x: list):
        """Predict over dt, correct with sample x; return (p, v, a) as lists."""
        self.P6, (k0, k1, k2) = self._step_cov(self.P6, dt)
        h2 = 0.5 * dt * dt
        p, v, a = [], [], []
        for pi, vi, ai, xi in zip(self._p, self._v, self._a, x, strict=True):
            pp = pi + dt * vi + h2 * ai
            vp = vi + dt * ai
            y = xi - pp
            p.append(pp + k0 * y)
            v.append(vp + k1 * y)
            a.append(ai + k2 * y)
        self._p, self._v, self._a = p, v, a
        return p, v, a

    def steady_velocity_std(self, dt: float) -> float:
        """Std of the velocity error (m/s) that sensor noise alone leaves once the gain has
        converged: ``Σ = A Σ Aᵀ + k R kᵀ`` with ``A = (I - k H) F`` (a target moving exactly as
        the model says; process noise only shapes the gain)."""
        P6 = list(self.P0)
        for _ in range(100000):
            new, k = self._step_cov(P6, dt)
            done = all(abs(a - b) <= 1e-13 * max(abs(a), 1e-300) for a, b in zip(new, P6, strict=True))
            P6 = new
            if done:
                break
        F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        kv = np.array(k)
        A = (np.eye(3) - np.outer(kv, [1.0, 0.0, 0.0])) @ F
        S = np.zeros((3, 3))
        kk = self.R * np.outer(kv, kv)
        for _ in range(100000):
            S_new = A @ S @ A.T + kk
            if np.allclose(S_new, S, rtol=1e-13, atol=0.0):
                S = S_new
                break
            S = S_new
        return math.sqrt(S[1, 1])
