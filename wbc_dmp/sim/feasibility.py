"""Deadline feasibility: can the arm follow the DMP's remaining path by the new deadline?

Checked at a deadline change, not every tick (DESIGN.md, "Around the tick"). The DMP knows no robot;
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
"""

from __future__ import annotations

import copy
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..dmp import Reference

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
]

POLICIES = ("feasible", "strict")
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class SupervisorConfig:
    """Settings of the feasibility check and the deadline policy.

    Attributes
    ----------
    policy : {"feasible", "strict"}
        ``"feasible"``: an infeasible deadline is replaced by ``max(T̂, earliest_uniform)``;
        ``"strict"``: the DMP is handed the requested deadline anyway (checked and recorded only).
    n_points : int
        Cartesian points of the remaining path mapped to joint space, >= 4.
    n_grid : int
        Grid points of both bounds along the spline, >= 4.
    n_roll : int
        DMP steps of the rollout to the deadline (its step is ``(T_r − t_c) / n_roll``), >= 20.
    tol : float
        Deadline changes smaller than this (s) do not trigger a check, > 0.
    min_remaining : float
        A rolled-out deadline closer than this (s) is replaced by the one the DMP was on, > 0.
    topp : bool
        Also compute the TOPP-RA bound at each check (tens of ms; see the module docstring).
    a_max : float or None
        Joint acceleration limit (rad/s²) for both bounds; None: none (the torque limit bounds q̈).
    max_iter : int
        Rollouts per check at most (:func:`check`), >= 1.
    skip_factor : float
        Rung 1 (b) of the ladder: no check when the requested remaining time is at least this many times
        the last check's earliest remaining time (shrunk with the phase), >= 1.
    latency : float
        0 (default): the check's decision applies at the tick of the change (synchronous). > 0 (s): a check
        beside the loop, emulated: its result is known ``latency`` later (the flag time too), and until then
        the DMP keeps the deadline it had (a change is not passed on unchecked).
    """

    policy: str = "feasible"
    n_points: int = 50
    n_grid: int = 100
    n_roll: int = 400
    tol: float = 0.05
    min_remaining: float = 0.2
    topp: bool = False
    a_max: float | None = None
    max_iter: int = 4
    skip_factor: float = 10.0
    latency: float = 0.0

    def __post_init__(self):
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        for name, lo in (("n_points", 4), ("n_grid", 4), ("n_roll", 20), ("max_iter", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        for name in ("tol", "min_remaining"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v < math.inf):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.skip_factor, (int, float)) and 1.0 <= self.skip_factor < math.inf):
            raise ValueError(f"skip_factor must be a finite number >= 1, got {self.skip_factor!r}")
        if not (isinstance(self.latency, (int, float)) and 0.0 <= self.latency < math.inf):
            raise ValueError(f"latency must be a finite number >= 0, got {self.latency!r}")
        if self.a_max is not None and not (0.0 < self.a_max < math.inf):
            raise ValueError(f"a_max must be None or a finite number > 0, got {self.a_max!r}")


@dataclass(frozen=True, eq=False)
class JointLimitSet:
    """The limits both bounds respect, arrays of shape (n,).

    ``q_min, q_max`` (rad), ``v_max`` (rad/s), ``tau_max`` (N·m), ``brake_accel`` (rad/s², the viability
    speed limit; None: no viability term), ``a_max`` (rad/s², or None)."""

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    tau_max: np.ndarray | None = None
    brake_accel: np.ndarray | None = None
    a_max: np.ndarray | None = None

    @classmethod
    def of_robot(cls, robot, a_max: float | None = None) -> JointLimitSet:
        """The controller's margined limits of ``robot`` (and its braking acceleration)."""
        lim = robot.limits
        n = robot.nv
        return cls(
            np.array(lim.q_min),
            np.array(lim.q_max),
            np.array(lim.v_max),
            np.array(lim.tau_max),
            np.array(robot.brake_accel),
            None if a_max is None else np.full(n, float(a_max)),
        )

    def velocity_bounds(self, q: np.ndarray) -> np.ndarray:
        """Speed bounds at ``q`` (n,): shape (n, 2), ``[lower, upper]`` (rad/s), viability included."""
        lo, hi = -self.v_max.copy(), self.v_max.copy()
        if self.brake_accel is not None:
            b = self.brake_accel
            hi = np.minimum(hi, np.sqrt(2.0 * b * np.maximum(self.q_max - q, 0.0)))
            lo = np.maximum(lo, -np.sqrt(2.0 * b * np.maximum(q - self.q_min, 0.0)))
        return np.stack([lo, hi], 1)


