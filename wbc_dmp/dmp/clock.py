"""The temporal core of a DMP run: phase s, temporal scaling tau, the deadline, the sub-step grid.

Time is one thing, space is several. One :class:`Clock` drives every transformation system of
an execution (position, :mod:`.position`; unit quaternion, :mod:`.orientation`): each control
step the clock advances tau by the temporal law ((9), (10)-(14) or (16), :mod:`.timing`), turns
it into the exact phase-time increment ``dtheta = integral dt / tau``, splits it into sub-steps
no longer than one kernel spacing, and integrates the phase (2)/(15) exactly over each of them.
The transformation systems then walk the same grid: they see the same ``s(t)``, ``tau(t)`` and
``tau'(t)`` and so finish together; the clock keeps the run's flags (``converged``, ``final_time``,
``deadline_missed``) from what they report at the end of each step (:meth:`Clock.finish`).

Per step (:func:`.core.clock_advance`, the one statement of it)::

    tau_a = tau                       tau at the start of the step
    dtheta, taudot = law(dt, T_hat)   tau -> tau_b, exact phase-time increment, d tau / dt at the end
    n = ceil(dtheta / theta_max)      sub-steps (1 unless the phase runs fast)
    h = dtheta / n
    s_j = Phi_h(s_{j-1}), tau_j = tau_a + (tau_b - tau_a) j / n,  j = 1..n
    t += dt

The state lives in the execution's :class:`.core.Data` and its constants in its :class:`.core.Model`
(:func:`execution_model` builds them); this class shows them as attributes.
"""

from __future__ import annotations

import math

import numpy as np

from . import compiled, timing
from .spatial import unit3

#: Most sub-steps a control step is split into (a deadline cut to tau ~ 1e-3 s still fits).
MAX_SUBSTEPS = compiled.core.MAX_SUBSTEPS


def execution_model(core, dmp, x0: np.ndarray):
    """The :class:`.core.Model` of one execution of ``dmp`` from ``x0`` (d,) (m): the law and its readings
    as codes, the phase, gains and bounds, the kernels' exponents, the forcing weights, (12)'s table."""
    cfg = dmp.config
    law = cfg.resolved_law
    phase = dmp.phase
    fc = dmp.forcing
    d = dmp.n_dims
    n_k = fc.centres.shape[0]
    # -h (s - c)^2 = [s^2, s, 1] @ expo
    expo = np.stack([-fc.widths, 2.0 * fc.widths * fc.centres, -fc.widths * fc.centres**2])
    BT = np.empty((d + 1, n_k))  # B^T psi -> [W^T psi, total]
    BT[:d] = fc.weights.T
    BT[d] = 1.0
    delta_demo = (dmp.goal_demo - dmp.x0_demo).tolist()
    roto3 = d == 3 and cfg.spatial == "rotodilation"
    om = dmp.orientation
    return core.Model(
        law=core.LAW_CODES[law],
        poly=phase.name == "polynomial",
        literal=cfg.tau_reading == "literal",
        every_step=cfg.tau_update == "every_step",
        analytic=cfg.desired_phase == "analytic",
        first_order=cfg.tau_response == "first_order",
        scaled_fb=cfg.goal_feedback == "scaled",
        roto3=roto3,
        alpha=phase.alpha,
        delta=phase.delta,
        alpha_prime=getattr(phase, "alpha_prime", 0.0),
        tau_min=cfg.tau_min_ratio * dmp.tau_demo,
        tau_max=cfg.tau_max_ratio * dmp.tau_demo,
        theta_max=cfg.substep_theta or dmp._dtheta_demo / cfg.n_kernels,
        max_rate=cfg.max_deadline_rate,
        k_tau=cfg.k_tau,
        tau_demo=dmp.tau_demo,
        duration=dmp.duration,
        K=cfg.K,
        D=cfg.damping,
        mu=cfg.mu,
        axis_tol=cfg.fraction_axis_tol,
        expo=expo,
        BT=BT,
        s_table=dmp._s_table,
        r_table=dmp._r_table,
        x0=x0,
        demo_unit=unit3(delta_demo) if roto3 else (1.0, 0.0, 0.0, 1.0),
        oWT=None if om is None else om.weights.T,
    )


