"""Every benchmark in one place: per-step and per-tick costs, measured against baselines of the same run.

- :mod:`.dmp_step`: one DMP step, the proposed laws against the baseline (9) and the peers
  (``wbc-dmp bench dmp``; the cost study's measurement);
- :mod:`.tick`: the whole closed-loop control tick by stage, and the real-time factor (``wbc-dmp bench tick``);
- :mod:`.worst`: the longest a tick can take, whatever its inputs (``wbc-dmp bench worst``);
- :mod:`.qp`: the controller's stages replayed one by one against a qpsolvers baseline
  (``python benchmarks/bench_qp.py``);
- :mod:`.episodes`: the robustness campaign's throughput in one process (``python benchmarks/bench_episodes.py``).

Timings move with the host and its load: each module compares against something measured in the same run.
The scripts under ``benchmarks/`` at the repository root are the runnable entry points.
"""