@dataclass
class FeasibilityCheck:
    """One check at a deadline change (times in s since the start of the run).

    Attributes
    ----------
    t : float                  time of the check (the change)
    requested : float          deadline requested
    rolled : float             deadline the path was rolled out with (``T_r``)
    earliest_uniform : float   earliest feasible deadline of the uniform stretch (inf: none; nan: failed)
    earliest_topp : float      t + TOPP-RA's minimum duration (nan when not computed or failed)
    scale : float              λ*, the uniform stretch factor relative to the rollout
    feasible : bool            ``earliest_uniform <= requested`` (within 1e-9 s)
    adopted : float            deadline handed to the DMP
    binding : str              the constraint that sets λ* ("velocity", "acceleration", "torque", "none")
    wall_ms, topp_ms : float   wall time of the check (TOPP-RA included) and of TOPP-RA alone (ms)
    predicted_arrival : float  when the stretched rollout converges (the DMP's final time it predicts)
    failed : str               why the check failed ("" when it did not)
    iterations : int           rollouts made (see :func:`check`)
    """

    t: float
    requested: float
    rolled: float = math.nan
    earliest_uniform: float = math.nan
    earliest_topp: float = math.nan
    scale: float = math.nan
    feasible: bool = True
    adopted: float = math.nan
    binding: str = ""
    wall_ms: float = math.nan
    topp_ms: float = math.nan
    predicted_arrival: float = math.nan
    failed: str = ""
    iterations: int = 0


# ------------------------------------------------------------------ the remaining path
#: steps one rollout of a check takes at most: bounds a check's time (~2 µs a compiled step). The finest step
#: (a quarter of tau / sqrt(K)) asked for 40,000 in the campaign (tau small, the deadline far), 3 s in one tick
MAX_ROLL_STEPS = 6000


def remaining_path(ex, deadline: float, n_roll: int = 400, min_remaining: float = 0.2):
    """Roll a copy of the execution ``ex`` out to convergence; the execution itself is not touched.

    Parameters
    ----------
    ex : wbc_dmp.dmp.Execution
    deadline : float
        Requested deadline (s since the start). When it is less than ``min_remaining`` ahead, the
        deadline the DMP was on is used (or ``t + 1 s`` if that is past too): the phase-time path is the same.
    n_roll : int
        Steps to the deadline (and at most :data:`MAX_ROLL_STEPS` in all: the step is coarsened to fit).

    Returns
    -------
    sigma : (m,) s since ``ex.t`` along the rollout's own timing (row 0: now)
    x : (m, 3) reference positions (m)
    rolled : float  the deadline rolled out with (s)
    final : float   convergence time of the rollout (s since the start; nan if it did not converge)
    """
    t0 = ex.t
    T = float(deadline)
    if T - t0 < min_remaining:
        T = float(ex.last_deadline)
        if T - t0 < min_remaining:
            T = t0 + 1.0
    c = copy.deepcopy(ex, memo={id(ex.dmp): ex.dmp})
    # the step: n_roll to the deadline, and fine enough to resolve the transformation system's own time
    # constant tau / sqrt(K) four times over (the stop of a demonstration that ends in motion)
    probe = copy.deepcopy(c, memo={id(ex.dmp): ex.dmp})
    probe.step((T - t0) / n_roll, T)
    dt = min((T - t0) / n_roll, probe.tau / math.sqrt(ex.cfg.K) / 4.0)
    dt = max(dt, 3.0 * (T - t0) / MAX_ROLL_STEPS)  # the exact spring step stays exact, only coarser
    n_max = min(3 * int(math.ceil((T - t0) / dt)), MAX_ROLL_STEPS)
    sig = np.empty(n_max + 1)
    X = np.empty((n_max + 1, ex.d))
    sig[0] = 0.0
    X[0] = c.x
    ref = Reference.zeros(ex.d)
    m = 1
    peak = 0.0
    for _ in range(n_max):
        c.step(dt, T, out=ref)
        sig[m] = c.t - t0
        X[m] = ref.x
        m += 1
        speed = float(np.sqrt(ref.xd @ ref.xd))
        peak = max(peak, speed)
        # past the deadline: stop once converged or (a goal-velocity feedback can park the DMP just
        # outside the mu ball) once the reference has all but stopped
        if c.t >= T - 1e-9 and (c.converged or speed <= 1e-2 * peak):
            break
    final = c.final_time if c.final_time is not None and c.final_time > t0 else math.nan
    return sig[:m], X[:m], T, (math.nan if final is None else float(final))


