r"""Checks along one recorded trajectory: the phase (:func:`check_phase`), tau (:func:`check_tau`), all of
them together with the certificate's (:func:`check_trajectory`), and the phase system's Jacobian
(:func:`phase_jacobian`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._common import _as_1d
from .certificate import ContractionCheck, DecayCheck, check_contraction, check_lyapunov_decay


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
