"""Roto-dilation (eq. 8): the map that carries the demonstrated displacement onto a new one."""

from __future__ import annotations

import math

import numpy as np


def rotodilation(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Matrix ``S = (|b|/|a|) R`` with ``S a = b``, R the smallest rotation taking a to b (eq. 8).

    Parameters
    ----------
    a : array, shape (d,)
        Demonstrated displacement ``g_d - x_d0`` (non-zero).
    b : array, shape (d,)
        New displacement ``g - x0``. If it is zero, S = 0 (the movement collapses to a point).
    out : array, shape (d, d), optional
        Written in place when given.

    Returns
    -------
    array, shape (d, d)

    Notes
    -----
    R rotates in the plane spanned by a and b and is the identity on its orthogonal complement,
    so in 2-D and 3-D it is the usual minimal rotation and in 1-D ``S = b / a`` (a sign flip
    is a rotation by pi). With ``K' = S K S^-1 = K`` for a scalar K, only F, x0, g and the
    state are transformed.
    """
    d = a.shape[0]
    S = np.empty((d, d)) if out is None else out
    if d == 3:
        return _rotodilation3(a, b, S)
    return _rotodilation_generic(a, b, S)


def _rotodilation_generic(a, b, S):
    d = a.shape[0]
    na = math.sqrt(float(a @ a))
    nb = math.sqrt(float(b @ b))
    if na == 0.0:
        raise ValueError("rotodilation: the demonstrated displacement a is zero")
    if d == 1:
        S[0, 0] = b[0] / a[0]
        return S
    S[:] = 0.0
    np.fill_diagonal(S, 1.0)
    if nb == 0.0:
        S[:] = 0.0
        return S
    u = a / na
    w = b / nb
    c = float(u @ w)
    p = w - c * u
    sn = math.sqrt(float(p @ p))
    if sn < 1e-12:
        if c > 0.0:
            S *= nb / na
            return S
        # antiparallel: rotate by pi in the plane of u and the axis least aligned with u
        e = np.zeros(d)
        e[int(np.argmin(np.abs(u)))] = 1.0
        p = e - float(e @ u) * u
        p /= math.sqrt(float(p @ p))
        sn = 0.0
    else:
        p = p / sn
    # R = I + sin(th)(p u^T - u p^T) + (cos(th) - 1)(u u^T + p p^T)
    S += sn * (np.outer(p, u) - np.outer(u, p)) + (c - 1.0) * (np.outer(u, u) + np.outer(p, p))
    S *= nb / na
    return S


def _rotodilation3(a, b, S):
    """3-D case in scalar arithmetic (Rodrigues' formula)."""
    vals = rotodilation3_values(a.tolist(), b.tolist())
    if vals is None:
        return _rotodilation_generic(a, b, S)
    S[:] = (vals[0:3], vals[3:6], vals[6:9])
    return S


def unit3(a):
    """``(u0, u1, u2, 1 / |a|)`` for a 3-vector ``a`` (a sequence of floats), non-zero."""
    a0, a1, a2 = a
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if na == 0.0:
        raise ValueError("rotodilation: the demonstrated displacement a is zero")
    ia = 1.0 / na
    return (a0 * ia, a1 * ia, a2 * ia, ia)


def rotodilation3_values(a, b, a_unit=None):
    """The 3-D roto-dilation in scalars: the nine entries of S, row by row, as a tuple.

    ``a`` and ``b`` are sequences of three floats (as :func:`rotodilation`); ``a_unit`` is
    :func:`unit3` of ``a`` when the caller keeps it (a moving goal changes only ``b``). Returns
    None for an antiparallel pair, which the generic path handles. The closed form is
    :func:`.core.rotodilation3` (Rodrigues' formula).
    """
    from . import compiled

    u0, u1, u2, ia = unit3(a) if a_unit is None else a_unit
    b0, b1, b2 = b
    S = np.empty(9)
    if not compiled.core.rotodilation3(u0, u1, u2, ia, float(b0), float(b1), float(b2), S):
        return None
    return tuple(S.tolist())
