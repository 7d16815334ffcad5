"""Dmp: learn from one demonstration; Execution: step it in a control loop; rollout().

The learned :class:`Dmp` is immutable (like a Pinocchio ``model``); an :class:`Execution` holds the
mutable state of one run (like ``data``) and preallocates every array its :meth:`Execution.step`
uses.
"""
from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass, field, replace

import numpy as np

from . import timing
from ._validate import choice, finite_array, positive
from .basis import Forcing, fit_weights, kernel_widths
from .goal import goal_estimate_gain
from .phase import ExponentialPhase, PolynomialPhase, make_phase
from .spatial import rotodilation, rotodilation3_values, unit3
from .transform import Discretisation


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
        N >= 2 Gaussian kernels.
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
        is (a front-end such as :class:`~wbc_dmp.dmp.frontend.TrackerFrontEnd` has already
        estimated, projected and rate-limited it); the velocity then only feeds (21).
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
            raise ValueError(f"tau_update 'every_step' recomputes tau from (16): it needs law='polynomial', "
                             f"got law={law!r}")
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
    if np.all(Y[-1] == Y[0]):
        raise ValueError(f"the demonstration's start equals its goal on every axis ({Y[0].tolist()}): "
                         "the fractions of eq. (12) divide by zero")
    return t, Y


