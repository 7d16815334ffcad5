"""Figs. 8-10 and the E-1..E-4 table: the UR5 experiments in closed loop (60 / 125 / 500 Hz) and the stress run.

Writes OUT/experiments/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/fig8_10_experiments.py [--out OUT] [--quick] [--no-progress] [--seeds A:B] [--html FILE] (the same as `wbc-dmp study experiments`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "experiments", *sys.argv[1:]]))
