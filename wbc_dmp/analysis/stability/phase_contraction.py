r"""Contraction of the polynomial phase (15) measured on an ensemble, against its closed form under
each tau model (``TAU_MODELS``: tau held, or tau fed back from the remaining time): :func:`phase_model`,
:func:`measure_phase_contraction`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._common import RateComparison, _log_slope, _no_rate
from .ensemble import EnsembleRun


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