def sample_points(sigma: np.ndarray, X: np.ndarray, end: float, n: int) -> np.ndarray:
    """``n`` path parameters in ``[0, end]`` (s), half spread evenly in σ, half at equal increments of
    ``∫ sqrt(|ẍ(σ)|) dσ`` (the spacing that equalises the interpolation error of a curve: dense where the
    rollout accelerates, e.g. the stop at the end of a demonstration that ends in motion).

    ``sigma`` (m,), ``X`` (m, d): the rollout (:func:`remaining_path`). Returns (n,), increasing."""
    m = np.searchsorted(sigma, end, side="right")
    sg, Xg = sigma[: max(m, 3)], X[: max(m, 3)]
    acc = np.linalg.norm(np.gradient(np.gradient(Xg, sg, axis=0), sg, axis=0), axis=1)
    w = np.sqrt(acc)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(sg))])
    total = cum[-1]
    even = sg - sg[0]
    dens = even / max(even[-1], 1e-12) + (cum / total if total > 0.0 else even / max(even[-1], 1e-12))
    u = np.linspace(0.0, dens[-1], n)
    s = np.interp(u, dens, sg)
    s[0], s[-1] = 0.0, end
    s = np.maximum.accumulate(s)
    s[1:] = np.maximum(s[1:], s[:-1] + 1e-9 * max(end, 1.0))
    return s


def joint_path(
    robot,
    q_start: np.ndarray,
    X: np.ndarray,
    R_ref: np.ndarray,
    iters: int = 30,
    tol: float = 1e-7,
    damping: float = 1e-6,
    data=None,
) -> np.ndarray:
    """Damped-least-squares IK of the tool points ``X`` (m, shape (m, 3)) with the tool orientation
    ``R_ref`` (3, 3) held, warm-started from ``q_start`` (6,) then from the previous point.

    Returns
    -------
    Q : (m, 6) rad. Raises ``ValueError`` when a point does not converge to ``tol`` (m, rad).
    """
    model, fid = robot.model, robot.tool_frame_id
    data = data or model.createData()
    q = np.array(q_start, dtype=float)
    Q = np.empty((len(X), model.nq))
    err = np.empty(6)
    lam = damping * np.eye(6)
    for i, x in enumerate(X):
        for _ in range(iters):
            pin.forwardKinematics(model, data, q)
            oMf = pin.updateFramePlacement(model, data, fid)
            err[:3] = x - oMf.translation
            err[3:] = pin.log3(R_ref @ oMf.rotation.T)
            if float(err @ err) < tol * tol:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, _LWA)
            q = q + J.T @ np.linalg.solve(J @ J.T + lam, err)
        else:
            raise ValueError(f"X: IK did not converge at point {i} ({x!r}): residual {np.linalg.norm(err):.3g}")
        Q[i] = q
    return Q


