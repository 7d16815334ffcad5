"""Upper bounds on every count a user can ask for (``wbc-dmp study`` / ``bench``), in one place.

Each bound keeps a run within hours and memory within a few hundred MB on a 2-core, 8 GB machine,
and is checked before any work starts (the CLI exits 2 with one line; the library functions raise
``ValueError`` naming the argument). Only standard-library imports: the CLI reads these while it builds its parser
(and checks a ``--scheduler`` address with :func:`check_scheduler` before any work).
"""

from __future__ import annotations

import argparse
import math
import operator

#: ``study experiments --seeds A:B``: at most this many target seeds (B - A); 20 seeds take ~5 min on 2 cores
MAX_SEEDS = 1000
#: the largest target seed + 1 (seeds are drawn by numpy from a 32-bit range elsewhere too)
SEED_LIMIT = 2**32
#: ``study robustness --episodes N``: 10,000 take ~1 h on 2 cores; every row is kept for the summary
MAX_EPISODES = 100_000
#: ``--seed S`` of a campaign: episode seeds S * 1,000,000 + i stay below 2**53 (exact in CSV and JSON)
MAX_CAMPAIGN_SEED = 1_000_000_000
#: ``--episode SEED``: any episode seed of any campaign
EPISODE_SEED_LIMIT = (MAX_CAMPAIGN_SEED + 1) * 1_000_000
#: ``--workers K`` of the LocalCluster (one process each)
MAX_WORKERS = 64
#: ``--hours H`` of the soak: 1 h simulated takes ~5 min
MAX_SOAK_HOURS = 1000.0
#: ``bench --reps N``
MAX_REPS = 1_000_000
#: seconds a ``--scheduler`` address has to accept a connection (the robustness study's client waits as long)
SCHEDULER_TIMEOUT_S = 10.0


def check_count(name: str, value, lo: int, hi: int) -> int:
    """``value`` as an int in ``[lo, hi]``, else a ValueError naming ``name`` and the value."""
    try:
        v = None if isinstance(value, bool) else operator.index(value)
    except TypeError:
        v = None
    if v is None or not lo <= v <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return v


def check_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> str:
    """A Dask scheduler address that accepts a TCP connection within ``timeout`` s (``tcp://HOST:PORT`` or
    ``HOST:PORT``), else a one-line ValueError; other schemes (``tls://``, ...) are left to the Dask client,
    which waits as long."""
    import socket
    from urllib.parse import urlsplit

    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return address
    try:
        u = urlsplit("tcp://" + rest)
        host, port = u.hostname, u.port
    except ValueError:
        host = port = None
    if not host or port is None:
        raise ValueError("not a scheduler address (valid: tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786)")
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or type(exc).__name__).lower()
        raise ValueError(
            f"no Dask scheduler reachable there within {timeout:g} s ({why}); start one with "
            "'dask scheduler --host 127.0.0.1', or leave --scheduler out to use a LocalCluster"
        ) from None
    return address


# ---------------------------------------------------------------------- argparse types for the CLI
def int_at_least(lo: int, what: str, hi: int | None = None):
    """An argparse type: an integer ``lo <= v`` (and ``v <= hi`` when given); ``what`` says so in words."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"invalid value {text!r} (valid: {what})")
        return v

    parse.__name__ = f"integer >= {lo}" if hi is None else f"integer in [{lo}, {hi}]"
    return parse


def int_in(lo: int, hi: int, what: str = ""):
    """An argparse type: an integer in ``[lo, hi]`` (the error says the range, then ``what``)."""
    return int_at_least(lo, f"an integer >= {lo} and <= {hi}" + (f", {what}" if what else ""), hi)


def positive_float(opt: str, what: str, hi: float = math.inf):
    """An argparse type: a finite number ``0 < v <= hi`` (``opt`` names the option, ``what`` its meaning)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and 0.0 < v <= hi):
            bound = "a number > 0" if hi == math.inf else f"a number > 0 and <= {hi:g}"
            raise argparse.ArgumentTypeError(f"invalid value {text!r} (valid: {bound}, {what})")
        return v

    parse.__name__ = "number > 0"
    return parse
