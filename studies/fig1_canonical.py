"""Fig. 1: the exponential and polynomial canonical systems, and the DMPs learned from one demonstration.

Writes OUT/canonical/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/fig1_canonical.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study canonical`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "canonical", *sys.argv[1:]]))
