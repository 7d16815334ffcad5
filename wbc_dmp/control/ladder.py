"""The fallback ladder: every tick ends with a finite torque within the effort limit.

Each rung is tried when the one above fails; the rung taken is the tick's :class:`TickStatus`:

0. ``SOLVED`` — the warm-started ProxQP solve was accepted;
1. ``COLD_RETRY`` — it failed; the QP was re-initialised and solved cold;
2. ``RELAXED`` — that failed too; the closest feasible problem was solved: the task
   is dropped and the joint-acceleration bounds become the target of the cost,
   ``min ½‖q̈ − q̈_b‖²_M  s.t. −τ_max ≤ M q̈ + h ≤ τ_max`` with the braking
   acceleration ``q̈_b`` of rung 3 (always feasible: the torque box is not empty). It
   is the torque-feasible acceleration nearest, in the kinetic-energy metric, to the
   braking one; its torque needs no clipping, so the plant realises the planned
   acceleration (clipping one row of ``M q̈_b + h`` would disturb every joint).
   (ProxQP's ``primal_infeasibility_solving`` was tried for this and rejected: in 0.8.0,
   with box constraints it returned PRIMAL_INFEASIBLE after many iterations, and without
   them its "closest" point spread the violation through the inertial coupling, e.g. the
   elbow at +1200 rad/s² to relieve the shoulder's torque row);
3. ``BRAKE`` — no acceptable solution, or a non-finite reference: joint braking
   ``q̈ = clip(clip(−q̇/dt, −b, b), lo, hi)`` with the braking acceleration ``b``
   achievable within the torque limits (:mod:`wbc_dmp.robot.braking`);
4. ``HOLD`` — non-finite measured state: the bias torque ``h`` (gravity and
   Coriolis) of the last valid state, i.e. gravity compensation there (zero torque
   if even that is unusable).

:class:`FallbackLadder` owns the two ProxQP solvers (``qp``, ``qp_relaxed``: public, so that a fault
injector can stand in front of them); the arithmetic of the rungs (braking, the relaxed target,
decoding) is :mod:`wbc_dmp.control.tick_step`'s.
"""

from __future__ import annotations

from enum import IntEnum

import proxsuite

from .config import SolverConfig

__all__ = ["TickStatus", "FallbackLadder", "SOLVED_STATUS"]

#: ProxQP's status of an accepted solve
SOLVED_STATUS = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_COLD = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS

#: where a decoded torque's acceleration comes from (tick_step.decode's ``source``)
MAIN, RELAXED_X, BRAKING = 0, 1, 2


class TickStatus(IntEnum):
    """Which rung of the ladder a tick took (see the module docstring)."""

    SOLVED = 0
    COLD_RETRY = 1
    RELAXED = 2
    BRAKE = 3
    HOLD = 4


class FallbackLadder:
    """The QP solvers and the rungs below them.

    Parameters
    ----------
    n : int
        Joints (QP variables).
    config : SolverConfig
        Tolerances and iteration budgets of both solvers.

    Attributes
    ----------
    qp : proxsuite.proxqp.dense.QP
        The task QP (``n`` variables, ``n`` torque rows, box constraints), built once, warm-started.
    qp_relaxed : proxsuite.proxqp.dense.QP
        The closest feasible problem (torque rows only).
    info_main, info_relaxed
        The solvers' ``results.info`` (their ``status`` is read after each solve).
    x_main, x_relaxed : array, shape (n,)
        The solvers' solutions (views, stable for the solvers' lifetime).
    needs_init : bool
        The next solve starts cold (first tick after a reset or a lower rung).
    """

    def __init__(self, n: int, config: SolverConfig) -> None:
        self.qp = proxsuite.proxqp.dense.QP(n, 0, n, box_constraints=True)
        self.qp_relaxed = proxsuite.proxqp.dense.QP(n, 0, n)
        for qp, guess in ((self.qp, _WARM), (self.qp_relaxed, _COLD)):
            st = qp.settings
            st.eps_abs = config.eps_abs
            st.eps_rel = 0.0
            st.check_duality_gap = True
            st.eps_duality_gap_abs = config.eps_duality_gap_abs
            st.eps_duality_gap_rel = 0.0
            st.max_iter = config.max_iter
            st.max_iter_in = config.max_iter_in
            st.initial_guess = guess
            st.verbose = False
            st.compute_timings = False
        # nanobind views of the results: stable for the solvers' lifetime (fixed sizes)
        self.x_main = self.qp.results.x
        self.info_main = self.qp.results.info
        self.x_relaxed = self.qp_relaxed.results.x
        self.info_relaxed = self.qp_relaxed.results.info
        self.needs_init = True

    def warm(self, H, g, M, l, u, lo, hi) -> bool:  # noqa: E741
        """Rung 0: the warm-started update and solve; whether it was accepted."""
        qp = self.qp
        try:
            qp.update(H=H, g=g, C=M, l=l, u=u, l_box=lo, u_box=hi)
            qp.solve()
            return self.info_main.status == SOLVED_STATUS
        except Exception:
            return False

    def cold(self, H, g, M, l, u, lo, hi) -> bool:  # noqa: E741
        """Rung 1: re-initialise and solve cold; whether it was accepted (the next tick is then warm)."""
        qp = self.qp
        self.needs_init = True
        try:
            qp.settings.initial_guess = _COLD
            qp.init(H=H, g=g, C=M, l=l, u=u, l_box=lo, u_box=hi)
            qp.solve()
            ok = self.info_main.status == SOLVED_STATUS
        except Exception:
            ok = False
        finally:
            qp.settings.initial_guess = _WARM
        if ok:
            self.needs_init = False
        return ok

    def relaxed(self, M, g_relaxed, l, u) -> bool:  # noqa: E741
        """Rung 2: ``min ½ q̈ᵀ M q̈ + g_relaxedᵀ q̈  s.t. l ≤ M q̈ ≤ u`` (``g_relaxed = −M q̈_b``); whether solved."""
        try:
            qr = self.qp_relaxed
            qr.init(H=M, g=g_relaxed, C=M, l=l, u=u)
            qr.solve()
            return self.info_relaxed.status == SOLVED_STATUS
        except Exception:
            return False
