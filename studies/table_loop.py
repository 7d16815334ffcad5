"""The PID tracking loop after inverse dynamics (python-control): margins, bandwidth, the UR5 step response.

Writes OUT/loop/ (CSV and figures) and rebuilds OUT/REPORT.md from every study section in OUT.
Usage: python studies/table_loop.py [--out OUT] [--quick] [--no-progress] (the same as `wbc-dmp study loop`).
"""

import sys

from wbc_dmp.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "loop", *sys.argv[1:]]))
