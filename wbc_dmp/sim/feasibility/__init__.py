r"""Deadline feasibility: can the arm follow the DMP's remaining path by the new deadline?

Checked at a deadline change, not every tick. The DMP knows no robot;
this module is where the DMP's remaining Cartesian path meets the UR5's model and limits, and the
closed-loop runner asks it (through :class:`DeadlineSupervisor`) which deadline the DMP is handed.

The problem
-----------
At time ``t_c``, from the execution's state, a copy of the DMP is rolled out to convergence with the
current deadline ``T_r`` (a deadline already past, or closer than :attr:`SupervisorConfig.min_remaining`,
is replaced by the one the DMP was on: the path in phase time does not depend on tau, only its timing
does). ``n_points`` Cartesian points ``x(σ_k)``, ``σ = t − t_c`` (s of the rollout's own timing), are mapped
to joint space by damped least squares from the measured ``q``, position task plus the tool orientation the
controller holds (its start orientation): ``q(σ)``, a cubic spline (``toppra.SplineInterpolator``). The
limits are the controller's margined ones (``robot.limits``: 0.90 of the URDF velocity and effort here), with
the viability bound of :mod:`wbc_dmp.control.limits` as a position-dependent speed limit
``−sqrt(2 b (q − q_min)) ≤ q̇ ≤ sqrt(2 b (q_max − q))`` (``b`` = ``robot.brake_accel``), and, optionally, a
joint acceleration limit ``a_max`` (the controller has none of its own: the torque limit bounds q̈).

(a) **uniform scaling**, what a DMP can do: the same path with the DMP's timing stretched by ``λ``,
``t = t_c + λ σ``. With ``u = 1/λ²``::

    q̇ = q'/λ,  q̈ = q''/λ²,  τ = rnea(q, q'/λ, q''/λ²) = u (rnea(q, q', q'') − g(q)) + g(q)

so every constraint at every grid point is one linear inequality in ``u`` (velocity ``q'² u ≤ v_lim²``,
acceleration ``|q''| u ≤ a_max``, torque ``−τ_max ≤ a u + g ≤ τ_max``): the largest admissible ``u`` is a
closed-form minimum, no bisection. ``earliest_uniform = t_c + λ* (T_r − t_c)``: for the polynomial law
(16) this is exact (tau is recomputed once and held, so a later deadline is exactly a uniform stretch of the
phase-time trajectory); for the exponential system's adaptive law it is the deadline whose proportional
stretch of the DMP's timing is feasible. A gravity torque beyond the limits makes every λ infeasible
(``inf``).

(b) **TOPP-RA** (``toppra``), the time-optimal parameterisation of the same spline path under the same
velocity (varying), acceleration and torque (``JointTorqueConstraint`` with ``pinocchio.rnea``)
constraints on the same grid: the physical lower bound along this path. Boundary speeds: at the end the
uniform plan's own path speed ``1/λ*`` (so the uniform plan is one of TOPP-RA's admissible
parameterisations and ``earliest_topp <= earliest_uniform`` holds by construction, up to the solver's
tolerance); at the start the largest controllable speed. Both bounds therefore let the path speed jump at
the change, as the DMP's own reference does when tau is recomputed (the tracking controller absorbs the
step); neither is a bound from the arm's measured velocity. ``earliest_topp = t_c + T_topp``.

What it costs, where it runs
----------------------------
One bound is a rollout of the copy (to the deadline in steps of at most ``tau / sqrt(K) / 4``: ~700 DMP steps in
the stress run, about two thirds of the time), ``n_points`` IK solves (warm-started from the previous point), one
spline and ``n_grid`` calls of ``pinocchio.rnea``; a check that iterates (see :func:`check`) repeats it. Measured
(2 cores, shared): 17-41 ms for the check at t = 0, 38-82 ms for the stress run's cut (3 rollouts); TOPP-RA on
the same grid adds 5-14 ms and is off in the loop by default (``topp=False``; the feasibility study turns it on).
In the simulated loop the check runs *synchronously*, inside the tick where the deadline changed (its wall time
is added to that tick's ``tick_us``), so a change is flagged at the tick it arrives: 0 s of simulated latency, one
long tick. A real 500 Hz loop cannot take that tick: there it belongs beside the loop (a thread), and the flag
arrives one check later.

The decision ladder (:meth:`DeadlineSupervisor.deadline`, once per tick)
------------------------------------------------------------------------
0. the requested deadline is the one last decided on (within ``tol``): nothing to do (the common case,
   0.2 µs median per tick);
1. it is later than the deadline the DMP is on, which was found feasible (a longer stretch of a feasible plan
   lowers every speed and inertial torque; gravity does not change), or its remaining time is at least
   ``skip_factor`` (10) times the earliest remaining time of the last check, shrunk with the phase since:
   feasible without a check (so a slow ramp such as E-2's costs no check per tick);
2. otherwise check: ``earliest_uniform <= T̂`` → feasible, adopted as requested;
3. infeasible: flagged (time recorded); ``policy="feasible"`` hands the DMP ``max(T̂, earliest_uniform)``,
   ``policy="strict"`` hands it ``T̂`` (today's behaviour: it tries anyway);
4. the check itself failed (IK did not converge, a non-finite value): recorded as ``failed``, the deadline
   is left as requested (the loop never raises on it).

The package, one concept per module: :mod:`.config` (settings, limits, the check's record), :mod:`.path` (the
DMP's remaining path), :mod:`.ik` (that path in joint space), :mod:`.time_scaling` (uniform scaling and TOPP-RA),
:mod:`.earliest` (one check: :func:`check`) and :mod:`.supervisor` (the decision ladder, :class:`DeadlineSupervisor`).
"""

from __future__ import annotations

from .config import POLICIES, FeasibilityCheck, JointLimitSet, SupervisorConfig
from .earliest import check
from .ik import joint_path
from .path import MAX_ROLL_STEPS, remaining_path, sample_points
from .supervisor import DeadlineSupervisor
from .time_scaling import topp_time, uniform_scale

__all__ = [
    "SupervisorConfig",
    "FeasibilityCheck",
    "DeadlineSupervisor",
    "JointLimitSet",
    "remaining_path",
    "joint_path",
    "sample_points",
    "uniform_scale",
    "topp_time",
    "check",
    "POLICIES",
    "MAX_ROLL_STEPS",
]
