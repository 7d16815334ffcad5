"""Deadline feasibility: earliest uniform / TOPP-RA arrivals, both deadline policies, E-3 and the stress run.

Writes OUT/feasibility/ (CSV and figure) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/table_feasibility.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study feasibility`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "feasibility", *sys.argv[1:]]))
