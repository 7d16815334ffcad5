"""Regenerate models/demo_reach_10s.csv, the 3-D demonstration of the experiments (Fig. 7)."""

from wbc_dmp.sim.demos import REACH_CSV, reach_demo, save_demo

if __name__ == "__main__":
    print(save_demo(REACH_CSV, *reach_demo()))