# ------------------------------------------------------------------ the two bounds
def _spline(sigma, Q):
    import toppra

    return toppra.SplineInterpolator(np.asarray(sigma, float), np.asarray(Q, float))


def uniform_scale(path, grid: np.ndarray, limits: JointLimitSet, model=None, data=None):
    """Smallest stretch λ of ``path`` (a spline ``q(σ)``) keeping every limit at every grid point.

    Closed form (module docstring): with ``u = 1/λ²`` each constraint is linear in u.

    Parameters
    ----------
    path : toppra.SplineInterpolator (or callable ``path(s, order)``), dof n
    grid : (N,) path parameter values (s)
    limits : JointLimitSet
    model : pinocchio.Model, optional; needed for the torque limit.

    Returns
    -------
    lam : float  (0 when nothing limits, inf when the gravity torque alone exceeds a limit)
    binding : str  "velocity", "acceleration", "torque" or "none"
    """
    q = path(grid, 0)
    qd = path(grid, 1)
    qdd = path(grid, 2)
    u_best, binding = math.inf, "none"
    vb = np.array([limits.velocity_bounds(qi) for qi in q])  # (N, n, 2)
    lim_v = np.where(qd > 0.0, vb[:, :, 1], -vb[:, :, 0])  # speed limit in the direction of motion
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.where(np.abs(qd) > 0.0, (lim_v / np.abs(qd)) ** 2, math.inf)
    if np.any(lim_v <= 0.0) and np.any(uv[lim_v <= 0.0] == 0.0):
        return math.inf, "velocity"
    u = float(np.min(uv))
    if u < u_best:
        u_best, binding = u, "velocity"
    if limits.a_max is not None:
        with np.errstate(divide="ignore"):
            ua = np.where(np.abs(qdd) > 0.0, limits.a_max / np.abs(qdd), math.inf)
        u = float(np.min(ua))
        if u < u_best:
            u_best, binding = u, "acceleration"
    if limits.tau_max is not None and model is not None:
        data = data or model.createData()
        tmax = limits.tau_max
        for qi, qdi, qddi in zip(q, qd, qdd, strict=False):
            g = pin.computeGeneralizedGravity(model, data, qi).copy()
            if np.any(np.abs(g) > tmax):
                return math.inf, "torque"
            a = pin.rnea(model, data, qi, qdi, qddi) - g
            with np.errstate(divide="ignore", invalid="ignore"):
                ut = np.where(a > 0.0, (tmax - g) / a, np.where(a < 0.0, (tmax + g) / -a, math.inf))
            u = float(np.min(ut))
            if u < u_best:
                u_best, binding = u, "torque"
    if u_best == math.inf:
        return 0.0, "none"
    return 1.0 / math.sqrt(u_best), binding


