"""The temporal core of a DMP run: phase s, temporal scaling tau, the deadline, the sub-step grid.

Time is one thing, space is several. One :class:`Clock` drives every transformation system of
an execution (position, :mod:`.position`; unit quaternion, :mod:`.orientation`): each control
step the clock advances tau by the temporal law ((9), (10)-(14) or (16), :mod:`.timing`), turns
it into the exact phase-time increment ``dtheta = integral dt / tau``, splits it into sub-steps
no longer than one kernel spacing, and integrates the phase (2)/(15) exactly over each of them.
The transformation systems then walk the same grid: they see the same ``s(t)``, ``tau(t)`` and
``tau'(t)`` and so finish together; the clock keeps the run's flags (``converged``, ``final_time``,
``deadline_missed``) from what they report at the end of each step (:meth:`Clock.finish`).

Per step (:meth:`Clock.advance`)::

    tau_a = tau                       tau at the start of the step
    dtheta, taudot = law(dt, T_hat)   tau -> tau_b, exact phase-time increment, d tau / dt at the end
    n = ceil(dtheta / theta_max)      sub-steps (1 unless the phase runs fast)
    h = dtheta / n
    s_j = Phi_h(s_{j-1}), tau_j = tau_a + (tau_b - tau_a) j / n,  j = 1..n
    t += dt

The per-step state lives in plain attributes and two preallocated lists (``s_sub``,
``tau_sub``, length :data:`MAX_SUBSTEPS`), so a compiled step can mirror it one to one.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from . import timing

#: Most sub-steps a control step is split into (a deadline cut to tau ~ 1e-3 s still fits).
MAX_SUBSTEPS = 1000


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
        integrate = self.phase.integrate_step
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
                tau, missed = timing.polynomial_tau(
                    self.phase, self.s, self.t, deadline, dt, self.tau_min, self.tau_max
                )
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
            s_end = math.exp(-cfg.alpha)  # the demonstration's end phase (tau = T_d, section II)
            if self.s > s_end and (deadline != self._last_deadline or self.t == 0.0 or self.deadline_missed):
                tau, missed = timing.exponential_exact_tau(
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
        assert self.predictor is not None, "the forward-simulation law needs a predictor"
        t_pred = self.predictor(self._lam * self.tau0, dt, None)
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
