"""The terminal tables, and the typed summaries they read, on summaries made by hand."""

from __future__ import annotations

import dataclasses

import pytest

from testbed.evaluation.summary import (
    Comparison,
    DiagnosticSummary,
    EstimatorSummary,
    FailedRun,
    LidarSummary,
    ResultsFormatError,
    RobotProperties,
    RobotSummary,
    RunSummary,
    SweepEstimatorSummary,
    SweepSummary,
)
from testbed.outputs.report import summary_table, sweep_table


def estimator(rmse: float, **extra) -> EstimatorSummary:
    return EstimatorSummary(rmse_x=rmse, rmse_y=rmse, rmse_theta=0.01, rmse_pos=rmse * 1.4142,
                            mae_x=rmse / 2, mae_y=rmse / 3, mae_theta=0.005,
                            final_error_m=rmse * 2, cpu_s=0.0312, nees_mean=2.04,
                            nees3_mean=3.1, updates=60, rejected=4, **extra)


NOMINAL = RobotProperties(wheel_radius_l_m=0.015, wheel_radius_r_m=0.015, wheel_base_m=0.05,
                          tyre_friction_l=1.0, tyre_friction_r=1.0, mass_kg=0.26,
                          com_x_m=-0.003, com_y_m=0.0, motor_gain_l=1.0, motor_gain_r=1.0,
                          tyre_stiffness_l=10.0, tyre_stiffness_r=10.0)
ACTUAL = RobotProperties(wheel_radius_l_m=0.01503, wheel_radius_r_m=0.014985,
                         wheel_base_m=0.0505, tyre_friction_l=0.95, tyre_friction_r=1.02,
                         mass_kg=0.273, com_x_m=-0.001, com_y_m=0.002, motor_gain_l=1.01,
                         motor_gain_r=0.99, tyre_stiffness_l=10.5, tyre_stiffness_r=9.0)

RUN = RunSummary(
    scenario="paper", world="paper_room", seed=7, sim_s=12.98, wall_s=1.234, physics_steps=3245,
    distance_m=5.04, goal_reached=True, goal_distance_m=0.0256, collisions=0,
    max_tilt_deg=2.5, estimator_in_loop="mine",
    lidar=LidarSummary(scans=65, observations=64, scans_with_landmark=55, longest_blind_s=1.2),
    estimators={"odometry": estimator(0.02),
                "mine": estimator(0.003, diagnostics={
                    "gain": DiagnosticSummary(final=0.25, mean=0.125)})},
    time_to_goal_s=12.5, planner="rrtstar", path_length_m=4.7, path_length_raw_m=5.1,
    planning_s=0.9, replans=0, min_clearance_m=0.11,
    robot=RobotSummary(nominal=NOMINAL, actual=ACTUAL))


def test_the_run_table_prints_each_estimator_in_the_paper_s_layout():
    text = summary_table(RUN, {"mine": {"rmse_pos": 0.046, "cpu_s": 6.5},
                               "absent": {"rmse_pos": 1.0}}, "paper, Table 1")
    lines = text.splitlines()
    assert lines[0] == ("scenario paper (world paper_room, seed 7): 12.98 s simulated in 1.23 s, "
                        "5.04 m driven")
    assert lines[1] == ("goal reached: yes (0.026 m from the goal), collisions: 0, in the loop: "
                        "mine")
    assert lines[2] == ("uncalibrated: the filters use the stated noise (the scenario names no "
                        "estimators.calibration)")
    lines.pop(2)
    assert lines[2] == ("lidar: 65 scans, 64 landmark observations, longest stretch without one "
                        "1.2 s")
    assert " ".join(lines[3:5]).replace("   ", " ") == (
        "robot (against nominal): wheel radii +0.20% / -0.10%, wheel base +1.00%, "
        "tyre friction -5.00% / +2.00%, mass +5.00%, motor gains +1.00% / -1.00%, "
        "tyre stiffness +5.00% / -10.00%")
    assert " ".join(lines[5:7]).replace("   ", " ") == (
        "navigation: driven 5.04 m against the shortest possible - m (SPL -), time to goal "
        "12.5 s, least clearance 0.110 m, jerk 0 m^2/s^5, curvature 0.000 /m")
    assert all(len(line) <= 100 for line in lines), max(lines, key=len)
    header = lines[8].split()
    assert header == ["estimator", "mae", "x", "mae", "y", "mae", "th", "rmse", "pos",
                      "cpu", "s", "final", "nees", "nees3", "used", "gated"]
    mine = next(line for line in lines if line.startswith("mine "))
    assert mine.split() == ["mine", "0.0015", "0.0010", "0.0050", "0.0042", "0.0312", "0.0060",
                            "2.04", "3.10", "60", "4"]
    # the relative pose error and the NIS in a table of their own ("-": not reported)
    rpe = lines.index(next(line for line in lines if line.startswith("estimator  rpe 1 m")))
    assert lines[rpe + 2].split() == ["odometry", "-", "-", "-", "-"]
    # the paper's numbers in a second table, for the estimators that ran
    paper = lines.index(next(line for line in lines if line.startswith("paper, Table 1")))
    assert lines[paper].split() == ["paper,", "Table", "1", "mae", "x", "mae", "y", "mae", "th",
                                    "rmse", "pos", "cpu", "s"]
    assert lines[paper + 2].split() == ["mine", "-", "-", "-", "0.046", "6.5"]
    assert not any(line.startswith("odometry") for line in lines[paper:])
    assert lines[-1] == "mine: gain 0.125 (last 0.25)"
    assert "absent" not in text  # a reference for an estimator that did not run


