"""Dmp: learn from one demonstration; Execution: step it in a control loop; rollout().

The learned :class:`Dmp` is immutable (like a Pinocchio ``model``); an :class:`Execution` holds the
mutable state of one run (like ``data``) and preallocates every array its :meth:`Execution.step`
uses.

Layout: time is one thing, space is several. An :class:`Execution` is one
:class:`~.clock.Clock` (phase, tau law, deadline, sub-steps, ``deadline_missed``) driving a
:class:`~.position.PositionSystem` (eq. 7/21) and, for a full-pose DMP, a
:class:`~.orientation.QuaternionSystem` (unit quaternion) on the same sub-step grid, so both see
the same ``s(t)``, ``tau(t)``, ``tau'(t)`` and finish together. This module holds the configuration,
the learning (:meth:`Dmp.fit`) and the façade; :class:`Reference` is re-exported from
:mod:`.position`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..validation import finite_array, positive
from . import compiled
from .basis import Forcing, fit_weights, kernel_widths
from .clock import Clock
from .config import MAX_KERNELS, DmpConfig  # noqa: F401 (re-exported)
from .orientation import (
    UNIT_NORM_TOL,
    OrientationModel,
    OrientationReference,
    QuaternionSystem,
    continuous_hemisphere,
    fit_orientation,
)
from .phase import ExponentialPhase, make_phase
from .position import PositionSystem, Reference, _as_vector, _usable, _vec  # noqa: F401 (re-exported)


def _check_orientation(Q, n):
    """(n, 4) unit quaternions (w, x, y, z): finite, norms within UNIT_NORM_TOL of 1 (normalised),
    made hemisphere-continuous."""
    Q = np.array(finite_array("orientation", Q, 2))
    if Q.shape != (n, 4):
        raise ValueError(f"orientation must have shape ({n}, 4) (w, x, y, z per sample), got {Q.shape}")
    norms = np.linalg.norm(Q, axis=1)
    bad = np.nonzero(np.abs(norms - 1.0) > UNIT_NORM_TOL)[0]
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"orientation[{k}] is not a unit quaternion: |q| = {norms[k]!r} (tolerance {UNIT_NORM_TOL})")
    return continuous_hemisphere(Q / norms[:, None])


def _bad_times(**times) -> None:
    """Raise a ValueError naming the first of ``times`` that is not a finite real scalar > 0 (s)."""
    for name, v in times.items():
        try:
            good = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and 0 < v < math.inf
        except TypeError:
            good = False
        if not good:
            raise ValueError(f"{name} must be a finite real number > 0 (a scalar, s), got {v!r}")


#: largest |value| of a demonstration (its times and positions): its squares must not overflow the fit
MAX_DEMO_VALUE = 1e6
#: a demonstration whose start-to-goal displacement is below this fraction of its extent cannot be
#: roto-dilated (8) to a new goal: its shape would be multiplied by |g - x0| / |g_d - x0_d|
MIN_DISPLACEMENT_RATIO = 1e-3
#: steps one rollout records at most (1e7 steps x ~20 floats is ~1.6 GB)
MAX_ROLLOUT_STEPS = 10_000_000


def _check_demo(t, Y):
    t = np.array(finite_array("t", t, 1))  # copies: the learned model owns (and freezes) its arrays
    Y = np.array(finite_array("Y", Y))
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2:
        raise ValueError(f"Y must have shape (n_samples, n_dims), got {Y.shape}")
    if Y.shape[0] != t.shape[0]:
        raise ValueError(f"t and Y disagree: t has {t.shape[0]} samples, Y has shape {Y.shape}")
    if t.shape[0] < 5:
        raise ValueError(f"a demonstration needs at least 5 samples, got {t.shape[0]}")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        k = int(np.argmax(dt <= 0.0))
        raise ValueError(f"t must be strictly increasing; t[{k}]={t[k]!r} >= t[{k + 1}]={t[k + 1]!r}")
    for name, a in (("t", t), ("Y", Y)):
        big = float(np.max(np.abs(a)))
        if big > MAX_DEMO_VALUE:
            raise ValueError(
                f"{name}: values up to {big:.3g} exceed {MAX_DEMO_VALUE:g} (s or m); the fit squares them "
                "(overflow); rescale the demonstration"
            )
    if np.all(Y[-1] == Y[0]):
        raise ValueError(
            f"the demonstration's start equals its goal on every axis ({Y[0].tolist()}): "
            "the fractions of eq. (12) divide by zero"
        )
    return t, Y


def _check_displacement(Y, spatial: str) -> None:
    """Roto-dilation (8) scales the shape by ``|g - x0| / |g_d - x0_d|``: reject a demonstration that
    (nearly) returns to its start, whose displacement no goal can be scaled from."""
    if spatial != "rotodilation" or Y.shape[1] < 2:
        return
    disp = float(np.linalg.norm(Y[-1] - Y[0]))
    extent = float(np.max(np.linalg.norm(Y - Y[0], axis=1)))
    if disp < MIN_DISPLACEMENT_RATIO * extent:
        raise ValueError(
            f"Y: the demonstration ends {disp:.3g} m from its start after moving up to {extent:.3g} m "
            f"(< {MIN_DISPLACEMENT_RATIO:g} of it): roto-dilation (8) would scale its shape by "
            f"|g - x0| / {disp:.3g} for a new goal; demonstrate a motion that goes somewhere, or use spatial='none'"
        )


class Dmp:
    """A discrete DMP learned from one demonstration, formulation (7)/(21).

    Build with :meth:`fit`. Run with :meth:`start` (step by step) or :meth:`rollout`.

    Attributes
    ----------
    config : DmpConfig
    t_demo : array, shape (n,)
        Demonstration times shifted to start at 0 (s).
    y_demo : array, shape (n, d)
    duration : float
        Demonstration length T_d (s).
    tau_demo : float
        tau that reproduces the demonstration in T_d (s).
    s_demo : array, shape (n,)
        Phase along the demonstration.
    forcing : Forcing
        Learned forcing term (demonstration frame).
    orientation : OrientationModel or None
        The unit-quaternion part of a full-pose DMP (:mod:`.orientation`; its forcing term uses
        the same kernels on the same phase), None for a position-only DMP.
    """

    def __init__(
        self,
        config: DmpConfig,
        t_demo,
        y_demo,
        s_demo,
        tau_demo_profile,
        forcing,
        orientation: OrientationModel | None = None,
    ):
        self.config = config
        self.orientation = orientation
        for a in (t_demo, y_demo, s_demo, tau_demo_profile):
            a.setflags(write=False)
        self.t_demo = t_demo
        self.y_demo = y_demo
        self.duration = float(t_demo[-1])
        self.s_demo = s_demo
        self.tau_demo_profile = tau_demo_profile
        self.tau_demo = float(tau_demo_profile[0])
        self.forcing = forcing
        self.phase = make_phase(config.system, config.alpha, config.delta, config.tau_reading)
        self.x0_demo = y_demo[0].copy()
        self.goal_demo = y_demo[-1].copy()
        self.x0_demo.setflags(write=False)
        self.goal_demo.setflags(write=False)
        self.n_dims = y_demo.shape[1]
        # remaining-way table for eq. (12): phase ascending, rows g_d - x_d(s)
        order = np.argsort(s_demo, kind="stable")
        self._s_table = np.ascontiguousarray(s_demo[order])
        self._r_table = np.ascontiguousarray((self.goal_demo - y_demo)[order])
        self._r_list = self._r_table.tolist()
        self._dtheta_demo = float(np.trapezoid(1.0 / tau_demo_profile, t_demo))

    # ------------------------------------------------------------------ learning
    @classmethod
    def fit(cls, t, Y=None, config: DmpConfig | None = None, orientation=None, **overrides) -> Dmp:
        """Learn a DMP from one demonstration.

        Parameters
        ----------
        t : array, shape (n,), or a path
            Sample times (s), strictly increasing, n >= 5. A path (str or Path) with ``Y`` left
            out reads a demonstration CSV (``t,x,y,z`` or ``t,x,y,z,qw,qx,qy,qz``, see
            :mod:`.demo_file`), with its orientation when it has one.
        Y : array, shape (n, d) or (n,)
            Positions (m or any unit); start and goal must differ on at least one axis.
        config : DmpConfig, optional
            Defaults from the paper's simulation setup; keyword ``overrides`` replace fields.
        orientation : array, shape (n, 4), optional
            Unit quaternions (w, x, y, z) of the demonstration: learns a full-pose DMP whose
            quaternion system (:mod:`.orientation`) runs on the position's clock. Norms within
            ``UNIT_NORM_TOL`` of 1 are normalised; sign flips between samples are undone.

        Returns
        -------
        Dmp
        """
        if Y is None:
            if not isinstance(t, (str, Path)):
                raise ValueError(f"Y: the positions are missing (or pass a CSV path as t), got t={type(t).__name__}")
            from .demo_file import read_demo

            t, Y, Q = read_demo(t)
            if orientation is None:
                orientation = Q
        config = replace(config or DmpConfig(), **overrides) if overrides else (config or DmpConfig())
        t, Y = _check_demo(t, Y)
        _check_displacement(Y, config.spatial)
        Q = None if orientation is None else _check_orientation(orientation, t.shape[0])
        t = t - t[0]
        T = float(t[-1])
        phase = make_phase(config.system, config.alpha, config.delta, config.tau_reading)
        s, tau = cls._demo_phase(phase, t, T)
        # a law may ask for an unbounded tau at the very end of the demonstration (the printed
        # (16) at s -> 0): keep tau within the bounds an execution would, and fit only where the
        # phase is above delta (below it the forcing term is gated out by s anyway)
        tau = np.clip(tau, config.tau_min_ratio * tau[0], config.tau_max_ratio * tau[0])
        K, D = config.K, config.damping
        g, x0 = Y[-1], Y[0]
        xd = np.gradient(Y, t, axis=0, edge_order=2)
        v = tau[:, None] * xd
        vd = np.gradient(v, t, axis=0, edge_order=2)
        # tau dv/dt = K (g - x) - D v - K (g - x0) s + K f   (eq. 7)
        f_target = (tau[:, None] * vd - K * (g - Y) + D * v) / K + (g - x0) * s[:, None]
        # centres: the demonstration's phase at N instants uniform in time
        tc = np.linspace(0.0, T, config.n_kernels)
        centres = np.interp(tc, t, s)
        if np.any(np.diff(centres) >= 0.0):
            raise ValueError(
                "the phase system does not decrease along the demonstration; "
                f"cannot place {config.n_kernels} distinct kernel centres"
            )
        widths = kernel_widths(centres)
        fit = s > config.delta
        W = fit_weights(s[fit], f_target[fit], centres, widths, config.regression, config.ridge)
        om = None
        if Q is not None:
            om = fit_orientation(t, Q, s, tau, K, D, centres, widths, config.regression, config.ridge, config.delta)
        return cls(config, t, Y, s, tau, Forcing(centres, widths, W), om)

    #: config fields that only change how an execution runs, not what was learned
    RUNTIME_FIELDS = frozenset(
        {
            "goal_feedback",
            "goal_estimate",
            "prediction_horizon",
            "tau_update",
            "mu",
            "max_deadline_rate",
            "substep_theta",
            "fraction_axis_tol",
            "k_tau",
            "tau_response",
            "desired_phase",
            "baseline_sign",
            "baseline_kp",
            "baseline_kd",
        }
    )

    def with_config(self, **overrides) -> Dmp:
        """The same learned DMP with run-time options changed (:attr:`RUNTIME_FIELDS` only;
        the others would need a new fit)."""
        bad = sorted(set(overrides) - self.RUNTIME_FIELDS)
        if bad:
            raise ValueError(
                f"with_config: {bad[0]!r} changes what is learned; fit a new Dmp "
                f"(run-time fields: {sorted(self.RUNTIME_FIELDS)})"
            )
        return Dmp(
            replace(self.config, **overrides),
            self.t_demo,
            self.y_demo,
            self.s_demo,
            self.tau_demo_profile,
            self.forcing,
            self.orientation,
        )

    @staticmethod
    def _demo_phase(phase, t, T):
        """Phase and tau along a demonstration of length T executed by the system's own law."""
        if isinstance(phase, ExponentialPhase) or phase.tau_reading == "consistent":
            tau0 = phase.tau_for_duration(T)
            return phase.analytical_solution(t, tau0), np.full_like(t, tau0)
        # literal (16): tau recomputed as time passes -> the printed (17)
        s = np.maximum(phase.paper_solution(t, T), 1e-12)
        remaining = np.maximum(T - t, t[1] - t[0])
        return s, np.array([phase.tau_for_deadline(si, r) for si, r in zip(s, remaining, strict=False)])

    # ------------------------------------------------------------------ running
    def start(self, deadline: float | None = None, x0=None, goal=None, q0=None, goal_orientation=None) -> Execution:
        """A fresh execution from ``x0`` (default: the demonstration's start) towards ``goal``.

        Parameters
        ----------
        deadline : float, optional
            Initial desired execution time T_hat (s); default the demonstration's duration.
        x0, goal : array, shape (d,), optional
        q0, goal_orientation : array, shape (4,), optional
            Start and goal orientation (unit quaternions w, x, y, z) of a full-pose DMP; default
            the demonstration's. An error for a position-only DMP.
        """
        return Execution(self, self.duration if deadline is None else deadline, x0, goal, q0, goal_orientation)

    @property
    def has_orientation(self) -> bool:
        """Whether this DMP has a quaternion system (learned from a full-pose demonstration)."""
        return self.orientation is not None

    def rollout(
        self,
        dt: float,
        deadline=None,
        goal=None,
        goal_velocity=None,
        t_end: float | None = None,
        x0=None,
        stop_on_convergence: bool = False,
        q0=None,
        goal_orientation=None,
    ) -> Rollout:
        """Run a whole deadline profile and goal trajectory in one call.

        Parameters
        ----------
        dt : float
            Control period (s).
        deadline : float, callable ``t -> T_hat`` or array (n_steps,), optional
            Desired execution time seen at each step (default: constant, the demonstration's).
        goal : array (d,), callable ``t -> (d,)`` or array (n_steps, d), optional
            Measured goal at each step (default: the demonstration's goal).
        goal_velocity : callable or array (n_steps, d), optional
            Goal velocity at each step; when given, the goal estimate (22) and the velocity
            feedback of (21) are used.
        t_end : float, optional
            Duration simulated; default ``1.5 * max(T_hat(0), T_d) + 0.5``.
        stop_on_convergence : bool
            Stop at the first step where the convergence criterion holds.
        q0, goal_orientation : array, shape (4,), optional
            Start and goal orientation of a full-pose DMP (see :meth:`start`).

        Returns
        -------
        Rollout
            With ``q``, ``w``, ``wd`` for a full-pose DMP.
        """
        dt = positive("dt", dt)
        T0 = _sample(deadline, 0, 0.0, 1) if deadline is not None else self.duration
        if t_end is None:
            t_end = 1.5 * max(float(T0), self.duration) + 0.5
        n = int(round(positive("t_end", t_end) / dt))
        if n > MAX_ROLLOUT_STEPS:
            raise ValueError(
                f"dt: t_end / dt = {t_end!r} / {dt!r} is {n} steps; a rollout records at most {MAX_ROLLOUT_STEPS} "
                "(a larger dt, or Execution.step in a loop of your own)"
            )
        ex = self.start(T0, x0, _sample(goal, 0, 0.0, 2) if goal is not None else None, q0, goal_orientation)
        d = self.n_dims
        rec = Rollout.empty(n + 1, d, self.has_orientation)
        ref = Reference.zeros(d)
        if rec.q is not None:
            ex.reference()
        rec.record(0, ex, ex.x, ex.v / ex.tau, np.zeros(d), float(T0))
        if rec.q is not None:
            rec.wd[0] = 0.0
        k_last = n
        for k in range(n):
            tk = k * dt
            Tk = float(_sample(deadline, k, tk, 1)) if deadline is not None else self.duration
            gk = _sample(goal, k, tk, 2) if goal is not None else None
            gv = _sample(goal_velocity, k, tk, 2) if goal_velocity is not None else None
            ex.step(dt, Tk, gk, gv, out=ref)
            rec.record(k + 1, ex, ref.x, ref.xd, ref.xdd, Tk)
            if stop_on_convergence and ex.converged:
                k_last = k + 1
                break
        rec.truncate(k_last + 1)
        rec.final_time = ex.final_time
        rec.converged = ex.converged
        rec.deadline_missed = ex.deadline_missed
        return rec


