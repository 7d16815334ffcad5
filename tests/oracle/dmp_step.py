"""The numpy DMP step the project shipped before its step was written once (:mod:`wbc_dmp.dmp.core`),
kept as the oracle the single-source step is held against (tests/test_dmp_compiled.py), the way
Crocoddyl keeps its Python reference models among its tests.

It is the old ``Clock`` (clock.py), ``PositionSystem`` (position.py, without its compiled goal frame),
``QuaternionSystem`` (orientation.py), the phase steps and tau laws (phase.py, timing.py), the exact
discretisation (transform.py) and the 3-D roto-dilation (spatial.py) as they were, verbatim but for
imports, plus :class:`OracleExecution`, the old ``Execution.__init__`` and numpy ``Execution.step``.
It shares with the package only what is not part of the step: the learned ``Dmp``, the quaternion
algebra, the generic d-dimensional roto-dilation, (22)'s gain and the input checks.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Callable

import numpy as np

from wbc_dmp.dmp.goal import goal_estimate_gain
from wbc_dmp.dmp.orientation import (
    ORIENTATION_TOL_FLOOR,
    OrientationReference,
    _cross_terms,
    _jr_coeffs,
    _unit,
    quat_error,
    quat_exp,
    quat_mul,
)
from wbc_dmp.dmp.position import Reference, _as_vector, _usable, _vec
from wbc_dmp.dmp.spatial import _rotodilation_generic, unit3

MAX_SUBSTEPS = 1000


# ---------------------------------------------------------------- phase.py: the exact phase steps and (16)
def integrate_step(phase, s: float, dtheta: float) -> float:
    """``ExponentialPhase.integrate_step`` / ``PolynomialPhase.integrate_step``."""
    if phase.name == "exponential":
        return s * math.exp(-phase.alpha * dtheta)
    d = phase.delta
    if s > d:
        s2 = s * s - 2.0 * dtheta / phase.alpha
        if s2 >= d * d:
            return math.sqrt(s2)
        dtheta -= phase.alpha * (s * s - d * d) / 2.0
        s = d
    return s * math.exp(-phase.alpha_prime * dtheta)


def tau_for_deadline(phase, s: float, remaining: float) -> float:
    if phase.tau_reading == "consistent":
        return 2.0 * remaining / (phase.alpha * s * s)
    return 2.0 * phase.alpha * remaining / (s * s)


def tau_rate(phase, s: float, deadline_rate: float) -> float:
    if phase.tau_reading == "consistent":
        return 2.0 * deadline_rate / (phase.alpha * s * s)
    return (2.0 * phase.alpha * (deadline_rate - 1.0) + 2.0 / phase.alpha) / (s * s)


# ---------------------------------------------------------------- timing.py
def adaptive_control(
    s: float, s_hat: float, ratio: float, tau_hat: float, delta: float, tau_min: float, tau_max: float
) -> float:
    """Control input u of eq. (11), clamped to ``[tau_min, tau_max]``.

    Parameters
    ----------
    s, s_hat : float
        Current and desired phase.
    ratio : float
        ``|x_bar| / |x_bar_d|`` of eq. (12).
    tau_hat : float
        Desired tau of eq. (14) (s).
    """
    u = (s_hat / s) * ratio * tau_hat if s > delta else tau_hat
    return min(max(u, tau_min), tau_max)


def first_order_response(tau: float, u: float, k_tau: float, dt: float):
    """Exact step of ``dtau/dt = -k_tau (tau - u)`` (eq. 10) with u held over ``dt``.

    Returns
    -------
    tau_end : float
    dtheta : float
        ``integral_0^dt ds / tau(s) = dt/u + ln(tau_end / tau) / (u k_tau)``.
    taudot_end : float
        ``dtau/dt`` at the end of the step.
    """
    tau_end = u + (tau - u) * math.exp(-k_tau * dt)
    dtheta = dt / u + math.log(tau_end / tau) / (u * k_tau)
    return tau_end, dtheta, -k_tau * (tau_end - u)


def polynomial_tau(phase, s: float, t: float, deadline: float, dt: float, tau_min: float, tau_max: float):
    """tau of eq. (16) for the polynomial system; returns ``(tau, missed)``.

    ``missed`` is True when the deadline is less than one control step ahead (or past).
    """
    remaining = deadline - t
    missed = remaining < dt
    tau = tau_for_deadline(phase, s, max(remaining, dt))
    return min(max(tau, tau_min), tau_max), missed


def baseline_update(
    lam: float, t_pred: float, t_pred_prev: float, deadline: float, kp: float, kd: float, sign: str
) -> float:
    """Scaling factor of eq. (9): ``lambda <- lambda -/+ k_p (T_pred - T_hat) - k_d dT_pred``."""
    p = kp * (t_pred - deadline)
    lam = lam - p if sign == "corrected" else lam + p
    return lam - kd * (t_pred - t_pred_prev)


def exponential_exact_tau(
    alpha: float, s: float, s_end: float, t: float, deadline: float, dt: float, tau_min: float, tau_max: float
):
    """tau that brings the exponential phase (2) from ``s`` to ``s_end`` at ``deadline`` (s) exactly:
    ``alpha (T_hat - t) / ln(s / s_end)``, clamped to ``[tau_min, tau_max]``; returns ``(tau, missed)``.

    ``missed`` is True when the deadline is less than one control step ahead (or past): it is then treated
    as one step away, as in :func:`polynomial_tau`. Needs ``s > s_end``."""
    remaining = deadline - t
    missed = remaining < dt
    tau = alpha * max(remaining, dt) / math.log(s / s_end)
    return min(max(tau, tau_min), tau_max), missed


# ---------------------------------------------------------------- transform.py
class Discretisation:
    """Exact zero/first-order-hold discretisation of ``[[0, 1], [-K, -D]]`` over phase time h.

    After :meth:`update`, one step is
    ``[e', v'] = Phi [e, v] + G0 F_a + G1 (F_b - F_a)`` with ``e = x - g``, where F is linear in
    phase time between ``F_a`` (start) and ``F_b`` (end); the same 2x2 system applies to every
    coordinate, so with the rows ``[e; v; F_a; F_b]`` stacked, a step is one (2, 4) product.

    Parameters
    ----------
    K, D : float
        Stiffness and damping (> 0).
    """

    def __init__(self, K: float, D: float):
        self.K = float(K)
        self.D = float(D)
        self.h = -1.0
        self.M = np.zeros((2, 4))
        """``[P | G]``: state transition ``exp(A h)`` and input matrix, shape (2, 4)."""
        self.M[0, 0] = self.M[1, 1] = 1.0
        self._m = self.M.reshape(-1)

    def __getstate__(self):
        state = self.__dict__.copy()
        del state["_m"]  # a view of M: rebuilt, not copied
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._m = self.M.reshape(-1)

    @property
    def P(self) -> np.ndarray:
        """State transition ``exp(A h)``, shape (2, 2)."""
        return self.M[:, :2]

    @property
    def G(self) -> np.ndarray:
        """Input matrix, columns multiplying ``F_a`` and ``F_b``, shape (2, 2)."""
        return self.M[:, 2:]

    def update(self, h: float) -> None:
        """Compute the coefficients for a phase-time step ``h`` (> 0); cached when h repeats."""
        if h == self.h:
            return
        self.h = h
        K, D = self.K, self.D
        mu = -0.5 * D
        disc = 0.25 * D * D - K
        z = disc * h * h
        if abs(z) < 1e-6:
            C = 1.0 + z / 2.0 + z * z / 24.0
            S = h * (1.0 + z / 6.0 + z * z / 120.0)
        elif disc > 0.0:
            w = math.sqrt(disc)
            C = math.cosh(w * h)
            S = math.sinh(w * h) / w
        else:
            w = math.sqrt(-disc)
            C = math.cos(w * h)
            S = math.sin(w * h) / w
        ex = math.exp(mu * h)
        # exp(A h) = e^{mu h} [(C - mu S) I + S A],  A = [[0, 1], [-K, -D]]
        p01 = ex * S
        p11 = ex * (C - mu * S - D * S)
        if h * (D + math.sqrt(K)) < 0.02:
            # series of G0 = sum A^k e2 h^(k+1)/(k+1)! and G1 = sum A^k e2 h^(k+1)/(k+2)!: the
            # closed forms below cancel catastrophically for tiny phase steps (tau near tau_max)
            a1 = (1.0, -D)
            a2 = (-D, D * D - K)
            a3 = (D * D - K, 2.0 * K * D - D**3)
            h2, h3, h4 = h * h, h**3, h**4
            g0e = a1[0] * h2 / 2 + a2[0] * h3 / 6 + a3[0] * h4 / 24
            g0v = h + a1[1] * h2 / 2 + a2[1] * h3 / 6 + a3[1] * h4 / 24
            g1e = a1[0] * h2 / 6 + a2[0] * h3 / 24 + a3[0] * h4 / 120
            g1v = h / 2 + a1[1] * h2 / 6 + a2[1] * h3 / 24 + a3[1] * h4 / 120
        else:
            # A^-1 = (1/K) [[-D, -1], [K, 0]];  G0 = A^-1 (Phi - I) e2
            g0e = (-D * p01 - (p11 - 1.0)) / K
            g0v = p01
            # G1 = A^-2 (Phi - I - h A) e2 / h = A^-1 (G0 - h e2) / h
            ye, yv = g0e, g0v - h
            g1e = (-D * ye - yv) / (K * h)
            g1v = ye / h
        # one assignment through the flat view (cheaper than eight item assignments)
        self._m[:] = (ex * (C - mu * S), p01, g0e - g1e, g1e, -K * p01, p11, g0v - g1v, g1v)

    def step(self, zf: np.ndarray, tmp: np.ndarray) -> None:
        """Advance the state rows of ``zf = [e; v; F_a; F_b]`` (shape (4, d)) in place.

        ``tmp`` is a (2, d) scratch array.
        """
        np.dot(self.M, zf, out=tmp)
        zf[:2] = tmp


# ---------------------------------------------------------------- spatial.py
def rotodilation3_values(a, b, a_unit=None):
    """The 3-D roto-dilation in scalars: the nine entries of S, row by row, as a tuple.

    ``a`` and ``b`` are sequences of three floats (as :func:`rotodilation`); ``a_unit`` is
    :func:`unit3` of ``a`` when the caller keeps it (a moving goal changes only ``b``). Returns
    None for an antiparallel pair, which the generic path handles. This is the per-tick path of
    a moving goal: plain floats cost less than numpy's calls for nine numbers.
    """
    u0, u1, u2, ia = unit3(a) if a_unit is None else a_unit
    b0, b1, b2 = b
    nb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if nb == 0.0:
        return (0.0,) * 9
    ib = 1.0 / nb
    w0, w1, w2 = b0 * ib, b1 * ib, b2 * ib
    c = u0 * w0 + u1 * w1 + u2 * w2
    k0, k1, k2 = u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0  # sin(th) * axis
    sn2 = k0 * k0 + k1 * k1 + k2 * k2
    sc = nb * ia
    if sn2 < 1e-24:
        if c > 0.0:
            return (sc, 0.0, 0.0, 0.0, sc, 0.0, 0.0, 0.0, sc)
        return None
    f = (1.0 - c) / sn2  # (1 - cos) / sin^2
    # R = c I + [k]x + f k k^T
    return (
        sc * (c + f * k0 * k0),
        sc * (-k2 + f * k0 * k1),
        sc * (k1 + f * k0 * k2),
        sc * (k2 + f * k1 * k0),
        sc * (c + f * k1 * k1),
        sc * (-k0 + f * k1 * k2),
        sc * (-k1 + f * k2 * k0),
        sc * (k0 + f * k2 * k1),
        sc * (c + f * k2 * k2),
    )


# ---------------------------------------------------------------- clock.py
class Clock:
    """Phase, tau and deadline of one run, shared by its transformation systems.

    Parameters
    ----------
    dmp : Dmp
        The learned DMP (its config, phase system, demonstration duration and tau).
    deadline : float
        Initial desired execution time T_hat (s), > 0.

    Attributes (read them; a perturbation study may write ``s``)
    ----------
    t : float
        Elapsed time (s).
    s, tau : float
        Phase and temporal scaling (s) at the end of the last step.
    s_start, tau_start : float
        The same at the start of the last step.
    n_sub : int
        Sub-steps of the last step; ``s_sub[:n_sub]``, ``tau_sub[:n_sub]`` are the phase and tau
        at the end of each, ``h`` its phase-time length.
    taudot : float
        ``d tau / dt`` at the end of the last step (1/1; 0 for a jump, see
        ``DmpConfig.max_deadline_rate``).
    deadline_missed : bool
        True once the run was still going later than the deadline, or was asked to finish in
        less than one control step.
    converged, final_time : bool, float or None
        Whether every transformation system was within its convergence ball at the end of some
        step, and the first such time (s) (:meth:`finish`).
    substeps_taken : int
        Extra sub-steps taken because the phase ran fast (small tau).
    """

    def __init__(self, dmp, deadline: float):
        cfg = dmp.config
        self.dmp = dmp
        self.cfg = cfg
        self.law = cfg.resolved_law
        self.phase = dmp.phase
        self.t = 0.0
        self.s = 1.0
        # tau scales linearly with the execution time (eq. 14)
        self.tau0 = dmp.tau_demo * deadline / dmp.duration
        self.tau = self.tau0
        self.tau_min = cfg.tau_min_ratio * dmp.tau_demo
        self.tau_max = cfg.tau_max_ratio * dmp.tau_demo
        self.s_start = 1.0
        self.tau_start = self.tau0
        self.taudot = 0.0
        self.n_sub = 1
        self.h = 0.0
        self.s_sub = [1.0] * MAX_SUBSTEPS
        self.tau_sub = [self.tau0] * MAX_SUBSTEPS
        self.theta_max = cfg.substep_theta or dmp._dtheta_demo / cfg.n_kernels
        self.deadline_missed = False
        self.converged = False
        self.final_time: float | None = None
        self.substeps_taken = 0
        self._last_deadline = deadline
        self._s_hat = 1.0
        self._lam = 1.0
        self._t_pred_prev = math.nan
        self._fast_poly = self.law == "polynomial" and cfg.tau_reading != "literal" and cfg.tau_update == "on_change"
        #: ``|x_bar| / |x_bar_d|`` of (12) at the current phase (adaptive law), set by the owner
        self.ratio: Callable[[], float] | None = None
        #: ``tau -> predicted finish time`` (baseline (9)), set by the owner
        self.predictor: Callable[[float, float, float | None], float] | None = None

    # -------------------------------------------------------------- the step
    def advance(self, dt: float, deadline: float) -> int:
        """Advance tau, the sub-step grid, the phase and t by one control step; return ``n_sub``.

        ``dt`` (s) and ``deadline`` (s) were checked by the caller.
        """
        s = self.s
        tau_a = self.tau
        self.s_start = s
        self.tau_start = tau_a
        if self._fast_poly and deadline == self._last_deadline and self.t != 0.0 and not self.deadline_missed:
            dtheta, taudot = dt / tau_a, 0.0  # _advance_tau with nothing to update (the common case)
        else:
            dtheta, taudot = self._advance_tau(dt, deadline)
        tau_b = self.tau
        self.taudot = taudot
        # sub-steps: the forcing term is sampled at least once per kernel spacing
        if dtheta <= self.theta_max:
            n_sub = 1
        else:
            n_sub = min(int(math.ceil(dtheta / self.theta_max)), MAX_SUBSTEPS)
            self.substeps_taken += n_sub - 1
        h = dtheta / n_sub
        self.h = h
        self.n_sub = n_sub
        integrate = lambda s, h, ph=self.phase: integrate_step(ph, s, h)  # noqa: E731
        s_sub, tau_sub = self.s_sub, self.tau_sub
        if n_sub == 1:
            s = integrate(s, h)
            s_sub[0] = s
            tau_sub[0] = tau_b
        else:
            for j in range(1, n_sub + 1):
                s = integrate(s, h)
                s_sub[j - 1] = s
                tau_sub[j - 1] = tau_b if j == n_sub else tau_a + (tau_b - tau_a) * (j / n_sub)
        self.s = s
        self.t += dt
        self._last_deadline = deadline
        return n_sub

    def finish(self, done: bool, deadline: float) -> None:
        """End-of-step bookkeeping shared by every transformation system: ``done`` (all systems
        within their convergence balls this step) sets ``converged`` and ``final_time`` (s) the
        first time; still running later than ``deadline`` (s) sets ``deadline_missed``."""
        if done:
            self.converged = True
            self.final_time = self.t
        elif self.t > deadline + 1e-9:
            self.deadline_missed = True

    # -------------------------------------------------------------- temporal laws
    def _advance_tau(self, dt, deadline):
        """Advance tau over one step; return (dtheta, taudot at the end of the step)."""
        tau = self.tau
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
            if self.s > self.phase.delta and (
                changed
                or self.t == 0.0
                or self.deadline_missed
                or cfg.tau_reading == "literal"
                or cfg.tau_update == "every_step"
            ):
                tau, missed = polynomial_tau(self.phase, self.s, self.t, deadline, dt, self.tau_min, self.tau_max)
                if missed:
                    self.deadline_missed = True
                # d/dt of (16) along the phase (0 while tau is clamped or the deadline is past)
                clamped = tau <= self.tau_min or tau >= self.tau_max
                taudot = 0.0 if (missed or clamped) else tau_rate(self.phase, self.s, rate)
            else:
                taudot = 0.0
            self.tau = tau
            return dt / tau, taudot
        if law == "constant":
            return dt / tau, 0.0
        if law == "exponential_exact":
            s_end = math.exp(-cfg.alpha)  # the demonstration's end phase (tau = T_d, section II)
            if self.s > s_end and (deadline != self._last_deadline or self.t == 0.0 or self.deadline_missed):
                tau, missed = exponential_exact_tau(
                    cfg.alpha, self.s, s_end, self.t, deadline, dt, self.tau_min, self.tau_max
                )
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
            ratio = self.ratio() if (self.s > cfg.delta and self.ratio is not None) else 1.0
            u = adaptive_control(self.s, s_hat, ratio, tau_hat, cfg.delta, self.tau_min, self.tau_max)
            if cfg.tau_response == "first_order":
                tau_end, dtheta, taudot = first_order_response(tau, u, cfg.k_tau, dt)
            else:
                # tau = u: a change larger than a deadline moving at max_deadline_rate would cause
                # is a jump, whose (impulsive) derivative is left out of the acceleration
                big = abs(u - tau) > cfg.max_deadline_rate * dt * self.dmp.tau_demo / self.dmp.duration
                tau_end, dtheta, taudot = u, dt / u, (0.0 if big else (u - tau) / dt)
            self.tau = tau_end
            return dtheta, taudot
        # forward-simulation baseline (9)
        assert self.predictor is not None, "the forward-simulation law needs a predictor"
        t_pred = self.predictor(self._lam * self.tau0, dt, None)
        prev = t_pred if math.isnan(self._t_pred_prev) else self._t_pred_prev
        kp = cfg.baseline_kp if cfg.baseline_kp is not None else 1.0 / self.dmp.duration
        lam = baseline_update(self._lam, t_pred, prev, deadline, kp, cfg.baseline_kd, cfg.baseline_sign)
        lam = min(max(lam, self.tau_min / self.tau0), self.tau_max / self.tau0)
        self._lam = lam
        self._t_pred_prev = t_pred
        new_tau = lam * self.tau0
        taudot = (new_tau - tau) / dt
        self.tau = new_tau
        return dt / new_tau, taudot


# ---------------------------------------------------------------- position.py
class PositionSystem:
    """The position transformation system of one run, driven by a :class:`~.clock.Clock`.

    Parameters
    ----------
    dmp : Dmp
        The learned DMP (forcing weights, demonstration, config).
    clock : Clock
        The run's temporal core; this system reads ``s``, ``tau`` and the sub-step grid from it.
    x0, goal : array, shape (d,), optional
        Start (default: the demonstration's) and goal (default: the demonstration's).

    Attributes (read them; do not write them)
    ----------
    x, v : array, shape (d,)
        Position and tau-scaled velocity.
    goal : array, shape (d,)
        Goal currently used (estimate (22) when a goal velocity is given).
    goal_faults : int
        Goal measurements that were not finite (the last valid goal was held).
    """

    # attributes that are views of other attributes: numpy's deepcopy/pickle would detach them
    # (and _frame, the compiled goal frame bound to these arrays, and its bound take)
    _VIEWS = ("_z", "v", "_FF", "_Fa", "_Fb", "_S", "_S_aug_flat", "_SBT_top", "_u", "_frame", "_frame_take")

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
        if "_gd" in self.__dict__:  # (__init__ binds the frame once its arrays exist)
            self._bind_frame()

    def _bind_frame(self):
        self._frame = None  # (the package's compiled goal frame; the oracle has none)
        self._frame_take = None

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in self._VIEWS:
            state.pop(k, None)
        return state

    def __setstate__(self, state):
        """Copies (``copy.deepcopy``, pickle) get their own views of their own buffers."""
        self.__dict__.update(state)
        self._bind_views()

    def __init__(self, dmp, clock, x0=None, goal=None):
        cfg = dmp.config
        self.dmp = dmp
        self.cfg = cfg
        self.clock = clock
        d = dmp.n_dims
        self.d = d
        self.x0 = dmp.x0_demo.copy() if x0 is None else _vec("x0", x0, d)
        self.goal = dmp.goal_demo.copy() if goal is None else _vec("goal", goal, d)
        self._goal_list = self.goal.tolist()
        self._goal_used_list = self.goal.tolist()
        self._gd_list = [0.0] * d
        self._zero = np.zeros(d)
        self.x = self.x0.copy()
        self._zf = np.zeros((5, d))  # rows: e = x - goal, v, F_a, F_b, goal (one product per step)
        self.goal_faults = 0
        self._K = cfg.K
        self._D = cfg.damping
        self._disc = Discretisation(cfg.K, cfg.damping)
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
        self._expo = np.stack([-fc.widths, 2.0 * fc.widths * fc.centres, -fc.widths * fc.centres**2])
        self._s3 = np.ones(3)
        self._y = np.empty(d + 1)  # [u; total] of the last forcing evaluation
        # the goal frame in _goal.c (compiled.goal_kernels), when built and selected: d = 3, (8)
        self._frame_c = False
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
        self._kgd = np.zeros(d)  # the feedback term of (21), D tau gd (or D gd), cached
        self._k_gd = math.nan  # the factor it was computed with (nan: stale)
        self._eq22 = cfg.goal_estimate == "eq22"
        self._inv_delta = np.zeros(d)
        self._Fa_valid = False
        self._bind_frame()
        self._set_goal_frame()

    # -------------------------------------------------------------- helpers
    def _set_goal_frame(self, goal: list | None = None):
        """Recompute everything that depends on the goal: S (eq. 8), the input map, (12)'s axes.

        ``goal`` is ``self.goal.tolist()`` when the caller has it. Scalar arithmetic: for a
        handful of coordinates it is cheaper than numpy's calls (this runs at the goal
        sensor's rate). For d = 3 and the roto-dilation, ``_goal.GoalFrame.set`` does the same
        arithmetic in one call (S, ``[S | -delta]``, its product with the weights, ``zf``) when
        built and selected (:func:`.compiled.goal_kernels`); this body is its reference.
        """
        cfg, d = self.cfg, self.d
        if goal is None:
            goal = self.goal.tolist()
        dl = [g - x for g, x in zip(goal, self._x0_list, strict=False)]
        nd = math.hypot(*dl)
        self._delta_norm = nd
        m = cfg.mu * nd
        self._tol2 = m * m  # (a float ** raises on overflow; * gives inf)
        if self._frame is not None and self._frame.set(dl, goal):
            self._goal_used_list = goal
            self._Fa_valid = False
            self._axes_valid = False
            return
        self._delta[:] = dl
        # F = K (s / total) [S | -delta] [W^T psi; total]: a new goal only changes this d x (d+1),
        # folded into the forcing weights once here rather than at every evaluation
        vals = None
        if cfg.spatial == "rotodilation" and d == 3:
            vals = rotodilation3_values(self._delta_demo_list, dl, self._demo_unit)
        if vals is not None:
            self._S_aug_flat[:] = (
                vals[0],
                vals[1],
                vals[2],
                -dl[0],
                vals[3],
                vals[4],
                vals[5],
                -dl[1],
                vals[6],
                vals[7],
                vals[8],
                -dl[2],
            )
        else:
            if cfg.spatial == "rotodilation":
                _rotodilation_generic(self._delta_demo, self._delta, self._S)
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
        self._mu2 = self.cfg.mu**2
        self._axes_valid = True

    def _input(self, s, tau, out):
        """F of the phase-time system (eq. 21 with K f) at phase s, written into out (d,)."""
        psi = self.kernels(s, self._psi)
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

    def kernels(self, s: float, out: np.ndarray) -> np.ndarray:
        """Kernel values ``psi_i = exp(-h_i (s - c_i)^2)``, up to a common factor, at phase s into ``out`` (n_kernels,).

        The factor makes ``max_i psi_i = 1`` (see the body); every user takes ratios of them.

        The orientation system shares these kernels (same phase, same centres): it reads
        :attr:`_psi` when ``_y_phase == s`` and calls this with its own buffer otherwise.
        """
        s3 = self._s3
        s3[0] = s * s
        s3[1] = s
        np.dot(s3, self._expo, out=out)  # -h (s - c)^2 expanded: one product
        # shifted by the largest exponent, so the largest kernel is exactly 1: the forcing term
        # uses psi only through ratios (W^T psi / sum psi), which the common factor leaves
        # unchanged, and far from every centre (s -> 0 with many or narrow kernels) the raw
        # values underflow to a subnormal or zero sum and their ratio to NaN
        out -= out.max()
        return np.exp(out, out=out)

    def _add_feedback(self, tau, out):
        """``out += D tau gd`` (the consistent (21)) or ``D gd`` (the printed one)."""
        k = self._D * (tau if self.cfg.goal_feedback == "scaled" else 1.0)
        if k != self._k_gd:
            np.multiply(self._gd, k, out=self._kgd)
            self._k_gd = k
        out += self._kgd

    def _input_again(self, s, tau, out):
        """F at the phase of the last forcing evaluation, in the current goal frame.

        The kernel values ``psi`` depend on the phase only, so a new goal needs one product
        with the refreshed weights, not a new evaluation of the kernels.
        """
        if self._c_last > 0.0:
            np.dot(self._SBT, self._psi, out=self._y)
            np.multiply(self._u, self._c_last, out=out)
        else:
            np.multiply(self._delta, -self._K * s, out=out)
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
        s = self.clock.s
        i = bisect_left(st, s)
        if i <= 0:
            rd = rt[0]
        elif i >= len(st):
            rd = rt[-1]
        else:
            w = (s - st[i - 1]) / (st[i] - st[i - 1])
            rd = [a + w * (b - a) for a, b in zip(rt[i - 1], rt[i], strict=False)]
        xbar_d2 = 0.0
        for row in self._ratio_rows:  # rows of S scaled by 1 / (g - x0), used axes only
            y = 0.0
            for r, c in zip(row, rd, strict=False):
                y += r * c
            xbar_d2 += y * y
        if xbar_d2 <= self._mu2:
            return 1.0
        xbar2 = 0.0
        for e, inv in zip(self._zf[0].tolist(), self._inv_list, strict=False):
            y = e * inv
            xbar2 += y * y
        return math.sqrt(xbar2 / xbar_d2)

    # -------------------------------------------------------------- the baseline's predictor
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
        s = self.clock.s
        Fa, Fb = zf[2], zf[3]
        self._input(s, tau, Fa)
        tol2 = (self.cfg.mu * self._delta_norm) ** 2
        e = zf[0]
        integrate = lambda s, h, ph=self.dmp.phase: integrate_step(ph, s, h)  # noqa: E731
        for k in range(1, int(max_time / dt) + 1):
            s = integrate(s, dtheta)
            self._input(s, tau, Fb)
            disc.step(zf, tmp)
            Fa[:] = Fb
            if float(e @ e) < tol2:
                return self.clock.t + k * dt
        return self.clock.t + max_time

    def reference(self, out: Reference | None = None) -> Reference:
        """The reference at the current time without advancing: ``x``, ``v / tau`` and the
        acceleration with tau held (use it for the first tick of a loop; :meth:`step` returns
        the next ones)."""
        if out is None:
            out = Reference.zeros(self.d)
        s, tau = self.clock.s, self.clock.tau
        F = self._input(s, tau, np.empty(self.d))
        out.x[:] = self.x
        np.divide(self.v, tau, out=out.xd)
        out.xdd[:] = (-self._K * self._zf[0] - self._D * self.v + F) / (tau * tau)
        return out

    # -------------------------------------------------------------- the step
    def take_goal(self, dt: float, deadline: float, goal=None, goal_velocity=None) -> None:
        """Take this step's goal measurement and goal velocity (before the clock advances).

        ``goal`` (d,) and ``goal_velocity`` (d,) are as in :meth:`~.primitive.Execution.step`:
        a non-finite measurement is held over and counted in ``goal_faults``; a wrong shape is
        a programming error (ValueError). With a goal velocity and ``goal_estimate="eq22"`` the
        estimate (22) is evaluated at the clock's current ``t`` when a measurement arrives or the
        deadline (s) jumps, and held in between.
        """
        take = self._frame_take
        if take is not None and (goal is not None or goal_velocity is not None):
            # the common case (float64 3-vectors, usable values) in _goal.c; -1: not handled there
            done = take(self, goal, goal_velocity)
            if done >= 0:
                if done == 1:  # an antiparallel goal: the generic goal frame
                    self._set_goal_frame(self._goal_list)
                return
        cfg = self.cfg
        new_meas = False
        if goal is not None:
            g = goal if type(goal) is np.ndarray and goal.dtype.kind == "f" else _as_vector("goal", goal, self.d)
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
            gv = (
                goal_velocity
                if type(goal_velocity) is np.ndarray and goal_velocity.dtype.kind == "f"
                else _as_vector("goal_velocity", goal_velocity, self.d)
            )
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
            clock = self.clock
            if new_meas or abs(deadline - clock._last_deadline) > cfg.max_deadline_rate * dt:
                # goal_estimate(goal_meas, gd, t, deadline), in scalars
                k = goal_estimate_gain(clock.t, deadline)
                ghat = [k * v + g for g, v in zip(self._goal_list, self._gd_list, strict=False)]
                if ghat != self._goal_used_list:
                    self.goal[:] = ghat
                    self._set_goal_frame(ghat)
        elif new_meas and self._goal_list != self._goal_used_list:
            self.goal[:] = self._goal_list
            self._set_goal_frame(self._goal_list)

    def advance(self, out: Reference) -> bool:
        """Walk the clock's sub-step grid of this step (after :meth:`.Clock.advance`), write the
        outputs into ``out`` and return whether ``|g - x| < mu |g - x0|`` now.

        Per sub-step, exact in phase time: ``[e'; v'] = Phi [e; v] + G0 F_a + G1 (F_b - F_a)``
        (:class:`.transform.Discretisation`), F of (7)/(21) at the sub-step's phase and tau.
        Outputs ``x = e + g``, ``x' = v / tau``, ``x'' = (dv/dtheta - v tau') / tau^2`` with
        ``dv/dtheta = -K e - D v + F_b`` (eq. 7 and the tau-dot term), all from one product.
        """
        clock = self.clock
        zf = self._zf
        n_sub = clock.n_sub
        h = clock.h
        tau_a = clock.tau_start
        if h != self._M3_h:  # (the orientation system reads the same discretisation after this)
            disc = self._disc
            disc.update(h)
            self._M3[:2, :4] = disc.M
            self._M3_h = h
        if not self._Fa_valid:
            s0 = clock.s_start
            if self._y_phase == s0:
                self._input_again(s0, tau_a, self._Fa)
            else:
                self._input(s0, tau_a, self._Fa)
        Fb, M3, tmp = self._Fb, self._M3, self._tmp3
        if n_sub == 1:
            self._input(clock.s, clock.tau, Fb)
            np.dot(M3, zf, out=tmp)  # Discretisation.step, with F_a <- F_b in the same product
            zf[:3] = tmp
        else:
            s_sub, tau_sub = clock.s_sub, clock.tau_sub
            for j in range(n_sub):
                self._input(s_sub[j], tau_sub[j], Fb)
                np.dot(M3, zf, out=tmp)
                zf[:3] = tmp
        self._Fa_valid = True
        # --- outputs: [x; xd; xdd] = O zf, x = e + g, xdd = (dv/dtheta - v taudot) / tau^2,
        # dv/dtheta = -K e - D v + F_b
        tau_b = clock.tau
        taudot = clock.taudot
        O = self._O
        if tau_b != self._O_key[0] or taudot != self._O_key[1]:
            itau2 = 1.0 / (tau_b * tau_b)
            O[1, 1] = 1.0 / tau_b
            O[2] = (-self._K * itau2, -(self._D + taudot) * itau2, 0.0, itau2, 0.0)
            self._O_key = (tau_b, taudot)
        B = out.block
        if B is not None:
            np.dot(O, zf, out=B)
            x = out.x  # B[0], checked when out was made
            if x.base is not B:
                x = B[0]  # a row reassigned since: the state never reads a stale array
            self.x[:] = x
        else:
            np.add(self.goal, zf[0], out=self.x)
            out.x[:] = self.x
            np.dot(O[1], zf, out=out.xd)
            np.dot(O[2], zf, out=out.xdd)
        e = zf[0]
        return float(e @ e) < self._tol2


# ---------------------------------------------------------------- orientation.py
def _jr_output_coeffs(th2: float):
    """``(c2, c3, c2'/theta, c3'/theta)`` at ``theta^2 = th2``: :func:`_jr_coeffs`' c2, c3 and their
    derivatives by theta over theta, for ``(dJ_r/dtheta) v`` along a moving rotation vector (one
    sqrt, sin and cos; series below 1e-4 rad)."""
    if th2 < 1e-8:
        return (0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0, -1.0 / 12.0 + th2 / 180.0, -1.0 / 60.0 + th2 / 1260.0)
    th = math.sqrt(th2)
    sn, cs = math.sin(th), math.cos(th)
    c2 = (1.0 - cs) / th2
    c3 = (th - sn) / (th2 * th)
    return c2, c3, (sn / th - 2.0 * c2) / th2, (c2 - 3.0 * c3) / th2


class QuaternionSystem:
    """The orientation transformation system of one run, driven by a :class:`~.clock.Clock`.

    Parameters
    ----------
    dmp : Dmp
        A DMP with an orientation part (``dmp.orientation``).
    clock : Clock
        The run's temporal core (shared with the position system).
    shared : PositionSystem
        The run's position system, whose kernels this system shares (same phase, same centres):
        its kernel values are reused when they are current, saving one evaluation per step.
    q0, goal : array, shape (4,), optional
        Start and goal orientation (default: the demonstration's), unit quaternions (w, x, y, z).

    Attributes (read them)
    ----------
    q : tuple of 4 float
        Current orientation; ``zeta`` (3 floats): tau-scaled velocity in the goal's chart (rad).
    goal : tuple of 4 float
    out : OrientationReference
        q, omega (rad/s), omega' (rad/s^2) at the end of the last step (written in place).
    """

    def __init__(self, dmp, clock, shared, q0=None, goal=None):
        om = dmp.orientation
        cfg = dmp.config
        self.clock = clock
        self.shared = shared
        self._K = cfg.K
        self._D = cfg.damping
        self._mu = cfg.mu
        self._spatial = cfg.spatial == "rotodilation"
        n_k = dmp.forcing.centres.shape[0]
        self._psi = np.empty(n_k)
        self._WT = np.ascontiguousarray(om.weights.T)  # (3, n_k), demonstration frame
        self._B = np.empty((4, n_k))  # [S_o W^T; 1]: psi -> [u; total]
        self._B[3] = 1.0
        self._y = np.empty(4)
        e0d = om.e0_demo.tolist()
        self._e0_demo = e0d
        self._demo_unit = unit3(e0d) if math.hypot(*e0d) > 1e-9 else None
        self.q0 = _unit("q0", om.q0_demo if q0 is None else q0)
        self.zeta = (0.0, 0.0, 0.0)
        self._Fa = (0.0, 0.0, 0.0)
        self._Fa_valid = False
        self._m, self._m_h = None, math.nan
        self.out = OrientationReference()
        self.out.block[:4] = self.q0
        self.set_goal(om.goal_demo if goal is None else goal)
        self.reference()

    # -------------------------------------------------------------- goal
    def set_goal(self, goal) -> None:
        """A new goal orientation (4,), unit quaternion (either sign). q and omega are kept (no
        jump): z is re-read the shortest way, zeta = J_r^-1(e) tau omega; e0, S_o and the forcing
        input follow the new goal."""
        g = _unit("goal", goal)
        cur = self.__dict__.get("goal")
        if cur is not None and (g == cur or g == (-cur[0], -cur[1], -cur[2], -cur[3])):
            return  # the same goal handed again (e.g. every tick): nothing to recompute
        q = self.q
        z = tuple(-c for c in quat_error(g, q))
        # the sign of g that gives back q itself (not -q): exp(z/2) (x) g = +q
        qz = quat_mul(quat_exp((0.5 * z[0], 0.5 * z[1], 0.5 * z[2])), g)
        if qz[0] * q[0] + qz[1] * q[1] + qz[2] * q[2] + qz[3] * q[3] < 0.0:
            g = (-g[0], -g[1], -g[2], -g[3])
        if "_z" in self.__dict__:  # a change mid-run: carry omega over
            tw = self._tau_omega()
            c_inv = _jr_coeffs(*z)[0]
            # J_r^-1(-z) v = v - z x v / 2 + c z x (z x v)
            self.zeta = _cross_terms(z[0], z[1], z[2], -0.5, c_inv, tw[0], tw[1], tw[2])
        self.goal = g
        self._z = z
        e0 = quat_error(g, self.q0)
        self._e0 = e0
        n0 = math.sqrt(e0[0] * e0[0] + e0[1] * e0[1] + e0[2] * e0[2])
        tol = max(self._mu * min(n0, math.pi), ORIENTATION_TOL_FLOOR)
        self._tol2 = tol * tol
        vals = None
        if self._spatial and self._demo_unit is not None and n0 > 1e-9:
            vals = rotodilation3_values(self._e0_demo, list(e0), self._demo_unit)
        S = np.eye(3) if vals is None else np.array(vals).reshape(3, 3)
        np.dot(S, self._WT, out=self._B[:3])
        self._Fa_valid = False

    def _tau_omega(self):
        """``tau omega = J_r(e) zeta`` (3 floats)."""
        z = self._z
        c2, c3 = _jr_output_coeffs(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])[:2]
        return _cross_terms(*z, c2, c3, *self.zeta)

    # -------------------------------------------------------------- forcing
    def _input(self, s: float) -> list:
        """F of the orientation system at phase s: ``K s (S_o W^T psi / sum psi - e0)`` (3 floats)."""
        sh = self.shared
        psi = sh._psi if sh._y_phase == s else sh.kernels(s, self._psi)
        y0, y1, y2, total = np.dot(self._B, psi, out=self._y).tolist()
        e0 = self._e0
        Ks = self._K * s
        if total > 0.0:
            c = Ks / total
            return [c * y0 - Ks * e0[0], c * y1 - Ks * e0[1], c * y2 - Ks * e0[2]]
        return [-Ks * e0[0], -Ks * e0[1], -Ks * e0[2]]

    # -------------------------------------------------------------- the step
    def advance(self) -> bool:
        """Walk the clock's sub-step grid of this step; write ``q``, ``omega``, ``omega'`` into
        :attr:`out`; return whether the angle to the goal is below the tolerance now.

        Per sub-step of phase time h, with ``M`` the position system's exact (2, 4) map
        (coordinates unrolled: scalars cost less than numpy calls for three numbers)::

            [z'; zeta'] = M [z; zeta; F_a; F_b]
        """
        clock = self.clock
        # the linear part is the position system's (same K, D, h): its discretisation, already
        # brought to this step's h by PositionSystem.advance, which runs first
        disc = self.shared._disc
        if disc.h != self._m_h:
            self._m = disc.M.tolist()
            self._m_h = disc.h
        (p00, p01, ga0, gb0), (p10, p11, ga1, gb1) = self._m
        if not self._Fa_valid:
            self._Fa = self._input(clock.s_start)
        fa0, fa1, fa2 = self._Fa
        z0, z1, z2 = self._z
        n0, n1, n2 = self.zeta
        s_sub = clock.s_sub
        for j in range(clock.n_sub):
            fb0, fb1, fb2 = self._input(s_sub[j])
            z0, z1, z2, n0, n1, n2 = (
                p00 * z0 + p01 * n0 + ga0 * fa0 + gb0 * fb0,
                p00 * z1 + p01 * n1 + ga0 * fa1 + gb0 * fb1,
                p00 * z2 + p01 * n2 + ga0 * fa2 + gb0 * fb2,
                p10 * z0 + p11 * n0 + ga1 * fa0 + gb1 * fb0,
                p10 * z1 + p11 * n1 + ga1 * fa1 + gb1 * fb1,
                p10 * z2 + p11 * n2 + ga1 * fa2 + gb1 * fb2,
            )
            fa0, fa1, fa2 = fb0, fb1, fb2
        self._z = (z0, z1, z2)
        self.zeta = (n0, n1, n2)
        self._Fa = (fa0, fa1, fa2)
        self._Fa_valid = True
        K = self._K
        self._write(
            clock.tau,
            clock.taudot,
            (-K * z0 - self._D * n0 + fa0, -K * z1 - self._D * n1 + fa1, -K * z2 - self._D * n2 + fa2),
        )
        return z0 * z0 + z1 * z1 + z2 * z2 < self._tol2

    def _write(self, tau: float, taudot: float, zdd) -> None:
        """q, omega, omega' from (z, zeta) and ``zdd = dzeta/dtheta`` into :attr:`out` (one assignment).

        ``q = exp(z/2) (x) g``, ``omega = J_r(e) zeta / tau``,
        ``omega' = [J_r(e) (zdd - zeta tau') + (dJ_r/dtheta) zeta] / tau^2``, e = -z, with
        ``J_r(e) v = v + c2 z x v + c3 z x (z x v)`` and, along dz/dtheta = zeta,
        ``(dJ_r/dtheta) zeta = (z . zeta) (c2'/theta z x zeta + c3'/theta z x (z x zeta)) + c3 zeta x (z x zeta)``.
        """
        z0, z1, z2 = self._z
        n0, n1, n2 = self.zeta
        th2 = z0 * z0 + z1 * z1 + z2 * z2
        # q = exp(z/2) (x) g  (quat_exp and quat_mul written out: this runs every tick)
        hth = 0.5 * math.sqrt(th2)
        ew = math.cos(hth)
        k = 0.5 * math.sin(hth) / hth if hth > 1e-8 else 0.5 - th2 / 48.0
        ex, ey, ez = k * z0, k * z1, k * z2
        gw, gx, gy, gz = self.goal
        w = ew * gw - ex * gx - ey * gy - ez * gz
        x = ew * gx + ex * gw + ey * gz - ez * gy
        y = ew * gy - ex * gz + ey * gw + ez * gx
        zz = ew * gz + ex * gy - ey * gx + ez * gw
        r = 1.0 / math.sqrt(w * w + x * x + y * y + zz * zz)  # round-off only
        c2, c3, k2, k3 = _jr_output_coeffs(th2)
        b0, b1, b2 = z1 * n2 - z2 * n1, z2 * n0 - z0 * n2, z0 * n1 - z1 * n0  # z x zeta
        d0, d1, d2 = z1 * b2 - z2 * b1, z2 * b0 - z0 * b2, z0 * b1 - z1 * b0  # z x (z x zeta)
        f0, f1, f2 = n1 * b2 - n2 * b1, n2 * b0 - n0 * b2, n0 * b1 - n1 * b0  # zeta x (z x zeta)
        a0, a1, a2 = zdd[0] - n0 * taudot, zdd[1] - n1 * taudot, zdd[2] - n2 * taudot
        g0, g1, g2 = z1 * a2 - z2 * a1, z2 * a0 - z0 * a2, z0 * a1 - z1 * a0  # z x a
        h0, h1, h2 = z1 * g2 - z2 * g1, z2 * g0 - z0 * g2, z0 * g1 - z1 * g0  # z x (z x a)
        dot = z0 * n0 + z1 * n1 + z2 * n2
        it = 1.0 / tau
        it2 = it * it
        self.out.block[:] = (
            w * r,
            x * r,
            y * r,
            zz * r,
            (n0 + c2 * b0 + c3 * d0) * it,
            (n1 + c2 * b1 + c3 * d1) * it,
            (n2 + c2 * b2 + c3 * d2) * it,
            (a0 + c2 * g0 + c3 * h0 + dot * (k2 * b0 + k3 * d0) + c3 * f0) * it2,
            (a1 + c2 * g1 + c3 * h1 + dot * (k2 * b1 + k3 * d1) + c3 * f1) * it2,
            (a2 + c2 * g2 + c3 * h2 + dot * (k2 * b2 + k3 * d2) + c3 * f2) * it2,
        )

    def reference(self) -> OrientationReference:
        """The reference at the current time without advancing (tau held), into :attr:`out`."""
        clock = self.clock
        F = self._input(clock.s)
        z, n = self._z, self.zeta
        K, D = self._K, self._D
        self._write(clock.tau, 0.0, tuple(-K * z[i] - D * n[i] + F[i] for i in range(3)))
        return self.out

    @property
    def q(self) -> tuple:
        """Current orientation (w, x, y, z), 4 floats (the last one written to :attr:`out`)."""
        return tuple(self.out.block[:4].tolist())


# ---------------------------------------------------------------- primitive.py: Execution's numpy step
class OracleExecution:
    """The old ``Execution`` on its numpy step: ``Clock``, ``PositionSystem`` and ``QuaternionSystem`` above."""

    def __init__(self, dmp, deadline: float, x0=None, goal=None, q0=None, goal_orientation=None):
        self.dmp = dmp
        self.cfg = dmp.config
        self.law = dmp.config.resolved_law
        self.d = dmp.n_dims
        self.clock = clock = Clock(dmp, deadline)
        self.position = pos = PositionSystem(dmp, clock, x0, goal)
        clock.ratio = pos._ratio
        clock.predictor = pos.predict_finish_time
        self.orientation = None if dmp.orientation is None else QuaternionSystem(dmp, clock, pos, q0, goal_orientation)

    t = property(lambda self: self.clock.t)
    tau = property(lambda self: self.clock.tau)
    x = property(lambda self: self.position.x)
    v = property(lambda self: self.position.v)
    goal = property(lambda self: self.position.goal)

    @property
    def s(self) -> float:
        return self.clock.s

    @s.setter
    def s(self, value: float) -> None:
        self.clock.s = float(value)
        self.position._Fa_valid = False
        if self.orientation is not None:
            self.orientation._Fa_valid = False

    def set_goal_orientation(self, goal) -> None:
        self.orientation.set_goal(goal)

    def reference(self, out=None):
        if out is None:
            out = Reference.zeros(self.d)
        self.position.reference(out)
        if self.orientation is not None:
            self.orientation.reference()
        return out

    def step(self, dt, deadline, goal=None, goal_velocity=None, out=None, goal_orientation=None, orientation_out=None):
        if out is None:
            out = Reference.zeros(self.d)
        pos = self.position
        if goal is not None or goal_velocity is not None or (pos._has_gd and pos._eq22):
            pos.take_goal(dt, deadline, goal, goal_velocity)
        if goal_orientation is not None:
            self.set_goal_orientation(goal_orientation)
        ori = self.orientation
        clock = self.clock
        clock.advance(dt, deadline)
        done = pos.advance(out)
        if ori is not None:
            done = ori.advance() and done
            if orientation_out is not None:
                orientation_out.block[:] = ori.out.block
        if not clock.converged:
            clock.finish(done, deadline)
        return out