def topp_time(
    path, grid: np.ndarray, limits: JointLimitSet, model=None, sd_end: float = 0.0, sd_start: float | None = None
) -> float:
    """Minimum duration (s) of ``path`` under the limits, by TOPP-RA (``toppra``).

    Parameters
    ----------
    path, grid, limits, model : as in :func:`uniform_scale` (the torque constraint uses ``pinocchio.rnea``).
    sd_end : float
        Path speed at the end (dσ/dt, dimensionless), >= 0.
    sd_start : float, optional
        Path speed at the start; default the largest controllable one.

    Returns
    -------
    float: the duration, nan if TOPP-RA found no parameterisation.
    """
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    n = path.dof
    cons = [constraint.JointVelocityConstraintVarying(lambda s: limits.velocity_bounds(path(s, 0)))]
    if limits.a_max is not None:
        cons.append(constraint.JointAccelerationConstraint(np.stack([-limits.a_max, limits.a_max], 1)))
    if limits.tau_max is not None and model is not None:
        data = model.createData()

        def inv_dyn(q, qd, qdd):
            return pin.rnea(model, data, np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float))

        cons.append(
            constraint.JointTorqueConstraint(inv_dyn, np.stack([-limits.tau_max, limits.tau_max], 1), np.zeros(n))
        )
    # a boundary speed exactly on the edge of the admissible set sometimes fails TOPP-RA's numerics: retry
    # just inside it (1e-6, then 1e-3 relative), which lengthens the result by as much at most
    for f in (1.0, 1.0 - 1e-6, 0.999):
        inst = algo.TOPPRA(cons, path, gridpoints=np.asarray(grid, float), solver_wrapper="seidel")
        K = inst.compute_controllable_sets(sd_end * f, sd_end * f)
        if K is None or np.isnan(K).any():
            continue
        sd0 = sd_start if sd_start is not None else math.sqrt(max(K[0, 1], 0.0)) * f
        sdd, sd, _ = inst.compute_parameterization(sd0, sd_end * f)
        if sd is not None and not np.isnan(sd).any():
            break
    else:
        return math.nan
    ds = np.diff(np.asarray(grid, float))
    v = sd[:-1] + sd[1:]
    if np.any(v <= 0.0):
        return math.inf
    return float(np.sum(2.0 * ds / v))


def _bound(ex, robot, q, R_ref, T_roll, cfg, limits):
    """(a) for the rollout with deadline ``T_roll``: ``(earliest, lam, binding, path, grid, final, T_r)``."""
    t = float(ex.t)
    sig, X, T_r, final = remaining_path(ex, T_roll, cfg.n_roll, cfg.min_remaining)
    # the path to convergence (or to the end of the rollout), n_points spread by sample_points
    end = (final - t) if math.isfinite(final) else sig[-1]
    end = max(min(end, sig[-1]), sig[1])
    idx = np.unique(
        np.concatenate(
            [
                np.arange(min(4, len(sig))),  # the change's own first steps, always
                np.searchsorted(sig, sample_points(sig, X, end, cfg.n_points)),
            ]
        ).clip(0, len(sig) - 1)
    )
    s_pts, X_pts = sig[idx], X[idx]  # rollout samples themselves (no interpolation between steps)
    Q = joint_path(robot, q, X_pts, R_ref)
    path = _spline(s_pts, Q)
    grid = sample_points(sig, X, s_pts[-1], cfg.n_grid)
    lam, binding = uniform_scale(path, grid, limits, robot.model)
    E = t + lam * (T_r - t) if math.isfinite(lam) else math.inf
    return E, lam, binding, path, grid, final, T_r


