"""Upper bounds on every count a user can ask for (``wbc-dmp study`` / ``bench``), in one place.

Each bound keeps a run within hours and memory within a few hundred MB on a 2-core, 8 GB machine,
and is checked before any work starts (the CLI exits 2 with one line; the library functions raise
``ValueError`` naming the argument). No imports: the CLI reads these while it builds its parser.
"""

from __future__ import annotations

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


def check_count(name: str, value, lo: int, hi: int) -> int:
    """``value`` as an int in ``[lo, hi]``, else a ValueError naming ``name`` and the value."""
    try:
        v = None if isinstance(value, bool) else operator.index(value)
    except TypeError:
        v = None
    if v is None or not lo <= v <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return v
