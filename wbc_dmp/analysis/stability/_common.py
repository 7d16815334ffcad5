"""Helpers shared by the parts of :mod:`wbc_dmp.analysis.stability` (none of them imports another part here).

The readings of (21) (``Reading``, ``READINGS``), a positive-definiteness test, argument checks, the closed
form of (20)'s transition matrix and the least-squares decay rate with its result type.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

Reading = Literal["consistent", "printed", "none"]


READINGS: tuple[str, ...] = ("consistent", "printed", "none")


def _is_pos_def(M: np.ndarray, tol: float = 0.0) -> tuple[bool, np.ndarray]:
    Ms = 0.5 * (M + M.T)
    w = np.linalg.eigvalsh(Ms)
    return bool(np.all(w > tol)), w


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


def _fn_of_t(obj, d: int | None = None) -> Callable[[float], np.ndarray]:
    if callable(obj):
        return obj
    val = np.asarray(obj, dtype=float)
    return lambda _t: val


def _expm_A0(K: float, D: float, theta: np.ndarray) -> np.ndarray:
    """``exp(theta [[0, 1], [-K, -D]])`` for each phase time in theta, shape (n, 2, 2).

    scipy's Pade ``expm`` (batched), independent of the step's own closed form.
    """
    import scipy.linalg as sla

    A0 = np.array([[0.0, 1.0], [-float(K), -float(D)]])
    return sla.expm(np.multiply.outer(np.asarray(theta, dtype=float), A0))


def _log_slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of ``ln y`` against t [1/s] (y > 0)."""
    A = np.stack([t - t[0], np.ones_like(t)], axis=1)
    return float(np.linalg.lstsq(A, np.log(y), rcond=None)[0][0])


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
