"""Figs. 2-4: scenarios S-1..S-4 (deadline profiles, phase, trajectories), stationary and moving target.

Writes OUT/scenarios/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/fig2_4_scenarios.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study scenarios`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "scenarios", *sys.argv[1:]]))
