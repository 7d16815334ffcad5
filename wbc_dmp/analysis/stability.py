r"""Stability checks for the DMP transformation system (paper section III-C, eqs (19)-(22)).

Notation (one Cartesian axis; a d-dimensional DMP is d identical, decoupled copies):

* ``x`` position [m], ``v = tau * xdot`` the tau-scaled velocity [m] (tau in s, xdot in m/s),
* ``g`` goal [m], ``e = x - g`` position error [m], ``s`` phase [-], ``tau`` temporal scaling [s],
* ``K`` stiffness and ``D`` damping of (7) [dimensionless: they multiply lengths and give
  ``tau * vdot`` in m, so the natural frequency of (20) is ``sqrt(K)/tau`` rad/s].

Eq (20), the error dynamics once ``s = 0`` and ``f = 0``::

    d/dt [e, v] = A [e, v],   A = (1/tau_s) [[0, 1], [-K, -D]].

The paper picks the constant matrix (section III-C)::

    P = 1/2 [[K/D + 1/D + D/K, 1/K], [1/K, 1/D + 1/(K D)]]

and states that it gives ``P A + A^T P = -Q`` with ``Q = I / tau_s``.  :func:`check_lyapunov`
verifies that numerically against :func:`control.lyap` (python-control solves
``A X + X A^T + Q = 0``, so the equation ``P A + A^T P + Q = 0`` is ``lyap(A.T, Q)``).
Finding: for every ``K, D > 0`` (in particular K = 1000 and K = 800 with D = 2 sqrt(K)) the
printed ``P`` *is* the exact solution; the residual is at round-off level.  ``P`` does not depend on
``tau_s``, so ``dP/dt = 0`` even when tau varies and ``P A(t) + A(t)^T P = -I / tau(t)``.

The moving-goal system (21) is analysed in :func:`moving_goal_error_model`,
:func:`steady_state_tracking_error` and :func:`goal_speed_limit`, under two readings:

``"consistent"`` (the one chosen in this project, see /work/shared/NOTES.md)::

    tau xdot = v,  tau vdot = K(g - x) - D(v - tau gdot) - K(g - x0) s + K f(s)

``"printed"`` (the text of (21), which feeds back ``D(v - gdot)``; v is in m, gdot in m/s)::

    tau xdot = v,  tau vdot = K(g - x) - D(v - gdot)     - K(g - x0) s + K f(s)

and ``"none"`` = eq (7) (no goal-velocity feedback) for comparison.
(The printed (21) also writes ``f(s)`` instead of ``K f(s)``; that only rescales the learned weights
and is irrelevant once ``f = 0``.)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

import control as ct

__all__ = [
    "paper_P",
    "system_matrix",
    "LyapunovCheck",
    "check_lyapunov",
    "PhaseCheck",
    "check_phase",
    "TauCheck",
    "check_tau",
    "ContractionCheck",
    "check_contraction",
    "DecayCheck",
    "check_lyapunov_decay",
    "TrajectoryReport",
    "check_trajectory",
    "Rollout",
    "rollout_linear_dmp",
    "MovingGoalErrorModel",
    "moving_goal_error_model",
    "steady_state_tracking_error",
    "GoalSpeedLimit",
    "goal_speed_limit",
    "phase_jacobian",
    "READINGS",
    "perturb_execution",
    "pair_state",
    "EnsembleRun",
    "run_ensemble",
    "MeasuredContraction",
    "measure_contraction",
    "TAU_MODELS",
    "phase_model",
    "MeasuredPhaseContraction",
    "measure_phase_contraction",
    "LinearStep",
]

Reading = Literal["consistent", "printed", "none"]
READINGS: tuple[str, ...] = ("consistent", "printed", "none")


# --------------------------------------------------------------------------------------------
# 1. The paper's Lyapunov matrix
# --------------------------------------------------------------------------------------------
def paper_P(K: float, D: float) -> np.ndarray:
    r"""The constant Lyapunov matrix printed in section III-C.

    Parameters
    ----------
    K, D : float
        Stiffness and damping of (7) [-]. Must be non-zero (the formula divides by both).

    Returns
    -------
    P : ndarray, shape (2, 2)
        ``1/2 [[K/D + 1/D + D/K, 1/K], [1/K, 1/D + 1/(K D)]]`` for the state ``[e, v]``
        (e in m, v in m); V = z^T P z is then in m^2.  It solves ``P A0 + A0^T P = -I`` with
        ``A0 = [[0, 1], [-K, -D]]`` for any non-zero K, D (positive definite iff K, D > 0).
    """
    K = float(K)
    D = float(D)
    if K == 0.0 or D == 0.0:
        raise ValueError("paper_P needs K != 0 and D != 0 (it divides by both)")
    return 0.5 * np.array([[K / D + 1.0 / D + D / K, 1.0 / K], [1.0 / K, 1.0 / D + 1.0 / (K * D)]])


def system_matrix(K: float, D: float, tau_s: float) -> np.ndarray:
    r"""The matrix of eq (20), ``A = (1/tau_s) [[0, 1], [-K, -D]]``.

    Parameters
    ----------
    K, D : float
        Gains of (7) [-].
    tau_s : float
        Temporal scaling [s]; must be non-zero.

    Returns
    -------
    A : ndarray, shape (2, 2)
        In 1/s, acting on the state ``[e, v]``.
    """
    if tau_s == 0.0:
        raise ValueError("tau_s must be non-zero")
    return np.array([[0.0, 1.0], [-float(K), -float(D)]]) / float(tau_s)


def _is_pos_def(M: np.ndarray, tol: float = 0.0) -> tuple[bool, np.ndarray]:
    Ms = 0.5 * (M + M.T)
    w = np.linalg.eigvalsh(Ms)
    return bool(np.all(w > tol)), w


@dataclass
class LyapunovCheck:
    """Result of :func:`check_lyapunov`.

    Attributes
    ----------
    holds : bool
        True iff the paper's P is positive definite, solves ``P A + A^T P = -Q`` to ``rtol``,
        and A is Hurwitz (i.e. the paper's stability proof goes through for these numbers).
    K, D, tau_s : float
        Inputs ([-], [-], [s]).
    A : ndarray, shape (2, 2)
        Eq (20) [1/s].
    A_eigs : ndarray, shape (2,)
        Eigenvalues of A [1/s] (complex).
    Q : ndarray, shape (2, 2)
        Target ``I / tau_s`` [1/s].
    P_paper : ndarray, shape (2, 2)
        :func:`paper_P`.
    P_lyap : ndarray, shape (2, 2)
        ``control.lyap(A.T, Q)``: the unique solution of ``P A + A^T P + Q = 0`` (A Hurwitz).
    residual : ndarray, shape (2, 2)
        ``P_paper A + A^T P_paper + Q``.
    rel_residual : float
        ``||residual||_F / ||Q||_F``.
    rel_diff_P : float
        ``||P_paper - P_lyap||_F / ||P_lyap||_F``.
    paper_P_solves : bool
        ``rel_residual <= rtol``.
    P_paper_eigs : ndarray, shape (2,)
        Eigenvalues of the paper's P (positive definite iff all > 0).
    P_paper_pos_def, P_lyap_pos_def : bool
    Q_paper : ndarray, shape (2, 2)
        The Q the paper's P actually produces, ``-(P_paper A + A^T P_paper)``.
    Q_paper_eigs : ndarray, shape (2,)
        Its eigenvalues; all > 0 means ``V = z^T P z`` is a strict Lyapunov function anyway.
    Q_paper_pos_def : bool
    decay_rate : float
        Guaranteed exponential decay rate of V [1/s]: ``lambda_min(Q_paper)/lambda_max(P_paper)``
        (``V(t) <= V(0) exp(-decay_rate t)``); nan when P is not positive definite.
    reason : str
        Empty when ``holds``; otherwise what failed.
    """

    holds: bool
    K: float
    D: float
    tau_s: float
    A: np.ndarray
    A_eigs: np.ndarray
    Q: np.ndarray
    P_paper: np.ndarray
    P_lyap: np.ndarray
    residual: np.ndarray
    rel_residual: float
    rel_diff_P: float
    paper_P_solves: bool
    P_paper_eigs: np.ndarray
    P_paper_pos_def: bool
    P_lyap_pos_def: bool
    Q_paper: np.ndarray
    Q_paper_eigs: np.ndarray
    Q_paper_pos_def: bool
    decay_rate: float
    reason: str = ""


def check_lyapunov(K: float, D: float, tau_s: float, rtol: float = 1e-9) -> LyapunovCheck:
    r"""Check the paper's Lyapunov argument of section III-C for given gains.

    Compares the printed ``P`` (:func:`paper_P`) with ``control.lyap(A.T, Q)``, ``Q = I/tau_s``,
    ``A`` from (20).  python-control's ``lyap(A, Q)`` solves ``A X + X A^T + Q = 0``; passing
    ``A.T`` gives ``A^T X + X A + Q = 0``, the equation of the paper.

    Parameters
    ----------
    K, D : float
        Gains of (7) [-] (the paper uses K = 1000 or 800, D = 2 sqrt(K)).
    tau_s : float
        Temporal scaling at the fixed point s = 0 [s].
    rtol : float
        Tolerance on ``||P A + A^T P + Q||_F / ||Q||_F``.

    Returns
    -------
    LyapunovCheck
        See its attributes.  ``holds`` is False (with a ``reason``) for unstable gains (K <= 0 or
        D <= 0, where P is indefinite and A is not Hurwitz) and for ``tau_s <= 0`` (then the
        paper's P gives ``Q = I/tau_s`` negative definite).
    """
    K = float(K)
    D = float(D)
    tau_s = float(tau_s)
    A = system_matrix(K, D, tau_s)
    A_eigs = np.linalg.eigvals(A)
    Q = np.eye(2) / tau_s
    P = paper_P(K, D)
    try:
        X = np.asarray(ct.lyap(A.T, Q), dtype=float)
    except Exception as exc:  # singular Lyapunov operator (eigenvalues summing to zero)
        X = np.full((2, 2), np.nan)
        lyap_err = f"control.lyap failed: {exc}"
    else:
        lyap_err = ""
    residual = P @ A + A.T @ P + Q
    rel_res = float(np.linalg.norm(residual) / np.linalg.norm(Q))
    rel_diff = float(np.linalg.norm(P - X) / np.linalg.norm(X)) if np.all(np.isfinite(X)) else np.nan
    P_pd, P_eigs = _is_pos_def(P)
    X_pd = _is_pos_def(X)[0] if np.all(np.isfinite(X)) else False
    Qp = -(P @ A + A.T @ P)
    Qp = 0.5 * (Qp + Qp.T)
    Qp_pd, Qp_eigs = _is_pos_def(Qp)
    hurwitz = bool(np.all(A_eigs.real < 0))
    rate = float(Qp_eigs.min() / P_eigs.max()) if P_pd else float("nan")
    reasons = []
    solves = rel_res <= rtol
    if not solves:
        reasons.append(
            f"paper's P does not solve P A + A^T P = -I/tau_s: relative residual {rel_res:.3g} "
            f"(rel. difference to control.lyap {rel_diff:.3g})"
        )
    if not P_pd:
        reasons.append(f"paper's P is not positive definite (eigenvalues {P_eigs})")
    if not Qp_pd:
        reasons.append(f"-(P A + A^T P) is not positive definite (eigenvalues {Qp_eigs}): V is no Lyapunov function")
    if not hurwitz:
        reasons.append(f"A is not Hurwitz (eigenvalues {A_eigs})")
    if lyap_err:
        reasons.append(lyap_err)
    return LyapunovCheck(
        holds=solves and P_pd and Qp_pd and hurwitz,
        K=K,
        D=D,
        tau_s=tau_s,
        A=A,
        A_eigs=A_eigs,
        Q=Q,
        P_paper=P,
        P_lyap=X,
        residual=residual,
        rel_residual=rel_res,
        rel_diff_P=rel_diff,
        paper_P_solves=solves,
        P_paper_eigs=P_eigs,
        P_paper_pos_def=P_pd,
        P_lyap_pos_def=X_pd,
        Q_paper=Qp,
        Q_paper_eigs=Qp_eigs,
        Q_paper_pos_def=Qp_pd,
        decay_rate=rate,
        reason="; ".join(reasons),
    )


# --------------------------------------------------------------------------------------------
# 2. Checks along a trajectory
# --------------------------------------------------------------------------------------------
def _as_1d(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must have shape (n,), got {a.shape}")
    return a


def _as_2d(name: str, a, n: int) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] != n:
        raise ValueError(f"{name} must have shape (n, d) with n = {n}, got {a.shape}")
    return a


@dataclass
class PhaseCheck:
    """Result of :func:`check_phase` (check (a): s monotone non-increasing and in [0, 1]).

    Attributes
    ----------
    holds : bool
    s_min, s_max : float
        Range of s [-].
    max_increase : float
        Largest ``s[k+1] - s[k]`` (> 0 means an increase) [-].
    first_violation : int or None
        First sample index where s increases by more than ``atol`` or leaves [0, 1].
    s_final : float
        Last sample of s.
    reason : str
    """

    holds: bool
    s_min: float
    s_max: float
    max_increase: float
    first_violation: int | None
    s_final: float
    reason: str = ""


def check_phase(t, s, atol: float = 1e-12) -> PhaseCheck:
    """Check (a): the phase is monotone non-increasing and stays in [0, 1].

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], strictly increasing.
    s : array_like, shape (n,)
        Phase [-].
    atol : float
        Allowed increase per sample and allowed excursion outside [0, 1] (round-off) [-].

    Returns
    -------
    PhaseCheck
    """
    t = _as_1d("t", t)
    s = _as_1d("s", s)
    if t.shape != s.shape:
        raise ValueError("t and s must have the same length")
    reasons = []
    first = None
    if np.any(np.diff(t) <= 0):
        reasons.append("t is not strictly increasing")
        first = int(np.argmax(np.diff(t) <= 0)) + 1
    if not np.all(np.isfinite(s)):
        reasons.append("s contains non-finite values")
        k = int(np.argmax(~np.isfinite(s)))
        first = k if first is None else min(first, k)
    ds = np.diff(s)
    max_inc = float(np.nanmax(ds)) if ds.size else 0.0
    bad_inc = np.nonzero(ds > atol)[0]
    if bad_inc.size:
        k = int(bad_inc[0]) + 1
        reasons.append(
            f"s increases at {bad_inc.size} sample(s), first at index {k} (t = {t[k]:.4g} s), "
            f"largest increase {max_inc:.3g}"
        )
        first = k if first is None else min(first, k)
    bad_rng = np.nonzero((s < -atol) | (s > 1.0 + atol))[0]
    if bad_rng.size:
        k = int(bad_rng[0])
        reasons.append(
            f"s leaves [0, 1] at {bad_rng.size} sample(s), first at index {k} "
            f"(s = {s[k]:.4g}); range [{np.nanmin(s):.4g}, {np.nanmax(s):.4g}]"
        )
        first = k if first is None else min(first, k)
    return PhaseCheck(
        holds=not reasons,
        s_min=float(np.nanmin(s)),
        s_max=float(np.nanmax(s)),
        max_increase=max_inc,
        first_violation=first,
        s_final=float(s[-1]),
        reason="; ".join(reasons),
    )


@dataclass
class TauCheck:
    """Result of :func:`check_tau` (check (b): tau > 0 and bounded).

    Attributes
    ----------
    holds : bool
    tau_min, tau_max : float
        Range of tau over the trajectory [s].
    n_nonpositive : int
        Number of samples with tau <= tau_lower.
    first_violation : int or None
    reason : str
    """

    holds: bool
    tau_min: float
    tau_max: float
    n_nonpositive: int
    first_violation: int | None
    reason: str = ""


def check_tau(tau, tau_upper: float = np.inf, tau_lower: float = 0.0) -> TauCheck:
    """Check (b): ``tau_lower < tau <= tau_upper`` and finite at every sample.

    Parameters
    ----------
    tau : array_like, shape (n,)
        Temporal scaling [s].
    tau_upper : float
        Upper bound [s] (default: only finiteness is required).
    tau_lower : float
        Strict lower bound [s] (default 0: tau must be positive).

    Returns
    -------
    TauCheck
    """
    tau = _as_1d("tau", tau)
    reasons = []
    first = None
    nonfinite = ~np.isfinite(tau)
    if nonfinite.any():
        first = int(np.argmax(nonfinite))
        reasons.append(f"tau is not finite at {int(nonfinite.sum())} sample(s), first at index {first}")
    low = np.nonzero(tau <= tau_lower)[0]
    if low.size:
        k = int(low[0])
        first = k if first is None else min(first, k)
        reasons.append(f"tau <= {tau_lower:g} s at {low.size} sample(s), first at index {k} (tau = {tau[k]:.4g} s)")
    high = np.nonzero(tau > tau_upper)[0]
    if high.size:
        k = int(high[0])
        first = k if first is None else min(first, k)
        reasons.append(f"tau > {tau_upper:g} s at {high.size} sample(s), first at index {k} (tau = {tau[k]:.4g} s)")
    fin = tau[np.isfinite(tau)]
    return TauCheck(
        holds=not reasons,
        tau_min=float(fin.min()) if fin.size else float("nan"),
        tau_max=float(fin.max()) if fin.size else float("nan"),
        n_nonpositive=int(low.size),
        first_violation=first,
        reason="; ".join(reasons),
    )


def _start_index(s: np.ndarray, s_eps: float) -> int | None:
    idx = np.nonzero(s <= s_eps)[0]
    return int(idx[0]) if idx.size else None


def _metric(K: float, D: float, metric) -> np.ndarray:
    if metric is None or (isinstance(metric, str) and metric == "paper"):
        return paper_P(K, D)
    if isinstance(metric, str) and metric == "lyap":
        # solution of P A0 + A0^T P = -I, A0 = [[0,1],[-K,-D]] (independent of tau)
        return np.asarray(ct.lyap(system_matrix(K, D, 1.0).T, np.eye(2)), dtype=float)
    M = np.asarray(metric, dtype=float)
    if M.shape != (2, 2):
        raise ValueError("metric must be 'paper', 'lyap' or a (2, 2) array")
    return M


@dataclass
class ContractionCheck:
    r"""Result of :func:`check_contraction` (check (c)).

    Attributes
    ----------
    holds : bool
    max_eig : float
        Largest eigenvalue, over the checked samples, of the symmetric part of the generalised
        Jacobian ``F = Theta J Theta^{-1}`` [1/s] (``< 0`` means contracting). nan if not computed.
    worst_index : int or None
        Sample where ``max_eig`` occurs.
    contraction_rate : float
        ``-max_eig`` [1/s]: virtual displacements shrink at least like ``exp(-rate t)`` in the metric.
    n_checked : int
        Samples with ``s <= s_eps``.
    start_index : int or None
        First sample with ``s <= s_eps``.
    metric : ndarray, shape (2, 2)
        ``M = Theta^T Theta`` used.
    reason : str
    """

    holds: bool
    max_eig: float
    worst_index: int | None
    contraction_rate: float
    n_checked: int
    start_index: int | None
    metric: np.ndarray
    reason: str = ""


def check_contraction(t, s, tau, K: float, D: float, s_eps: float = 1e-3, metric="paper") -> ContractionCheck:
    r"""Check (c): contraction of (20) in the metric P once the phase has converged.

    For each sample with ``s <= s_eps`` the Jacobian of (19)/(20) with respect to ``[e, v]`` is
    ``J = (1/tau_k) [[0, 1], [-K, -D]]`` (it does not depend on s, f or the goal).  With
    ``M = Theta^T Theta`` (``Theta = chol(M)^T``, upper triangular) the generalised Jacobian
    ``F = Theta J Theta^{-1}`` must have a negative-definite symmetric part; its largest eigenvalue
    is reported.  For the paper's P and K, D, tau > 0 it equals ``-1 / (2 tau lambda_max(P))``.

    Parameters
    ----------
    t, s, tau : array_like, shape (n,)
        Time [s], phase [-], temporal scaling [s].
    K, D : float
        Gains [-].
    s_eps : float
        Phase threshold below which the fixed-point argument of the paper applies [-]
        (default 1e-3, ten times below the paper's delta = 0.01; the Jacobian itself does not
        depend on s, so any threshold gives the same eigenvalues).
    metric : {"paper", "lyap"} or array_like, shape (2, 2)
        ``"paper"`` = :func:`paper_P`; ``"lyap"`` = ``control.lyap`` solution; or a given matrix.

    Returns
    -------
    ContractionCheck
        ``holds`` is False if the metric is not positive definite (e.g. K < 0 or D < 0 with the
        paper's P), if the symmetric part is not negative definite at some sample (e.g. tau < 0),
        or if s never drops below ``s_eps``.
    """
    t = _as_1d("t", t)
    s = _as_1d("s", s)
    tau = _as_1d("tau", tau)
    if not (t.shape == s.shape == tau.shape):
        raise ValueError("t, s, tau must have the same length")
    try:
        M = _metric(K, D, metric)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return ContractionCheck(False, np.nan, None, np.nan, 0, None, np.full((2, 2), np.nan), f"no metric: {exc}")
    k0 = _start_index(s, s_eps)
    if k0 is None:
        return ContractionCheck(
            False,
            np.nan,
            None,
            np.nan,
            0,
            None,
            M,
            f"s never reaches s_eps = {s_eps:g} (min s = {np.nanmin(s):.4g}): fixed point s = 0 not reached",
        )
    Ms = 0.5 * (M + M.T)
    try:
        L = np.linalg.cholesky(Ms)
    except np.linalg.LinAlgError:
        return ContractionCheck(
            False,
            np.nan,
            None,
            np.nan,
            0,
            k0,
            M,
            f"metric is not positive definite (eigenvalues {np.linalg.eigvalsh(Ms)}); "
            f"no contraction certificate (A0 eigenvalues {np.linalg.eigvals(system_matrix(K, D, 1.0))})",
        )
    Theta = L.T
    Theta_inv = np.linalg.inv(Theta)
    A0 = np.array([[0.0, 1.0], [-float(K), -float(D)]])
    idx = np.arange(k0, t.size)
    taus = tau[idx]
    if np.any(~np.isfinite(taus)) or np.any(taus == 0):
        bad = idx[(~np.isfinite(taus)) | (taus == 0)][0]
        return ContractionCheck(
            False, np.nan, int(bad), np.nan, idx.size, k0, M, f"tau is zero or not finite at index {bad}"
        )
    F0 = Theta @ A0 @ Theta_inv
    # eigenvalues of sym(F) scale with 1/tau: compute for tau = 1 and rescale (exactly linear).
    w0 = np.linalg.eigvalsh(0.5 * (F0 + F0.T))
    lam = np.where(taus > 0, w0.max() / taus, w0.min() / taus)  # largest eigenvalue per sample
    j = int(np.argmax(lam))
    max_eig = float(lam[j])
    reason = ""
    if not max_eig < 0:
        reason = (
            f"symmetric part of Theta J Theta^-1 not negative definite: largest eigenvalue "
            f"{max_eig:.4g} 1/s at index {int(idx[j])} (tau = {taus[j]:.4g} s)"
        )
    return ContractionCheck(
        holds=max_eig < 0,
        max_eig=max_eig,
        worst_index=int(idx[j]),
        contraction_rate=-max_eig,
        n_checked=int(idx.size),
        start_index=k0,
        metric=M,
        reason=reason,
    )


@dataclass
class DecayCheck:
    r"""Result of :func:`check_lyapunov_decay` (check (d)).

    Attributes
    ----------
    holds : bool
    V : ndarray, shape (n,)
        ``sum_i z_i^T P z_i`` over the d axes, ``z_i = [e_i, w_i]`` [m^2], at every sample.
    V_bound : ndarray, shape (n,)
        ``V(t0) exp(-int_{t0}^t rate / tau dt)`` with ``rate = lambda_min(I)/lambda_max(P)`` [m^2]
        (nan before start).
    start_index : int or None
        First sample with ``s <= s_eps`` (t0).
    t_start : float
    max_rel_increase : float
        Largest ``(V[k+1] - V[k]) / V[t0]`` after t0.
    max_bound_excess : float
        Largest ``(V - V_bound) / V[t0]`` after t0 (<= rtol when the bound holds).
    decay_rate_per_tau : float
        ``1 / lambda_max(P)`` [-]; V decays at least as ``exp(-decay_rate_per_tau * t/tau)``.
    V_final_ratio : float
        ``V[-1] / V[t0]``.
    reason : str
    """

    holds: bool
    V: np.ndarray
    V_bound: np.ndarray
    start_index: int | None
    t_start: float
    max_rel_increase: float
    max_bound_excess: float
    decay_rate_per_tau: float
    V_final_ratio: float
    reason: str = ""

    @classmethod
    def failed(cls, V: np.ndarray, reason: str) -> DecayCheck:
        """The check could not run: ``holds`` False, ``V`` as far as computed, no bound, NaN figures."""
        nan = np.nan
        return cls(False, V, np.full(V.shape, nan), None, nan, nan, nan, nan, nan, reason)


def check_lyapunov_decay(
    t,
    s,
    tau,
    x,
    v,
    goal,
    K: float,
    D: float,
    s_eps: float = 1e-3,
    rtol: float = 1e-3,
    atol: float = 1e-14,
    goal_dot=None,
    P=None,
) -> DecayCheck:
    r"""Check (d): ``V = z^T P z`` decays once the phase has converged.

    With ``e = x - goal`` and ``w = v`` (static goal) or ``w = v - tau * goal_dot`` (moving goal,
    consistent reading of (21), pass ``goal_dot``), the state ``z = [e, w]`` obeys (20) for s = 0,
    f = 0, so ``dV/dt = -|z|^2 / tau <= -V / (tau lambda_max(P))``.  From the first sample with
    ``s <= s_eps`` on, V must (i) not increase by more than ``rtol * V(t0) + atol`` per sample and
    (ii) stay below ``V(t0) exp(-int dt / (tau lambda_max(P))) (1 + rtol) + atol``.

    Parameters
    ----------
    t, s, tau : array_like, shape (n,)
        Time [s], phase [-], temporal scaling [s].
    x, v, goal : array_like, shape (n, d)
        Position [m], tau-scaled velocity ``tau * xdot`` [m], goal (the one fed to the DMP) [m].
    K, D : float
        Gains [-].
    s_eps : float
        Phase threshold (default 1e-3).  The residual forcing ``-K (g - x0) s`` is then at most
        ``1e-3 K |g - x0|``; it decays with s, faster than the bound.
    rtol, atol : float
        Tolerances (relative to ``V(t0)``, absolute in m^2).
    goal_dot : array_like, shape (n, d), optional
        Goal velocity [m/s]; if given, ``w = v - tau goal_dot``.
    P : array_like, shape (2, 2), optional
        Metric; default :func:`paper_P`.

    Returns
    -------
    DecayCheck
        ``holds`` is False if P is not positive definite (unstable gains), tau <= 0 after t0,
        s never reaches ``s_eps``, V increases, or V exceeds the exponential bound (e.g. a goal
        that keeps a steady tracking lag).
    """
    t = _as_1d("t", t)
    s = _as_1d("s", s)
    tau = _as_1d("tau", tau)
    n = t.size
    x = _as_2d("x", x, n)
    v = _as_2d("v", v, n)
    goal = _as_2d("goal", goal, n)
    try:
        Pm = paper_P(K, D) if P is None else np.asarray(P, dtype=float)
    except ValueError as exc:
        return DecayCheck.failed(np.full(n, np.nan), str(exc))
    P_pd, P_eigs = _is_pos_def(Pm)
    e = x - goal
    w = v.copy()
    if goal_dot is not None:
        w = w - tau[:, None] * _as_2d("goal_dot", goal_dot, n)
    V = (Pm[0, 0] * e**2 + 2 * Pm[0, 1] * e * w + Pm[1, 1] * w**2).sum(axis=1)
    if not P_pd:
        return DecayCheck.failed(
            V,
            f"P is not positive definite (eigenvalues {P_eigs}): V is no Lyapunov function "
            f"(gains K = {K:g}, D = {D:g})",
        )
    k0 = _start_index(s, s_eps)
    if k0 is None:
        return DecayCheck.failed(V, f"s never reaches s_eps = {s_eps:g} (min s = {np.nanmin(s):.4g})")
    reasons = []
    tt = t[k0:]
    ta = tau[k0:]
    if np.any(~(ta > 0)):
        reasons.append(f"tau <= 0 after t0 (min {np.nanmin(ta):.4g} s): no decay guarantee")
    rate = 1.0 / P_eigs.max()
    inv_tau = np.where(ta > 0, 1.0 / np.where(ta > 0, ta, 1.0), 0.0)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (inv_tau[1:] + inv_tau[:-1]) * np.diff(tt))])
    V0 = V[k0]
    bound = np.full(n, np.nan)
    bound[k0:] = V0 * np.exp(-rate * integral)
    Vs = V[k0:]
    scale = max(V0, atol)
    dV = np.diff(Vs)
    max_inc = float(dV.max() / scale) if dV.size else 0.0
    excess = (Vs - bound[k0:]) / scale
    max_exc = float(excess.max())
    if not np.all(np.isfinite(Vs)):
        reasons.append("V is not finite after t0 (diverged)")
    else:
        inc = np.nonzero(dV > rtol * V0 + atol)[0]
        if inc.size:
            k = k0 + int(inc[0]) + 1
            reasons.append(
                f"V increases after s <= {s_eps:g}: first at index {k} (t = {t[k]:.4g} s), "
                f"largest step {max_inc:.3g} V(t0)"
            )
        over = np.nonzero(Vs > bound[k0:] * (1 + rtol) + atol)[0]
        if over.size:
            k = k0 + int(over[0])
            reasons.append(
                f"V exceeds the exponential bound V(t0) exp(-int dt/(tau lambda_max P)) from index "
                f"{k} (t = {t[k]:.4g} s) on, by up to {max_exc:.3g} V(t0); V(end)/V(t0) = "
                f"{Vs[-1] / scale:.3g}"
            )
    return DecayCheck(
        holds=not reasons,
        V=V,
        V_bound=bound,
        start_index=k0,
        t_start=float(t[k0]),
        max_rel_increase=max_inc,
        max_bound_excess=max_exc,
        decay_rate_per_tau=float(rate),
        V_final_ratio=float(Vs[-1] / scale),
        reason="; ".join(reasons),
    )


@dataclass
class TrajectoryReport:
    """All four trajectory checks of :func:`check_trajectory`.

    Attributes
    ----------
    holds : bool
        All checks hold.
    phase : PhaseCheck
    tau : TauCheck
    contraction : ContractionCheck
    decay : DecayCheck
    reason : str
        The failing checks' reasons, prefixed by their names.
    """

    holds: bool
    phase: PhaseCheck
    tau: TauCheck
    contraction: ContractionCheck
    decay: DecayCheck
    reason: str = ""


def check_trajectory(
    t,
    s,
    tau,
    x,
    v,
    goal,
    K: float,
    D: float,
    s_eps: float = 1e-3,
    tau_upper: float = np.inf,
    goal_dot=None,
    rtol: float = 1e-3,
) -> TrajectoryReport:
    """Run checks (a)-(d) on one rollout (the arrays a DMP rollout exposes).

    Parameters
    ----------
    t, s, tau : array_like, shape (n,)
        Time [s], phase [-], temporal scaling [s].
    x, v, goal : array_like, shape (n, d)
        Position [m], tau-scaled velocity [m], goal [m].
    K, D : float
        Gains [-].
    s_eps, tau_upper, goal_dot, rtol
        See :func:`check_contraction`, :func:`check_tau`, :func:`check_lyapunov_decay`.

    Returns
    -------
    TrajectoryReport
    """
    ph = check_phase(t, s)
    tc = check_tau(tau, tau_upper=tau_upper)
    cc = check_contraction(t, s, tau, K, D, s_eps=s_eps)
    dc = check_lyapunov_decay(t, s, tau, x, v, goal, K, D, s_eps=s_eps, goal_dot=goal_dot, rtol=rtol)
    parts = [
        f"{name}: {r.reason}"
        for name, r in (("phase", ph), ("tau", tc), ("contraction", cc), ("decay", dc))
        if not r.holds
    ]
    return TrajectoryReport(holds=not parts, phase=ph, tau=tc, contraction=cc, decay=dc, reason="; ".join(parts))


def phase_jacobian(
    s, tau, alpha: float, kind: str = "exponential", delta: float = 0.01, alpha_prime: float | None = None
):
    r"""``d(sdot)/ds`` of the canonical system [1/s] (negative = contracting in s).

    Parameters
    ----------
    s : float or array_like
        Phase [-].
    tau : float or array_like
        Temporal scaling [s].
    alpha : float
        Decay constant [-].
    kind : {"exponential", "polynomial"}
        (2): ``tau sdot = -alpha s`` -> ``-alpha/tau``.  (15): ``tau sdot = -1/(alpha s)`` for
        ``s > delta`` -> ``+1/(alpha tau s^2)`` (**positive**: the polynomial branch is not
        contracting in s; neighbouring phases diverge, and they reach delta at different times),
        ``-alpha'/tau`` below delta (``alpha' = 1/(delta^2 alpha)`` by default).
    delta : float
        Switching phase of (15).
    alpha_prime : float, optional

    Returns
    -------
    float or ndarray
    """
    s = np.asarray(s, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if kind == "exponential":
        return -alpha / tau + 0.0 * s
    if kind == "polynomial":
        ap = 1.0 / (delta**2 * alpha) if alpha_prime is None else alpha_prime
        return np.where(s > delta, 1.0 / (alpha * tau * np.maximum(s, 1e-300) ** 2), -ap / tau)
    raise ValueError("kind must be 'exponential' or 'polynomial'")


# --------------------------------------------------------------------------------------------
# A simple reference integrator of (19)/(21) (used by the tests and goal_speed_limit)
# --------------------------------------------------------------------------------------------
@dataclass
class Rollout:
    """Arrays of a simulated linear DMP (same fields a real DMP rollout exposes, plus goal_dot).

    Attributes
    ----------
    t, s, tau : ndarray, shape (n,)
        Time [s], phase [-], temporal scaling [s].
    x, v, goal, goal_dot : ndarray, shape (n, d)
        Position [m], tau-scaled velocity [m], goal [m], goal velocity [m/s].
    """

    t: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    v: np.ndarray
    goal: np.ndarray
    goal_dot: np.ndarray


def _fn_of_t(obj, d: int | None = None) -> Callable[[float], np.ndarray]:
    if callable(obj):
        return obj
    val = np.asarray(obj, dtype=float)
    return lambda _t: val


def rollout_linear_dmp(
    T: float,
    dt: float,
    K: float,
    D: float,
    x0,
    goal,
    tau: float | Callable = 1.0,
    alpha: float = 4.0,
    reading: Reading = "none",
    goal_dot: Callable | None = None,
    forcing: Callable | None = None,
    v0=None,
    s0: float = 1.0,
    substeps: int | None = None,
) -> Rollout:
    r"""Integrate (19)/(21) with an exponential phase ``tau sdot = -alpha s`` (RK4, fixed step).

    ``tau xdot = v``, ``tau vdot = K(g - x) - D(v - fb) - K(g - x0) s + K f(s)`` with
    ``fb = 0`` (``"none"``, eq (7)), ``fb = tau gdot`` (``"consistent"``), ``fb = gdot``
    (``"printed"`` (21)).

    Parameters
    ----------
    T, dt : float
        Duration and output sample period [s].
    K, D : float
        Gains [-].
    x0 : array_like, shape (d,)
        Start position [m] (also the ``x0`` of the ``-K(g - x0)s`` term).
    goal : array_like, shape (d,), or callable ``t -> (d,)``
        Goal [m].
    tau : float or callable ``t -> float``
        Temporal scaling [s] (a negative value is integrated as given, to build violating cases).
    alpha : float
        Phase decay constant [-].
    reading : {"none", "consistent", "printed"}
    goal_dot : callable ``t -> (d,)``, optional
        Goal velocity [m/s]; default: central difference of ``goal`` (zero for a constant goal).
    forcing : callable ``s -> (d,)``, optional
        f(s) [m]; default 0.
    v0 : array_like, shape (d,), optional
        Initial tau-scaled velocity [m]; default 0.
    s0 : float
        Initial phase.
    substeps : int, optional
        RK4 steps per output sample; default: enough for ``h (|D| + sqrt|K| + alpha)/|tau(0)| <= 0.25``.

    Returns
    -------
    Rollout
    """
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {READINGS}")
    x0 = np.atleast_1d(np.asarray(x0, dtype=float))
    d = x0.size
    g_fn = _fn_of_t(goal)
    tau_fn = _fn_of_t(tau)
    if goal_dot is None:
        if callable(goal):
            h = 1e-6
            gd_fn = lambda tt: (np.asarray(g_fn(tt + h)) - np.asarray(g_fn(tt - h))) / (2 * h)
        else:
            gd_fn = lambda tt: np.zeros(d)
    else:
        gd_fn = goal_dot
    f_fn = forcing if forcing is not None else (lambda ss: np.zeros(d))

    def rhs(tt, y):
        ss, xx, vv = y[0], y[1 : 1 + d], y[1 + d :]
        ta = float(tau_fn(tt))
        g = np.asarray(g_fn(tt), dtype=float)
        if reading == "consistent":
            fb = ta * np.asarray(gd_fn(tt), dtype=float)
        elif reading == "printed":
            fb = np.asarray(gd_fn(tt), dtype=float)
        else:
            fb = 0.0
        sd = -alpha * ss / ta
        xd = vv / ta
        vd = (K * (g - xx) - D * (vv - fb) - K * (g - x0) * ss + K * np.asarray(f_fn(ss))) / ta
        return np.concatenate([[sd], xd, vd])

    n = int(round(T / dt)) + 1
    t = np.arange(n) * dt
    if substeps is None:
        rate = (abs(D) + np.sqrt(abs(K)) + abs(alpha)) / max(abs(float(tau_fn(0.0))), 1e-9)
        substeps = max(1, int(np.ceil(dt * rate / 0.25)))
    y = np.concatenate([[s0], x0, np.zeros(d) if v0 is None else np.asarray(v0, float)])
    Y = np.empty((n, 1 + 2 * d))
    Y[0] = y
    h = dt / substeps
    for k in range(n - 1):
        tt = t[k]
        for _ in range(substeps):
            k1 = rhs(tt, y)
            k2 = rhs(tt + h / 2, y + h / 2 * k1)
            k3 = rhs(tt + h / 2, y + h / 2 * k2)
            k4 = rhs(tt + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            tt += h
        Y[k + 1] = y
    taus = np.array([float(tau_fn(tt)) for tt in t])
    goals = np.array([np.broadcast_to(np.asarray(g_fn(tt), float), (d,)) for tt in t])
    gds = np.array([np.broadcast_to(np.asarray(gd_fn(tt), float), (d,)) for tt in t])
    return Rollout(t=t, s=Y[:, 0], tau=taus, x=Y[:, 1 : 1 + d], v=Y[:, 1 + d :], goal=goals, goal_dot=gds)


# --------------------------------------------------------------------------------------------
# 3. Moving goal, eq (21)
# --------------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------------
# 4. Contraction measured on the real step (pairs of executions from perturbed states)
# --------------------------------------------------------------------------------------------
def perturb_execution(ex, dx=None, dv=None, ds: float = 0.0):
    r"""A copy of a running :class:`~wbc_dmp.dmp.Execution` with its state displaced.

    The one place that writes an execution's state from outside: the copy (``copy.deepcopy``,
    which rebinds the internal views; the learned :class:`~wbc_dmp.dmp.Dmp` is shared, not
    copied) gets ``x += dx`` (the row ``e = x - goal`` of its state moves with it), ``v += dv``
    and ``s += ds``.  A phase displacement also invalidates the cached forcing input of the next
    step (it was evaluated at the old phase).  tau is *not* touched: what the temporal law does
    with the displaced phase is what is being measured.

    Parameters
    ----------
    ex : Execution
        Left unchanged.
    dx : array_like, shape (d,), optional
        Position displacement [m].
    dv : array_like, shape (d,), optional
        Displacement of the tau-scaled velocity ``v = tau xdot`` [m].
    ds : float
        Phase displacement [-]; the displaced phase must stay in (0, 1].

    Returns
    -------
    Execution
        The displaced copy.
    """
    import copy

    d = ex.d

    def vec(name, a):
        a = np.asarray(a, dtype=float)
        if a.shape != (d,) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be a finite array of shape ({d},), got {a!r}")
        return a

    ds = float(ds)
    if not np.isfinite(ds) or not 0.0 < ex.s + ds <= 1.0:
        raise ValueError(f"ds must keep the phase in (0, 1]: s = {ex.s!r}, ds = {ds!r}")
    c = copy.deepcopy(ex, memo={id(ex.dmp): ex.dmp, id(ex.phase): ex.phase})
    pos = c.position
    if dx is not None:
        dx = vec("dx", dx)
        pos.x += dx
        pos._zf[0] += dx  # row 0 of the state: e = x - goal
    if dv is not None:
        pos._zf[1] += vec("dv", dv)  # row 1: v (``c.v`` is a view of it)
    if ds:
        c.s += ds  # the clock's phase; the forcing inputs cached for the next step are dropped
    return c


def pair_state(x, v, goal, tau, goal_velocity=None) -> np.ndarray:
    r"""The state compared between executions, ``z = [x - goal, v - tau xdot_g]``.

    This is the state in which the consistent (21) reduces to (20) (``w = v - tau xdot_g``; for a
    goal at rest ``z = [e, v]`` of (19)).  Two executions running with different tau but the same
    goal then converge to the same z, whereas their ``v = tau xdot`` differ by ``(tau_a - tau_b)
    xdot_g`` forever.

    Parameters
    ----------
    x, v, goal : array_like, shape (d,)
        Position [m], tau-scaled velocity [m], goal in use [m].
    tau : float
        Temporal scaling [s].
    goal_velocity : array_like, shape (d,), optional
        Goal velocity fed to the step [m/s]; None = goal at rest.

    Returns
    -------
    ndarray, shape (2, d)
    """
    x = np.asarray(x, dtype=float)
    w = np.array(v, dtype=float)
    if goal_velocity is not None:
        w = w - tau * np.asarray(goal_velocity, dtype=float)
    return np.stack([x - np.asarray(goal, dtype=float), w])


@dataclass
class EnsembleRun:
    r"""Recorded steps of an ensemble of executions driven by the same inputs (:func:`run_ensemble`).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time after each recorded step [s] (row 0 = the state before the first step).
    s, tau : ndarray, shape (m, n)
        Phase [-] and temporal scaling [s] of each of the m members.
    z : ndarray, shape (m, n, 2, d)
        :func:`pair_state` of each member [m].
    deadline : ndarray, shape (n,)
        T_hat fed at each step [s].
    goal : ndarray, shape (n, d)
        Goal member 0 used in the step ending at each sample (the estimate (22) when a goal
        velocity is fed) [m].
    goal_velocity : ndarray, shape (n, d)
        Goal velocity fed in that step (zeros when none) [m/s].
    final_time : list of (float or None), length m
        Each member's convergence time [s] (``Execution.final_time``).
    deadline_missed : list of bool, length m
    """

    t: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    z: np.ndarray
    deadline: np.ndarray
    goal: np.ndarray
    goal_velocity: np.ndarray
    final_time: list
    deadline_missed: list


def _value_at(spec, t):
    if spec is None:
        return None
    return spec(t) if callable(spec) else spec


def run_ensemble(members, dt: float, t_end: float, deadline, goal=None, goal_velocity=None) -> EnsembleRun:
    r"""Step every member with the same deadline and goal inputs until ``t_end``; record their states.

    ``members`` are objects with the interface of :class:`~wbc_dmp.dmp.Execution`: a method
    ``step(dt, deadline, goal, goal_velocity)`` and readable ``t, s, tau, x, v, goal`` (the real
    step, or a test double such as :class:`LinearStep`).  They must all be at the same time ``t``.

    Parameters
    ----------
    members : sequence of Execution-like, length m >= 2
    dt : float
        Control period [s], > 0.
    t_end : float
        Time to run to [s] (absolute, as ``Execution.t``).
    deadline : float or callable ``t -> T_hat``
        Desired execution time [s], evaluated at the start of each step.
    goal, goal_velocity : array_like (d,) or callable ``t -> (d,)``, optional
        Measured goal [m] and goal velocity [m/s] fed at each step (None: not fed).

    Returns
    -------
    EnsembleRun
    """
    members = list(members)
    if len(members) < 2:
        raise ValueError(f"members must hold at least 2 executions, got {len(members)}")
    if not (dt > 0.0 and np.isfinite(dt)):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    t0 = float(members[0].t)
    if any(abs(float(m.t) - t0) > 1e-9 for m in members):
        raise ValueError(f"members must be at the same time, got t = {[float(m.t) for m in members]}")
    n = int(round((t_end - t0) / dt)) + 1
    if n < 2:
        raise ValueError(f"t_end must be at least one step after t = {t0:g} s, got {t_end!r}")
    m_, d = len(members), np.asarray(members[0].x).shape[0]
    t = np.empty(n)
    s = np.empty((m_, n))
    tau = np.empty((m_, n))
    z = np.empty((m_, n, 2, d))
    dl = np.empty(n)
    goal_used = np.empty((n, d))
    gvel_fed = np.zeros((n, d))
    gv = _value_at(goal_velocity, t0)

    def record(k, gvel):
        t[k] = members[0].t
        for i, mb in enumerate(members):
            s[i, k], tau[i, k] = mb.s, mb.tau
            z[i, k] = pair_state(mb.x, mb.v, mb.goal, mb.tau, gvel)
        goal_used[k] = members[0].goal
        if gvel is not None:
            gvel_fed[k] = gvel

    record(0, gv)
    dl[0] = float(_value_at(deadline, t0))
    for k in range(1, n):
        tk = t0 + (k - 1) * dt
        T_hat = float(_value_at(deadline, tk))
        g, gv = _value_at(goal, tk), _value_at(goal_velocity, tk)
        for mb in members:
            mb.step(dt, T_hat, g, gv)
        dl[k] = T_hat
        record(k, gv)
    return EnsembleRun(
        t,
        s,
        tau,
        z,
        dl,
        goal_used,
        gvel_fed,
        [getattr(mb, "final_time", None) for mb in members],
        [bool(getattr(mb, "deadline_missed", False)) for mb in members],
    )


def _p_norm(dz: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``sqrt(sum_axes dz^T P dz)`` for dz of shape (..., 2, d) [m]."""
    e, w = dz[..., 0, :], dz[..., 1, :]
    return np.sqrt(np.maximum((P[0, 0] * e * e + 2 * P[0, 1] * e * w + P[1, 1] * w * w).sum(axis=-1), 0.0))


