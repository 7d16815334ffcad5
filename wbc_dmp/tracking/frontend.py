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
``k(t, T̂) <= min(T̂ / 4, prediction_horizon)`` (the bound: :func:`wbc_dmp.dmp.goal.prediction_gain`), and (21)'s feedback turns a velocity error δv into a position offset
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
velocity only, so for ``e = x − g`` and ``u = τ ė`` ``τ u̇ = −K e − D u + f − τ² g̈ − τ τ̇ ġ``: a goal whose
speed changes drags the DMP ``τ² |g̈| / K`` behind it (the lag ``smooth_time`` was sized for). Fed
``(1 + τ̇ / D) ġ + (τ / D) g̈`` instead of ``ġ`` (so that ``D τ ġ`` becomes ``D τ ġ + τ² g̈ + τ τ̇ ġ``, with the
governed goal's own acceleration, and τ, τ̇ the DMP's at the tick), ``e`` obeys the unforced DMP exactly,
whatever the goal does: the moving-frame form of (21), not tuned. (Without the ``τ̇`` term a τ falling from
3000 s to the 1000 s of its clamp, as the adaptive law (10) does at a 3000 s deadline, left the DMP's
scaled velocity at the old τ's: the reference ran at 2.5 times its goal's speed, out of reach.) It also removes the lag's growth with τ after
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

import numpy as np

from ..dmp import compiled
from ..validation import positive
from .config import FrontEndConfig
from .estimator import SharedKalman, lowpass_velocity
from .gate import CandidateTrack, GoalFaults, is_jump, read_sample
from .governor import goal_acceleration_gain, govern
from .prediction import predict, prediction_gain
from .workspace import project_goal

__all__ = ["FrontEndConfig", "FrontEndEvents", "TrackerFrontEnd"]

_TWO_PI = 2.0 * math.pi
#: deadline changes faster than this (s/s) re-evaluate (22) at once (as DmpConfig.max_deadline_rate)
DEADLINE_JUMP_RATE = 2.0
#: FrontEndConfig.feedback -> its code in ``_goal.governed_tick``
_FEEDBACK = {"none": 0, "goal_used": 1, "measured": 2}
#: FrontEndConfig.prediction -> its code in ``_goal.governed_tick``
_PREDICTION = {"none": 0, "eq22": 1, "eq22_smooth": 2}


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
        c = self.config
        self._kf = (
            None
            if c.estimator == "lowpass"
            else SharedKalman(
                c.estimator == "kalman_ca",
                c.jerk_psd if c.estimator == "kalman_ca" else c.accel_psd,
                c.noise_std,
                c.speed_prior,
                c.accel_prior,
            )
        )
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
        self._candidates = CandidateTrack()  # jump candidates
        self._cand = self._candidates.samples  # (the same list: [(t, x)])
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
            float(c.prediction_horizon),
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
        """(22)'s gain ``k`` and its partial derivatives ``(k, ∂k/∂t, ∂k/∂T̂)`` for this front-end's
        ``prediction`` reading, ``prediction_horizon`` and ``smooth_time``
        (:func:`wbc_dmp.dmp.goal.prediction_gain` states the readings and the horizon bound)."""
        c = self.config
        return prediction_gain(t, deadline, c.prediction, c.prediction_horizon, c.smooth_time)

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
        if is_jump(xs, pred, dt, c.max_speed, c.jump_floor):
            f.jumps += 1
            f.events.append((t, "jump"))
            # (0: the same frame again, no evidence of a new track)
            if self._candidates.add(t, xs, c.max_speed, c.jump_floor) >= c.reacquire_samples:
                self._acquire(t, xs, "reacquired")
            return False
        self._cand.clear()
        if self._kf is not None:
            self._p, v, a = self._kf.update(dt, xs)
            # a fresh track's velocity is used once the filter trusts it to velocity_trust
            if self._kf.P6[3] <= c.velocity_trust**2:
                self._v, self._a = v, a
        else:
            self._v = lowpass_velocity(self._v, xs, self._raw, dt, c.velocity_cutoff_hz)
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
    def tick(self, t: float, dt: float, deadline: float, tau: float | None = None, taudot: float = 0.0) -> bool:
        """Advance to control time ``t`` (s) with tick length ``dt`` (s) and desired time
        ``deadline`` (s); return True when :attr:`goal` / :attr:`goal_velocity` moved enough to
        be handed to the DMP (on a fresh estimate; between estimates see ``push_accel``). ``tau``
        is the DMP's current tau (s), used by that hand-over criterion (None: every tick while
        the goal moves) and, with ``taudot`` (its rate, 1, jumps excluded: the DMP's
        ``Execution.taudot``), by the goal-acceleration feedback (module docstring)."""
        if not (taudot == taudot and abs(taudot) < math.inf):
            taudot = 0.0  # (a bad rate from the caller: the feedback without it)
        fast = self._tick_c
        if fast is not None:  # the common case in _goal.c; -1: not that case, the path below
            done = fast(t, dt, deadline, tau, taudot)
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
            kf, kv = tau / self.D, 1.0 + taudot / self.D
            self.feed_velocity[:] = [kv * v + kf * a for v, a in zip(gd, self._gacc, strict=True)]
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
        gh, gd = predict(p, v, self._a, k, kdot, c.feedback)
        self.position[:] = p
        self.velocity[:] = v
        gh, gd, projected = project_goal(self.workspace, gh, gd)
        if projected:
            ev = self.events
            ev.projected_samples += 1
            if ev.target_unreachable is None:
                ev.target_unreachable = t
                ev.log.append((t, "unreachable"))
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
        a_max: float = c.goal_accel_max  # type: ignore[assignment]  # the governor runs only with a bound
        g, gd, self._gacc, limited, vn = govern(
            g,
            gd,
            self._gh,
            tgt_v,
            t - self._t_gh,
            dt,
            self._omega,
            a_max,
            c.goal_speed_max,
            c.feedback != "none",
            self.workspace,
        )
        if limited:
            self.events.governor_ticks += 1
        self._gc, self._gcd = g, gd
        # at rest on a still target: nothing left to integrate until the next estimate
        self._settled = not any(tgt_v) and vn < 1e-9 and math.dist(g, self._gh) < 1e-9
        return g, gd
