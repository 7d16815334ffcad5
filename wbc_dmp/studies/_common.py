"""Shared plumbing of the studies: output folders, result records, progress."""

from __future__ import annotations

import collections
import contextlib
import csv
import itertools
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class StudyResult:
    """What one study hands back to ``wbc-dmp study`` and to REPORT.md.

    Attributes
    ----------
    name : str
        Study name, equal to its output sub-folder (``DIR/name``).
    report_md : str
        A Markdown section (starting with a ``## `` heading) for REPORT.md.
    files : list of Path
        Every file the study wrote.
    claims : list of dict
        Optional machine-readable claims: ``{"claim", "paper", "measured", "holds"}``.
    """

    name: str
    report_md: str
    files: list[Path] = field(default_factory=list)
    claims: list[dict] = field(default_factory=list)


def study_dir(out: Path, name: str) -> Path:
    """Create and return ``out/name``."""
    d = Path(out) / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
    """Write rows under a header; floats keep 6 significant digits."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in r])
    return path


class Progress:
    """A dependency-free text progress bar on stderr (silent when ``enabled`` is false)."""

    def __init__(self, total: int, label: str = "", enabled: bool = True, width: int = 30):
        self.total = max(int(total), 1)
        self.label = label
        self.enabled = enabled
        self.width = width
        self.n = 0
        self.tty = sys.stderr.isatty()

    def update(self, k: int = 1) -> None:
        self.n = min(self.n + k, self.total)
        if not self.enabled or (not self.tty and self.n < self.total):
            return
        frac = self.n / self.total
        bar = "#" * int(frac * self.width)
        sys.stderr.write(f"{chr(13) if self.tty else ''}{self.label:<12} [{bar:<{self.width}}] {self.n}/{self.total}")
        if self.n == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


@contextlib.contextmanager
def worker_pool(workers: int):
    """A ``ProcessPoolExecutor`` of ``workers`` processes, or ``None`` (run here) for ``workers <= 1``."""
    if workers <= 1:
        yield None
        return
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers) as pool:
        yield pool


def map_lazily(pool, fn: Callable, items: Iterable, in_flight: int | None = None) -> Iterator[tuple]:
    """``(item, fn(item))`` for each of ``items``, in their order.

    ``items`` is drawn lazily: at most ``in_flight`` (default: twice the pool's workers) are
    submitted at a time, so a long generator of jobs is never built up front (``Executor.map``
    would submit them all at once). With ``pool=None`` each item runs here.
    """
    if pool is None:
        for item in items:
            yield item, fn(item)
        return
    n = in_flight or 2 * max(int(getattr(pool, "_max_workers", 1)), 1)
    it = iter(items)
    queue = collections.deque((item, pool.submit(fn, item)) for item in itertools.islice(it, n))
    try:
        while queue:
            item, fut = queue.popleft()
            res = fut.result()
            for nxt in itertools.islice(it, 1):
                queue.append((nxt, pool.submit(fn, nxt)))
            yield item, res
    finally:
        for _, fut in queue:
            fut.cancel()
