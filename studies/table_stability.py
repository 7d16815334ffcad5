"""Section III-C: the Lyapunov matrix, the contraction claims on real rollouts, the moving-goal limits.

Writes OUT/stability/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/table_stability.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study stability`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "stability", *sys.argv[1:]]))
