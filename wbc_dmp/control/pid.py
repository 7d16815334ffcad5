"""Cartesian PID tracking law on the tool position (3-D, world frame).

The law is written once, in :func:`wbc_dmp.control.tick_step.pid_law` (compiled, or run as Python);
:class:`CartesianPid` owns its model (gains) and data (integral, last error, measured state).
"""

from __future__ import annotations

import math

import numpy as np

from .._compiled import is_compiled, load, select
from .config import PidConfig

#: A reference farther than this from the measured state, ``|x_r - x|`` (m), ``|ẋ_r - ẋ|`` (m/s) and
#: ``|ẍ_r|`` (m/s²) per axis, is a fault, treated like a non-finite one (NaN out; the controller brakes).
REF_BOUND: tuple[float, float, float] = load("wbc_dmp.control.tick_step").REF_BOUND

__all__ = ["CartesianPid", "REF_BOUND"]


class CartesianPid:
    """Task-space PID producing the desired tool acceleration ``a*``.

    ``a* = ẍ_r + Kd (ẋ_r − ẋ) + Kp (x_r − x) + Ki I``, with
    ``I_k = clamp(I_{k−1} + dt_k (x_r − x)_k, ±integral_limit)`` (rectangle rule
    with the current error; the clamp is the anti-windup). ``Kp, Kd, Ki`` are
    diagonal, per world axis. A reference beyond :data:`REF_BOUND` or not finite gives NaN
    and leaves the integral unchanged.

    Parameters
    ----------
    config : PidConfig
        Gains (1/s², 1/s, 1/s³) and the clamp (m·s).
    accelerated : bool, optional
        The compiled law (True) or its ``.py`` run as Python (False); default: compiled where built.

    Attributes
    ----------
    measured : array, shape (9,)
        ``[x; ẋ; 0]``, the measured tool state read by :meth:`update_stacked` (write the
        first six entries in place; the last three stay zero).
    model, data : PidModel, PidData
        The gains and the state (:mod:`wbc_dmp.control.tick_step`).
    """

    def __init__(self, config: PidConfig | None = None, *, accelerated: bool | None = None) -> None:
        cfg = PidConfig() if config is None else config
        if not isinstance(cfg, PidConfig):
            raise ValueError(f"config must be a PidConfig, got {cfg!r}")
        self.config = cfg
        step = self._step = select("wbc_dmp.control.tick_step", accelerated)
        self.accelerated = is_compiled(step)
        self.model = step.PidModel(cfg.kp, cfg.kd, cfg.ki, cfg.integral_limit)
        self.data = step.PidData()
        self.measured = np.asarray(self.data.measured)
        self._I = np.asarray(self.data.I)
        self._e = np.asarray(self.data.e)
        self._ref = np.zeros(9)

    def reset(self) -> None:
        """Zero the integral state."""
        self._I[:] = 0.0

    @property
    def integral(self) -> np.ndarray:
        """``I``, the clamped integral of the position error (m·s), shape (3,), a copy."""
        return self._I.copy()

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
        for name, a in (("x", x), ("xd", xd), ("x_ref", x_ref), ("xd_ref", xd_ref), ("xdd_ref", xdd_ref)):
            if np.shape(a) != (3,):
                raise ValueError(f"{name} must have shape (3,), got {np.shape(a)}")
        self.measured[:3] = x
        self.measured[3:6] = xd
        ref = self._ref
        ref[:3] = x_ref
        ref[3:6] = xd_ref
        ref[6:] = xdd_ref
        return self.update_stacked(ref, dt, np.empty(3) if out is None else out)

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
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        self._step.pid_law(self.model, self.data, np.ascontiguousarray(ref, dtype=np.float64), dt, out)
        return out
