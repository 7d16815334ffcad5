"""Peers table: Ruckig, movement_primitives and pydmps on the same tasks, open and closed loop.

Writes OUT/peers/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/table_peers.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study peers`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "peers", *sys.argv[1:]]))
