"""The estimator: target position, velocity and acceleration from the gated samples.

:class:`SharedKalman` (``estimator="kalman_ca"`` / ``"kalman_cv"`` of the front-end): a Kalman filter per
axis, constant acceleration (state (p, v, a), white jerk of spectral density q, m²/s⁵) or constant
velocity (state (p, v), white acceleration, m²/s³), measurement noise R = noise_std² (m²); all axes
share one covariance. :func:`lowpass_velocity` (``estimator="lowpass"``): the first-order filtered
finite difference of the printed pairing.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SharedKalman", "lowpass_velocity"]

_TWO_PI = 2.0 * math.pi


def lowpass_velocity(v: list, x: list, raw: list, dt: float, cutoff_hz: float) -> list:
    """One step of the low-pass velocity (m/s, d floats): ``v + a ((x - raw) / dt - v)`` with
    ``a = 1 - exp(-2 pi cutoff_hz dt)``, from the last accepted raw sample ``raw`` to ``x`` (m) over ``dt`` (s)."""
    a_v = 1.0 - math.exp(-_TWO_PI * cutoff_hz * dt)
    return [vi + a_v * ((xi - r) / dt - vi) for xi, r, vi in zip(x, raw, v, strict=True)]


class SharedKalman:
    """Kalman filter of d independent axes with one covariance: constant velocity (white
    acceleration) or constant acceleration (white jerk), both written as the 3-state (p, v, a)
    model (the velocity model keeps a = 0 and no noise on it). Scalar arithmetic on the six
    entries of the symmetric covariance: for three axes it costs a few µs where numpy's calls on
    3 x 3 arrays cost ~15 µs (this runs once per sensor sample, inside the tick).
    ``tests/test_frontend.py`` holds it equal to filterpy's ``KalmanFilter``."""

    def __init__(self, ca: bool, q: float, noise_std: float, speed_prior: float, accel_prior: float):
        self.ca = bool(ca)
        self.q = q
        self.R = noise_std**2
        self.P0 = [self.R, 0.0, 0.0, speed_prior**2, 0.0, accel_prior**2 if self.ca else 0.0]
        self._dt = math.nan
        self._p: list[float] = []  # the state per axis: position, velocity, acceleration (set by start)
        self._v: list[float] = []
        self._a: list[float] = []
        self.P6 = list(self.P0)  # p00 p01 p02 p11 p12 p22

    @property
    def P(self) -> np.ndarray:
        """The shared covariance, shape (3, 3) (the acceleration row is 0 for the velocity model)."""
        a, b, c, d, e, f = self.P6
        return np.array([[a, b, c], [b, d, e], [c, e, f]])

    def _q(self, h):
        if h != self._dt:
            q = self.q
            if self.ca:
                self._Q = (q * h**5 / 20, q * h**4 / 8, q * h**3 / 6, q * h**3 / 3, q * h * h / 2, q * h)
            else:
                self._Q = (q * h**3 / 3, q * h * h / 2, 0.0, q * h, 0.0, 0.0)
            self._dt = h
        return self._Q

    def start(self, x: list) -> None:
        d = len(x)
        self._p, self._v, self._a = list(x), [0.0] * d, [0.0] * d
        self.P6 = list(self.P0)

    def _step_cov(self, P6, h):
        """Predict over h and correct with one position sample: (P6 after, gain (k0, k1, k2))."""
        p00, p01, p02, p11, p12, p22 = P6
        h2 = 0.5 * h * h
        # A = F P (rows), then F P F^T
        a00, a01, a02 = p00 + h * p01 + h2 * p02, p01 + h * p11 + h2 * p12, p02 + h * p12 + h2 * p22
        a11, a12 = p11 + h * p12, p12 + h * p22  # (row 1, column 0 of F P is not needed)
        q00, q01, q02, q11, q12, q22 = self._q(h)
        n00 = a00 + h * a01 + h2 * a02 + q00
        n01 = a01 + h * a02 + q01
        n02 = a02 + q02
        n11 = a11 + h * a12 + q11
        n12 = a12 + q12
        n22 = p22 + q22
        s = n00 + self.R
        k0, k1, k2 = n00 / s, n01 / s, n02 / s
        return [n00 - k0 * n00, n01 - k0 * n01, n02 - k0 * n02, n11 - k1 * n01, n12 - k1 * n02, n22 - k2 * n02], (
            k0,
            k1,
            k2,
        )

    def update(self, dt: float, x: list):
        """Predict over dt, correct with sample x; return (p, v, a) as lists."""
        self.P6, (k0, k1, k2) = self._step_cov(self.P6, dt)
        h2 = 0.5 * dt * dt
        p, v, a = [], [], []
        for pi, vi, ai, xi in zip(self._p, self._v, self._a, x, strict=True):
            pp = pi + dt * vi + h2 * ai
            vp = vi + dt * ai
            y = xi - pp
            p.append(pp + k0 * y)
            v.append(vp + k1 * y)
            a.append(ai + k2 * y)
        self._p, self._v, self._a = p, v, a
        return p, v, a

    def steady_velocity_std(self, dt: float) -> float:
        """Std of the velocity error (m/s) that sensor noise alone leaves once the gain has
        converged: ``Σ = A Σ Aᵀ + k R kᵀ`` with ``A = (I - k H) F`` (a target moving exactly as
        the model says; process noise only shapes the gain)."""
        P6 = list(self.P0)
        for _ in range(100000):
            new, k = self._step_cov(P6, dt)
            done = all(abs(a - b) <= 1e-13 * max(abs(a), 1e-300) for a, b in zip(new, P6, strict=True))
            P6 = new
            if done:
                break
        F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        kv = np.array(k)
        A = (np.eye(3) - np.outer(kv, [1.0, 0.0, 0.0])) @ F
        S = np.zeros((3, 3))
        kk = self.R * np.outer(kv, kv)
        for _ in range(100000):
            S_new = A @ S @ A.T + kk
            if np.allclose(S_new, S, rtol=1e-13, atol=0.0):
                S = S_new
                break
            S = S_new
        return math.sqrt(S[1, 1])
