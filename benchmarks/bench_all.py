"""Every benchmark of ``wbc-dmp bench``: the DMP step, the tick and the worst-case tick.

Usage: python benchmarks/bench_all.py [--reps N] [--plot FILE] (the same as ``wbc-dmp bench all``).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "all", *sys.argv[1:]]))
