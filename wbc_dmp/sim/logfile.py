"""A closed-loop run's per-tick log as a file (``wbc-dmp run --log FILE``): CSV, or NumPy ``.npz``.

One row per control tick; the quantities and their units (:data:`LOG_FIELDS`):

==================  ===========  ==========================================================
name                unit         what
==================  ===========  ==========================================================
``t``               s            tick time
``q``, ``v``        rad, rad/s   joint positions and velocities (6 each, ``q1`` .. ``q6``)
``tau``             N·m          torque commanded (6)
``tool``            m            tool0 position (x, y, z), robot base frame
``reference``       m            the DMP's reference position at the tick
``target``          m            the true target position
``goal``            m            the goal the DMP used (estimated, (22), projected, governed)
``deadline``        s            the deadline the DMP was handed
``phase``           1            the DMP's phase s
``tracking_error``  m            ``|reference − tool|``
``status``          1            the QP's tick status (0: solved; see ``TickStatus``)
==================  ===========  ==========================================================

CSV: a header of ``name [unit]`` cells (vectors one column per component: ``q1 [rad]``, ``tool_x [m]``),
then one comma-separated row per tick. ``.npz``: one array per name (``(n,)`` or ``(n, k)``) and ``units``,
a JSON text ``{name: unit}``. :func:`read_run_log` reads either back into ``{name: array}``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

#: name -> (unit, component names or None for a scalar per tick)
LOG_FIELDS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "t": ("s", None),
    "q": ("rad", tuple(str(i) for i in range(1, 7))),
    "v": ("rad/s", tuple(str(i) for i in range(1, 7))),
    "tau": ("N·m", tuple(str(i) for i in range(1, 7))),
    "tool": ("m", ("_x", "_y", "_z")),
    "reference": ("m", ("_x", "_y", "_z")),
    "target": ("m", ("_x", "_y", "_z")),
    "goal": ("m", ("_x", "_y", "_z")),
    "deadline": ("s", None),
    "phase": ("1", None),
    "tracking_error": ("m", None),
    "status": ("1", None),
}
#: the file types :func:`write_run_log` writes
LOG_SUFFIXES = (".csv", ".npz")


def log_arrays(log) -> dict[str, np.ndarray]:
    """The :data:`LOG_FIELDS` of a :class:`~wbc_dmp.sim.runner.RunLog` as arrays, one row per tick."""
    return {
        "t": np.asarray(log.t, float),
        "q": np.asarray(log.q, float),
        "v": np.asarray(log.v, float),
        "tau": np.asarray(log.tau, float),
        "tool": np.asarray(log.tool, float),
        "reference": np.asarray(log.ref_x, float),
        "target": np.asarray(log.target, float),
        "goal": np.asarray(log.goal_used, float),
        "deadline": np.asarray(log.deadline, float),
        "phase": np.asarray(log.s, float),
        "tracking_error": log.tracking_error(),
        "status": np.asarray(log.status, np.int64),
    }


def csv_header() -> list[str]:
    """The CSV header: ``name [unit]`` per column (vectors: one column per component)."""
    out = []
    for name, (unit, comps) in LOG_FIELDS.items():
        out += [f"{name} [{unit}]"] if comps is None else [f"{name}{c} [{unit}]" for c in comps]
    return out


def write_run_log(path, log) -> Path:
    """Write a run's per-tick log to ``path``: CSV for ``.csv``, NumPy's ``.npz`` for ``.npz`` (module docstring).

    Raises ValueError naming ``path`` for another file type."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in LOG_SUFFIXES:
        raise ValueError(
            f"path: unsupported log file type {path.suffix or '(none)'!r} (valid: {', '.join(LOG_SUFFIXES)})"
        )
    arrays = log_arrays(log)
    if suffix == ".npz":
        units = json.dumps({k: u for k, (u, _) in LOG_FIELDS.items()}, ensure_ascii=False)
        np.savez(path, units=np.array(units), **arrays)  # type: ignore[arg-type]
        return path
    cols = [a.reshape(len(a), -1) for a in arrays.values()]
    table = np.hstack([c.astype(float) for c in cols])
    n_status = table.shape[1] - 1
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(csv_header())
        for row in table:
            w.writerow([_fmt(x) for x in row[:n_status]] + [str(int(row[n_status]))])
    return path


def _fmt(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ("nan" if math.isnan(x) else ("inf" if x > 0 else "-inf"))


def read_run_log(path) -> dict[str, np.ndarray]:
    """Read a file of :func:`write_run_log` back: ``{name: array}`` with the shapes of :func:`log_arrays`
    (and ``units``, ``{name: unit}``, as a dict)."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        with np.load(path) as z:
            out = {k: z[k] for k in z.files if k != "units"}
            out["units"] = json.loads(str(z["units"]))
        return out
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    head, body = rows[0], np.array(rows[1:], dtype=float).reshape(len(rows) - 1, len(rows[0]))
    if head != csv_header():
        raise ValueError(f"path: {path.name} is not a run log (its header is not {', '.join(csv_header()[:3])}, ...)")
    out, j = {}, 0
    for name, (_, comps) in LOG_FIELDS.items():
        k = 1 if comps is None else len(comps)
        block = body[:, j : j + k]
        out[name] = block[:, 0] if comps is None else block
        j += k
    out["status"] = out["status"].astype(np.int64)
    out["units"] = {k: u for k, (u, _) in LOG_FIELDS.items()}
    return out
