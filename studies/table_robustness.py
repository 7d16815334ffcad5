"""Robustness campaign: randomised, fault-injected closed-loop episodes on Dask, each checked independently.

Writes OUT/robustness/ (episodes.csv, summary.json, figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/table_robustness.py [--out OUT] [--episodes N] [--seed S] [--workers K | --scheduler ADDRESS]
[--hours H] (the same as `wbc-dmp study robustness`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "robustness", *sys.argv[1:]]))
