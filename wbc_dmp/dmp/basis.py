"""Gaussian kernels and the forcing term, eqs. (3)-(6).

The kernel centres follow the phase system actually used: they are the demonstration's phase
values at N instants spread uniformly over the demonstration's duration. Eq. (5) as printed,
``c_i = exp(-alpha i T / N)`` with T = 2 s, puts half the centres at phases the demonstration
never reaches; it is the special case T = 1 of the rule used here for the exponential
system, and it is meaningless for the polynomial system.
"""

from __future__ import annotations

import numpy as np

from ..validation import choice, finite_array, positive


def kernel_widths(centres: np.ndarray) -> np.ndarray:
    """Widths ``h_i = 1 / (c_{i+1} - c_i)^2`` with ``h_N = h_{N-1}`` (eq. 6).

    Parameters
    ----------
    centres : array, shape (N,)
        Kernel centres in phase, N >= 2, pairwise distinct.

    Returns
    -------
    array, shape (N,)
    """
    c = np.asarray(centres, dtype=float)
    if c.ndim != 1 or c.size < 2:
        raise ValueError(f"centres must be a 1-D array of at least 2 values, got shape {c.shape}")
    d = np.diff(c)
    if np.any(d == 0.0):
        raise ValueError("centres must be pairwise distinct (two kernels share a centre)")
    h = np.empty_like(c)
    h[:-1] = 1.0 / d**2
    h[-1] = h[-2]
    return h


def activations(s: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Kernel activations ``psi_i(s) = exp(-h_i (s - c_i)^2)`` (eq. 4).

    Parameters
    ----------
    s : array, shape (n,)
        Phase values.
    centres, widths : array, shape (N,)

    Returns
    -------
    array, shape (n, N)
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    return np.exp(-widths[None, :] * (s[:, None] - centres[None, :]) ** 2)


def features(s: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised, phase-gated features ``psi_i(s) s / sum_j psi_j(s)`` of eq. (3), shape (n, N)."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    # each row shifted by its largest exponent (a common factor per phase, which the
    # normalisation cancels): the raw kernels underflow far from every centre
    expo = -widths[None, :] * (s[:, None] - centres[None, :]) ** 2
    psi = np.exp(expo - expo.max(axis=1, keepdims=True))
    return psi * (s[:, None] / psi.sum(axis=1, keepdims=True))


def fit_weights(
    s: np.ndarray,
    f_target: np.ndarray,
    centres: np.ndarray,
    widths: np.ndarray,
    method: str = "lwr",
    ridge: float = 1e-8,
) -> np.ndarray:
    """Fit kernel weights so that eq. (3) reproduces ``f_target`` along the demonstration.

    Parameters
    ----------
    s : array, shape (n,)
        Demonstration phase at each sample.
    f_target : array, shape (n, d)
        Forcing term each sample needs.
    centres, widths : array, shape (N,)
    method : {"lwr", "ridge"}
        ``"lwr"``: locally weighted regression, one weighted least-squares problem per kernel,
        ``w_i = sum_t psi_i s_t f_t / sum_t psi_i s_t^2`` (Schaal & Atkeson). ``"ridge"``: one
        global least-squares fit of all weights through the normalised features, with Tikhonov
        term ``ridge``.
    ridge : float
        Regularisation of the ``"ridge"`` fit (and the floor of LWR denominators).

    Returns
    -------
    array, shape (N, d)
    """
    choice("method", method, {"lwr", "ridge"})
    s = np.asarray(s, dtype=float)
    f_target = np.asarray(f_target, dtype=float)
    if method == "lwr":
        psi = activations(s, centres, widths)  # (n, N)
        num = psi.T @ (s[:, None] * f_target)  # (N, d)
        den = psi.T @ (s**2)  # (N,)
        return num / np.maximum(den, ridge)[:, None]
    positive("ridge", ridge)
    phi = features(s, centres, widths)  # (n, N)
    a = phi.T @ phi
    a[np.diag_indices_from(a)] += ridge
    return np.linalg.solve(a, phi.T @ f_target)


class Forcing:
    """The learned forcing term of eq. (3): kernel centres, widths and weights (read-only).

    Parameters
    ----------
    centres, widths : array, shape (N,)
    weights : array, shape (N, d)
    """

    def __init__(self, centres: np.ndarray, widths: np.ndarray, weights: np.ndarray):
        self.centres = _frozen(finite_array("centres", centres, 1))
        self.widths = _frozen(finite_array("widths", widths, 1))
        self.weights = _frozen(finite_array("weights", weights, 2))

    def batch(self, s: np.ndarray) -> np.ndarray:
        """``f(s)`` for many phases at once, shape (n, d)."""
        return features(s, self.centres, self.widths) @ self.weights


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