def test_without_a_reference_there_are_no_paper_columns():
    text = summary_table(RUN)
    # ours and the relative pose errors alone
    assert sum(line.startswith("---") for line in text.splitlines()) == 2


def test_a_run_summary_reads_back_what_it_wrote():
    data = RUN.to_json()
    assert list(data)[:3] == ["scenario", "world", "seed"]
    assert data["estimators"]["mine"]["diagnostics"] == {"gain": {"final": 0.25, "mean": 0.125}}
    assert data["lidar"]["longest_blind_s"] == 1.2
    assert RunSummary.from_json(data) == RUN
    broken = dict(data)
    del broken["collisions"]
    with pytest.raises(ResultsFormatError, match="has no field 'collisions'"):
        RunSummary.from_json(broken)
    with pytest.raises(ResultsFormatError, match=r"results.estimators.mine: must be a table"):
        RunSummary.from_json({**data, "estimators": {"mine": 3}})


def sweep_row(anees: float, consistent: bool) -> SweepEstimatorSummary:
    return SweepEstimatorSummary(
        rmse_pos_mean=0.0041, rmse_pos_std=0.0011, mae_x_mean=0.0023, mae_x_std=0.0,
        mae_y_mean=0.0020, mae_y_std=0.0, mae_theta_mean=0.0043, mae_theta_std=0.0,
        cpu_s_mean=0.068, cpu_s_std=0.0, anees=anees, anees_low=1.2212, anees_high=2.9664,
        anees_in_bounds=0.69, anees_consistent=consistent, anees3=6.3, anees3_low=2.02,
        anees3_high=4.16, anees3_in_bounds=0.28, anees3_consistent=False,
        diagnostics={"r_trace": 0.00231} if consistent else {})


def test_the_sweep_table_prints_the_anees_test_and_the_paired_comparisons():
    summary = SweepSummary(
        runs=20, failed=[FailedRun(3, "RuntimeError: boom")], seeds=list(range(21)),
        scenario="paper", estimators={"ukf": sweep_row(2.44, False), "faukf": sweep_row(2.0, True)},
        comparisons={"faukf_vs_ukf": Comparison("faukf", "ukf", 0.55, 0.0042)}, goal_rate=0.95,
        collisions=1, time_to_goal_mean_s=12.9)
    lines = sweep_table(summary).splitlines()
    assert lines[0] == "scenario paper: 20 runs, 1 failed"
    assert lines[1] == "goal reached in 95% of runs, 1 collisions"
    ukf = next(line for line in lines if line.startswith("ukf "))
    assert ukf.split() == ["ukf", "0.0041", "0.0011", "0.0023", "0.0020", "0.0043", "0.068",
                           "2.44", "[1.22,", "2.97]", "69%", "no"]
    assert next(line for line in lines if line.startswith("faukf ")).endswith(" yes")
    assert lines[2].startswith("navigation: means over the runs: shortest possible path - m ")
    assert max(map(len, lines)) <= 100
    assert "faukf beats ukf on 55% of seeds (Wilcoxon signed-rank p = 0.0042)" in lines
    assert lines[-1] == "faukf: r_trace 0.00231"
    assert summary.to_json()["failed"] == [{"seed": 3, "error": "RuntimeError: boom"}]


def test_a_sweep_with_no_finished_run_says_so():
    summary = SweepSummary(runs=0, failed=[FailedRun(0, "x")], seeds=[0])
    assert sweep_table(summary).splitlines() == ["scenario ?: 0 runs, 1 failed", "no run finished"]


def test_an_uncalibrated_run_says_so_and_a_calibrated_one_names_its_calibration():
    calibrated = summary_table(dataclasses.replace(RUN, calibration="paper"))
    assert "in the loop: mine (calibration: paper)" in calibrated
    assert "uncalibrated" not in calibrated
    assert "uncalibrated: the filters use the stated noise" in summary_table(RUN)


def test_check_names_the_scenarios_that_ran_uncalibrated(tmp_path):
    from testbed.experiments.suite import Case, junit_xml, suite_table

    cases = [Case("mine", tmp_path / "mine.toml", 0, 1.0),
             Case("paper", tmp_path / "paper.toml", 0, 1.0, calibration="paper"),
             Case("broken", tmp_path / "broken.toml", 0, 0.0, error="ValueError: no")]
    table = suite_table(cases).splitlines()
    assert table[-1] == ("uncalibrated: the filters use the stated noise (the scenario names no "
                         "estimators.calibration): mine")
    xml = junit_xml(cases, 2.0)
    assert xml.count("<system-out>uncalibrated: the filters use the stated noise") == 1
    mine = xml[xml.index('classname="mine"'):xml.index('classname="paper"')]
    assert "<system-out>" in mine and "</testcase>" in mine