class Clock:
    """Phase, tau and deadline of one run, shared by its transformation systems.

    Parameters
    ----------
    dmp : Dmp
        The learned DMP (its config, phase system, demonstration duration and tau).
    deadline : float
        Initial desired execution time T_hat (s), > 0.
    x0 : array, shape (d,), optional
        The run's start (m; default the demonstration's): a constant of the execution's model.
    core : module, optional
        The step's implementation (:func:`.compiled.step_module`, the default).

    Attributes (read them; a perturbation study may write ``s``)
    ----------
    model, data : core.Model, core.Data
        The execution's constants and state (shared with its transformation systems).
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

    def __init__(self, dmp, deadline: float, x0=None, core=None):
        cfg = dmp.config
        self.core = compiled.step_module() if core is None else core
        self.dmp = dmp
        self.cfg = cfg
        self.law = cfg.resolved_law
        self.phase = dmp.phase
        x0 = dmp.x0_demo if x0 is None else x0
        self.model = execution_model(self.core, dmp, np.asarray(x0, dtype=float))
        # tau scales linearly with the execution time (eq. 14)
        self.tau0 = dmp.tau_demo * deadline / dmp.duration
        self.data = self.core.Data(dmp.n_dims, dmp.forcing.centres.shape[0], self.tau0)
        self.data.last_deadline = deadline
        self._bind()

    def _bind(self):
        self._s_sub = np.asarray(self.data.s_sub)
        self._tau_sub = np.asarray(self.data.tau_sub)

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in ("_s_sub", "_tau_sub", "core"):
            state.pop(k, None)
        state["_compiled"] = compiled.is_step_module_compiled(self.core)
        return state

    def __setstate__(self, state):
        self.core = compiled.step_module(state.pop("_compiled"))
        self.__dict__.update(state)
        self._bind()

    # -------------------------------------------------------------- the state, read from data
    t = property(lambda self: self.data.t)
    tau = property(lambda self: self.data.tau)
    s_start = property(lambda self: self.data.s_start)
    tau_start = property(lambda self: self.data.tau_start)
    taudot = property(lambda self: self.data.taudot)
    n_sub = property(lambda self: self.data.n_sub)
    h = property(lambda self: self.data.h)
    s_sub = property(lambda self: self._s_sub)
    tau_sub = property(lambda self: self._tau_sub)
    deadline_missed = property(lambda self: bool(self.data.deadline_missed))
    converged = property(lambda self: bool(self.data.converged))
    substeps_taken = property(lambda self: self.data.substeps_taken)
    tau_min = property(lambda self: self.model.tau_min)
    tau_max = property(lambda self: self.model.tau_max)
    theta_max = property(lambda self: self.model.theta_max)
    _last_deadline = property(lambda self: self.data.last_deadline)
    _s_hat = property(lambda self: self.data.s_hat)

    @property
    def s(self) -> float:
        """Phase. Writable (perturbation studies): the caller invalidates the systems' cached inputs."""
        return self.data.s

    @s.setter
    def s(self, value: float) -> None:
        self.data.s = float(value)

    @property
    def final_time(self) -> float | None:
        ft = self.data.final_time
        return None if math.isnan(ft) else ft

    # -------------------------------------------------------------- the step
    def advance(self, dt: float, deadline: float) -> int:
        """Advance tau, the sub-step grid, the phase and t by one control step; return ``n_sub``
        (:func:`.core.clock_advance`). ``dt`` (s) and ``deadline`` (s) were checked by the caller."""
        if self.model.law == self.core.LAW_CODES["forward_simulation"]:
            self.baseline(dt, deadline)
        return self.core.clock_advance(self.model, self.data, dt, deadline)

    def finish(self, done: bool, deadline: float) -> None:
        """End-of-step bookkeeping shared by every transformation system: ``done`` (all systems
        within their convergence balls this step) sets ``converged`` and ``final_time`` (s) the
        first time; still running later than ``deadline`` (s) sets ``deadline_missed``."""
        self.core.finish(self.data, done, deadline)

    def baseline(self, dt: float, deadline: float) -> None:
        """The forward-simulation baseline (9): predict the finish time with the current factor, update
        ``lambda`` (:func:`.timing.baseline_update`), clamp it, and set the tau the next step takes
        (``data.tau_cmd``). The predictor (:func:`.core.predict_finish_time`) costs ~100 steps."""
        cfg, data, m = self.cfg, self.data, self.model
        t_pred = self.core.predict_finish_time(m, data, data.lam * self.tau0, dt, 10.0 * self.dmp.duration)
        prev = t_pred if math.isnan(data.t_pred_prev) else data.t_pred_prev
        kp = cfg.baseline_kp if cfg.baseline_kp is not None else 1.0 / self.dmp.duration
        lam = timing.baseline_update(data.lam, t_pred, prev, deadline, kp, cfg.baseline_kd, cfg.baseline_sign)
        lam = min(max(lam, m.tau_min / self.tau0), m.tau_max / self.tau0)
        data.lam = lam
        data.t_pred_prev = t_pred
        data.tau_cmd = lam * self.tau0
