"""Campaign throughput: robustness episodes per second, compiled DMP step against the numpy one, in one process.

Usage::

    python benchmarks/bench_episodes.py [--episodes 60] [--seed 5] [--rounds 3]

Runs the same seeded episodes (:mod:`wbc_dmp.sim.campaign`) in interleaved rounds with the DMP step compiled
(the default), with the numpy DMP step (``wbc_dmp.dmp.compiled.ACCELERATED = False``: the loop before the
compiled step), and with everything in numpy (the controller's glue too); prints episodes/s and simulated
seconds per wall second of each and their ratios, medians over the rounds. One process: the Dask
campaign's figure is this times the number of workers when the cores are free.
"""

from __future__ import annotations

import argparse
import statistics
import time


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=60, help="episodes per variant and round (default: 60)")
    p.add_argument("--seed", type=int, default=5, help="campaign seed (default: 5)")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default: 3)")
    a = p.parse_args(argv)

    from wbc_dmp.dmp import compiled
    from wbc_dmp.sim.campaign import draw_episode, episode_seed, run_spec

    specs = [draw_episode(episode_seed(a.seed, i)) for i in range(a.episodes)]
    sim_s = sum(s.t_end for s in specs)
    run_spec(specs[0])  # warm up (imports, caches)
    variants = {"compiled DMP step": (True, None), "numpy DMP step": (False, None), "all numpy": (False, False)}
    rate: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(a.rounds):
        for name, (dmp_compiled, glue) in variants.items():
            compiled.ACCELERATED = dmp_compiled and compiled.is_step_module_compiled(compiled.core)
            t0 = time.perf_counter()
            for s in specs:
                run_spec(s, accelerated=glue)
            rate[name].append(len(specs) / (time.perf_counter() - t0))
    compiled.ACCELERATED = compiled.is_step_module_compiled(compiled.core)
    base = statistics.median(rate["numpy DMP step"])
    print(f"{a.episodes} episodes ({sim_s:.0f} s simulated) x {a.rounds} interleaved rounds, one process")
    print(f"{'variant':<20}{'episodes/s':>12}{'real-time factor':>18}{'vs numpy DMP step':>20}")
    for name in variants:
        r = statistics.median(rate[name])
        print(f"{name:<20}{r:>12.2f}{r * sim_s / len(specs):>18.1f}{r / base:>19.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
