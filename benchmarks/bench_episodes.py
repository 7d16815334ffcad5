"""Campaign throughput: robustness episodes per second, in one process (:mod:`wbc_dmp.bench.episodes`).

Usage: python benchmarks/bench_episodes.py [--episodes 60] [--seed 5] [--rounds 3]
"""

from wbc_dmp.bench.episodes import main

if __name__ == "__main__":
    raise SystemExit(main())
