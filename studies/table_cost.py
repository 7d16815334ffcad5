"""Cost table: one DMP control step, the proposed laws against the forward-simulation baseline (9).

Writes OUT/cost/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/table_cost.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study cost`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "cost", *sys.argv[1:]]))