def _sample(spec, k, t, profile_ndim):
    """Value of a rollout input at step k (time t): callable, constant, or per-step array."""
    if callable(spec):
        return spec(t)
    a = np.asarray(spec, dtype=float)
    if a.ndim == profile_ndim:
        return a[min(k, a.shape[0] - 1)]
    return a if a.ndim else float(a)


@dataclass
class Rollout:
    """Everything one run produced, sampled at each control step (row 0 = initial state).

    Attributes
    ----------
    t, s, tau, deadline : array, shape (n,)
    x, xd, xdd : array, shape (n, d)
        Reference position (m), velocity (m/s), acceleration (m/s^2).
    v : array, shape (n, d)
        tau-scaled velocity ``tau xd`` (the DMP's own state).
    goal : array, shape (n, d)
        Goal used by the transformation system (the estimate (22) when velocities are given).
    final_time : float or None
        Time of first convergence (s).
    q, w, wd : array, shape (n, 4), (n, 3), (n, 3), or None
        Full-pose DMPs: orientation (w, x, y, z), angular velocity (rad/s) and acceleration
        (rad/s^2, with the tau-dot term), world frame.
    """

    t: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    deadline: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    v: np.ndarray
    goal: np.ndarray
    final_time: float | None = None
    converged: bool = False
    deadline_missed: bool = False
    q: np.ndarray | None = None
    w: np.ndarray | None = None
    wd: np.ndarray | None = None

    @classmethod
    def empty(cls, n, d, orientation: bool = False):
        z1 = lambda: np.full(n, np.nan)  # noqa: E731
        z2 = lambda: np.full((n, d), np.nan)  # noqa: E731
        rec = cls(z1(), z1(), z1(), z1(), z2(), z2(), z2(), z2(), z2())
        if orientation:
            rec.q, rec.w, rec.wd = np.full((n, 4), np.nan), np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        return rec

    def record(self, k, ex, x, xd, xdd, deadline):
        self.t[k] = ex.t
        self.s[k] = ex.s
        self.tau[k] = ex.tau
        self.deadline[k] = deadline
        self.x[k] = x
        self.xd[k] = xd
        self.xdd[k] = xdd
        self.v[k] = ex.v
        self.goal[k] = ex.goal
        if self.q is not None:
            self.q[k] = ex.orientation_reference.q
            self.w[k] = ex.orientation_reference.w
            self.wd[k] = ex.orientation_reference.wd

    def truncate(self, n):
        for name in ("t", "s", "tau", "deadline", "x", "xd", "xdd", "v", "goal", "q", "w", "wd"):
            a = getattr(self, name)
            if a is not None:
                setattr(self, name, a[:n])


