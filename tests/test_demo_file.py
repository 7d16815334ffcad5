"""Demonstration files (``t,x,y,z`` / ``t,x,y,z,qw,qx,qy,qz``): every problem named, sign flips undone."""

import math

import numpy as np
import pytest

from wbc_dmp.cli import main
from wbc_dmp.dmp import Dmp
from wbc_dmp.dmp.demo_file import MIN_DISPLACEMENT, read_demo, write_demo
from wbc_dmp.dmp.orientation import UNIT_NORM_TOL
from wbc_dmp.sim.demos import REACH_POSE_CSV, load_demo, load_pose_demo, reach_pose_demo

POSE = "t,x,y,z,qw,qx,qy,qz"
ROWS = [f"{1.0 + 0.1 * k},{0.01 * k},0.1,0.2,1,0,0,0" for k in range(6)]


def _file(tmp_path, header, rows):
    p = tmp_path / "demo.csv"
    p.write_text("\n".join([header, *rows]) + "\n")
    return p


@pytest.mark.parametrize(
    "header, rows, message",
    [
        ("t,x,y", [r.split(",", 3)[0] + ",0,0" for r in ROWS], r"missing column\(s\) z"),
        ("t,x,y,z,speed", [r[:-8] + ",1" for r in ROWS], r"extra column\(s\) 'speed'"),
        ("t,x,y,z,qw,qx,qy", ROWS, r"missing column\(s\) qz"),
        ("t,y,x,z", [",".join(r.split(",")[:4]) for r in ROWS], "columns must be in the order t,x,y,z"),
        (
            POSE,
            ROWS[:3] + ["1.3,0.03,0.1,0.2,1,0,0"] + ROWS[4:],
            "rows must have 8 fields like the header: line 5 has 7",
        ),
        (POSE, ROWS[:2] + ["1.2,abc,0.1,0.2,1,0,0,0"] + ROWS[3:], "not a number: line 4 column x: 'abc'"),
        (POSE, ROWS[:2] + ["1.2,nan,0.1,0.2,1,0,0,0"] + ROWS[3:], r"non-finite values \(NaN or inf\): line 4 column x"),
        (POSE, ROWS[:2] + ["1.1,0.02,0.1,0.2,1,0,0,0"] + ROWS[3:], "duplicate times: t = 1.1 at lines 3 and 4"),
        (
            POSE,
            ROWS[:2] + ["1.05,0.02,0.1,0.2,1,0,0,0"] + ROWS[3:],
            r"times must increase: line 4 \(t = 1.05 after 1.1\)",
        ),
        (
            POSE,
            ROWS[:2] + ["1.2,0.02,0.1,0.2,0.9,0,0,0"] + ROWS[3:],
            rf"quaternions must have unit norm \(within {UNIT_NORM_TOL}\): line 4 \(\|q\| = 0.9\)",
        ),
        (POSE, ROWS[:4], r"4 sample\(s\); a demonstration needs at least 5"),
        (
            POSE,
            [r.replace(f",{0.01 * k}," if k else ",0.0,", ",0.5,") for k, r in enumerate(ROWS)],
            rf"start and end are 0 m apart; at least {MIN_DISPLACEMENT} m is needed",
        ),
    ],
)
def test_each_problem_has_its_own_message(tmp_path, header, rows, message):
    with pytest.raises(ValueError, match=message):
        read_demo(_file(tmp_path, header, rows))


def test_several_problems_are_all_reported_on_one_line(tmp_path):
    rows = ROWS[:2] + ["1.1,nan,0.1,0.2,1,0,0,0", "1.3,0.03,0.1,0.2,2,0,0,0"]
    with pytest.raises(ValueError) as exc:
        read_demo(_file(tmp_path, POSE, rows))
    msg = str(exc.value)
    assert "\n" not in msg
    for part in ("non-finite", "at least 5", "duplicate times", "unit norm"):
        assert part in msg, msg


def test_missing_file_and_empty_file(tmp_path):
    with pytest.raises(ValueError, match="path: no demonstration file at"):
        read_demo(tmp_path / "none.csv")
    (tmp_path / "e.csv").write_text("\n\n")
    with pytest.raises(ValueError, match="e.csv: empty"):
        read_demo(tmp_path / "e.csv")


def test_sign_flips_are_undone_and_small_norm_errors_normalised(tmp_path):
    t, Y, Q = reach_pose_demo(turn_deg=120.0)
    Qf = Q.copy()
    Qf[::7] *= -1.0  # q and -q: the same rotation, a flip every 7 samples
    Qf[3] *= 1.0 + 0.5 * UNIT_NORM_TOL
    p = write_demo(tmp_path / "flips.csv", t + 3.0, Y, Qf)  # any start time
    t2, Y2, Q2 = read_demo(p)
    np.testing.assert_allclose(t2, t + 3.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", Q2[1:], Q2[:-1]) > 0.0)
    np.testing.assert_allclose(np.linalg.norm(Q2, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", Q2, Q)), 1.0, atol=1e-8)
    # the DMP learned from the file is the DMP learned from the arrays (one format, one reader)
    a, b = Dmp.fit(p), Dmp.fit(t2, Y2, orientation=Q2)
    np.testing.assert_array_equal(a.forcing.weights, b.forcing.weights)
    np.testing.assert_array_equal(a.orientation.weights, b.orientation.weights)


def test_shipped_pose_demo_and_position_reader_agree():
    t, Y, Q = load_pose_demo(REACH_POSE_CSV)
    t1, Y1 = load_demo(REACH_POSE_CSV)
    np.testing.assert_array_equal(Y, Y1)
    assert Q.shape == (len(t), 4)
    turn = 2 * math.degrees(math.acos(min(1.0, abs(float(Q[0] @ Q[-1])))))
    assert turn == pytest.approx(60.0, abs=1e-6)


def test_cli_names_the_file_problem(tmp_path, capsys):
    bad = _file(tmp_path, POSE, ROWS[:2] + ["1.2,0.02,0.1,0.2,0.5,0,0,0"] + ROWS[3:])
    with pytest.raises(SystemExit) as exc:
        main(["run", "E-3", "--demo", str(bad)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--demo: demo.csv: quaternions must have unit norm (within 0.001)" in err[1]
