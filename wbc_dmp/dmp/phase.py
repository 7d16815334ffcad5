"""Canonical (phase) systems: exponential (2) and polynomial (15)-(17).

Both systems are written in *phase time* ``theta``, with ``d theta = dt / tau``: then
``ds/dtheta`` does not depend on tau, and one step of any temporal law reduces to a phase-time
increment ``dtheta = integral dt / tau(t)``, which the laws in :mod:`.timing` compute exactly.
Each system exposes the three verbs of a dynamical system: :meth:`differential_equation`,
:meth:`analytical_solution` (constant tau) and :meth:`integrate_step` (exact in phase time).
"""

from __future__ import annotations

import math

import numpy as np

from ..validation import choice, positive
from . import compiled


class ExponentialPhase:
    """Exponential canonical system ``tau ds/dt = -alpha s`` (eq. 2).

    Parameters
    ----------
    alpha : float
        Decay constant, > 0 (dimensionless).
    delta : float
        Phase below which the adaptive law (11) stops using the phase ratio, > 0.

    Notes
    -----
    tau equals the execution time of the demonstration (section II), so the phase at the end of
    the demonstration is ``exp(-alpha)``.
    """

    name = "exponential"

    def __init__(self, alpha: float = 4.0, delta: float = 0.01):
        self.alpha = positive("alpha", alpha)
        self.delta = positive("delta", delta)
        if self.delta >= 1.0:
            raise ValueError(f"delta must be < 1, got {delta!r}")

    def tau_for_duration(self, duration: float) -> float:
        """The constant tau that executes the demonstration in ``duration`` seconds: tau = T."""
        return positive("duration", duration)

    def differential_equation(self, s, tau):
        """``ds/dt`` for phase ``s`` and temporal scaling ``tau`` (eq. 2)."""
        return -self.alpha * np.asarray(s) / tau

    def analytical_solution(self, t, tau: float, s0: float = 1.0):
        """``s(t) = s0 exp(-alpha t / tau)`` for constant tau; ``t`` array of times (s)."""
        return s0 * np.exp(-self.alpha * np.asarray(t, dtype=float) / tau)

    def integrate_step(self, s: float, dtheta: float) -> float:
        """Advance ``s`` by the phase-time increment ``dtheta`` (exact, :func:`.core.integrate_phase`)."""
        return compiled.core.integrate_phase(False, self.alpha, self.delta, 0.0, s, dtheta)

    def theta_to(self, s: float, s_end: float) -> float:
        """Phase time needed to go from ``s`` down to ``s_end`` (inf if unreachable)."""
        if s_end <= 0.0:
            return math.inf
        return max(math.log(s / s_end), 0.0) / self.alpha


