r"""The section III-C certificate checked along a recorded trajectory: contraction of (20) in the
metric ``P`` (:func:`check_contraction`) and the decay of ``V = [e, v]^T P [e, v]`` once the phase has
reached its fixed point (:func:`check_lyapunov_decay`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import control as ct

from ._common import _as_1d, _as_2d, _is_pos_def
from .lyapunov import paper_P, system_matrix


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
