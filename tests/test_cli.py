"""``testbed run`` end to end: results JSON, TUM trajectories and a recording that verifies."""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from testbed.cli.main import main, status_line
from testbed.core.errors import Interrupted
from testbed.core.geometry import yaw_from_quaternion
from testbed.evaluation.metrics import error_summary
from testbed.loop.run import Status

from .conftest import DATA, RERUN, recording_entities


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    argv = ["run", str(DATA / "short.toml"), "--quiet", "--json", str(out / "r.json"),
            "--record", str(out / "r.rrd"), "--tum", str(out / "tum")]
    code = main(argv)
    return code, out


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (k,) and planar poses (k, 3) from a TUM file the testbed wrote."""
    rows = np.loadtxt(path, ndmin=2)
    theta = yaw_from_quaternion(rows[:, 4:8])
    return rows[:, 0], np.stack([rows[:, 1], rows[:, 2], theta], axis=1)


def test_run_writes_results_json_with_the_documented_fields(short_run):
    code, out = short_run
    assert code == 0
    result = json.loads((out / "r.json").read_text())
    for key in ("scenario", "seed", "sim_s", "wall_s", "physics_steps", "distance_m",
                "goal_reached", "collisions", "estimators"):
        assert key in result
    assert result["scenario"] == "short" and result["seed"] == 3
    assert result["goal_reached"] is True and result["collisions"] == 0
    assert result["physics_steps"] == round(result["sim_s"] * 250)
    assert 1.5 < result["distance_m"] < 2.0
    assert list(result["estimators"]) == ["odometry", "ekf", "ukf", "faukf", "aukf", "amcl"]
    assert result["estimator_in_loop"] == "faukf"
    for name, e in result["estimators"].items():
        for key in ("rmse_x", "rmse_y", "rmse_theta", "rmse_pos", "mae_x", "mae_y", "mae_theta",
                    "final_error_m", "cpu_s", "nees_mean", "nees3_mean"):
            assert np.isfinite(e[key]), (name, key)
        assert 0 < e["rmse_pos"] < 0.05
        assert e["cpu_s"] > 0
        if name == "amcl":  # it weighs the scans; the landmarks give it a NIS, not an update
            assert e["updates"] == 0 and e["nis_mean"] > 0
            continue
        assert e["updates"] + e["rejected"] == (0 if name == "odometry"
                                                else result["lidar"]["observations"])
    # each estimator's diagnostics: the adaptive filters' R, the FAUKF's degree of match
    assert result["estimators"]["odometry"]["diagnostics"] == {}
    assert set(result["estimators"]["aukf"]["diagnostics"]) == {"r_trace"}
    assert set(result["estimators"]["faukf"]["diagnostics"]) == {"dom", "alpha", "r_trace"}
    assert set(result["estimators"]["amcl"]["diagnostics"]) == {"particles", "beams",
                                                               "w_fast_slow"}
    r0 = 0.05**2 + math.radians(0.05) ** 2  # tr(R) the adaptive filters start from
    for name in ("faukf", "aukf"):  # both have moved R away from where it started
        r_trace = result["estimators"][name]["diagnostics"]["r_trace"]
        assert abs(r_trace["final"] / r0 - 1.0) > 0.01, name
    # the FAUKF's R changes by (1 + alpha^3) an update once its window has filled, so a
    # degree of match reported means R has moved with it
    faukf = result["estimators"]["faukf"]["diagnostics"]
    assert faukf["dom"]["final"] > 0 and faukf["alpha"]["final"] != 0.0


def test_tum_files_hold_exactly_the_ticks_the_errors_were_computed_over(short_run):
    _, out = short_run
    result = json.loads((out / "r.json").read_text())
    times, truth = read_tum(out / "tum" / "truth.tum")
    times_o, odometry = read_tum(out / "tum" / "odometry.tum")
    np.testing.assert_array_equal(times, times_o)
    assert times[-1] == pytest.approx(result["sim_s"])
    np.testing.assert_allclose(np.diff(times), 0.02, atol=1e-6)
    line = (out / "tum" / "truth.tum").read_text().splitlines()[0].split()
    assert len(line) == 8 and line[3] == "0"
    recomputed = error_summary(truth, odometry)
    for key in ("rmse_x", "rmse_y", "rmse_theta", "rmse_pos", "mae_x", "final_error_m"):
        assert recomputed[key] == pytest.approx(result["estimators"]["odometry"][key], abs=2e-6)


def test_recording_verifies_and_holds_the_run(short_run):
    _, out = short_run
    rrd = out / "r.rrd"
    subprocess.run([RERUN, "rrd", "verify", str(rrd)], check=True, capture_output=True,
                   timeout=120)
    rows = recording_entities(rrd)
    result = json.loads((out / "r.json").read_text())
    ticks = round(result["sim_s"] * 50) + 1
    for static in ("/world/map/walls", "/world/map/boxes", "/world/map/landmarks",
                   "/world/truth/path", "/world/route", "/summary", "/world/robot/urdf_mount"):
        assert rows.get(static) == 1, static
    for link in ("base_link", "left_wheel", "right_wheel", "lidar_link"):  # the robot's URDF
        assert rows.get(f"/world/robot/urdf/diffbot/visual_geometries/{link}/visual_0"), link
    for series in ("/world/robot", "/encoders/ds_l", "/encoders/ds_r", "/wheels/left/commanded",
                   "/world/robot/joints/left_wheel_joint",
                   "/world/robot/joints/right_wheel_joint"):  # the URDF's wheels turn
        assert rows.get(series) == ticks, series
    for name in ("odometry", "ekf", "ukf", "faukf", "aukf"):
        assert rows.get(f"/world/{name}/path") == 1, name
        for series in (f"/world/{name}/pose", f"/world/{name}/covariance",
                       f"/errors/position/{name}", f"/errors/heading/{name}", f"/nees/{name}"):
            assert rows.get(series) == ticks, series
    updates = result["lidar"]["scans_with_landmark"]  # the adaptive filters log each one
    for series in ("/diagnostics/faukf/r_trace", "/diagnostics/aukf/r_trace"):
        assert rows.get(series) == updates, series
    # the degree of match exists once the FAUKF's window (20 innovations) has filled
    assert 0 < rows.get("/diagnostics/faukf/dom") == rows.get("/diagnostics/faukf/alpha") < updates
    assert not any(entity.startswith(("/diagnostics/ekf", "/diagnostics/odometry"))
                   for entity in rows)
    scans = result["lidar"]["scans"]
    assert rows.get("/world/lidar/rays") == scans
    assert rows.get("/world/robot/observations") == scans
    assert not list(out.glob(".*.tmp"))


def test_same_scenario_and_seed_give_the_same_numbers(tmp_path):
    for name in ("a", "b"):
        assert main(["run", str(DATA / "short.toml"), "--quiet", "--seed", "11",
                     "--json", str(tmp_path / f"{name}.json")]) == 0
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("a", "b"))
    a.pop("wall_s"), b.pop("wall_s")
    for r in (a, b):
        for e in r["estimators"].values():
            e.pop("cpu_s")
    assert a == b


def test_worlds_show_writes_a_recording_of_the_world(tmp_path, capsys):
    rrd = tmp_path / "office.rrd"
    assert main(["worlds", "show", "office", "--record", str(rrd)]) == 0
    assert "office" in capsys.readouterr().out
    rows = recording_entities(rrd)
    assert rows.get("/world/map/walls") == 1 and rows.get("/world/map/landmarks") == 1


def test_shipped_worlds_validate(capsys):
    assert main(["worlds", "validate", "paper_room", "office", "warehouse"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[1] for line in out] == ["paper_room:", "office:", "warehouse:"]


def test_the_steps_csv_holds_truth_estimates_and_errors(tmp_path):
    assert main(["run", str(DATA / "short.toml"), "--quiet", "--json", str(tmp_path / "r.json"),
                 "--csv", str(tmp_path / "steps.csv"), "--tum", str(tmp_path / "tum")]) == 0
    table = np.genfromtxt(tmp_path / "steps.csv", delimiter=",", names=True)
    times, truth = read_tum(tmp_path / "tum" / "truth.tum")
    _, faukf = read_tum(tmp_path / "tum" / "faukf.tum")
    np.testing.assert_allclose(table["t"], times, atol=1e-6)
    np.testing.assert_allclose(table["true_x"], truth[:, 0], atol=1e-6)
    np.testing.assert_allclose(table["faukf_error_y"], faukf[:, 1] - truth[:, 1], atol=2e-6)
    assert "aukf_error_theta" in table.dtype.names


def test_the_recording_opens_in_its_own_layout(short_run):
    _, out = short_run
    listing = subprocess.run([RERUN, "rrd", "print", "-vvv", str(out / "r.rrd")],
                             capture_output=True, text=True, timeout=120, check=True).stdout
    for view in ("world", "map (from above)", "results", "position error [m]", "dom (faukf)",
                 "alpha (faukf)", "r_trace (faukf, aukf)", "wheel rim speeds [m/s]",
                 "encoder increments [m]", "$origin/plan/**"):  # the tree, not in the 3-D view
        assert view in listing, view


def test_list_names_the_shipped_files_and_every_component(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("scenarios: clutter, crowd, faults, noise_burst, office, paper,")
    assert lines[1] == "worlds: cafe, office, paper_room, rooms, ward, warehouse"
    assert lines[2] == ("calibrations: clutter, crowd, faults, office, paper, paper_literal, "
                        "warehouse")
    assert lines[3:] == ["estimators: odometry, ekf, ukf, faukf, aukf, amcl",
                         "planners: rrtstar, informed_rrtstar, bitstar, prmstar",
                         "controllers: follower",
                         "sensors: encoders, lidar"]


def test_progress_tells_the_planning_then_the_distance_along_the_route(tmp_path):
    from testbed.cli.jobs import run_job

    planned = tmp_path / "planned.toml"  # short.toml, its route planned
    planned.write_text((DATA / "short.toml").read_text().replace("waypoints = [[1.6, 0.4]]\n",
                                                                 ""))
    seen: list[Status] = []
    result, _ = run_job(str(planned), json_path=tmp_path / "r.json", progress=seen.append)
    assert result.summary.goal_reached and len(result.plans) == 1
    assert seen[0] == Status("planning", 0.0, result.scenario.duration_s, 0.0, 0.0)
    driving = [s for s in seen if s.phase == "driving"]
    assert len(driving) == len(seen) - 1 and driving[0].t == 0.0
    route = result.summary.path_length_m
    assert all(s.route_m == route for s in driving)
    along = np.array([s.along_m for s in driving])
    assert along[0] < 0.02 and route - along[-1] < 0.05  # from the start to the goal
    assert np.all(np.diff(along) > -0.005)  # it only moves on (the pose jitters)
    assert status_line(driving[-1]).startswith(f"{along[-1]:5.2f} / {route:.2f} m along the "
                                               "route (")
    assert status_line(seen[0]) == "planning the route"
    lost = Status("relocalising", 20.04, 60.0, 2.5, 6.0)
    assert status_line(lost) == "lost, relocalising at 2.50 m along the route, 20.0 of 60 s " \
        "simulated"
    assert len(status_line(Status("planning", 86_399.0, 86_400.0, 9999.99, 9999.99))) <= 80


def test_an_interrupted_run_leaves_a_valid_recording_up_to_then(tmp_path):
    from testbed.cli.jobs import run_job

    def interrupt_at_two_seconds(status: Status) -> None:
        if status.t >= 2.0:
            raise KeyboardInterrupt

    rrd, json_path = tmp_path / "cut.rrd", tmp_path / "cut.json"
    with pytest.raises(Interrupted, match=f"^the recording up to then is in {rrd}$"):
        run_job(str(DATA / "short.toml"), record=rrd, json_path=json_path,
                progress=interrupt_at_two_seconds)
    subprocess.run([RERUN, "rrd", "verify", str(rrd)], check=True, capture_output=True,
                   timeout=120)
    rows = recording_entities(rrd)
    # the ticks before t = 2 s were complete: the one at 2 s was interrupted half-way
    assert rows.get("/world/robot") == rows.get("/nees/faukf") == 100
    assert rows.get("/world/map/walls") == 1 and rows.get("/summary") == 1
    listing = subprocess.run([RERUN, "rrd", "print", "-vvv", str(rrd)], capture_output=True,
                             text=True, timeout=120, check=True).stdout
    assert "The run was interrupted, at t = 1.98 s" in listing
    assert not json_path.exists() and not list(tmp_path.glob(".*.tmp"))


def test_an_interrupt_is_one_line_naming_what_it_kept(monkeypatch, capsys):
    import testbed.cli.jobs

    def interrupted(*args, **kwargs):
        raise Interrupted("the recording up to then is in cut.rrd")

    monkeypatch.setattr(testbed.cli.jobs, "run_job", interrupted)
    assert main(["run", "paper", "--quiet"]) == 130
    assert capsys.readouterr().err == ("testbed: interrupted; the recording up to then is in "
                                       "cut.rrd\n")


@pytest.mark.parametrize("signum, code, said", [
    (signal.SIGINT, 130, "testbed: interrupted; "),
    (signal.SIGTERM, 143, "testbed: interrupted by SIGTERM; "),
])
def test_a_second_signal_while_the_first_is_handled_is_ignored(monkeypatch, capsys, signum,
                                                               code, said):
    import os

    import testbed.cli.jobs

    finished = []

    def run_job(*args, **kwargs):
        try:
            os.kill(os.getpid(), signum)
            time.sleep(5)  # the handler raises in here
        except KeyboardInterrupt:
            os.kill(os.getpid(), signum)  # a second one, while the recording is finished
            time.sleep(0.2)
            finished.append(True)
            raise Interrupted("the recording up to then is in cut.rrd") from None

    before = {each: signal.getsignal(each) for each in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(testbed.cli.jobs, "run_job", run_job)
    assert main(["run", "paper", "--quiet"]) == code
    assert finished == [True]
    assert capsys.readouterr().err == said + "the recording up to then is in cut.rrd\n"
    assert {each: signal.getsignal(each) for each in before} == before  # put back


def test_a_run_streams_its_recording_to_a_viewer(tmp_path):
    with socket.socket() as probe:  # a free port for a headless Rerun server
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    received = tmp_path / "received.rrd"
    server = subprocess.Popen([RERUN, "--port", str(port), "--save", str(received)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "the Rerun server did not start"
                time.sleep(0.2)
        assert main(["run", str(DATA / "short.toml"), "--quiet", "--json",
                     str(tmp_path / "r.json"), "--connect",
                     f"rerun+http://127.0.0.1:{port}/proxy"]) == 0
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=30)
    result = json.loads((tmp_path / "r.json").read_text())
    rows = recording_entities(received)
    assert rows.get("/world/robot") == round(result["sim_s"] * 50) + 1
    assert rows.get("/summary") == 1


def test_connecting_to_no_viewer_is_one_line_before_the_run(tmp_path, capsys):
    assert main(["run", str(DATA / "short.toml"), "--quiet", "--json", str(tmp_path / "r.json"),
                 "--connect", "rerun+http://127.0.0.1:9/proxy"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("testbed: error: --connect: no Rerun viewer answers at "
                          "rerun+http://127.0.0.1:9/proxy")
    assert len(err.splitlines()) == 1 and not (tmp_path / "r.json").exists()
