"""The benchmark entry points run and report what they claim (timings are not asserted, except
one loose ratio)."""

from __future__ import annotations

import pytest

from wbc_dmp.bench import tick as bench_tick
from wbc_dmp.cli import main
from wbc_dmp.control import tsid


@pytest.mark.slow
def test_tick_benchmark_reports_stages_baseline_and_realtime(tmp_path):
    res = bench_tick.measure(n_ticks=500)
    assert res["n"] >= 500
    assert set(res["stages"]) == {"sense", "dmp", "limits", "kinematics", "task", "qp_data", "solve", "decode", "tick"}
    med, p99 = res["tick"]
    assert 0 < med <= p99
    assert res["realtime"] > 1.0
    table = bench_tick.format_table(res)
    assert "whole tick" in table and "real time" in table
    if tsid.ACCELERATED:
        # the compiled glue must not be slower than the numpy path it replaces (loose: ~1.4x measured)
        assert res["baseline"]["tick"][0] > med
        assert "ratio baseline / compiled" in table
    else:
        assert res["baseline"] is None and "numpy glue" in table
    assert 0.05 < res["fresh"].mean() < 0.2  # 60 Hz samples at 500 Hz ticks: ~12 %
    bench_tick.plot(res, tmp_path / "hist.png")
    assert (tmp_path / "hist.png").stat().st_size > 10_000


def test_cli_bench_dmp_runs(capsys):
    assert main(["bench", "dmp", "--reps", "200"]) == 0
    out = capsys.readouterr().out
    assert "baseline / exponential" in out and "polynomial" in out
