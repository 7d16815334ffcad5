"""The whole 500 Hz control tick by stage, and the real-time factor (:mod:`wbc_dmp.bench.tick`).

Usage: python benchmarks/bench_tick.py [--reps N] [--plot FILE] (the same as ``wbc-dmp bench tick``).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "tick", *sys.argv[1:]]))
