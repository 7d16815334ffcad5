"""TOML tables -> frozen dataclasses, with unknown keys as errors.

Shared by :mod:`wbc_dmp.robot` and :mod:`wbc_dmp.control` (the controller's
configuration follows the same rules as the robot's).

Rules
-----
* Every key of a table must be a field of the dataclass, otherwise ``ValueError``
  naming the file, the table and the key.
* A field whose type is itself a dataclass is read from a sub-table.
* TOML arrays become tuples, so a loaded configuration compares equal to the
  code defaults (``load(path) == Config()`` is what the tests check).
* Missing keys take the code default.
* Values are validated by the dataclasses' ``__post_init__``; a ``ValueError``
  raised there is re-raised with the file and table prepended.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = [
    "from_mapping",
    "load_toml",
    "check_float",
    "check_int",
    "check_vector",
    "check_choice",
]


def from_mapping(cls: type[T], data: Mapping[str, Any], where: str) -> T:
    """Build dataclass ``cls`` from one TOML table.

    Parameters
    ----------
    cls : dataclass type
        The (frozen) dataclass to build.
    data : mapping
        The parsed TOML table.
    where : str
        Location used in error messages, e.g. ``"models/ur5.toml [margins]"``.

    Raises
    ------
    ValueError
        On an unknown key, a scalar where a table is expected, or any value the
        dataclass rejects.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a table, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]  # cls: a dataclass type
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed keys are {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        ftype = hints[key]
        if isinstance(ftype, type) and dataclasses.is_dataclass(ftype):
            kwargs[key] = from_mapping(ftype, value, f"{where} [{key}]")
        elif isinstance(value, list):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc


def load_toml(cls: type[T], path: str | Path) -> T:
    """Read a TOML file into dataclass ``cls`` (see module rules)."""
    path = Path(path)
    with path.open("rb") as fh:
        data = tomllib.load(fh)
    return from_mapping(cls, data, str(path))


# ----------------------------------------------------------------- validators
# Each returns the normalised value (float / int / tuple of floats) so that the
# dataclasses can store it with object.__setattr__ and compare equal whether the
# value came from code (1) or from TOML (1.0).


def check_float(
    name: str,
    value: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """Return ``float(value)`` if it is a finite real in the given interval.

    Raises
    ------
    ValueError
        Naming ``name`` and the bad ``value``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        op = ">" if lo_open else ">="
        raise ValueError(f"{name} must be {op} {lo}, got {value!r}")
    if hi is not None and (x > hi or (hi_open and x == hi)):
        op = "<" if hi_open else "<="
        raise ValueError(f"{name} must be {op} {hi}, got {value!r}")
    return x


def check_int(name: str, value: Any, *, lo: int | None = None) -> int:
    """Return ``value`` if it is an int (not a bool) >= ``lo``; else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if lo is not None and value < lo:
        raise ValueError(f"{name} must be >= {lo}, got {value!r}")
    return int(value)


def check_vector(
    name: str,
    value: Any,
    n: int,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``n`` checked floats.

    Raises
    ------
    ValueError
        If ``value`` is not a sequence of length ``n`` or an element fails
        :func:`check_float`; the message names ``name`` and the value.
    """
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        try:  # accept numpy arrays
            value = tuple(value)
        except TypeError:
            raise ValueError(f"{name} must be a sequence of {n} numbers, got {value!r}") from None
    if len(value) != n:
        raise ValueError(f"{name} must have {n} elements, got {len(value)}: {value!r}")
    return tuple(
        check_float(f"{name}[{i}]", float(v) if hasattr(v, "dtype") else v, lo=lo, hi=hi, lo_open=lo_open)
        for i, v in enumerate(value)
    )


def check_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``choices``; else ``ValueError``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value
