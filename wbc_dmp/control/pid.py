"""Cartesian PID tracking law on the tool position (3-D, world frame)."""

from __future__ import annotations

import math

import numpy as np

from .config import PidConfig

#: A reference farther than this from the measured state, ``|x_r - x|`` (m), ``|ẋ_r - ẋ|`` (m/s) and
#: ``|ẍ_r|`` (m/s²) per axis, is a fault, treated like a non-finite one (NaN out; the controller brakes).
#: No arm follows it, and beyond ~1e6 the QP spends its whole iteration budget (ms per tick).
REF_BOUND = (10.0, 100.0, 1000.0)

__all__ = ["CartesianPid"]


class CartesianPid:
    """Task-space PID producing the desired tool acceleration ``a*``.

    ``a* = ẍ_r + Kd (ẋ_r − ẋ) + Kp (x_r − x) + Ki I``, with
    ``I_k = clamp(I_{k−1} + dt_k (x_r − x)_k, ±integral_limit)`` (rectangle rule
    with the current error; the clamp is the anti-windup). ``Kp, Kd, Ki`` are
    diagonal, per world axis.

    Implementation: the state is one vector ``z = [e; ė; ẍ_r; S]`` with ``S = I / dt``
    (so the integral update is a single add, and ``Ki dt`` sits in the matrix) and the law
    is one product with the ``(3, 12)`` matrix ``[Kp Kd 1 Ki·dt]``; when ``dt`` changes,
    ``S`` is rescaled so that ``I`` is unchanged. With the reference and the measurement
    stacked (:meth:`update_stacked`), ``[e; ė; ẍ_r]`` is a single subtraction.

    Parameters
    ----------
    config : PidConfig
        Gains (1/s², 1/s, 1/s³) and the clamp (m·s).

    Attributes
    ----------
    measured : array, shape (9,)
        ``[x; ẋ; 0]``, the measured tool state read by :meth:`update_stacked` (write the
        first six entries in place; the last three stay zero).
    """

    def __init__(self, config: PidConfig | None = None) -> None:
        cfg = PidConfig() if config is None else config
        if not isinstance(cfg, PidConfig):
            raise ValueError(f"config must be a PidConfig, got {cfg!r}")
        self.config = cfg
        self._kp = np.array(cfg.kp)
        self._kd = np.array(cfg.kd)
        self._ki = np.array(cfg.ki)
        self._lim = np.array(cfg.integral_limit)
        self._z = np.zeros(12)
        self._e = self._z[0:3]
        self._ed = self._z[3:6]
        self._xdd = self._z[6:9]
        self._eex = self._z[0:9]
        self._S = self._z[9:12]
        self.measured = np.zeros(9)
        self._G = np.zeros((3, 12))
        self._lim_s = np.zeros(3)
        self._neg_lim_s = np.zeros(3)
        self._dt = math.nan
        self._set_dt(1.0)

    def _set_dt(self, dt: float) -> None:
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        if math.isfinite(self._dt):
            scale = self._dt / dt
            self._S *= scale
        self._G[:] = np.hstack([np.diag(self._kp), np.diag(self._kd), np.eye(3), np.diag(self._ki * dt)])
        self._lim_s[:] = self._lim / dt
        self._neg_lim_s[:] = -self._lim_s
        self._dt = dt

    def reset(self) -> None:
        """Zero the integral state."""
        self._S[:] = 0.0

    @property
    def integral(self) -> np.ndarray:
        """``I``, the clamped integral of the position error (m·s), shape (3,), a copy."""
        return self._S * self._dt

    @property
    def error(self) -> np.ndarray:
        """Last position error ``x_r − x`` (m), shape (3,), a copy."""
        return self._e.copy()

    def update(self, x, xd, x_ref, xd_ref, xdd_ref, dt: float, out: np.ndarray | None = None) -> np.ndarray:
        """One tick of the law.

        Parameters
        ----------
        x, xd : array, shape (3,)
            Measured tool position (m) and velocity (m/s).
        x_ref, xd_ref, xdd_ref : array, shape (3,)
            Reference position (m), velocity (m/s), acceleration (m/s²).
        dt : float
            Time since the last update (s), > 0.
        out : array, shape (3,), optional
            Output buffer.

        Returns
        -------
        a_star : array, shape (3,)
            Desired tool acceleration (m/s²). A non-finite measurement or reference gives an
            all-NaN output and leaves the integral unchanged. No floating-point warning is
            raised.
        """
        try:
            np.subtract(x_ref, x, out=self._e)
            np.subtract(xd_ref, xd, out=self._ed)
            self._xdd[:] = xdd_ref
        except ValueError:
            _shape_error(x=x, xd=xd, x_ref=x_ref, xd_ref=xd_ref, xdd_ref=xdd_ref)
            raise
        return self._law(dt, np.empty(3) if out is None else out)

    def update_stacked(self, ref: np.ndarray, dt: float, out: np.ndarray) -> np.ndarray:
        """:meth:`update` with the reference stacked and the measurement in :attr:`measured`.

        Parameters
        ----------
        ref : array, shape (9,)
            ``[x_r; ẋ_r; ẍ_r]`` (m, m/s, m/s²), e.g. a (3, 3) reference block raveled.
        dt : float
            Time since the last update (s), > 0.
        out : array, shape (3,)
            Output buffer (desired tool acceleration, m/s²).
        """
        np.subtract(ref, self.measured, out=self._eex)
        return self._law(dt, out)

    def _law(self, dt: float, out: np.ndarray) -> np.ndarray:
        if dt != self._dt:
            self._set_dt(dt)
        eex = self._eex
        if not _within_bound(eex.tolist()):
            # checked before any product with the gain matrix: 0 * inf would warn
            out[:] = math.nan
            return out
        S = self._S
        S += self._e
        # two public ufuncs (0.5 µs): np.clip's wrapper costs ~1 µs more; numpy._core.umath.clip is private
        np.minimum(np.maximum(S, self._neg_lim_s, out=S), self._lim_s, out=S)
        self._G.dot(self._z, out=out)
        return out


def _all_finite(values: list) -> bool:
    """All of ``values`` (floats) finite. The sum is finite exactly when every term is, unless it
    overflows: only then are the terms looked at one by one."""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


_B0, _B1, _B2 = REF_BOUND


def _within_bound(e: list) -> bool:
    """``[e; ė; ẍ_r]`` (9 floats) finite and within :data:`REF_BOUND` (comparisons are false for NaN)."""
    return (
        abs(e[0]) <= _B0
        and abs(e[1]) <= _B0
        and abs(e[2]) <= _B0
        and abs(e[3]) <= _B1
        and abs(e[4]) <= _B1
        and abs(e[5]) <= _B1
        and abs(e[6]) <= _B2
        and abs(e[7]) <= _B2
        and abs(e[8]) <= _B2
    )


def _shape_error(**arrays) -> None:
    """Raise a ValueError naming the first argument that is not a 3-vector."""
    for name, a in arrays.items():
        shape = np.shape(a)
        if shape != (3,):
            raise ValueError(f"{name} must have shape (3,), got {shape}")
