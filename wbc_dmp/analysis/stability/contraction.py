r"""Contraction measured on the real step: the decay of the distance between executions of an
ensemble, in the metric ``P``, against the linear model (20) and the section III-C certificate
(:func:`measure_contraction`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._common import RateComparison, _expm_A0, _is_pos_def, _log_slope, _no_rate
from .ensemble import EnsembleRun
from .lyapunov import paper_P


def _p_norm(dz: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``sqrt(sum_axes dz^T P dz)`` for dz of shape (..., 2, d) [m]."""
    e, w = dz[..., 0, :], dz[..., 1, :]
    return np.sqrt(np.maximum((P[0, 0] * e * e + 2 * P[0, 1] * e * w + P[1, 1] * w * w).sum(axis=-1), 0.0))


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