class Execution:
    """State of one DMP run, advanced by :meth:`step` in a control loop.

    One :class:`~.clock.Clock` (``clock``) drives the :class:`~.position.PositionSystem`
    (``position``) and, for a full-pose DMP, the :class:`~.orientation.QuaternionSystem`
    (``orientation``) on the same sub-step grid.

    Attributes (read them; do not write them)
    ----------
    t : float
        Elapsed time (s).
    s, tau : float
        Phase and temporal scaling (s).
    x, v : array, shape (d,)
        Position and tau-scaled velocity of the transformation system.
    goal : array, shape (d,)
        Goal currently used (estimate (22) when a goal velocity is given).
    orientation_reference : OrientationReference or None
        Full-pose DMPs: q (4,), w (3,) rad/s, wd (3,) rad/s^2 at the end of the last step.
    converged : bool
        Whether ``|g - x| < mu |g - x0|`` has held at some step (and, for a full-pose DMP, the
        angle to the goal orientation below ``max(mu |e0|, 1e-3 rad)`` at the same step);
        ``final_time`` is the first such time.
    deadline_missed : bool
        True once the DMP was still running at a time later than the deadline, or was asked
        to finish in less than one control step.
    goal_faults : int
        Goal measurements that were not finite (the last valid goal was held).
    substeps_taken : int
        Extra phase-time sub-steps taken because the phase ran fast (small tau).
    """

    def __init__(self, dmp: Dmp, deadline: float, x0=None, goal=None, q0=None, goal_orientation=None):
        deadline = positive("deadline", deadline)
        self.dmp = dmp
        self.cfg = dmp.config
        self.phase = dmp.phase
        self.law = dmp.config.resolved_law
        self.d = d = dmp.n_dims
        x0 = dmp.x0_demo if x0 is None else _vec("x0", x0, d)
        self.clock = clock = Clock(dmp, deadline, x0)
        self.position = pos = PositionSystem(dmp, clock, goal=goal)
        if dmp.orientation is None:
            if q0 is not None or goal_orientation is not None:
                raise ValueError("q0, goal_orientation: this DMP has no orientation (fit it with orientation=...)")
            self.orientation = None
        else:
            self.orientation = QuaternionSystem(dmp, clock, pos, q0, goal_orientation)
        self._bind()

    # full-pose DMPs: the quaternion system's output (OrientationReference), else None
    orientation_reference = property(lambda self: None if self.orientation is None else self.orientation.out)

    def _bind(self):
        """The step's module, model and data, bound once (the step reads them every tick)."""
        self._core, self._model, self._data = self.clock.core, self.clock.model, self.clock.data
        self._baseline, self._eq22 = self.law == "forward_simulation", self.cfg.goal_estimate == "eq22"

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in ("_core", "_model", "_data")}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    # whether this execution steps in the compiled core (else the same code run as Python)
    compiled = property(lambda self: compiled.is_step_module_compiled(self._core))

    # read-only views of the parts' state, under the names an execution always had
    t = property(lambda self: self.clock.t)
    tau = property(lambda self: self.clock.tau)
    taudot = property(lambda self: self.clock.taudot)
    """d tau / dt (1) at the end of the last step, a jump's impulse excluded."""
    tau0 = property(lambda self: self.clock.tau0)
    deadline_missed = property(lambda self: self.clock.deadline_missed)
    converged = property(lambda self: self.clock.converged)
    final_time = property(lambda self: self.clock.final_time)
    substeps_taken = property(lambda self: self.clock.substeps_taken)
    x = property(lambda self: self.position.x)
    v = property(lambda self: self.position.v)
    goal = property(lambda self: self.position.goal)
    x0 = property(lambda self: self.position.x0)
    goal_faults = property(lambda self: self.position.goal_faults)
    last_deadline = property(lambda self: self._data.last_deadline)
    """The deadline (s) the last step was taken with."""

    @property
    def s(self) -> float:
        """Phase. Writable for perturbation studies (:func:`wbc_dmp.analysis.stability.perturb_execution`):
        a written phase invalidates the forcing inputs cached for the next step."""
        return self.clock.s

    @s.setter
    def s(self, value: float) -> None:
        self.clock.s = float(value)
        self.position._Fa_valid = False
        if self.orientation is not None:
            self.orientation._Fa_valid = False

    def predict_finish_time(self, tau: float, dt: float, max_time: float | None = None) -> float:
        """The predictor of (9): :meth:`.PositionSystem.predict_finish_time`."""
        return self.position.predict_finish_time(tau, dt, max_time)

    def reference(self, out: Reference | None = None) -> Reference:
        """The reference at the current time without advancing: ``x``, ``v / tau`` and the
        acceleration with tau held (use it for the first tick of a loop; :meth:`step` returns
        the next ones). A full-pose DMP also refreshes :attr:`orientation_reference`."""
        if out is None:
            out = Reference.zeros(self.d)
        self.position.reference(out)
        if self.orientation is not None:
            self.orientation.reference()
        return out

    def set_goal_orientation(self, goal) -> None:
        """A new goal orientation (4,), unit quaternion (w, x, y, z), either sign; takes effect at
        the next step, with no jump in the angular velocity."""
        if self.orientation is None:
            raise ValueError("goal_orientation: this DMP has no orientation")
        self.orientation.set_goal(goal)

    # -------------------------------------------------------------- the step
    def step(
        self,
        dt: float,
        deadline: float,
        goal=None,
        goal_velocity=None,
        out: Reference | None = None,
        goal_orientation=None,
        orientation_out: OrientationReference | None = None,
    ) -> Reference:
        """Advance the DMP by one control period.

        Parameters
        ----------
        dt : float
            Control period (s), > 0.
        deadline : float
            Current desired execution time T_hat (s, counted from the start), > 0. A deadline
            earlier than the elapsed time is not an error: the DMP finishes as fast as its
            dynamics allow and ``deadline_missed`` is set.
        goal : array, shape (d,), optional
            Measured goal; a non-finite measurement is ignored (the last valid goal is held and
            ``goal_faults`` counts it). ``None`` keeps the previous goal. A wrong shape is a
            programming error and raises ``ValueError``.
        goal_velocity : array, shape (d,), optional
            Goal velocity (m/s). Once given, the goal estimate (22) and the velocity feedback
            of (21) are used; ``None`` keeps the last velocity (pass zeros to stop the
            feedback); non-finite values count as zero (and as a fault). The estimate (22) is
            re-evaluated when a measurement arrives or the deadline jumps, and held in between,
            so a controller faster than its goal sensor pays for it only at the sensor's rate.
        out : Reference, optional
            Written in place (no allocation). Otherwise a new Reference is returned.
        goal_orientation : array, shape (4,), optional
            Full-pose DMPs: a new goal orientation (see :meth:`set_goal_orientation`).
        orientation_out : OrientationReference, optional
            Full-pose DMPs: also written with q, omega, omega' (the object in
            :attr:`orientation_reference` is always written).

        Returns
        -------
        Reference
            Position, velocity ``v / tau`` and acceleration ``(dv/dt) / tau - v taudot / tau^2``
            at the end of the step. The values are copies, never views of the state.
        """
        try:
            ok = 0.0 < dt < math.inf and 0.0 < deadline < math.inf
        except (TypeError, ValueError):  # complex, array, object
            ok = False
        if not ok:
            _bad_times(dt=dt, deadline=deadline)
        if type(out) is not Reference:
            if out is not None:
                raise ValueError(f"out must be a Reference (e.g. Reference.zeros({self.d})), got {type(out).__name__}")
            out = Reference.zeros(self.d)
        data = self._data
        if goal is not None or goal_velocity is not None or (self._eq22 and data.has_gd):
            self.position.take_goal(dt, deadline, goal, goal_velocity)  # (without new measurements only (22) moves)
        if goal_orientation is not None:
            self.set_goal_orientation(goal_orientation)
        if self._baseline:
            self.clock.baseline(dt, deadline)  # (9): tau from a forward simulation, in Python
        B = out.block
        self._core.step(self._model, data, dt, deadline, B)
        if B is None:
            out.x[:], out.xd[:], out.xdd[:] = self.position._ref
        if orientation_out is not None and self.orientation is not None:
            orientation_out.block[:] = self.orientation.out.block
        return out