class PolynomialPhase:
    """Polynomial canonical system (15) with the switch to (2) below ``delta``.

    ``tau ds/dt = -1/(alpha s)`` for ``s > delta``; ``tau ds/dt = -alpha' s`` otherwise, with
    ``alpha' = 1 / (delta^2 alpha)`` so that ds/dt is continuous at the switch (section III-B).

    Parameters
    ----------
    alpha : float
        > 0. With tau from (16) recomputed as the deadline moves, alpha only sets the scale of tau:
        the phase trajectory itself is ``s = sqrt((T - t) / T)``.
    delta : float
        Switching phase, 0 < delta < 1.
    alpha_prime : float, optional
        Decay of the exponential tail; default ``1 / (delta^2 alpha)``.
    tau_reading : {"consistent", "literal"}
        Which (16) to use (see :meth:`tau_for_deadline`).

    Notes
    -----
    (15) with constant tau integrates to ``s^2 = s_t^2 - 2 (t' - t) / (alpha tau)``, so the tau
    that brings s to 0 exactly at the deadline is ``tau = 2 (T - t) / (alpha s_t^2)`` (alpha in
    the denominator): the ``"consistent"`` reading, the default. The printed (16),
    ``tau = 2 alpha (T - t) / s_t^2``, recomputed continuously, integrates to the printed (17),
    ``s = ((T - t)/T)^(1/(2 alpha^2))``: with alpha = 4 the phase stays near 1 until the last
    instant and never reaches delta before the deadline (``"literal"``; kept for the studies).
    """

    name = "polynomial"

    def __init__(
        self,
        alpha: float = 4.0,
        delta: float = 0.01,
        alpha_prime: float | None = None,
        tau_reading: str = "consistent",
    ):
        self.alpha = positive("alpha", alpha)
        self.delta = positive("delta", delta)
        if self.delta >= 1.0:
            raise ValueError(f"delta must be < 1, got {delta!r}")
        self.alpha_prime = (
            1.0 / (self.delta**2 * self.alpha) if alpha_prime is None else positive("alpha_prime", alpha_prime)
        )
        self.tau_reading = choice("tau_reading", tau_reading, {"consistent", "literal"})

    def tau_for_deadline(self, s: float, remaining: float) -> float:
        """tau of eq. (16) for phase ``s`` and ``remaining`` = T_hat - t (s) (:func:`.core.tau_eq16`)."""
        return compiled.core.tau_eq16(self.tau_reading == "literal", self.alpha, s, remaining)

    def tau_for_duration(self, duration: float) -> float:
        """tau at t = 0 (s = 1) for an execution time ``duration`` (eq. 16)."""
        return self.tau_for_deadline(1.0, positive("duration", duration))

    def tau_rate(self, s: float, deadline_rate: float) -> float:
        """d tau / dt of (16) along the phase, for a deadline moving at ``deadline_rate`` (s/s).

        Consistent reading: ``2 T_hat' / (alpha s^2)`` (the -1 of ``d(T - t)/dt`` and the
        phase's own decay cancel). Printed reading, recomputed every step:
        ``2 alpha (T_hat' - 1) / s^2 + 2 / (alpha s^2)`` (:func:`.core.tau_rate_eq16`).
        """
        return compiled.core.tau_rate_eq16(self.tau_reading == "literal", self.alpha, s, deadline_rate)

    def differential_equation(self, s, tau):
        """``ds/dt`` of (15) for phase ``s`` (scalar or array) and ``tau``."""
        s = np.asarray(s, dtype=float)
        poly = -1.0 / (self.alpha * np.maximum(s, self.delta) * tau)
        return np.where(s > self.delta, poly, -self.alpha_prime * s / tau)

    def analytical_solution(self, t, tau: float, s0: float = 1.0):
        """Exact solution of (15) for constant tau, polynomial part then exponential tail."""
        theta = np.asarray(t, dtype=float) / tau
        th_sw = self.theta_to(s0, self.delta) if s0 > self.delta else 0.0
        s2 = np.maximum(s0 * s0 - 2.0 * theta / self.alpha, self.delta**2)
        tail = min(s0, self.delta) * np.exp(-self.alpha_prime * np.maximum(theta - th_sw, 0.0))
        return np.where(theta <= th_sw, np.sqrt(s2), tail)

    def paper_solution(self, t, deadline: float):
        """The printed eq. (17), ``((T - t)/T)^(1/(2 alpha^2))`` (the literal reading's phase)."""
        r = np.clip(1.0 - np.asarray(t, dtype=float) / deadline, 0.0, 1.0)
        return r ** (1.0 / (2.0 * self.alpha**2))

    def integrate_step(self, s: float, dtheta: float) -> float:
        """Advance ``s`` by the phase-time increment ``dtheta`` (exact, across the switch:
        :func:`.core.integrate_phase`)."""
        return compiled.core.integrate_phase(True, self.alpha, self.delta, self.alpha_prime, s, dtheta)

    def theta_to(self, s: float, s_end: float) -> float:
        """Phase time needed to go from ``s`` down to ``s_end``."""
        d = self.delta
        if s_end <= 0.0:
            return math.inf
        theta = 0.0
        if s > d:
            lo = max(s_end, d)
            theta += self.alpha * (s * s - lo * lo) / 2.0
            s = lo
        if s_end < s:
            theta += math.log(s / s_end) / self.alpha_prime
        return max(theta, 0.0)


def make_phase(system: str, alpha: float, delta: float, tau_reading: str = "consistent"):
    """Build the phase system named ``system`` ("exponential" or "polynomial")."""
    choice("system", system, {"exponential", "polynomial"})
    if system == "exponential":
        return ExponentialPhase(alpha, delta)
    return PolynomialPhase(alpha, delta, tau_reading=tau_reading)
