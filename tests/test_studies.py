"""The studies on reduced grids: their files, their columns, and the claims that hold."""

import csv
import math

import pytest

from wbc_dmp.cli import main
from wbc_dmp.studies import canonical, scenarios, step_sweep
from wbc_dmp.studies.paper_setup import DT


def read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def sweep_rows():
    return step_sweep.sweep(quick=True)


def test_step_sweep_polynomial_meets_cuts_before_delta(sweep_rows):
    poly = [r for r in sweep_rows if r["system"] == "polynomial" and r["reading"] == "consistent"]
    for r in poly:
        if r["deadline_after"] == 1.0:  # every 2 -> 1 s step happens while s > delta
            assert abs(r["final_time"] - 1.0) <= DT + 1e-9, r


def test_step_sweep_polynomial_never_worse_than_exponential(sweep_rows):
    expo = {r["t_step"]: r for r in sweep_rows if r["system"] == "exponential" and r["reading"] == "literal"}
    for r in sweep_rows:
        if r["system"] == "polynomial" and r["reading"] == "consistent":
            e = expo[r["t_step"]]
            assert abs(r["final_time"] - r["deadline_after"]) <= abs(e["final_time"] - e["deadline_after"]) + 1e-9


def test_step_sweep_exponential_error_grows_with_step_time(sweep_rows):
    for after in (1.0, 3.0):
        rr = sorted(
            (
                r
                for r in sweep_rows
                if r["system"] == "exponential" and r["reading"] == "literal" and r["deadline_after"] == after
            ),
            key=lambda r: r["t_step"],
        )
        err = [abs(r["final_time"] - after) for r in rr]
        assert err[-1] > err[0] + 0.05
        # non-decreasing up to one control step of jitter
        assert all(b >= a - DT - 1e-9 for a, b in zip(err, err[1:], strict=False)), err


def test_literal_readings_fail_as_documented(sweep_rows):
    lit = [r for r in sweep_rows if r["system"] == "polynomial" and r["reading"] == "literal"]
    assert all(math.isnan(r["final_time"]) for r in lit)  # printed (16): never converges in time


def test_scenarios_polynomial_meets_stationary_deadlines():
    from wbc_dmp.sim.scenarios import paper_scenarios

    for sc in paper_scenarios().values():
        row = scenarios.simulate("polynomial", "consistent", sc, "stationary", 0)[0]
        assert abs(row["final_time"] - sc.final) <= 0.02, row
        row_e = scenarios.simulate("exponential", "literal", sc, "stationary", 0)[0]
        assert abs(row["final_time"] - sc.final) <= abs(row_e["final_time"] - sc.final) + 1e-9


def test_cli_study_writes_files_and_report(tmp_path):
    assert main(["study", "step-sweep", "--out", str(tmp_path), "--quick", "--no-progress"]) == 0
    rows = read_csv(tmp_path / "step-sweep" / "results.csv")
    assert list(rows[0]) == ["t_step", "deadline_before", "deadline_after", "system", "reading", "final_time"]
    assert {r["system"] for r in rows} == {"exponential", "polynomial", "baseline"}
    assert "literal" in {r["reading"] for r in rows}
    assert (tmp_path / "step-sweep" / "fig5_step_sweep.png").stat().st_size > 10_000
    report = (tmp_path / "REPORT.md").read_text()
    assert "Claims at a glance" in report and "1.38" in report


def test_scenarios_and_canonical_studies_write_their_files(tmp_path):
    res = scenarios.run(tmp_path, quick=True, progress=False)
    rows = read_csv(tmp_path / "scenarios" / "results.csv")
    assert list(rows[0]) == ["scenario", "target", "seed", "system", "reading", "desired_time", "final_time"]
    assert {r["target"] for r in rows} == {"stationary", "moving"}
    for name in ("fig2_deadlines.png", "fig3_phase.png", "fig4_trajectories.png"):
        assert (tmp_path / "scenarios" / name).stat().st_size > 10_000
    assert res.claims
    res = canonical.run(tmp_path, quick=True, progress=False)
    assert all(c["holds"] for c in res.claims)


def test_seeds_option_parses_ranges_and_rejects_bad_ones(capsys):
    from wbc_dmp.studies.experiments import parse_seeds

    assert list(parse_seeds("0:3")) == [0, 1, 2] and list(parse_seeds("4")) == [4]
    for bad in ("3:1", "a:b", "-1:2", "1:2:3"):
        with pytest.raises(ValueError, match="seeds"):
            parse_seeds(bad)
    with pytest.raises(SystemExit) as exc:
        main(["study", "experiments", "--seeds", "5:2", "--out", "unused"])
    assert exc.value.code == 2 and "--seeds" in capsys.readouterr().err


def test_experiments_study_over_two_seeds_writes_the_new_columns(tmp_path):
    from wbc_dmp.studies import experiments

    res = experiments.run(tmp_path, quick=True, progress=False, names=["E-4"], seeds=range(2))
    rows = read_csv(tmp_path / "experiments" / "summary.csv")
    assert [r["seed"] for r in rows] == ["0", "1"]
    for r in rows:
        for col in (
            "phase_end_time",
            "ideal_final_time",
            "arrival_error",
            "max_orientation_error_deg",
            "tracker_lost",
            "target_unreachable",
            "final_time",
            "max_tracking_error_m",
        ):
            assert col in r
        assert abs(float(r["arrival_error"]) - (float(r["final_time"]) - float(r["ideal_final_time"]))) < 1e-4
    assert "arrival error" in res.report_md
