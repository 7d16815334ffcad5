"""The peers study's CSV files: ``peers.csv`` (:data:`HEADER`), ``variants.csv`` (:data:`VARIANT_HEADER`) and
``closed_loop.csv`` (:data:`~wbc_dmp.studies.peers.closed_loop.CL_HEADER`)."""

from __future__ import annotations

import math
from pathlib import Path

from .._common import write_csv
from .closed_loop import CL_HEADER

HEADER = [
    "method",
    "task",
    "arrival_error_s",
    "shape_error_mm",
    "max_speed",
    "max_acceleration",
    "max_jerk",
    "step_median_us",
    "step_p99_us",
    "converged",
    "settle_error_s",
    "error_at_deadline_mm",
    "note",
]


VARIANT_HEADER = [
    "method",
    "variant",
    "task",
    "arrival_error_s",
    "settle_error_s",
    "error_at_deadline_mm",
    "shape_error_mm",
    "max_jerk",
    "converged",
]


def _cell(v):
    """A CSV cell: booleans as words, non-finite floats empty."""
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return "" if not math.isfinite(v) else v
    return v


def write_csvs(d: Path, rows: list[dict], variant_rows: list[dict], cl: dict) -> list[Path]:
    """``peers.csv``, ``variants.csv`` and ``closed_loop.csv`` in ``d``."""
    files = [write_csv(d / "peers.csv", HEADER, [[_cell(r.get(k, "")) for k in HEADER] for r in rows])]
    files.append(
        write_csv(
            d / "variants.csv", VARIANT_HEADER, [[_cell(r.get(k, "")) for k in VARIANT_HEADER] for r in variant_rows]
        )
    )
    files.append(
        write_csv(d / "closed_loop.csv", CL_HEADER, [[_cell(r.get(k, "")) for k in CL_HEADER] for r in cl.values()])
    )
    return files
