"""The PID loop model against the simulated UR5, and the loop study's files."""

import pytest

from wbc_dmp.analysis.loop import PIDGains, analyse_loop
from wbc_dmp.analysis.responses import compare_step
from wbc_dmp.studies import loop


@pytest.mark.parametrize("rate", [60.0, 500.0])
def test_ur5_step_matches_the_model_without_delay(rate):
    t, y = loop.measure_step(rate)
    g = loop.gains_for(rate)
    model = analyse_loop(g, dt=1.0 / rate, delay_steps=0)
    c = compare_step(t, y, model, rel_tol=0.15, overshoot_atol=3.0, y0=y[0], y_final=y[0] + loop.STEP)
    assert c.holds, c.reason
    # a model of a different loop is told apart: twice the proportional gain
    wrong = analyse_loop(PIDGains(2 * g.Kp, g.Kd, g.Ki), dt=1.0 / rate, delay_steps=0)
    c_wrong = compare_step(t, y, wrong, rel_tol=0.15, overshoot_atol=3.0, y0=y[0], y_final=y[0] + loop.STEP)
    assert not c_wrong.holds


def test_every_rate_is_stable_with_margin():
    for rate in loop.RATES:
        a = analyse_loop(loop.gains_for(rate), dt=1.0 / rate, delay_steps=1)
        assert a.stable and a.phase_margin_deg >= 45.0 and a.gain_margin > 2.0
    # the 500 Hz gains would not be stable at 60 Hz: why each rate has its own file
    assert not analyse_loop(loop.gains_for(500.0), dt=1 / 60, delay_steps=1).phase_margin_deg >= 45.0


def test_loop_study_writes_files(tmp_path):
    res = loop.run(tmp_path, quick=True, progress=False)
    for name in ("results.csv", "bode_nyquist.png", "poles.png"):
        assert (tmp_path / "loop" / name).stat().st_size > 500
    assert all(c["holds"] for c in res.claims)
