"""The full pose in closed loop: a full-pose DMP (position + unit quaternion on one clock) tracked by
the QP's position and orientation PIDs, on the shipped full-pose demonstration and on one with a
110 deg turn; the summary's orientation columns; ``wbc-dmp run --csv``."""

import csv
import math

import numpy as np
import pytest

from test_closed_loop import assert_within_limits
from wbc_dmp.cli import main
from wbc_dmp.control import TsidController, tsid
from wbc_dmp.dmp.orientation import quat_conj, quat_mul
from wbc_dmp.robot import load_ur5
from wbc_dmp.sim.demos import REACH_POSE_CSV, reach_pose_demo, save_demo
from wbc_dmp.sim.experiments import SUMMARY_HEADER, experiment_dmp, run_experiment, summary_row

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


@pytest.fixture(scope="module")
def turn110(tmp_path_factory):
    t, Y, Q = reach_pose_demo(turn_deg=110.0, axis=(0.4, -0.3, 1.0))
    return save_demo(tmp_path_factory.mktemp("demos") / "turn110.csv", t, Y, Q)


@pytest.mark.parametrize("which, turn_deg", [("shipped", 60.0), ("turn110", 110.0)])
def test_full_pose_closed_loop_tracks_the_orientation_and_arrives(robot, turn110, which, turn_deg):
    demo = REACH_POSE_CSV if which == "shipped" else turn110
    dmp = experiment_dmp(str(demo))
    assert dmp.has_orientation
    log = run_experiment("E-3", 125.0, 0, demo=demo)
    row = summary_row("E-3", log, robot, 0, dmp)
    assert_within_limits(log, robot)
    assert row["qp_failures"] == 0
    # the goal orientation is the demonstration's final one, placed at the tool's start pose
    om = dmp.orientation
    placed = np.array(quat_mul(quat_mul(om.goal_demo, quat_conj(om.q0_demo)), log.q0_tool))
    assert abs(float(placed @ log.goal_orientation)) == pytest.approx(1.0, abs=1e-12)
    assert math.degrees(2 * math.acos(min(1.0, abs(float(log.q0_tool @ log.goal_orientation))))) == pytest.approx(
        turn_deg, abs=1e-3
    )
    # the tool turns with the DMP (measured: 0.06 / 0.11 deg) and is within the DMP's own mu ball of
    # the goal orientation at the final time (measured: 0.39 / 0.71 deg; mu = 1 % of the turn)
    assert row["max_orientation_tracking_error_deg"] < 0.3
    assert row["final_orientation_error_deg"] <= dmp.config.mu * turn_deg + 0.05
    assert row["max_orientation_error_deg"] == pytest.approx(turn_deg, abs=0.5)  # it did turn
    # position as before: sub-millimetre tracking, and the full-pose DMP arrives on time
    assert row["max_tracking_error_m"] < 1e-3
    assert abs(row["arrival_error"]) <= 0.1
    # the reference's angular velocity is what the tool did (world frame; the largest gap, 0.03
    # rad/s, follows the deadline jump at 15 s, where tau and so omega_ref = J_r zeta / tau jump)
    dw = np.linalg.norm(log.tool_w - log.ref_w, axis=1)
    assert np.max(dw) < 0.05 and np.mean(dw) < 1e-3


def test_position_only_runs_hold_the_start_orientation_as_before(robot):
    log = run_experiment("E-3", 125.0, 0)
    # the same angle by two formulas (trace of R0^T R, quaternion dot): equal to round-off (1e-5 deg near 0)
    np.testing.assert_allclose(log.orientation_tracking_error_deg, log.orientation_error_deg, atol=1e-5)
    np.testing.assert_allclose(log.goal_orientation, log.q0_tool)
    row = summary_row("E-3", log, robot, 0)
    assert row["final_orientation_error_deg"] < 0.05
    assert row["max_orientation_tracking_error_deg"] == pytest.approx(row["max_orientation_error_deg"], abs=1e-5)


def test_run_csv_writes_the_summary_row(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["run", "E-3", "--rate", "60", "--demo", str(REACH_POSE_CSV), "--csv", str(out)]) == 0
    assert f"summary: {out}" in capsys.readouterr().out
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == SUMMARY_HEADER and len(rows) == 2
    row = dict(zip(rows[0], rows[1], strict=False))
    assert row["experiment"] == "E-3" and float(row["control_rate_hz"]) == 60.0
    assert int(row["limit_violations"]) == 0
    assert 0.0 <= float(row["final_orientation_error_deg"]) < 1.0
    assert 0.0 <= float(row["max_orientation_tracking_error_deg"]) < 1.0


@pytest.mark.skipif(tsid._glue is None, reason="wbc_dmp.control._glue is not built")
def test_orientation_tracking_is_the_same_in_both_builds(robot):
    """The orientation PID runs in numpy for both builds; the QP data it feeds stays equal."""
    dmp = experiment_dmp(str(REACH_POSE_CSV))
    ex = dmp.start(10.0, x0=robot.tool_position(robot.q0))
    ctrls = [TsidController(robot, accelerated=a) for a in (False, True)]
    rng = np.random.default_rng(0)
    for c in ctrls:
        c.reset(robot.q0)
    ref = ex.reference()
    for _ in range(50):
        ex.step(0.002, 10.0, out=ref)
        q = np.asarray(robot.q0) + 0.01 * rng.standard_normal(6)
        v = 0.1 * rng.standard_normal(6)
        probs = []
        for c in ctrls:
            c.set_orientation_target(ex.orientation_reference.block)
            probs.append(c.build_problem(q, v, ref.x, ref.xd, ref.xdd, 0.002).copy())
        for name in ("H", "g", "a_task"):
            np.testing.assert_allclose(getattr(probs[0], name), getattr(probs[1], name), rtol=0, atol=1e-10)
    assert np.any(ex.orientation_reference.w != 0.0)


def test_replay_turns_the_tool_frame_triad(tmp_path):
    """The offline replay carries a triad at the tool point whose quaternion track is the tool's."""
    from test_viz_scene import _commands
    from wbc_dmp.dmp.orientation import quat_exp
    from wbc_dmp.viz import load_ur5_models as viz_ur5, write_replay_html

    t = np.linspace(0, 1, 101)
    q = np.zeros((101, 6))
    pts = np.c_[np.linspace(0.3, 0.5, 101), np.zeros(101), np.linspace(0.2, 0.4, 101)]
    Q = np.array([quat_exp((0.0, 0.0, 0.5 * math.radians(90.0) * u)) for u in t])  # 90 deg about z
    rep = write_replay_html(
        tmp_path / "r.html", *viz_ur5(), t, q, reference=pts, tool=pts, tool_q=Q, reference_q=Q, fps=20
    )
    cmds = _commands(rep.path.read_text())
    objs = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert any(p.endswith("/overlay/tool_frame") for p in objs)
    assert any(p.endswith("/overlay/reference_frame") for p in objs)
    clips = {a["path"]: a["clip"] for c in cmds if c["type"] == "set_animation" for a in c["animations"]}
    clip = next(c for p, c in clips.items() if p.endswith("/overlay/tool_frame"))
    tracks = {tr["name"]: tr for tr in clip["tracks"]}
    last = (
        tracks[".quaternion"]["keys"][-1]["value"]
        if ".quaternion" in tracks
        else next(tr for n, tr in tracks.items() if "quaternion" in n)["keys"][-1]["value"]
    )
    # three.js order (x, y, z, w): the last key is the 90 deg turn about z
    np.testing.assert_allclose(last, [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)], atol=1e-9)
