"""Per-tick cost of the UR5 controller, stage by stage, against a qpsolvers baseline (:mod:`wbc_dmp.bench.qp`).

Usage: python benchmarks/bench_qp.py [--ticks 12000] [--seed 0] [--passes 3] [--json FILE]
"""

from wbc_dmp.bench.qp import main

if __name__ == "__main__":
    raise SystemExit(main())
