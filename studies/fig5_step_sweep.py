"""Fig. 5: final execution time after a deadline step, at every step time, both systems and the baseline (9).

Writes OUT/step-sweep/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/fig5_step_sweep.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study step-sweep`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "step-sweep", *sys.argv[1:]]))
