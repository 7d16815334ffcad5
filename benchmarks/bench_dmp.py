"""One DMP step against the baseline (9) and the peers (:mod:`wbc_dmp.bench.dmp_step`).

Usage: python benchmarks/bench_dmp.py [--reps N] (the same as ``wbc-dmp bench dmp``).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "dmp", *sys.argv[1:]]))