def check(
    ex,
    robot,
    q: np.ndarray,
    R_ref: np.ndarray,
    deadline: float,
    cfg: SupervisorConfig | None = None,
    limits: JointLimitSet | None = None,
    topp: bool | None = None,
) -> FeasibilityCheck:
    """Both bounds for the execution ``ex`` at its current time, the robot at ``q`` (6,) holding ``R_ref``.

    The rollout is made with the deadline in question, because the DMP's step at a deadline change is not
    a pure stretch: the goal-velocity feedback ``D tau gd`` of (21) changes with tau inside that step and
    bends the path's start (the acceleration of the change tick). So: roll out with
    ``T_0 = max(requested, t + min_remaining)``; feasible when ``earliest(T_0) <= requested``; otherwise
    re-roll with ``T_{k+1} = earliest(T_k)`` until a deadline is feasible by its own rollout
    (``earliest(T_k) <= T_k``), at most ``max_iter`` rollouts; that ``T_k`` is ``earliest_uniform``. For a
    feasible request ``earliest_uniform`` is the estimate of the requested deadline's own rollout (no
    iteration: it is not needed for the decision, and a shorter deadline's rollout would bend differently).

    Returns a :class:`FeasibilityCheck` (``adopted`` set by the policy of ``cfg``); never raises on a
    failed check (``failed`` says why)."""
    cfg = cfg or SupervisorConfig()
    limits = limits or JointLimitSet.of_robot(robot, cfg.a_max)
    topp = cfg.topp if topp is None else topp
    w0 = time.perf_counter()
    t = float(ex.t)
    res = FeasibilityCheck(t=t, requested=float(deadline), adopted=float(deadline))
    try:
        T_k = max(float(deadline), t + cfg.min_remaining)
        for it in range(1, cfg.max_iter + 1):
            E, lam, binding, path, grid, final, T_r = _bound(ex, robot, q, R_ref, T_k, cfg, limits)
            res.iterations = it
            if T_k == deadline and E <= deadline + 1e-9:
                earliest = E  # the requested deadline is feasible
                break
            if E <= T_k + 1e-9:
                earliest = T_k  # feasible by its own rollout
                break
            if not math.isfinite(E) or it == cfg.max_iter:
                earliest = E
                break
            T_k = E
        res.rolled, res.scale, res.binding = T_r, lam, binding
        res.earliest_uniform = earliest
        res.predicted_arrival = (
            earliest + (final - T_r) * (earliest - t) / (T_r - t)
            if math.isfinite(final) and math.isfinite(earliest)
            else math.nan
        )
        if topp and math.isfinite(lam):
            c0 = time.perf_counter()
            sd_end = 1.0 / lam if lam > 0.0 else 0.0
            T_opt = topp_time(path, grid, limits, robot.model, sd_end=sd_end)
            if not math.isfinite(T_opt):  # TOPP-RA's numerics failed on the graded grid: once more on an even one
                T_opt = topp_time(path, np.linspace(0.0, grid[-1], cfg.n_grid), limits, robot.model, sd_end=sd_end)
            res.earliest_topp = t + T_opt
            res.topp_ms = (time.perf_counter() - c0) * 1e3
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        res.failed = str(exc)
    if not res.failed and not math.isnan(res.earliest_uniform):
        res.feasible = res.earliest_uniform <= res.requested + 1e-9
        if not res.feasible and cfg.policy == "feasible" and math.isfinite(res.earliest_uniform):
            res.adopted = max(res.requested, res.earliest_uniform)
    res.wall_ms = (time.perf_counter() - w0) * 1e3
    return res