@dataclass
class Reference:
    """Cartesian reference handed to a tracking controller, shape (d,) each (SI units).

    ``block`` is an optional (3, d) array whose rows *are* ``x``, ``xd`` and ``xdd`` (as made
    by :meth:`zeros`): :meth:`Execution.step` then writes all three with one product. It is
    dropped (set to None) when the three arrays are not its rows, e.g. after
    ``dataclasses.replace(ref, x=...)``; copies and pickles keep the rows as views of their own
    block.
    """

    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    block: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        b = self.block
        if b is not None:
            rows = (self.x, self.xd, self.xdd)
            ok = (isinstance(b, np.ndarray) and b.ndim == 2 and b.shape[0] == 3 and b.flags.c_contiguous
                  and b.dtype == np.float64
                  and all(isinstance(r, np.ndarray) and r.base is b and r.shape == b.shape[1:]
                          and r.ctypes.data == b[i].ctypes.data for i, r in enumerate(rows)))
            if not ok:
                self.block = None

    @classmethod
    def zeros(cls, d: int) -> "Reference":
        """Zeros, with the three rows in one (3, d) ``block``."""
        b = np.zeros((3, d))
        return cls(b[0], b[1], b[2], b)

    def __getstate__(self):
        # numpy pickles and deep-copies a view as an independent array: keep only the block
        if self.block is None:
            return dict(self.__dict__)
        return {"block": self.block}

    def __setstate__(self, state):
        if "x" in state:
            self.__dict__.update(state)
            return
        b = state["block"]
        self.x, self.xd, self.xdd, self.block = b[0], b[1], b[2], b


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
    """

    def __init__(self, config: DmpConfig, t_demo, y_demo, s_demo, tau_demo_profile, forcing):
        self.config = config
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
    def fit(cls, t, Y, config: DmpConfig | None = None, **overrides) -> "Dmp":
        """Learn a DMP from one demonstration.

        Parameters
        ----------
        t : array, shape (n,)
            Sample times (s), strictly increasing, n >= 5.
        Y : array, shape (n, d) or (n,)
            Positions (m or any unit); start and goal must differ on at least one axis.
        config : DmpConfig, optional
            Defaults from the paper's simulation setup; keyword ``overrides`` replace fields.

        Returns
        -------
        Dmp
        """
        config = replace(config or DmpConfig(), **overrides) if overrides else (config or DmpConfig())
        t, Y = _check_demo(t, Y)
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
            raise ValueError("the phase system does not decrease along the demonstration; "
                             f"cannot place {config.n_kernels} distinct kernel centres")
        widths = kernel_widths(centres)
        fit = s > config.delta
        W = fit_weights(s[fit], f_target[fit], centres, widths, config.regression, config.ridge)
        return cls(config, t, Y, s, tau, Forcing(centres, widths, W))

    #: config fields that only change how an execution runs, not what was learned
    RUNTIME_FIELDS = frozenset({"goal_feedback", "goal_estimate", "tau_update", "mu", "max_deadline_rate", "substep_theta",
                                "fraction_axis_tol", "k_tau", "tau_response", "desired_phase", "baseline_sign",
                                "baseline_kp", "baseline_kd"})

    def with_config(self, **overrides) -> "Dmp":
        """The same learned DMP with run-time options changed (:attr:`RUNTIME_FIELDS` only;
        the others would need a new fit)."""
        bad = sorted(set(overrides) - self.RUNTIME_FIELDS)
        if bad:
            raise ValueError(f"with_config: {bad[0]!r} changes what is learned; fit a new Dmp "
                             f"(run-time fields: {sorted(self.RUNTIME_FIELDS)})")
        return Dmp(replace(self.config, **overrides), self.t_demo, self.y_demo, self.s_demo,
                   self.tau_demo_profile, self.forcing)

    @staticmethod
    def _demo_phase(phase, t, T):
        """Phase and tau along a demonstration of length T executed by the system's own law."""
        if isinstance(phase, ExponentialPhase) or phase.tau_reading == "consistent":
            tau0 = phase.tau_for_duration(T)
            return phase.analytical_solution(t, tau0), np.full_like(t, tau0)
        # literal (16): tau recomputed as time passes -> the printed (17)
        s = np.maximum(phase.paper_solution(t, T), 1e-12)
        remaining = np.maximum(T - t, t[1] - t[0])
        return s, np.array([phase.tau_for_deadline(si, r) for si, r in zip(s, remaining)])

    # ------------------------------------------------------------------ running
    def start(self, deadline: float | None = None, x0=None, goal=None) -> "Execution":
        """A fresh execution from ``x0`` (default: the demonstration's start) towards ``goal``.

        Parameters
        ----------
        deadline : float, optional
            Initial desired execution time T_hat (s); default the demonstration's duration.
        x0, goal : array, shape (d,), optional
        """
        return Execution(self, self.duration if deadline is None else deadline, x0, goal)

    def rollout(self, dt: float, deadline=None, goal=None, goal_velocity=None, t_end: float | None = None,
                x0=None, stop_on_convergence: bool = False) -> "Rollout":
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

        Returns
        -------
        Rollout
        """
        dt = positive("dt", dt)
        T0 = _sample(deadline, 0, 0.0, 1) if deadline is not None else self.duration
        if t_end is None:
            t_end = 1.5 * max(float(T0), self.duration) + 0.5
        n = int(round(positive("t_end", t_end) / dt))
        ex = self.start(T0, x0, _sample(goal, 0, 0.0, 2) if goal is not None else None)
        d = self.n_dims
        rec = Rollout.empty(n + 1, d)
        ref = Reference.zeros(d)
        rec.record(0, ex, ex.x, ex.v / ex.tau, np.zeros(d), float(T0))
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

    @classmethod
    def empty(cls, n, d):
        z1 = lambda: np.full(n, np.nan)  # noqa: E731
        z2 = lambda: np.full((n, d), np.nan)  # noqa: E731
        return cls(z1(), z1(), z1(), z1(), z2(), z2(), z2(), z2(), z2())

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

    def truncate(self, n):
        for name in ("t", "s", "tau", "deadline", "x", "xd", "xdd", "v", "goal"):
            setattr(self, name, getattr(self, name)[:n])


class Execution:
    """State of one DMP run, advanced by :meth:`step` in a control loop.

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
    converged : bool
        Whether ``|g - x| < mu |g - x0|`` has held at some step; ``final_time`` is the first such time.
    deadline_missed : bool
        True once the DMP was still running at a time later than the deadline, or was asked
        to finish in less than one control step.
    goal_faults : int
        Goal measurements that were not finite (the last valid goal was held).
    substeps_taken : int
        Extra phase-time sub-steps taken because the phase ran fast (small tau).
    """

    # attributes that are views of other attributes: numpy's deepcopy/pickle would detach them
    _VIEWS = ("_z", "v", "_FF", "_Fa", "_Fb", "_S", "_S_aug_flat", "_SBT_top", "_u")

    def _bind_views(self):
        d = self.d
        zf = self._zf
        self._z = zf[:2]
        self.v = zf[1]
        self._FF = zf[2:4]
        self._Fa = zf[2]
        self._Fb = zf[3]
        self._S = self._S_aug[:, :d]
        self._S_aug_flat = self._S_aug.reshape(-1)
        self._SBT_top = self._SBT[:d]
        self._u = self._y[:d]

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in self._VIEWS:
            state.pop(k, None)
        return state

    def __setstate__(self, state):
        """Copies (``copy.deepcopy``, pickle) get their own views of their own buffers."""
        self.__dict__.update(state)
        self._bind_views()

    def __init__(self, dmp: Dmp, deadline: float, x0=None, goal=None):
        cfg = dmp.config
        self.dmp = dmp
        self.cfg = cfg
        self.law = cfg.resolved_law
        self.phase = dmp.phase
        d = dmp.n_dims
        self.d = d
        deadline = positive("deadline", deadline)
        self.x0 = dmp.x0_demo.copy() if x0 is None else _vec("x0", x0, d)
        self.goal = dmp.goal_demo.copy() if goal is None else _vec("goal", goal, d)
        self._goal_list = self.goal.tolist()
        self._goal_used_list = self.goal.tolist()
        self._gd_list = [0.0] * d
        self._zero = np.zeros(d)
        self.t = 0.0
        self.s = 1.0
        # tau scales linearly with the execution time (eq. 14)
        self.tau0 = dmp.tau_demo * deadline / dmp.duration
        self.tau = self.tau0
        self.tau_min = cfg.tau_min_ratio * dmp.tau_demo
        self.tau_max = cfg.tau_max_ratio * dmp.tau_demo
        self.x = self.x0.copy()
        self._zf = np.zeros((5, d))  # rows: e = x - goal, v, F_a, F_b, goal (one product per step)
        self.converged = False
        self.final_time: float | None = None
        self.deadline_missed = False
        self.goal_faults = 0
        self.substeps_taken = 0
        self._last_deadline = deadline
        self._s_hat = 1.0
        self._lam = 1.0
        self._t_pred_prev = math.nan
        self._K = cfg.K
        self._D = cfg.damping
        self._disc = Discretisation(cfg.K, cfg.damping)
        self._theta_max = cfg.substep_theta or dmp._dtheta_demo / cfg.n_kernels
        self._s_list = dmp._s_table.tolist()
        self._has_gd = False
        # preallocated work arrays
        n_k = dmp.forcing.centres.shape[0]
        self._delta = np.empty(d)
        self._delta_demo = dmp.goal_demo - dmp.x0_demo
        self._delta_demo_list = self._delta_demo.tolist()
        self._demo_unit = unit3(self._delta_demo_list) if d == 3 and cfg.spatial == "rotodilation" else None
        self._x0_list = self.x0.tolist()
        self._BT = np.empty((d + 1, n_k))  # B^T psi -> [W^T psi, total]
        self._BT[:d] = dmp.forcing.weights.T
        self._BT[d] = 1.0
        self._S_aug = np.zeros((d, d + 1))  # [S | -delta], S the roto-dilation (8), written in place
        self._S_aug[:, :d] = np.eye(d)
        # [S_aug B^T; 1^T]: psi -> [u; total] with F = K (s / total) u, refreshed on a goal change
        self._SBT = np.empty((d + 1, n_k))
        self._SBT[d] = 1.0
        self._c_last = 0.0  # K s / total of the last forcing evaluation (reused on a goal change)
        self._y_phase = math.nan  # phase of that evaluation
        self._psi = np.empty(n_k)
        fc = dmp.forcing
        # -h (s - c)^2 = [s^2, s, 1] @ expo
        self._expo = np.stack([-fc.widths, 2.0 * fc.widths * fc.centres, -fc.widths * fc.centres ** 2])
        self._s3 = np.ones(3)
        self._y = np.empty(d + 1)   # [u; total] of the last forcing evaluation
        self._bind_views()
        # one step: [e'; v'; F_a'] = M3 @ [e; v; F_a; F_b; g], M3 = [[P | G | 0]; [0 0 0 1 0]]
        # (the discretisation, plus F_b carried into the next step's F_a), refreshed when h changes
        self._M3 = np.zeros((3, 5))
        self._M3[2, 3] = 1.0
        self._M3_h = math.nan
        self._tmp3 = np.empty((3, d))
        # [x; xd; xdd] = O @ [e; v; F_a; F_b; g]; O depends on tau and taudot only (cached)
        self._O = np.zeros((3, 5))
        self._O[0, 0] = self._O[0, 4] = 1.0
        self._O_key = (math.nan, math.nan)
        self._gd = np.zeros(d)
        self._kgd = np.zeros(d)   # the feedback term of (21), D tau gd (or D gd), cached
        self._k_gd = math.nan     # the factor it was computed with (nan: stale)
        self._fast_poly = (self.law == "polynomial" and cfg.tau_reading != "literal"
                           and cfg.tau_update == "on_change")
        self._eq22 = cfg.goal_estimate == "eq22"
        self._inv_delta = np.zeros(d)
        self._Fa_valid = False
        self._set_goal_frame()

    # -------------------------------------------------------------- helpers
    def _set_goal_frame(self, goal: list | None = None):
        """Recompute everything that depends on the goal: S (eq. 8), the input map, (12)'s axes.

        ``goal`` is ``self.goal.tolist()`` when the caller has it. Scalar arithmetic: for a
        handful of coordinates it is cheaper than numpy's calls (this runs at the goal
        sensor's rate).
        """
        cfg, d = self.cfg, self.d
        if goal is None:
            goal = self.goal.tolist()
        dl = [g - x for g, x in zip(goal, self._x0_list)]
        self._delta[:] = dl
        nd = math.hypot(*dl)
        self._delta_norm = nd
        m = cfg.mu * nd
        self._tol2 = m * m   # (a float ** raises on overflow; * gives inf)
        # F = K (s / total) [S | -delta] [W^T psi; total]: a new goal only changes this d x (d+1),
        # folded into the forcing weights once here rather than at every evaluation
        vals = None
        if cfg.spatial == "rotodilation" and d == 3:
            vals = rotodilation3_values(self._delta_demo_list, dl, self._demo_unit)
        if vals is not None:
            self._S_aug_flat[:] = (vals[0], vals[1], vals[2], -dl[0], vals[3], vals[4], vals[5], -dl[1],
                                   vals[6], vals[7], vals[8], -dl[2])
        else:
            if cfg.spatial == "rotodilation":
                rotodilation(self._delta_demo, self._delta, out=self._S)
            np.negative(self._delta, out=self._S_aug[:, d])
        np.dot(self._S_aug, self._BT, out=self._SBT_top)
        zf = self._zf
        zf[4] = goal
        np.subtract(self.x, self.goal, out=zf[0])
        self._goal_used_list = goal
        self._Fa_valid = False
        self._axes_valid = False

    def _update_axes(self):
        """Axes used by the fractions of (12): displacement above fraction_axis_tol of the total."""
        nd = self._delta_norm
        axes = np.abs(self._delta) > self.cfg.fraction_axis_tol * nd if nd > 0 else np.zeros(self.d, bool)
        self._inv_delta[:] = 0.0
        self._inv_delta[axes] = 1.0 / self._delta[axes]
        self._any_axis = bool(axes.any())
        self._inv_list = self._inv_delta.tolist()
        self._ratio_rows = [(self._S[i] * self._inv_delta[i]).tolist() for i in range(self.d) if axes[i]]
        self._mu2 = self.cfg.mu ** 2
        self._axes_valid = True

    def _input(self, s, tau, out):
        """F of the phase-time system (eq. 21 with K f) at phase s, written into out (d,)."""
        s3 = self._s3
        s3[0] = s * s
        s3[1] = s
        psi = self._psi
        np.dot(s3, self._expo, out=psi)  # -h (s - c)^2 expanded: one product
        np.exp(psi, out=psi)
        y = self._y
        np.dot(self._SBT, psi, out=y)
        self._y_phase = s
        total = y[self.d]
        if total > 0.0:
            c = self._c_last = self._K * s / total
            np.multiply(self._u, c, out=out)
        else:
            self._c_last = 0.0
            np.multiply(self._delta, -self._K * s, out=out)
        if self._has_gd:
            self._add_feedback(tau, out)
        return out

    def _add_feedback(self, tau, out):
        """``out += D tau gd`` (the consistent (21)) or ``D gd`` (the printed one)."""
        k = self._D * (tau if self.cfg.goal_feedback == "scaled" else 1.0)
        if k != self._k_gd:
            np.multiply(self._gd, k, out=self._kgd)
            self._k_gd = k
        out += self._kgd

    def _input_again(self, tau, out):
        """F at the phase of the last forcing evaluation, in the current goal frame.

        The kernel values ``psi`` depend on the phase only, so a new goal needs one product
        with the refreshed weights, not a new evaluation of the kernels.
        """
        if self._c_last > 0.0:
            np.dot(self._SBT, self._psi, out=self._y)
            np.multiply(self._u, self._c_last, out=out)
        else:
            np.multiply(self._delta, -self._K * self.s, out=out)
        if self._has_gd:
            self._add_feedback(tau, out)
        return out

    def _ratio(self):
        """|x_bar| / |x_bar_d| of eq. (12) at the current phase (1 when ill-defined).

        ``x_bar_d`` is the transformed demonstration's remaining fraction, interpolated linearly
        between demonstration samples: ``S (g_d - x_d(s)) / (g - x0)`` per axis. Scalar
        arithmetic: for a handful of coordinates it is cheaper than numpy's calls.
        """
        if not self._axes_valid:
            self._update_axes()
        if not self._any_axis:
            return 1.0
        st = self._s_list
        rt = self.dmp._r_list
        s = self.s
        i = bisect_left(st, s)
        if i <= 0:
            rd = rt[0]
        elif i >= len(st):
            rd = rt[-1]
        else:
            w = (s - st[i - 1]) / (st[i] - st[i - 1])
            rd = [a + w * (b - a) for a, b in zip(rt[i - 1], rt[i])]
        xbar_d2 = 0.0
        for row in self._ratio_rows:  # rows of S scaled by 1 / (g - x0), used axes only
            y = 0.0
            for r, c in zip(row, rd):
                y += r * c
            xbar_d2 += y * y
        if xbar_d2 <= self._mu2:
            return 1.0
        xbar2 = 0.0
        for e, inv in zip(self._zf[0].tolist(), self._inv_list):
            y = e * inv
            xbar2 += y * y
        return math.sqrt(xbar2 / xbar_d2)

    # -------------------------------------------------------------- temporal laws
    def _advance_time(self, dt, deadline):
        """Advance tau over one step; return (dtheta, taudot at the end of the step)."""
        tau = self.tau
        if self._fast_poly and deadline == self._last_deadline and self.t != 0.0 and not self.deadline_missed:
            return dt / tau, 0.0   # the branch below with nothing to update (the common case)
        cfg = self.cfg
        law = self.law
        if law == "polynomial":
            changed = deadline != self._last_deadline
            jump = abs(deadline - self._last_deadline) > cfg.max_deadline_rate * dt
            rate = 0.0 if jump else (deadline - self._last_deadline) / dt
            # (16) "needs to be updated only when there is a change in T_hat": with the exact
            # phase step tau stays correct, and an unchanged tau keeps the discretisation cached
            # (the printed reading is recomputed every step: that is how it integrates to (17);
            # tau_update="every_step" recomputes the consistent one too: (16) as feedback on s)
            if self.s > self.phase.delta and (changed or self.t == 0.0 or self.deadline_missed
                                              or cfg.tau_reading == "literal"
                                              or cfg.tau_update == "every_step"):
                tau, missed = timing.polynomial_tau(self.phase, self.s, self.t, deadline, dt,
                                                    self.tau_min, self.tau_max)
                if missed:
                    self.deadline_missed = True
                # d/dt of (16) along the phase (0 while tau is clamped or the deadline is past)
                clamped = tau <= self.tau_min or tau >= self.tau_max
                taudot = 0.0 if (missed or clamped) else self.phase.tau_rate(self.s, rate)
            else:
                taudot = 0.0
            self.tau = tau
            return dt / tau, taudot
        if law == "constant":
            return dt / tau, 0.0
        if law == "exponential_exact":
            s_end = math.exp(-cfg.alpha)   # the demonstration's end phase (tau = T_d, section II)
            if self.s > s_end and (deadline != self._last_deadline or self.t == 0.0 or self.deadline_missed):
                tau, missed = timing.exponential_exact_tau(cfg.alpha, self.s, s_end, self.t, deadline, dt,
                                                           self.tau_min, self.tau_max)
                if missed:
                    self.deadline_missed = True
                jump = abs(deadline - self._last_deadline) > cfg.max_deadline_rate * dt
                clamped = tau <= self.tau_min or tau >= self.tau_max
                rate = 0.0 if (jump or missed or clamped) else (deadline - self._last_deadline) / dt
                self.tau = tau
                return dt / tau, cfg.alpha * rate / math.log(self.s / s_end)
            return dt / tau, 0.0
        tau_hat = self.dmp.tau_demo * deadline / self.dmp.duration  # eq. (14)
        if law == "adaptive":
            if cfg.desired_phase == "analytic":
                s_hat = math.exp(-cfg.alpha * self.t / tau_hat)
            else:
                s_hat = self._s_hat
                self._s_hat = s_hat * math.exp(-cfg.alpha * dt / tau_hat)
            ratio = self._ratio() if self.s > cfg.delta else 1.0
            u = timing.adaptive_control(self.s, s_hat, ratio, tau_hat, cfg.delta, self.tau_min, self.tau_max)
            if cfg.tau_response == "first_order":
                tau_end, dtheta, taudot = timing.first_order_response(tau, u, cfg.k_tau, dt)
            else:
                # tau = u: a change larger than a deadline moving at max_deadline_rate would cause
                # is a jump, whose (impulsive) derivative is left out of the acceleration
                big = abs(u - tau) > cfg.max_deadline_rate * dt * self.dmp.tau_demo / self.dmp.duration
                tau_end, dtheta, taudot = u, dt / u, (0.0 if big else (u - tau) / dt)
            self.tau = tau_end
            return dtheta, taudot
        # forward-simulation baseline (9)
        t_pred = self.predict_finish_time(self._lam * self.tau0, dt)
        prev = t_pred if math.isnan(self._t_pred_prev) else self._t_pred_prev
        kp = cfg.baseline_kp if cfg.baseline_kp is not None else 1.0 / self.dmp.duration
        lam = timing.baseline_update(self._lam, t_pred, prev, deadline, kp, cfg.baseline_kd, cfg.baseline_sign)
        lam = min(max(lam, self.tau_min / self.tau0), self.tau_max / self.tau0)
        self._lam = lam
        self._t_pred_prev = t_pred
        new_tau = lam * self.tau0
        taudot = (new_tau - tau) / dt
        self.tau = new_tau
        return dt / new_tau, taudot

    def predict_finish_time(self, tau: float, dt: float, max_time: float | None = None) -> float:
        """Forward-simulate the rest of the run with constant ``tau`` (the predictor of (9)).

        Returns the predicted time (s, from the start) of convergence, or ``t + max_time`` when
        it does not converge within ``max_time`` (default ``10 T_d``). The state is not changed.
        """
        max_time = 10.0 * self.dmp.duration if max_time is None else max_time
        disc = Discretisation(self._K, self._D)
        dtheta = dt / tau
        disc.update(dtheta)
        zf = self._zf[:4].copy()
        tmp = np.empty((2, self.d))
        s = self.s
        Fa, Fb = zf[2], zf[3]
        self._input(s, tau, Fa)
        tol2 = (self.cfg.mu * self._delta_norm) ** 2
        e = zf[0]
        integrate = self.phase.integrate_step
        for k in range(1, int(max_time / dt) + 1):
            s = integrate(s, dtheta)
            self._input(s, tau, Fb)
            disc.step(zf, tmp)
            Fa[:] = Fb
            if float(e @ e) < tol2:
                return self.t + k * dt
        return self.t + max_time

    def reference(self, out: Reference | None = None) -> Reference:
        """The reference at the current time without advancing: ``x``, ``v / tau`` and the
        acceleration with tau held (use it for the first tick of a loop; :meth:`step` returns
        the next ones)."""
        if out is None:
            out = Reference.zeros(self.d)
        F = self._input(self.s, self.tau, np.empty(self.d))
        out.x[:] = self.x
        np.divide(self.v, self.tau, out=out.xd)
        out.xdd[:] = (-self._K * self._zf[0] - self._D * self.v + F) / (self.tau * self.tau)
        return out

    # -------------------------------------------------------------- the step
    def step(self, dt: float, deadline: float, goal=None, goal_velocity=None,
             out: Reference | None = None) -> Reference:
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

        Returns
        -------
        Reference
            Position, velocity ``v / tau`` and acceleration ``(dv/dt) / tau - v taudot / tau^2``
            at the end of the step. The values are copies, never views of the state.
        """
        if not (dt > 0.0 and dt < math.inf):
            raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        if not (deadline > 0.0 and deadline < math.inf):
            raise ValueError(f"deadline must be a finite number > 0, got {deadline!r}")
        cfg = self.cfg
        zf = self._zf
        FF = self._FF
        # --- goal (bad measurements are held over, never raised)
        new_meas = False
        if goal is not None:
            g = goal if type(goal) is np.ndarray else _as_vector("goal", goal, self.d)
            gl = g.tolist()
            if gl != self._goal_list:  # an unchanged value was checked when it arrived
                if g.shape != (self.d,):
                    raise ValueError(f"goal must have shape ({self.d},), got {g.shape}")
                if _usable(gl):
                    self._goal_list = gl
                    new_meas = True
                else:
                    self.goal_faults += 1
        if goal_velocity is not None:
            gv = (goal_velocity if type(goal_velocity) is np.ndarray
                  else _as_vector("goal_velocity", goal_velocity, self.d))
            if gv.shape != (self.d,):
                raise ValueError(f"goal_velocity must have shape ({self.d},), got {gv.shape}")
            gl = gv.tolist()
            if gl != self._gd_list and not _usable(gl):
                self.goal_faults += 1
                gv = self._zero
                gl = self._zero.tolist()
            if gl != self._gd_list or not self._has_gd:
                self._gd_list = gl
                self._gd[:] = gv
                self._k_gd = math.nan
                self._has_gd = True
                new_meas = True
                self._Fa_valid = False
        if self._has_gd and self._eq22:
            # eq. (22), evaluated when a measurement arrives or the deadline jumps, and held in
            # between (a smoothly moving deadline moves the estimate by far less than the goal's
            # own motion between two measurements)
            if new_meas or abs(deadline - self._last_deadline) > cfg.max_deadline_rate * dt:
                # goal_estimate(goal_meas, gd, t, deadline), in scalars
                k = goal_estimate_gain(self.t, deadline)
                ghat = [k * v + g for g, v in zip(self._goal_list, self._gd_list)]
                if ghat != self._goal_used_list:
                    self.goal[:] = ghat
                    self._set_goal_frame(ghat)
        elif new_meas and self._goal_list != self._goal_used_list:
            self.goal[:] = self._goal_list
            self._set_goal_frame(self._goal_list)
        # --- time
        tau_a = self.tau
        dtheta, taudot = self._advance_time(dt, deadline)
        tau_b = self.tau
        # --- transformation system, exact in phase time, sub-stepped when the phase runs fast
        if dtheta <= self._theta_max:
            n_sub = 1
        else:
            n_sub = min(int(math.ceil(dtheta / self._theta_max)), 1000)
            self.substeps_taken += n_sub - 1
        h = dtheta / n_sub
        disc = self._disc
        disc.update(h)
        if h != self._M3_h:
            self._M3[:2, :4] = disc.M
            self._M3_h = h
        if not self._Fa_valid:
            if self._y_phase == self.s:
                self._input_again(tau_a, FF[0])
            else:
                self._input(self.s, tau_a, FF[0])
        s = self.s
        integrate = self.phase.integrate_step
        Fb, M3, tmp = self._Fb, self._M3, self._tmp3
        for j in range(1, n_sub + 1):
            s = integrate(s, h)
            self._input(s, tau_b if j == n_sub else tau_a + (tau_b - tau_a) * (j / n_sub), Fb)
            np.dot(M3, zf, out=tmp)   # Discretisation.step, with F_a <- F_b in the same product
            zf[:3] = tmp
        self._Fa_valid = True
        self.s = s
        self.t += dt
        self._last_deadline = deadline
        # --- outputs: [x; xd; xdd] = O zf, x = e + g, xdd = (dv/dtheta - v taudot) / tau^2,
        # dv/dtheta = -K e - D v + F_b
        O = self._O
        if tau_b != self._O_key[0] or taudot != self._O_key[1]:
            itau2 = 1.0 / (tau_b * tau_b)
            O[1, 1] = 1.0 / tau_b
            O[2] = (-self._K * itau2, -(self._D + taudot) * itau2, 0.0, itau2, 0.0)
            self._O_key = (tau_b, taudot)
        if out is None:
            out = Reference.zeros(self.d)
        B = out.block
        if B is not None:
            np.dot(O, zf, out=B)
            x = out.x   # B[0], checked when out was made
            if x.base is not B:
                x = B[0]   # a row reassigned since: the state never reads a stale array
            self.x[:] = x
        else:
            np.add(self.goal, zf[0], out=self.x)
            out.x[:] = self.x
            np.dot(O[1], zf, out=out.xd)
            np.dot(O[2], zf, out=out.xdd)
        # --- convergence and deadline
        if not self.converged:
            e = zf[0]
            if float(e @ e) < self._tol2:
                self.converged = True
                self.final_time = self.t
            elif self.t > deadline + 1e-9:
                self.deadline_missed = True
        return out


def _usable(values: list) -> bool:
    """A measurement whose squared norm is finite: no NaN or inf, and no overflow in the
    products that use it (no floating-point warning either)."""
    h = math.hypot(*values)
    return math.isfinite(h * h)


def _as_vector(name, value, d):
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape ({d},), got {value!r}") from None


def _vec(name, value, d):
    a = finite_array(name, value, 1)
    if a.shape != (d,):
        raise ValueError(f"{name} must have shape ({d},), got {a.shape}")
    return a.copy()