def _log_slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of ``ln y`` against t [1/s] (y > 0)."""
    A = np.stack([t - t[0], np.ones_like(t)], axis=1)
    return float(np.linalg.lstsq(A, np.log(y), rcond=None)[0][0])


def _expm_A0(K: float, D: float, theta: np.ndarray) -> np.ndarray:
    """``exp(theta [[0, 1], [-K, -D]])`` for each phase time in theta, shape (n, 2, 2).

    scipy's Pade ``expm`` (batched), independent of the step's own closed form.
    """
    import scipy.linalg as sla

    A0 = np.array([[0.0, 1.0], [-float(K), -float(D)]])
    return sla.expm(np.multiply.outer(np.asarray(theta, dtype=float), A0))


def _predict_linear(
    K: float, D: float, z0: np.ndarray, dtheta: np.ndarray, tau: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray
) -> np.ndarray:
    r"""One member's ``z = [e, w]`` predicted by the linear model (20)/(21) from ``z0``, driven by the
    recorded inputs exactly as the step sees them.

    Per step (phase time ``dtheta_k``, tau and goal velocity ``c`` held): the goal moves to its new
    value at the start of the step (``e -= dg``, ``w -= d(tau c)``), then ``d e/dtheta = w + tau c``,
    ``d w/dtheta = -K e - D w`` (the consistent (21) with s = 0, f = 0) is integrated exactly:
    ``z <- exp(A0 h) z + A0^-1 (exp(A0 h) - I) [tau c, 0]``.  For a goal at rest this is
    ``exp(A0 theta) z0``.

    Parameters
    ----------
    K, D : float
    z0 : ndarray, shape (2, d)
    dtheta : ndarray, shape (n - 1,)
        Phase-time increments [-].
    tau : ndarray, shape (n,)
        tau after each step [s].
    goal, goal_velocity : ndarray, shape (n, d)
        Goal used and goal velocity fed in the step ending at each sample [m], [m/s].

    Returns
    -------
    ndarray, shape (n, 2, d)
    """
    A0 = np.array([[0.0, 1.0], [-float(K), -float(D)]])
    Phis = _expm_A0(K, D, dtheta)
    A0inv = np.linalg.inv(A0) if K != 0 else None
    out = np.empty((dtheta.size + 1,) + z0.shape)
    z = np.array(z0, dtype=float)
    out[0] = z
    for k in range(dtheta.size):
        u = tau[k + 1] * goal_velocity[k + 1]
        z[0] -= goal[k + 1] - goal[k]
        z[1] -= u - tau[k] * goal_velocity[k]
        Phi = Phis[k]
        z = Phi @ z
        if A0inv is not None and np.any(u):
            z += np.outer((A0inv @ (Phi - np.eye(2)))[:, 0], u)
        out[k + 1] = z
    return out


@dataclass
class RateComparison:
    r"""A measured decay rate beside the rate an analysis predicts for it.

    Attributes
    ----------
    contracting : bool
        The measured distance contracts (see the subclass for the exact criterion).
    agrees : bool
        Measured and predicted rates within the relative tolerance asked for.
    holds : bool
    measured_rate, predicted_rate : float
        ``-d ln(distance)/dt`` [1/s], least squares over the window (negative: expanding).
    t_start, t_stop : float
        Window [s].
    """

    contracting: bool
    agrees: bool
    holds: bool
    measured_rate: float
    predicted_rate: float
    t_start: float
    t_stop: float


def _no_rate(cls, n: int, reason: str, t_start: float = np.nan, t_stop: float = np.nan):
    """A ``cls`` (a RateComparison) for a run on which no rate could be measured."""
    nan_n = np.full(n, np.nan)
    return cls(False, False, False, np.nan, np.nan, t_start, t_stop, dist=nan_n, dist_pred=nan_n.copy(), reason=reason)


@dataclass
class MeasuredContraction(RateComparison):
    r"""Result of :func:`measure_contraction`: the decay of the distance between executions.

    Attributes
    ----------
    contracting : bool
        The measured distance decays at least at the rate the section III-C certificate
        guarantees (``measured_rate >= certificate_rate > 0``).
    agrees : bool
        The measured rate is within ``rtol`` of the rate the linear model (20) predicts from the
        same starting states (the step does what the analysis says it does).
    holds : bool
        ``contracting and agrees``.
    measured_rate : float
        ``-d ln(dist)/dt`` of the measured distance, least-squares over the window [1/s]; for an
        ensemble, the smallest over the members compared with member 0.
    predicted_rate : float
        The same estimator applied to the distance the linear model (20) predicts: each member's
        z at the window start propagated with ``exp(A0 theta_i(t))``, ``theta_i = int dt/tau_i``
        with its own recorded tau [1/s].
    certificate_rate : float
        ``1 / (2 lambda_max(P) tau)`` at the largest tau in the window [1/s]: the rate of
        ``sqrt(V)`` implied by ``P A + A^T P = -I/tau`` (``dV/dt <= -V/(tau lambda_max(P))``).
    t_start, t_stop : float
        Window [s]: from the first sample at or after ``t_from`` where the forcing inputs of the
        members cancel (they share the same phase, or every member has ``s <= s_eps``, the fixed
        point of (20)) until the predicted distance has fallen by the factor ``decay`` (or the
        run ends).
    n_samples : int
    dist : ndarray, shape (n,)
        Measured distance of the slowest member to member 0 over the whole run [m].
    dist_pred : ndarray, shape (n,)
        Predicted distance over the window (nan outside) [m].
    reason : str
    """

    certificate_rate: float = np.nan
    n_samples: int = 0
    dist: np.ndarray | None = None
    dist_pred: np.ndarray | None = None
    reason: str = ""


def measure_contraction(
    run: EnsembleRun,
    K: float,
    D: float,
    P=None,
    s_eps: float = 1e-3,
    t_from: float = -np.inf,
    decay: float = 1e-6,
    rtol: float = 0.05,
    floor: float = 1e-13,
) -> MeasuredContraction:
    r"""Contraction of (19)/(21) measured on real executions, against (20) and its certificate.

    For each member i > 0 the distance ``|z_0 - z_i|_P`` (metric P) is compared with the distance
    (20) predicts: ``z_j(t) = exp(A0 theta_j(t)) z_j(t0)`` in each member's own coordinates
    (:func:`pair_state`), ``A0 = [[0, 1], [-K, -D]]``, ``theta_j`` the phase time of member j from
    its recorded tau (trapezoid).  Members are compared in the common coordinates
    ``[e, tau_ref (xdot - xdot_g)]`` (tau_ref: member 0's tau at the window start), which are
    ``[e, v - tau xdot_g]`` when their tau are equal: with different tau, the w of two members
    tracking a moving goal differ by a tau-proportional offset (the goal is held over each step),
    which is not a failure to contract.  Both curves get the same estimator (least-squares slope of the log over the
    window), so the polynomial factor of the critically damped mode biases neither.  With the gains
    the step really uses and a goal at rest or at constant speed (consistent reading), the real
    step is an exact discretisation of (20) once ``s ~ 0``, and the two rates agree; a step that
    integrates something else, or inputs that do not cancel between the members (the printed (21)
    when their tau differ), show up as a disagreement, or as a rate below the certificate's.

    Parameters
    ----------
    run : EnsembleRun
    K, D : float
        Gains of (20) [-] (those the analysis assumes; the step's own are not read).
    P : array_like, shape (2, 2), optional
        Metric; default :func:`paper_P` (must be positive definite).
    s_eps : float
        Phase below which (20) applies to members with different phases [-].
    t_from : float
        Earliest window start [s].
    decay : float
        Window end: the predicted distance has fallen by this factor (default 1e-6, far above
        round-off for millimetre displacements).
    rtol : float
        Allowed relative difference of measured and predicted rates.
    floor : float
        Distances below this [m] are treated as zero (round-off).

    Returns
    -------
    MeasuredContraction
        Never raises on a diverging or non-decaying run: ``contracting`` / ``agrees`` are False
        with a ``reason``.
    """
    if not (0.0 < decay < 1.0):
        raise ValueError(f"decay must be in (0, 1), got {decay!r}")
    if not rtol > 0.0:
        raise ValueError(f"rtol must be > 0, got {rtol!r}")
    Pm = paper_P(K, D) if P is None else np.asarray(P, dtype=float)
    P_pd, P_eigs = _is_pos_def(Pm)
    n = run.t.size
    nan_n = np.full(n, np.nan)
    if not P_pd:
        return _no_rate(
            MeasuredContraction, n, f"metric P is not positive definite (eigenvalues {P_eigs}; K = {K:g}, D = {D:g})"
        )
    # (20) governs the difference once the forcing inputs cancel: same phase, or phase converged
    same_phase = np.ptp(run.s, axis=0) <= 1e-12
    ok = (np.all(run.s <= s_eps, axis=0) | same_phase) & (run.t >= t_from - 1e-12)
    if not ok.any():
        return _no_rate(
            MeasuredContraction,
            n,
            f"the members never share their phase nor all reach s <= {s_eps:g} after t = {t_from:g} s",
        )
    k0 = int(np.argmax(ok))
    tt = run.t[k0:]
    inv_tau = 1.0 / run.tau[:, k0:]
    theta = np.concatenate(
        [np.zeros((inv_tau.shape[0], 1)), np.cumsum(0.5 * (inv_tau[:, 1:] + inv_tau[:, :-1]) * np.diff(tt), axis=1)],
        axis=1,
    )
    zpred = np.stack(
        [
            _predict_linear(
                K, D, run.z[j, k0], np.diff(theta[j]), run.tau[j, k0:], run.goal[k0:], run.goal_velocity[k0:]
            )
            for j in range(run.z.shape[0])
        ]
    )  # (m, n - k0, 2, d), own coordinates
    # common coordinates [e, tau_ref (xdot - xdot_g)]: w_j = tau_j (xdot - xdot_g) rescaled to one
    # tau, so members running with different tau are compared in the same units (equal tau: [e, w])
    tau_ref = float(run.tau[0, k0])
    zc = run.z.copy()
    zc[:, :, 1, :] *= (tau_ref / run.tau)[:, :, None]
    zpred[:, :, 1, :] *= (tau_ref / run.tau[:, k0:])[:, :, None]
    best = None
    for i in range(1, run.z.shape[0]):
        dist = _p_norm(zc[0] - zc[i], Pm)
        dp = _p_norm(zpred[0] - zpred[i], Pm)
        d0 = dp[0]
        if not d0 > floor:
            continue
        # the window ends when the predicted distance has fallen by `decay`, or reaches ten times
        # the floor it settles at (a goal held over each step leaves members of different tau a
        # small constant offset)
        below = np.nonzero(dp < max(decay * d0, 10.0 * float(dp[-1])))[0]
        k1 = int(below[0]) if below.size else dp.size - 1
        dm = dist[k0 : k0 + k1 + 1]
        use = np.arange(k1 + 1)
        if np.all(np.isfinite(dm)):
            use = use[dm > floor]  # a measured distance at round-off carries no rate
        if use.size < 5:
            cand = (np.nan, np.nan, i, dist, dp, k1, use.size)
        else:
            meas = -_log_slope(tt[use], dm[use]) if np.all(np.isfinite(dm[use])) else -np.inf
            pred = -_log_slope(tt[use], dp[use])
            cand = (meas, pred, i, dist, dp, k1, use.size)
        if best is None or not (cand[0] >= best[0]):
            best = cand
    if best is None:
        return _no_rate(
            MeasuredContraction, n, "no displacement between the members at the window start", float(run.t[k0])
        )
    meas, pred, i, dist, dp, k1, n_use = best
    tau_max = float(np.max(run.tau[:, k0 : k0 + k1 + 1]))
    cert = 1.0 / (2.0 * float(P_eigs.max()) * tau_max) if tau_max > 0 else -np.inf
    dpred = nan_n.copy()
    dpred[k0 : k0 + k1 + 1] = dp[: k1 + 1]
    reasons = []
    if not np.isfinite(meas) or not np.isfinite(pred):
        reasons.append(
            f"fewer than 5 usable samples in the window ({n_use})"
            if n_use < 5
            else "the measured distance is not finite (diverged)"
        )
        contracting = agrees = False
    else:
        contracting = bool(meas >= cert and cert > 0)
        agrees = bool(abs(meas - pred) <= rtol * abs(pred))
        if not contracting:
            reasons.append(
                f"measured rate {meas:.4g} 1/s below the certificate's {cert:.4g} 1/s "
                f"(member {i}: the distance does not contract as III-C claims)"
            )
        if not agrees:
            reasons.append(
                f"measured rate {meas:.4g} 1/s vs predicted {pred:.4g} 1/s by (20) "
                f"(relative difference {abs(meas - pred) / abs(pred):.3g} > {rtol:g})"
            )
    return MeasuredContraction(
        contracting=contracting,
        agrees=agrees,
        holds=contracting and agrees,
        measured_rate=float(meas),
        predicted_rate=float(pred),
        certificate_rate=float(cert),
        t_start=float(run.t[k0]),
        t_stop=float(run.t[k0 + k1]),
        n_samples=int(n_use),
        dist=dist,
        dist_pred=dpred,
        reason="; ".join(reasons),
    )


@dataclass
class MeasuredPhaseContraction(RateComparison):
    r"""Result of :func:`measure_phase_contraction`: the phase distance ``|s_0 - s_i|`` above delta.

    Attributes
    ----------
    contracting : bool
        ``measured_rate > 0``: the phase distance shrinks.
    agrees : bool
        Measured and predicted rates within ``rtol`` (relative to ``|predicted_rate|``).
    holds : bool
        ``agrees`` (the phase does what its tau model says; contracting or not).
    measured_rate, predicted_rate : float
        ``-d ln|s_0 - s_i| / dt``, least squares over the window [1/s] (negative: expanding);
        the slowest member for an ensemble.
    t_start, t_stop : float
        Window [s]: from ``t_from`` while every member has ``s > delta``.
    dist, dist_pred : ndarray, shape (n,)
        Measured and predicted ``|s_0 - s_i|`` (nan outside the window) [-].
    reason : str
    """

    dist: np.ndarray | None = None
    dist_pred: np.ndarray | None = None
    reason: str = ""


TAU_MODELS: tuple[str, ...] = ("held", "feedback")


def phase_model(s0: float, t0: float, t, alpha: float, tau_model: str, tau0: float = np.nan, deadline: float = np.nan):
    r"""The polynomial phase (15) above delta from ``s(t0) = s0`` under one tau model (closed form).

    * ``"held"`` (tau held between deadline changes, as (16) is stated): ``tau ds/dt = -1/(alpha s)``
      with ``tau = tau0`` gives ``s^2 = s0^2 - 2 (t - t0) / (alpha tau0)``; two phases keep
      ``s_a^2 - s_b^2`` constant, so ``|s_a - s_b|`` *grows* as they fall (d sdot/ds > 0).
    * ``"feedback"`` ((16) recomputed from the current phase at every step,
      ``tau = 2 (T_hat - t) / (alpha s^2)``): ``ds/dt = -s / (2 (T_hat - t))``, so
      ``s = s0 sqrt((T_hat - t) / (T_hat - t0))`` and two phases keep their *ratio*:
      ``|s_a - s_b|`` shrinks at the rate ``1 / (2 (T_hat - t))``.

    Parameters
    ----------
    s0 : float
        Phase at t0 (> delta) [-].
    t0 : float
        [s].
    t : array_like, shape (n,)
        Times [s], ``t0 <= t`` (and ``t < T_hat`` for "feedback").
    alpha : float
        Decay constant of (15) [-].
    tau_model : {"held", "feedback"}
    tau0 : float
        tau held [s] ("held" only).
    deadline : float
        T_hat [s] ("feedback" only).

    Returns
    -------
    ndarray, shape (n,)
        s(t); nan where the closed form has left the polynomial branch.
    """
    t = np.asarray(t, dtype=float)
    if tau_model == "held":
        s2 = s0 * s0 - 2.0 * (t - t0) / (alpha * tau0)
        return np.sqrt(np.where(s2 > 0.0, s2, np.nan))
    if tau_model == "feedback":
        r = (deadline - t) / (deadline - t0)
        return s0 * np.sqrt(np.where(r > 0.0, r, np.nan))
    raise ValueError(f"tau_model must be one of {TAU_MODELS}, got {tau_model!r}")


def measure_phase_contraction(
    run: EnsembleRun,
    alpha: float,
    delta: float,
    tau_model: str,
    t_from: float,
    rtol: float = 0.05,
    floor: float = 1e-14,
) -> MeasuredPhaseContraction:
    r"""Contraction of the polynomial phase (15) above delta, measured between executions.

    The predicted phase distance comes from :func:`phase_model` for the named tau model, started
    from each member's recorded phase (and, for ``"held"``, its recorded tau) at the window start;
    the deadline must be constant over the window.

    Parameters
    ----------
    run : EnsembleRun
    alpha, delta : float
        Of (15) [-].
    tau_model : {"held", "feedback"}
        The model the prediction assumes (not read from the executions).
    t_from : float
        Window start [s] (e.g. the time the phase was displaced).
    rtol : float
    floor : float
        Phase distances below this are round-off.

    Returns
    -------
    MeasuredPhaseContraction
    """
    if tau_model not in TAU_MODELS:
        raise ValueError(f"tau_model must be one of {TAU_MODELS}, got {tau_model!r}")
    n = run.t.size
    nan_n = np.full(n, np.nan)
    k0 = int(np.searchsorted(run.t, t_from - 1e-12))
    above = np.all(run.s > delta, axis=0)
    if k0 >= n or not above[k0]:
        return _no_rate(MeasuredPhaseContraction, n, f"no member above delta = {delta:g} at t = {t_from:g} s")
    stop = np.nonzero(~above[k0:])[0]
    k1 = k0 + (int(stop[0]) - 1 if stop.size else n - 1 - k0)
    dl = run.deadline[k0 + 1 : k1 + 1]
    if dl.size and np.ptp(dl) > 0:
        return _no_rate(
            MeasuredPhaseContraction, n, "the deadline changes inside the window: no closed-form prediction"
        )
    T_hat = float(dl[0]) if dl.size else float(run.deadline[k0])
    tt = run.t[k0 : k1 + 1]
    pred = [
        phase_model(run.s[j, k0], tt[0], tt, alpha, tau_model, run.tau[j, k0], T_hat) for j in range(run.s.shape[0])
    ]
    best = None
    for i in range(1, run.s.shape[0]):
        dm = np.abs(run.s[0, k0 : k1 + 1] - run.s[i, k0 : k1 + 1])
        dp = np.abs(pred[0] - pred[i])
        use = np.nonzero((dm > floor) & np.isfinite(dp) & (dp > floor))[0]
        if use.size < 5:
            continue
        cand = (-_log_slope(tt[use], dm[use]), -_log_slope(tt[use], dp[use]), dm, dp)
        if best is None or cand[0] < best[0]:
            best = cand
    if best is None:
        return _no_rate(
            MeasuredPhaseContraction,
            n,
            "fewer than 5 samples with a phase distance in the window",
            float(tt[0]),
            float(tt[-1]),
        )
    meas, prd, dm, dp = best
    dist, dist_p = nan_n.copy(), nan_n.copy()
    dist[k0 : k1 + 1], dist_p[k0 : k1 + 1] = dm, dp
    agrees = bool(abs(meas - prd) <= rtol * abs(prd))
    reason = (
        "" if agrees else (f"measured phase rate {meas:.4g} 1/s vs {prd:.4g} 1/s predicted by the '{tau_model}' model")
    )
    return MeasuredPhaseContraction(
        bool(meas > 0),
        agrees,
        agrees,
        float(meas),
        float(prd),
        float(tt[0]),
        float(tt[-1]),
        dist=dist,
        dist_pred=dist_p,
        reason=reason,
    )


class LinearStep:
    r"""Test double of :meth:`Execution.step <wbc_dmp.dmp.Execution.step>`: the linear model (20) alone.

    ``tau xdot = v``, ``tau vdot = -K (x - g) - D v`` with the goal at rest and the phase already
    at its fixed point (``s = 0``, no forcing), tau constant.  It exposes the attributes
    :func:`run_ensemble` reads (``t, s, tau, x, v, goal, final_time, deadline_missed``), so the
    contraction measurement can be pointed at a step whose behaviour is known: the exact one, one
    with the damping sign flipped (``D < 0``), or a deliberately broken integrator.

    Parameters
    ----------
    K, D : float
        Gains the step integrates [-] (D may be negative: an unstable step).
    tau : float
        Temporal scaling [s], > 0.
    x0, goal : array_like, shape (d,)
        Start and goal [m].
    v0 : array_like, shape (d,), optional
        Start tau-scaled velocity [m].
    scheme : {"exact", "euler"}
        ``"exact"``: ``[e, v] <- exp(A0 dt/tau) [e, v]``, the discretisation the real step uses;
        ``"euler"``: explicit Euler of (20), ``[e, v] <- (I + A0 dt/tau) [e, v]``: a broken step
        (wrong rate for moderate ``dt/tau``, divergent once ``dt/tau`` exceeds ~``2 / sqrt(K)``).
    """

    def __init__(self, K: float, D: float, tau: float, x0, goal, v0=None, scheme: str = "exact"):
        if not tau > 0:
            raise ValueError(f"tau must be > 0, got {tau!r}")
        if scheme not in ("exact", "euler"):
            raise ValueError(f"scheme must be 'exact' or 'euler', got {scheme!r}")
        self.K, self.D, self.tau, self.scheme = float(K), float(D), float(tau), scheme
        self.x = np.array(x0, dtype=float)
        self.goal = np.array(goal, dtype=float)
        self.v = np.zeros_like(self.x) if v0 is None else np.array(v0, dtype=float)
        if self.goal.shape != self.x.shape or self.v.shape != self.x.shape:
            raise ValueError(
                f"x0, goal, v0 must have the same shape (d,), got {self.x.shape}, {self.goal.shape}, {self.v.shape}"
            )
        self.t, self.s = 0.0, 0.0
        self.final_time, self.deadline_missed = None, False
        self._dt: float | None = None
        self._M: np.ndarray | None = None

    def step(self, dt: float, deadline: float, goal=None, goal_velocity=None):
        """Advance by ``dt`` [s]; ``deadline`` and ``goal_velocity`` are ignored, ``goal`` must be at rest."""
        if goal is not None:
            self.goal[:] = goal
        if dt != self._dt:
            h = dt / self.tau
            A0 = np.array([[0.0, 1.0], [-self.K, -self.D]])
            self._M = _expm_A0(self.K, self.D, np.array([h]))[0] if self.scheme == "exact" else np.eye(2) + h * A0
            self._dt = dt
        z = self._M @ np.stack([self.x - self.goal, self.v])
        self.x, self.v = z[0] + self.goal, z[1]
        self.t += dt
