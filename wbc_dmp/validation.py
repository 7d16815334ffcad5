"""Argument checks shared by the package (the DMP, the robot, the controller, the scenarios); each raises a
ValueError naming the argument and the value."""

from __future__ import annotations

import math

import numpy as np


def positive(name: str, value) -> float:
    """Return ``value`` as a float, or raise if it is not a finite number > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def choice(name: str, value, options) -> str:
    """Return ``value`` if it is one of ``options``, else raise."""
    if value not in options:
        raise ValueError(f"{name} must be one of {sorted(options)}, got {value!r}")
    return value


def short_repr(value, n: int = 80) -> str:
    """``repr(value)`` cut to ``n`` characters (an error message names a value, it does not dump it)."""
    r = repr(value)
    return r if len(r) <= n else r[: n - 3] + "..."


def real_array(name: str, value, shape: str = "") -> np.ndarray:
    """``value`` as a float array; a ValueError naming ``name`` for a complex, non-numeric or ragged one
    (numpy would drop an imaginary part with only a ComplexWarning). ``shape`` goes into the message."""
    what = f"a real numeric array{f' of shape {shape}' if shape else ''}"
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {short_repr(value)}") from None
    if a.dtype.kind == "c":
        raise ValueError(f"{name} must be {what}, got complex values ({short_repr(value)})")
    if a.dtype.kind not in "iuf":
        try:
            a = a.astype(float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be {what}, got {short_repr(value)} (dtype {a.dtype})") from None
        if a.dtype.kind not in "f":  # pragma: no cover (astype(float) gives floats)
            raise ValueError(f"{name} must be {what}, got dtype {a.dtype}")
    return a.astype(float, copy=False)


def finite_array(name: str, value, ndim: int | None = None) -> np.ndarray:
    """Return ``value`` as a float array with no NaN/inf (and ``ndim`` dims if given)."""
    a = real_array(name, value)
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0].tolist()
        raise ValueError(f"{name} contains NaN or inf (first at index {bad})")
    return a
