"""Temporal laws: how tau follows the desired execution time T_hat while the DMP runs.

Each law advances tau over one control step and returns the phase-time increment
``dtheta = integral dt / tau`` of that step, computed exactly, so the phase and the
transformation system are integrated without error from the temporal law itself. The laws are
stated once, in the step (:func:`.core.clock_advance`, with :func:`.core.tau_eq16`,
:func:`.core.tau_rate_eq16` and :func:`.core.tau_exponential_exact`); this module names them and
holds the baseline's update:

* ``"adaptive"``: the adaptive law (10)-(14) for the exponential system: u of (11) with (12)'s
  spatial ratio and (14)'s tau_hat, clamped, then (10)'s first-order response stepped exactly
  (``tau_end = u + (tau - u) exp(-k_tau dt)``, ``dtheta = dt/u + ln(tau_end / tau) / (u k_tau)``).
* ``"polynomial"``: tau of (16), recomputed whenever the deadline changes (polynomial system).
* ``"forward_simulation"``: the baseline (9) that the paper replaces (:func:`baseline_update`).
* ``"exponential_exact"`` (beyond the paper): the exponential system's
  own exact deadline law. With ``ds/dt = -alpha s / tau`` and tau held, ``s(t') = s exp(-alpha (t' - t)/tau)``
  reaches the demonstration's end phase ``s_end = exp(-alpha)`` at ``T_hat`` exactly when
  ``tau = alpha (T_hat - t) / ln(s / s_end)``; like (16) it is recomputed when the deadline changes and held
  in between, ``dtau/dt = alpha T_hat' / ln(s / s_end)`` along a moving deadline, held once ``s <= s_end``.

Readings chosen where the printed equations do not hold together:

* (10) with ``k_tau = 1 s^-1`` lags tau by about a second. ``tau_response="first_order"`` is the
  literal law (default); ``"direct"`` sets tau = u every step (no lag), the reading some of the
  paper's exponential-system figures look like.
* (13)-(14): the desired phase ``s_hat`` is the phase the DMP would have now had the current
  T_hat been known from the start, ``exp(-alpha t / tau_hat)`` (``desired_phase="analytic"``,
  default); ``"integrated"`` integrates (13) with the current tau_hat instead.
* (11)-(12): the spatial ratio ``|x_bar| / |x_bar_d|`` is used only while the demonstration still
  has more than ``mu`` of its way to go (``|x_bar_d| > mu``); at the end of the demonstration
  ``|x_bar_d| -> 0`` and the printed ratio is unbounded. u is clamped to ``[tau_min, tau_max]``.
* (16): alpha in the denominator (``"consistent"``, default) or as printed (``"literal"``), see
  :class:`.phase.PolynomialPhase`. It is recomputed when the deadline changes and held in between
  (``tau_update="on_change"``, default), or at every step from the current phase
  (``"every_step"``: (16) as feedback on s, which corrects a phase error). Once ``s <= delta`` tau is
  held. A deadline already past
  (or closer than one control step) is treated as one control step away: the DMP finishes as fast
  as the discrete dynamics allow, and the execution is flagged ``deadline_missed``.
* (9): with ``tau' = lambda tau``, the printed ``+ k_p (T_pred - T)`` makes a late prediction slow
  the DMP down further (unstable); ``baseline_sign="corrected"`` (default) uses ``- k_p``.
"""

from __future__ import annotations

LAWS = {"adaptive", "polynomial", "forward_simulation", "constant", "exponential_exact"}


def baseline_update(
    lam: float, t_pred: float, t_pred_prev: float, deadline: float, kp: float, kd: float, sign: str
) -> float:
    """Scaling factor of eq. (9): ``lambda <- lambda -/+ k_p (T_pred - T_hat) - k_d dT_pred``."""
    p = kp * (t_pred - deadline)
    lam = lam - p if sign == "corrected" else lam + p
    return lam - kd * (t_pred - t_pred_prev)