# ------------------------------------------------------------------ the supervisor the runner calls
@dataclass
class DeadlineSupervisor:
    """Decides, each tick, which deadline the DMP is handed (the ladder of the module docstring).

    Parameters
    ----------
    robot : Robot
    config : SupervisorConfig

    Attributes
    ----------
    checks : deque of FeasibilityCheck  the checks of the run, in order (the last 10,000: a long run stays bounded)
    flag_time : float                   first time a requested deadline was found infeasible (nan: never)
    """

    robot: Any
    config: SupervisorConfig = field(default_factory=SupervisorConfig)
    checks: deque = field(default_factory=lambda: deque(maxlen=10_000))
    flag_time: float = math.nan

    def __post_init__(self):
        if not isinstance(self.config, SupervisorConfig):
            raise ValueError(f"config must be a SupervisorConfig, got {self.config!r}")
        self._limits = JointLimitSet.of_robot(self.robot, self.config.a_max)
        import toppra  # noqa: F401  (imported here, not in the first check: ~0.5 s the loop must not pay)

        self.reset(np.array(self.robot.q0))

    def reset(self, q0: np.ndarray) -> None:
        """A new run from ``q0`` (6,): the orientation held is the tool's there (as the controller's)."""
        self._R_ref = self.robot.tool_placement(q0).rotation.copy()
        self.checks = deque(maxlen=10_000)
        self.flag_time = math.nan
        self._requested = math.nan  # requested deadline last decided on
        self._adopted = math.nan  # deadline handed to the DMP for it
        self._last = None  # (t, earliest_uniform, phase time left) of the last check
        self._adopted_ok = False  # the deadline handed to the DMP was found feasible
        self._pending = None  # (time the result is known, check) of a check beside the loop
        self._hold = math.nan  # deadline held while it runs
        self._handed = math.nan  # deadline handed to the DMP at the last tick
        self._theta_at_check = 0.0  # phase time left at the last check

    def deadline(self, t: float, requested: float, ex, q: np.ndarray) -> float:
        """The deadline (s) to hand the DMP this tick, for the requested one, execution ``ex``, joints ``q``."""
        if (
            self._pending is None
            and abs(requested - self._requested) <= self.config.tol
            and not math.isnan(self._adopted)
        ):
            # rung 0 of _decide, the every-tick case, without the call: what was decided holds
            h = self._adopted if self._adopted != self._requested else requested
        else:
            h = self._decide(t, requested, ex, q)
        self._handed = h
        return h

    def _decide(self, t, requested, ex, q):
        if self._pending is not None:  # a check beside the loop
            t_ready, res = self._pending
            if t < t_ready - 1e-9:
                return self._hold
            self._pending = None
            return self._apply(t, res, ex)
        if abs(requested - self._requested) <= self.config.tol and not math.isnan(self._adopted):
            # rung 0: the DMP keeps what was decided: the requested deadline as it moves, or the adopted one
            return self._adopted if self._adopted != self._requested else requested
        if self._known_feasible(t, requested, ex):
            self._requested, self._adopted = requested, requested  # rung 1
            self._adopted_ok = True
            return requested
        res = check(ex, self.robot, q, self._R_ref, requested, self.config, self._limits)
        self.checks.append(res)
        self._requested = requested
        self._theta_at_check = ex.phase.theta_to(ex.s, ex.phase.delta)
        if self.config.latency > 0.0:
            # the result arrives `latency` later; meanwhile the DMP keeps the deadline it had
            self._pending = (t + self.config.latency, res)
            self._hold = self._handed if not math.isnan(self._handed) else requested
            return self._hold
        return self._apply(t, res, ex)

    def _apply(self, t, res, ex):
        """Rungs 2-4 for the check ``res`` (made at ``res.t``), known at time ``t``."""
        requested = res.requested
        if res.failed:
            self._adopted, self._adopted_ok = requested, False  # rung 4
            return requested
        if math.isfinite(res.earliest_uniform):
            self._last = (res.t, res.earliest_uniform, self._theta_at_check)
        if not res.feasible and math.isnan(self.flag_time):
            self.flag_time = t  # rung 3
        self._adopted = res.adopted
        self._adopted_ok = res.feasible or res.adopted > requested
        return res.adopted

    def _known_feasible(self, t: float, requested: float, ex) -> bool:
        """Rung 1, no check needed: (a) the requested deadline is later than the one the DMP is on, which
        was found feasible (a slower stretch of a feasible plan); or (b) its remaining time is at least
        ``skip_factor`` times the last check's earliest remaining time, shrunk with the phase time left
        since (the remaining path is a suffix of the checked one; the factor covers what a check at the
        change itself would add: the change's own step bends the path, which moved the stress run's
        earliest remaining time from 0.75 to 1.51 s, and a moving goal moves the path)."""
        if self._last is None:
            return False
        if not math.isnan(self._adopted) and requested >= self._adopted and self._adopted_ok:
            return True
        t_c, E, theta_c = self._last
        if theta_c <= 0.0:
            return False
        left = (E - t_c) * ex.phase.theta_to(ex.s, ex.phase.delta) / theta_c
        return requested - t >= self.config.skip_factor * left

    # ---------------------------------------------------------------- summary of a run
    @property
    def deadline_feasible(self) -> bool:
        """No requested deadline of the run was found infeasible."""
        return math.isnan(self.flag_time)

    @property
    def earliest_feasible_time(self) -> float:
        """earliest_uniform of the last check that ran (s since the start; nan: none)."""
        ok = [c for c in self.checks if not c.failed]
        return ok[-1].earliest_uniform if ok else math.nan
