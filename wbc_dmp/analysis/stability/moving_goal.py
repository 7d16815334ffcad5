r"""The moving-goal system (21) under its readings: the error model for a goal at constant speed
(:func:`moving_goal_error_model`), its steady-state error (:func:`steady_state_tracking_error`) and the
goal speed the printed reading tolerates (:func:`goal_speed_limit`).

``"consistent"`` (the one this project chose)::

    tau xdot = v,  tau vdot = K(g - x) - D(v - tau gdot) - K(g - x0) s + K f(s)

``"printed"`` (the text of (21), which feeds back ``D(v - gdot)``; v is in m, gdot in m/s)::

    tau xdot = v,  tau vdot = K(g - x) - D(v - gdot)     - K(g - x0) s + K f(s)

and ``"none"`` = eq (7) (no goal-velocity feedback) for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._common import READINGS, Reading
from .lyapunov import system_matrix


@dataclass
class MovingGoalErrorModel:
    r"""Error dynamics of (21) for ``g = g0 + c t``, ``s = 0``, ``f = 0``, constant tau.

    State ``z = [e, w]`` with ``e = x - g`` [m] and ``w = v - tau c`` [m]:

    * consistent: ``tau edot = w``, ``tau wdot = -K e - D w`` (homogeneous: no input from c),
    * printed:    ``tau edot = w``, ``tau wdot = -K e - D w + D (1 - tau) c``,
    * none (7):   ``tau edot = w``, ``tau wdot = -K e - D w - D tau c``.

    i.e. ``zdot = A z + b c`` with ``A`` of (20).

    Attributes
    ----------
    reading : str
    A : ndarray, shape (2, 2)
        [1/s].
    b : ndarray, shape (2,)
        Input vector for the goal speed c [m/s] -> [m/s per m/s].
    steady_error_per_speed : float
        ``(g - x)_ss / c`` [s]: 0 (consistent), ``D (tau - 1)/K`` (printed), ``D tau / K`` (none).
    transient_peak_per_speed : float
        ``max_t |g - x| / c`` [s] when the goal starts moving at speed c from a converged rest
        state (x = g, v = 0).  Consistent reading, D = 2 sqrt(K): ``tau / (e sqrt(K))``.
    expression : str
        Human-readable derivation.
    """

    reading: str
    A: np.ndarray
    b: np.ndarray
    steady_error_per_speed: float
    transient_peak_per_speed: float
    expression: str


def steady_state_tracking_error(K: float, D: float, tau: float, c, reading: Reading):
    r"""Steady-state ``g - x`` [m] for a goal moving at constant velocity ``c`` [m/s] (s = 0, f = 0).

    Setting ``edot = 0`` (x moves with the goal, ``v = tau c``) and ``vdot = 0`` in (21):

    * consistent: ``0 = -K e - D (tau c - tau c)``  ->  ``g - x = 0`` (no lag for any c),
    * printed:    ``0 = -K e - D (tau c - c)``      ->  ``g - x = D (tau - 1) c / K``
      (zero only if tau = 1 s; the printed term mixes m and m/s),
    * none (7):   ``0 = -K e - D tau c``            ->  ``g - x = D tau c / K``.

    Parameters
    ----------
    K, D : float
        Gains [-] (K > 0).
    tau : float
        Temporal scaling [s].
    c : float or array_like, shape (d,)
        Goal velocity [m/s].
    reading : {"consistent", "printed", "none"}

    Returns
    -------
    float or ndarray, shape (d,)
        ``g - x`` in steady state [m].
    """
    c = np.asarray(c, dtype=float)
    if reading == "consistent":
        return 0.0 * c
    if reading == "printed":
        return D * (tau - 1.0) * c / K
    if reading == "none":
        return D * tau * c / K
    raise ValueError(f"reading must be one of {READINGS}")


def _sim_constant_speed(K, D, tau, c, reading, horizon, dt):
    """Exact (matrix exponential) simulation of [e, w] from x = g, v = 0, goal speed c (scalar)."""
    import scipy.linalg as sla

    m = moving_goal_error_model(K, D, tau, reading, _peak=False)
    A, b = m.A, m.b
    n = int(np.ceil(horizon / dt)) + 1
    Ad = sla.expm(A * dt)
    # exact ZOH input for constant c: Bd = int_0^dt expm(A s) ds b
    M = np.zeros((3, 3))
    M[:2, :2] = A
    M[:2, 2] = b
    Bd = sla.expm(M * dt)[:2, 2]
    z = np.array([0.0, -tau * c])  # e = 0, v = 0 -> w = -tau c
    E = np.empty(n)
    E[0] = z[0]
    for k in range(1, n):
        z = Ad @ z + Bd * c
        E[k] = z[0]
    return np.arange(n) * dt, -E  # g - x


def moving_goal_error_model(
    K: float, D: float, tau: float, reading: Reading, _peak: bool = True
) -> MovingGoalErrorModel:
    """Analytic error dynamics of (21) for a goal moving at constant speed (see the class).

    Parameters
    ----------
    K, D : float
        Gains [-].
    tau : float
        Temporal scaling [s] (constant).
    reading : {"consistent", "printed", "none"}

    Returns
    -------
    MovingGoalErrorModel
    """
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {READINGS}")
    A = system_matrix(K, D, tau)
    bw = {"consistent": 0.0, "printed": D * (1.0 - tau), "none": -D * tau}[reading]
    b = np.array([0.0, bw / tau])
    ss = float(steady_state_tracking_error(K, D, tau, 1.0, reading))
    expr = {
        "consistent": "tau e' = w, tau w' = -K e - D w  (w = v - tau c): e -> 0, zero lag for any c",
        "printed": "tau e' = w, tau w' = -K e - D w + D(1 - tau) c: (g - x)_ss = D (tau - 1) c / K",
        "none": "tau e' = w, tau w' = -K e - D w - D tau c: (g - x)_ss = D tau c / K",
    }[reading]
    peak = np.nan
    if _peak:
        eig = np.linalg.eigvals(A)
        slow = float(np.min(np.abs(eig.real)))
        horizon = 30.0 / slow if slow > 0 else 10.0 * abs(tau)
        fast = float(np.max(np.abs(eig)))
        dt = min(horizon / 2000.0, 0.05 / fast)
        _, err = _sim_constant_speed(K, D, tau, 1.0, reading, horizon, dt)
        peak = float(np.max(np.abs(err)))
    return MovingGoalErrorModel(reading, A, b, ss, peak, expr)


@dataclass
class GoalSpeedLimit:
    r"""Result of :func:`goal_speed_limit`.

    Attributes
    ----------
    reading : str
    K, D, tau, mu_distance : float
        Inputs ([-], [-], [s], [m]).
    steady_error_per_speed : float
        ``|g - x|_ss / |c|`` [s].
    speed_limit_analytic : float
        Goal speed [m/s] above which the steady error exceeds mu: ``mu / steady_error_per_speed``
        (inf when there is no steady lag).
    speed_limit_simulated : float
        The same from a time-stepped exact (matrix-exponential) simulation of the error dynamics,
        judged on the last 10 % of a long horizon (inf if no speed up to ``c_max`` loses
        convergence).  nan if not simulated.
    transient_peak_per_speed : float
        Peak ``|g - x| / |c|`` [s] after the goal starts moving from a converged rest state.
    transient_speed_limit : float
        ``mu / transient_peak_per_speed`` [m/s]: above it the error exceeds mu *temporarily*.
    holds : bool
        True iff the checked speed ``c_check`` (if given) is below the (steady) limit.
    c_check : float or None
        Speed [m/s] checked against the limit.
    reason : str
    """

    reading: str
    K: float
    D: float
    tau: float
    mu_distance: float
    steady_error_per_speed: float
    speed_limit_analytic: float
    speed_limit_simulated: float
    transient_peak_per_speed: float
    transient_speed_limit: float
    holds: bool = True
    c_check: float | None = None
    reason: str = ""


def goal_speed_limit(
    K: float,
    D: float,
    tau: float,
    mu_distance: float,
    reading: Reading = "consistent",
    simulate: bool = True,
    c_check: float | None = None,
    c_max: float = 1e3,
) -> GoalSpeedLimit:
    r"""Goal speed at which convergence of (21) to within ``mu_distance`` is lost.

    The goal moves at constant speed ``|c|`` after the phase has converged (s = 0, f = 0, constant
    tau).  The steady tracking error is linear in c (:func:`steady_state_tracking_error`), so the
    limit is ``mu / (|g - x|_ss / |c|)``; it is also found by bisection on a simulation
    (:func:`_sim_constant_speed`: exact discretisation, start at rest on the goal), where
    "lost" means ``|g - x| > mu`` over the whole last 10 % of a horizon of 30 slowest time
    constants (the simulated error is linear in c, so one unit-speed run gives the threshold).

    Parameters
    ----------
    K, D : float
        Gains [-].
    tau : float
        Temporal scaling [s].
    mu_distance : float
        Convergence tolerance [m] (the paper: ``mu |g - x0|`` with mu = 0.01).
    reading : {"consistent", "printed", "none"}
    simulate : bool
        Also find the limit by simulation.
    c_check : float, optional
        A goal speed [m/s] to test: ``holds`` is False (with a reason) if it exceeds the limit.
    c_max : float
        Simulated limits above this speed [m/s] are reported as inf.

    Returns
    -------
    GoalSpeedLimit
    """
    m = moving_goal_error_model(K, D, tau, reading)
    per = abs(m.steady_error_per_speed)
    lim_a = mu_distance / per if per > 0 else np.inf
    lim_s = np.nan
    if simulate:
        eig = np.linalg.eigvals(m.A)
        slow = float(np.min(np.abs(eig.real)))
        horizon = 30.0 / slow
        dt = min(horizon / 3000.0, 0.05 / float(np.max(np.abs(eig))))
        # The error dynamics are linear in c (input b c, initial state [0, -tau c]), so one
        # time-stepped run at unit speed gives |g - x|(t) = |c| err1(t) for every c.  "Lost" means
        # |c| err1 > mu over the whole last 10 % of the horizon, i.e. |c| > mu / min(tail of err1).
        _, err1 = _sim_constant_speed(K, D, tau, 1.0, reading, horizon, dt)
        tail_min = float(np.min(np.abs(err1[int(0.9 * err1.size) :])))
        # below ~1e-12 m per m/s the tail is round-off: no lag, no limit up to c_max
        lim_s = mu_distance / tail_min if tail_min > 1e-12 else np.inf
        if lim_s > c_max:
            lim_s = np.inf
    tpk = m.transient_peak_per_speed
    lim_t = mu_distance / tpk if tpk > 0 else np.inf
    holds, reason = True, ""
    if c_check is not None:
        lim = lim_a
        if abs(c_check) >= lim:
            holds = False
            reason = (
                f"goal speed {abs(c_check):.4g} m/s >= limit {lim:.4g} m/s ({reading} reading, "
                f"tau = {tau:g} s): steady |g - x| = {per * abs(c_check):.4g} m > mu = {mu_distance:g} m"
            )
    return GoalSpeedLimit(
        reading=reading,
        K=float(K),
        D=float(D),
        tau=float(tau),
        mu_distance=float(mu_distance),
        steady_error_per_speed=per,
        speed_limit_analytic=float(lim_a),
        speed_limit_simulated=float(lim_s),
        transient_peak_per_speed=float(tpk),
        transient_speed_limit=float(lim_t),
        holds=holds,
        c_check=c_check,
        reason=reason,
    )
