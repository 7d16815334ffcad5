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

from ..validation import choice, finite_array, positive
from . import compiled, timing
from .basis import Forcing, fit_weights, kernel_widths
from .clock import Clock
from .goal import PREDICTION_HORIZON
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

MAX_KERNELS = 1000
"""Largest ``DmpConfig.n_kernels``: a step is O(n_kernels), and 1000 kernels already resolve a
demonstration far finer than its samples usually justify."""


@dataclass(frozen=True)
class DmpConfig:
    """Parameters of a DMP and of its temporal law (defaults: section IV-A of the paper).

    Attributes
    ----------
    system : {"polynomial", "exponential"}
        Canonical system: (15)-(17) or (2).
    law : {"auto", "adaptive", "polynomial", "forward_simulation", "constant", "exponential_exact"}
        Temporal law. ``"auto"``: ``"polynomial"`` (16) for the polynomial system and
        ``"adaptive"`` (10)-(14) for the exponential one. ``"forward_simulation"`` is the baseline
        (9) (exponential system); ``"constant"`` keeps tau from the initial deadline;
        ``"exponential_exact"`` (exponential system, beyond the paper): tau = alpha (T_hat - t) / ln(s / s_end),
        see :mod:`.timing`.
    K, D : float
        Stiffness (1/s^2 in phase time) and damping; ``D=None`` means ``2 sqrt(K)``.
    alpha, delta : float
        Phase decay constant and switching phase.
    n_kernels : int
        2 <= N <= :data:`MAX_KERNELS` Gaussian kernels.
    k_tau : float
        Gain of (10), 1/s.
    mu : float
        Convergence tolerance: converged when ``|g - x| < mu |g - x0|``.
    regression : {"lwr", "ridge"}
        Weight fit (locally weighted regression by default).
    ridge : float
        Tikhonov term of the ridge fit.
    tau_reading, tau_response, desired_phase, baseline_sign : str
        Readings of (16), (10), (13) and (9), see :mod:`.timing`.
    tau_update : {"on_change", "every_step"}
        When the polynomial law recomputes tau from (16) while ``s > delta``: ``"on_change"``
        (default) only when the deadline changes, tau held in between, as section III-B says
        ("needs to be updated only when there is a change in T_hat"); ``"every_step"`` at every
        step from the current phase, i.e. (16) fed back continuously: then ``ds/dt =
        -s / (2 (T_hat - t))``, so a phase disturbance is corrected and the deadline still met.
        Unperturbed, both give the same tau (to round-off); see
        :mod:`wbc_dmp.analysis.stability` for the contraction of each.
    goal_feedback : {"scaled", "printed"}
        (21): ``D (v - tau gd)`` (consistent with ``tau x' = v``) or ``D (v - gd)`` as printed.
    goal_estimate : {"eq22", "external"}
        What a goal passed together with a goal velocity is. ``"eq22"``: a measurement, turned
        into the final-goal estimate (22) inside the step. ``"external"``: the goal to use as it
        is (a front-end such as :class:`~wbc_dmp.tracking.TrackerFrontEnd` has already
        estimated, projected and rate-limited it); the velocity then only feeds (21).
    prediction_horizon : float
        Largest horizon (s) of the DMP's own (22) (``goal_estimate="eq22"``); ``math.inf``: (22) as
        printed, whose horizon grows with the deadline (up to T_hat / 4). The default leaves (22) as
        printed for deadlines up to 50 s; see :func:`wbc_dmp.dmp.goal.prediction_gain`.
    spatial : {"rotodilation", "none"}
        Generalisation of the forcing term to new goals: eq. (8), or the demonstrated forcing as is.
    baseline_kp, baseline_kd : float or None
        Gains of (9) in 1/s; ``kp=None`` means ``1 / T_demo``.
    tau_min_ratio, tau_max_ratio : float
        tau is kept within ``[ratio_min, ratio_max] * tau_demo``.
    fraction_axis_tol : float
        Axes whose goal displacement is below this fraction of the total are left out of (12).
    max_deadline_rate : float
        Deadline changes faster than this (s/s) are jumps: they move tau at once, and the
        returned acceleration does not contain their (impulsive) derivative.
    substep_theta : float or None
        Largest phase-time sub-step; ``None`` means one kernel spacing of the demonstration.
    """

    system: str = "polynomial"
    law: str = "auto"
    K: float = 1000.0
    D: float | None = None
    alpha: float = 4.0
    delta: float = 0.01
    n_kernels: int = 100
    k_tau: float = 1.0
    mu: float = 0.01
    regression: str = "lwr"
    ridge: float = 1e-8
    tau_reading: str = "consistent"
    tau_update: str = "on_change"
    tau_response: str = "first_order"
    desired_phase: str = "analytic"
    baseline_sign: str = "corrected"
    goal_feedback: str = "scaled"
    goal_estimate: str = "eq22"
    prediction_horizon: float = PREDICTION_HORIZON
    spatial: str = "rotodilation"
    baseline_kp: float | None = None
    baseline_kd: float = 0.0
    tau_min_ratio: float = 0.01
    tau_max_ratio: float = 100.0
    fraction_axis_tol: float = 0.05
    max_deadline_rate: float = 2.0
    substep_theta: float | None = None

    def __post_init__(self):
        choice("system", self.system, {"polynomial", "exponential"})
        choice("law", self.law, timing.LAWS | {"auto"})
        positive("K", self.K)
        if self.D is not None:
            positive("D", self.D)
        positive("alpha", self.alpha)
        positive("delta", self.delta)
        if not self.delta < 1.0:
            raise ValueError(f"delta must be < 1, got {self.delta!r}")
        if isinstance(self.n_kernels, bool) or not isinstance(self.n_kernels, (int, np.integer)) or self.n_kernels < 2:
            raise ValueError(f"n_kernels must be an integer >= 2, got {self.n_kernels!r}")
        if self.n_kernels > MAX_KERNELS:
            raise ValueError(
                f"n_kernels must be <= {MAX_KERNELS} (a step costs O(n_kernels): ~17 us at 1000 here), "
                f"got {self.n_kernels!r}"
            )
        positive("k_tau", self.k_tau)
        positive("mu", self.mu)
        choice("regression", self.regression, {"lwr", "ridge"})
        positive("ridge", self.ridge)
        choice("tau_reading", self.tau_reading, {"consistent", "literal"})
        choice("tau_update", self.tau_update, {"on_change", "every_step"})
        choice("tau_response", self.tau_response, {"first_order", "direct"})
        choice("desired_phase", self.desired_phase, {"analytic", "integrated"})
        choice("baseline_sign", self.baseline_sign, {"corrected", "literal"})
        choice("goal_feedback", self.goal_feedback, {"scaled", "printed"})
        choice("goal_estimate", self.goal_estimate, {"eq22", "external"})
        choice("spatial", self.spatial, {"rotodilation", "none"})
        h = self.prediction_horizon
        if isinstance(h, bool) or not isinstance(h, (int, float, np.floating)) or not h > 0.0:
            raise ValueError(f"prediction_horizon must be a number > 0 (math.inf: as printed), got {h!r}")
        if self.baseline_kp is not None:
            positive("baseline_kp", self.baseline_kp)
        if not (self.baseline_kd >= 0.0 and math.isfinite(self.baseline_kd)):
            raise ValueError(f"baseline_kd must be >= 0, got {self.baseline_kd!r}")
        positive("tau_min_ratio", self.tau_min_ratio)
        positive("tau_max_ratio", self.tau_max_ratio)
        if self.tau_min_ratio >= self.tau_max_ratio:
            raise ValueError(f"tau_min_ratio must be < tau_max_ratio, got {self.tau_min_ratio!r}")
        positive("fraction_axis_tol", self.fraction_axis_tol)
        positive("max_deadline_rate", self.max_deadline_rate)
        if self.substep_theta is not None:
            positive("substep_theta", self.substep_theta)
        law = self.resolved_law
        if law == "polynomial" and self.system != "polynomial":
            raise ValueError("law 'polynomial' (eq. 16) needs system='polynomial', got system='exponential'")
        if self.tau_update == "every_step" and law != "polynomial":
            raise ValueError(
                f"tau_update 'every_step' recomputes tau from (16): it needs law='polynomial', got law={law!r}"
            )
        if law in ("adaptive", "forward_simulation", "exponential_exact") and self.system != "exponential":
            raise ValueError(f"law {law!r} (eqs. 9-14) needs system='exponential', got system={self.system!r}")

    @property
    def resolved_law(self) -> str:
        if self.law != "auto":
            return self.law
        return "polynomial" if self.system == "polynomial" else "adaptive"

    @property
    def damping(self) -> float:
        return 2.0 * math.sqrt(self.K) if self.D is None else float(self.D)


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
