"""The longest a control tick can take, whatever its inputs (:mod:`wbc_dmp.bench.worst`).

Usage: python benchmarks/bench_worst.py [--reps N] (the same as ``wbc-dmp bench worst``).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "worst", *sys.argv[1:]]))
