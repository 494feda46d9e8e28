"""Bad worlds and scenarios: one line naming the file, the field and the problem; exit 2."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from testbed.cli.main import main

GOOD_WORLD = """
[bounds]
min = [0.0, 0.0]
max = [2.0, 2.0]
[[walls]]
from = [1.0, 0.0]
to = [1.0, 1.0]
[[boxes]]
center = [1.5, 1.5]
size = [0.2, 0.2]
[[landmarks]]
id = 1
position = [0.5, 1.5]
"""

GOOD_SCENARIO = """
world = "world.toml"
duration_s = 5.0
start = [0.3, 0.3, 0.0]
goal = [0.5, 0.8]
"""


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _replace(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new)


WORLD_CASES = {
    "syntax error": (lambda w: w + "\n[[landmarks]\n", "", "not valid TOML"),
    "box yaw beyond a turn": (lambda w: _replace(w, "size = [0.2, 0.2]",
                                                 "size = [0.2, 0.2]\nyaw_deg = -720"),
                              "boxes[0].yaw_deg", "must be at least -360"),
    "unknown key deep": (lambda w: _replace(w, "size = [0.2, 0.2]",
                                            "size = [0.2, 0.2]\nhieght = 1"),
                         "boxes[0].hieght", "unknown key (did you mean 'height'?)"),
    "unknown table": (lambda w: w + "\n[floor]\nfriction = 0.5\nmu = 1\n", "floor.mu",
                      "unknown key"),
    "wrong type": (lambda w: _replace(w, "id = 1", 'id = "one"'), "landmarks[0].id",
                   "must be an integer"),
    "non-positive size": (lambda w: _replace(w, "size = [0.2, 0.2]", "size = [0.2, -0.1]"),
                          "boxes[0].size[1]", "must be positive"),
    "zero wall thickness": (lambda w: _replace(w, "to = [1.0, 1.0]",
                                               "to = [1.0, 1.0]\nthickness = 0"),
                            "walls[0].thickness", "must be positive"),
    "duplicate landmark id": (lambda w: w + "[[landmarks]]\nid = 1\nposition = [0.2, 1.8]\n",
                              "landmarks[1].id", "duplicate landmark id 1"),
    "landmark inside a wall": (lambda w: w + "[[landmarks]]\nid = 2\nposition = [1.0, 0.5]\n",
                               "landmarks[1].position", "inside or touches a wall"),
    "bounds beyond ten kilometres": (lambda w: _replace(w, "max = [2.0, 2.0]",
                                                        "max = [1e308, 2.0]"),
                                     "bounds.max[0]", "must lie within +/-10000 m, not 1e+308"),
    "a box larger than the world": (lambda w: _replace(w, "size = [0.2, 0.2]",
                                                       "size = [1e308, 0.2]"),
                                    "boxes[0].size[0]", "must be at most 4 m here, not 1e+308"),
    "a wall thicker than the world": (lambda w: _replace(w, "to = [1.0, 1.0]",
                                                         "to = [1.0, 1.0]\nthickness = 1e308"),
                                      "walls[0].thickness", "must be at most 4 m here"),
    "a name with a NUL": (lambda w: 'name = "a\\u0000b"\n' + w, "name",
                          "must be 1 to 128 printable characters"),
    "a zone named with a line break": (
        lambda w: w + '[[zones]]\nname = "wet\\nfloor"\nmin = [0.1, 0.1]\nmax = [0.5, 0.5]\n'
        'friction = 0.3\n', "zones[0].name", "must be 1 to 128 printable characters"),
    "bounds reversed": (lambda w: _replace(w, "max = [2.0, 2.0]", "max = [2.0, -2.0]"),
                        "bounds.max", "must be greater than min"),
    "unknown furniture": (lambda w: w + '[[furniture]]\nkind = "sofa"\ncenter = [0.5, 0.5]\n',
                          "furniture[0].kind", "must be one of chair, table"),
    "furniture leaving the bounds": (
        lambda w: w + '[[furniture]]\nkind = "table"\ncenter = [1.7, 0.5]\n',
        "furniture[0].center", "outside the bounds"),
    "furniture legs that meet": (
        lambda w: w + '[[furniture]]\nkind = "chair"\ncenter = [0.5, 0.5]\nleg_radius_m = 0.3\n',
        "furniture[0].leg_radius_m", "would meet"),
    "furniture of no size": (
        lambda w: w + '[[furniture]]\nkind = "chair"\ncenter = [0.5, 0.5]\nsize = [0, 0.4]\n',
        "furniture[0].size[0]", "must be positive"),
    "person at one spot": (lambda w: w + "[[people]]\nwaypoints = [[0.3, 0.3]]\n",
                           "people[0].waypoints", "at least two points"),
    "person walking through a box": (
        lambda w: w + "[[people]]\nwaypoints = [[1.2, 1.5], [1.8, 1.5]]\n",
        "people[0].waypoints[1]", "passes within 0.000 m of an obstacle"),
    "person leaving the bounds": (
        lambda w: w + "[[people]]\nwaypoints = [[0.3, 0.3], [0.3, 2.5]]\n",
        "people[0].waypoints[1]", "outside the bounds"),
    "person walking in place": (
        lambda w: w + "[[people]]\nwaypoints = [[0.3, 0.3], [0.3, 0.3]]\n",
        "people[0].waypoints[1]", "must differ from the point before"),
    "person too fast": (
        lambda w: w + "[[people]]\nwaypoints = [[0.3, 0.3], [0.3, 0.8]]\nspeed_m_s = 50\n",
        "people[0].speed_m_s", "at most 5"),
}


@pytest.mark.parametrize("case", sorted(WORLD_CASES))
def test_bad_world_is_one_clear_line(case, write, capsys):
    edit, field, problem = WORLD_CASES[case]
    world = write("world.toml", edit(textwrap.dedent(GOOD_WORLD)))
    scenario = write("scenario.toml", GOOD_SCENARIO)
    for argv in (["worlds", "validate", str(world)], ["run", str(scenario), "--quiet"]):
        code, out, err = _run(argv, capsys)
        assert code == 2
        assert out == "" or out.startswith("ok") is False
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"testbed: error: {world}: {field}")
        assert problem in lines[0]


SCENARIO_CASES = {
    "start outside the bounds": (lambda s: _replace(s, "start = [0.3, 0.3, 0.0]",
                                                    "start = [2.5, 0.3, 0.0]"),
                                 "start", "outside the bounds"),
    "start inside an obstacle": (lambda s: _replace(s, "start = [0.3, 0.3, 0.0]",
                                                    "start = [1.5, 1.5, 0.0]"),
                                 "start", "inside an obstacle"),
    "robot does not fit at the start": (lambda s: _replace(s, "start = [0.3, 0.3, 0.0]",
                                                           "start = [0.97, 0.3, 0.0]"),
                                        "start", "needs more than 0.043 m (the robot's radius"),
    "start heading beyond a turn": (lambda s: _replace(s, "start = [0.3, 0.3, 0.0]",
                                                       "start = [0.3, 0.3, 400.0]"),
                                    "start[2]", "must lie within +/-360 degrees, not 400"),
    "unknown key deep": (lambda s: s + "[lidar]\nray_range_sigma = 0.1\n",
                         "lidar.ray_range_sigma", "did you mean 'ray_range_sigma_m'?"),
    "moved key": (lambda s: s + "[lidar]\nrange_sigma_m = 0.1\n", "lidar.range_sigma_m",
                  "the per-landmark noise is now [lidar.landmark_noise]"),
    "variation word": (lambda s: s + "[robot]\nvariation = \"off\"\n", "robot.variation",
                       'must be "none" or a table of standard deviations, not \'off\''),
    "variation sd": (lambda s: s + "[robot.variation]\nwheel_base_pct = -1\n",
                     "robot.variation.wheel_base_pct", "at least 0"),
    "old torque key": (lambda s: s + "[robot]\nmax_wheel_torque_nm = 0.02\n",
                       "robot.max_wheel_torque_nm", "stall_torque_nm"),
    "scan longer than its period": (lambda s: s + "[lidar]\nscan_time_s = 0.5\n",
                                    "lidar.scan_time_s", "at most 0.2"),
    "dropout above one": (lambda s: s + "[lidar]\nray_dropout = 1.5\n", "lidar.ray_dropout",
                          "at most 1"),
    "variation not a table": (lambda s: s + "[robot]\nvariation = 3\n", "robot.variation",
                              'must be "none" or a table'),
    "wrong type": (lambda s: _replace(s, "duration_s = 5.0", 'duration_s = "long"'), "duration_s",
                   "must be a number"),
    "missing field": (lambda s: _replace(s, "goal = [0.5, 0.8]", ""), "goal",
                      "is required but missing"),
    "missing world file": (lambda s: _replace(s, '"world.toml"', '"nowhere.toml"'), "world",
                           "no such world file"),
    "rates that do not divide": (lambda s: s + "[rates]\ncontrol_hz = 60\n", "rates.control_hz",
                                 "must divide physics_hz"),
    "syntax error": (lambda s: s + "start = [1, 2, 3]\n", "", "not valid TOML"),
    "missing calibration file": (lambda s: s + '[estimators]\ncalibration = "cal.toml"\n',
                                 "estimators.calibration", "no such calibration file"),
    "unknown shipped calibration": (lambda s: s + '[estimators]\ncalibration = "nope"\n',
                                    "estimators.calibration",
                                    "no shipped calibration named 'nope'"),
    "negative wheel base": (lambda s: s + "[estimators.kinematics]\nwheel_base_m = -0.05\n",
                            "estimators.kinematics.wheel_base_m", "must be at least 0.001"),
    "unknown process noise model": (lambda s: s + '[estimators.process_noise]\nmodel = "slip"\n',
                                    "estimators.process_noise.model", "must be one of"),
    "known association without names": (
        lambda s: s + '[lidar]\ndetector = "scan"\n[estimators]\nassociation = "known"\n',
        "estimators.association", '"known" needs names for the poles'),
    "one estimator's known association": (
        lambda s: s + '[lidar]\ndetector = "scan"\n[estimators.ukf]\nassociation = "known"\n',
        "estimators.ukf.association", '"known" needs names for the poles'),
    "unknown association": (lambda s: s + '[estimators]\nassociation = "guess"\n',
                            "estimators.association", "must be one of known, nearest, jcbb"),
    "unknown detector": (lambda s: s + '[lidar]\ndetector = "eyes"\n', "lidar.detector",
                         "must be one of oracle, scan"),
    "pole detector wider than the scan": (
        lambda s: s + '[lidar]\nrays = 11\n[lidar.pole_detector]\nmin_points = 12\n',
        "lidar.pole_detector.min_points", "at most 11"),
    "a scenario's person through a box": (
        lambda s: s + "[[people]]\nwaypoints = [[1.2, 1.5], [1.8, 1.5]]\n",
        "people[0].waypoints[1]", "passes within 0.000 m of an obstacle"),
    "unknown fault": (lambda s: s + '[[faults]]\nkind = "gremlins"\nfrom_s = 1\nto_s = 2\n',
                      "faults[0].kind", "must be one of lidar_blackout"),
    "fault that ends before it begins": (
        lambda s: s + '[[faults]]\nkind = "lidar_blackout"\nfrom_s = 2\nto_s = 1\n',
        "faults[0].to_s", "must be later than from_s"),
    "fault after the run": (
        lambda s: s + '[[faults]]\nkind = "lidar_blackout"\nfrom_s = 9\nto_s = 10\n',
        "faults[0].from_s", "at most 5"),
    "fault with another kind's key": (
        lambda s: s + '[[faults]]\nkind = "lidar_blackout"\nfrom_s = 1\nto_s = 2\nrate_hz = 3\n',
        "faults[0].rate_hz", "unknown key"),
    "fault on a third wheel": (
        lambda s: s + '[[faults]]\nkind = "wheel_stall"\nwheel = "middle"\nfrom_s = 1\n'
        'to_s = 2\n', "faults[0].wheel", "must be one of left"),
    "kidnap turned beyond a turn": (
        lambda s: s + '[[faults]]\nkind = "kidnap"\nat_s = 1\noffset = [0, 0, 400]\n',
        "faults[0].offset[2]", "within +/-360 degrees"),
    "kidnap without its offset": (lambda s: s + '[[faults]]\nkind = "kidnap"\nat_s = 1\n',
                                  "faults[0].offset", "is required"),
    "faults not an array of tables": (lambda s: _replace(s, "duration_s = 5.0",
                                                         "duration_s = 5.0\nfaults = 3"),
                                      "faults", "must be an array of tables"),
    "empty file": (lambda s: "", "", "the file is empty"),
    "unfinished at the end": (lambda s: s + "goal = [1,", "",
                              "(at the end of the document, line 5)"),
    "blank file": (lambda s: "\n   \n", "", "the file is empty"),
    "integer of 4400 digits": (lambda s: s + "seed = " + "9" * 4400 + "\n", "",
                               "an integer of more than 4300 digits"),
    "nested 1000 deep": (lambda s: s + "x = " + "[" * 1000 + "]" * 1000 + "\n", "",
                         "nested too deeply"),
    "integer beyond 64 bits": (lambda s: s + "[estimators.faukf]\nwindow = " + "9" * 20 + "\n",
                               "estimators.faukf.window", "within +/-2^63"),
    "name that climbs out": (lambda s: s + 'name = "../../x/pwned"\n', "name",
                             "is not a usable name"),
    "name with a NUL": (lambda s: s + 'name = "a\\u0000b"\n', "name", "is not a usable name"),
    "name of 300 characters": (lambda s: s + f'name = "{"a" * 300}"\n', "name",
                               "at most 128 characters"),
    "huge alpha": (lambda s: s + "[estimators.sigma_points]\nalpha = 1e200\n",
                   "estimators.sigma_points.alpha", "at most 10"),
    "huge initial sigma": (lambda s: s + "[estimators]\ninitial_sigma = [1e200, 0.01, 1]\n",
                           "estimators.initial_sigma[0]", "at most 1000"),
    "output points by the trillion": (
        lambda s: s + "[estimators.faukf]\noutput_points = 1000000000000\n",
        "estimators.faukf.output_points", "at most 100001"),
    "r_min above r_max": (lambda s: s + "[estimators.faukf]\nr_min_factor = 10.0\n"
                          "r_max_factor = 1.0\n", "estimators.faukf.r_min_factor",
                          "must not exceed r_max_factor"),
    "physics by the gigahertz": (lambda s: s + "[rates]\nphysics_hz = 1000000000\n",
                                 "rates.physics_hz", "at most 20000"),
    "a run too long to hold": (lambda s: _replace(s, "duration_s = 5.0", "duration_s = 80000"),
                               "duration_s", "rows of trace"),
    "watchdog share above one": (lambda s: s + "[estimators.watchdog]\ngated_share = 2\n",
                                 "estimators.watchdog.gated_share", "at most 1"),
    "a cruise speed of 1e308": (lambda s: s + "[controller]\nspeed_m_s = 1e308\n",
                                "controller.speed_m_s", "at most 10"),
    "a planning time of 1e308": (lambda s: s + "[planner]\ntime_s = 1e308\n", "planner.time_s",
                                 "at most 600"),
    "planner iterations by the quintillion": (
        lambda s: s + "[planner]\niterations = 9223372036854775807\n", "planner.iterations",
        "at most 1000000"),
    "a range noise of 1e-300": (lambda s: s + "[estimators]\nrange_sigma_m = 1e-300\n",
                                "estimators.range_sigma_m", "at least 1e-06"),
    "a wheel base of 1e-300": (lambda s: s + "[estimators.kinematics]\nwheel_base_m = 1e-300\n",
                               "estimators.kinematics.wheel_base_m", "at least 0.001"),
    "an alpha universe to 1e308": (
        lambda s: s + "[estimators.faukf]\noutput_range = [-1e308, 1e308]\n",
        "estimators.faukf.output_range[0]", "at least -10"),
    "an unknown estimator alone": (lambda s: s + '[estimators]\nrun = ["nosuch"]\n',
                                   "estimators.run[0]", "no estimator named 'nosuch'"),
    "watchdog unknown key": (lambda s: s + "[estimators.watchdog]\nwindow = 3\n",
                             "estimators.watchdog.window", "did you mean 'window_scans'?"),
}


@pytest.mark.parametrize("case", sorted(SCENARIO_CASES))
def test_bad_scenario_is_one_clear_line(case, write, capsys):
    edit, field, problem = SCENARIO_CASES[case]
    write("world.toml", GOOD_WORLD)
    scenario = write("scenario.toml", edit(textwrap.dedent(GOOD_SCENARIO)))
    code, out, err = _run(["run", str(scenario), "--quiet", "--json",
                           str(scenario.parent / "r.json")], capsys)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"testbed: error: {scenario}: {field}")
    assert problem in lines[0]
    assert not (scenario.parent / "r.json").exists()


def test_missing_scenario_file_and_unknown_name(tmp_path, capsys):
    code, _, err = _run(["run", str(tmp_path / "absent.toml")], capsys)
    assert code == 2
    assert err.strip() == f"testbed: error: {tmp_path / 'absent.toml'}: no such scenario file"
    code, _, err = _run(["run", "no_such_scenario"], capsys)
    assert code == 2
    assert "no shipped scenario named 'no_such_scenario'" in err
    assert "paper" in err


def test_the_installed_command_prints_no_traceback(write):
    write("world.toml", GOOD_WORLD)
    scenario = write("scenario.toml", GOOD_SCENARIO + "[robot]\nwheel_friction = -1\n")
    done = subprocess.run([sys.executable, "-m", "testbed", "run", str(scenario)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr == (f"testbed: error: {scenario}: robot.wheel_friction: "
                           "must be positive, not -1\n")


def test_a_urdf_that_is_not_the_robot_is_one_clear_line(write):
    write("world.toml", GOOD_WORLD)
    bad = write("bad.urdf", "<robot name='x'><link name='base_link'/></robot>")
    broken = write("broken.urdf", "<robot name='x'><link")
    for urdf, problem in ((bad, "the robot needs the joints left_wheel_joint"),
                          (broken, "PyBullet cannot load this URDF")):
        scenario = write("scenario.toml", GOOD_SCENARIO + f'[robot]\nurdf = "{urdf.name}"\n')
        done = subprocess.run([sys.executable, "-m", "testbed", "run", str(scenario)],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2
        assert done.stdout == ""
        lines = done.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"testbed: error: {urdf}: {problem}")


def test_viewing_a_recording_that_is_not_there_is_one_clear_line(tmp_path, capsys):
    assert main(["view", str(tmp_path / "none.rrd")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"testbed: error: {tmp_path / 'none.rrd'}: no such recording")


def test_viewing_without_a_display_is_one_clear_line(tmp_path, capsys, monkeypatch):
    rrd = tmp_path / "r.rrd"
    rrd.write_bytes(b"not looked at")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, out, err = _run(["view", str(rrd)], capsys)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "the viewer needs a display" in lines[0]


def test_the_command_loads_the_simulation_only_once_it_runs():
    """So that a Ctrl-C while numpy and PyBullet load is caught like any other: one line."""
    import subprocess
    import sys

    loaded = subprocess.run([sys.executable, "-c", "import sys, testbed.cli.main; print("
                             "[m for m in ('numpy', 'pybullet', 'testbed.loop.run') "
                             "if m in sys.modules])"], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert loaded == "[]"


@pytest.mark.parametrize("outputs, flag, problem", [
    (["--json", "{scenario}"], "--json {scenario}", "is the scenario file"),
    (["--record", "{world}", "--json", "r.json"], "--record {world}", "is the world file"),
    (["--json", "same", "--csv", "same"], "--csv same", "is also --json's file"),
    (["--json", "r.json", "--record", "r.json"], "--record r.json", "is also --json's file"),
])
def test_an_output_may_not_replace_an_input_or_another_output(write, capsys, monkeypatch,
                                                              outputs, flag, problem):
    world = write("world.toml", GOOD_WORLD)
    scenario = write("scenario.toml", GOOD_SCENARIO)
    monkeypatch.chdir(scenario.parent)
    before = {p: p.read_bytes() for p in (world, scenario)}
    argv = [a.format(scenario=scenario, world=world) for a in outputs]
    code, out, err = _run(["run", str(scenario), "--quiet", *argv], capsys)
    assert code == 2 and out == ""
    assert err.strip() == (f"testbed: error: {flag.format(scenario=scenario, world=world)}: "
                           f"{problem}; each output needs a file of its own")
    assert {p: p.read_bytes() for p in before} == before
    assert sorted(p.name for p in scenario.parent.iterdir()) == ["scenario.toml", "world.toml"]


def test_a_name_too_long_to_write_is_one_line(write, capsys, tmp_path):
    write("world.toml", GOOD_WORLD)
    scenario = write("scenario.toml", GOOD_SCENARIO)
    for target, problem in ((tmp_path / ("a" * 245 + ".json"),
                             "the file's name is longer than the 241 bytes it may have here"),
                            (tmp_path / ("d" * 256) / "r.json",
                             "a folder's name is longer than 255 bytes")):
        code, _, err = _run(["run", str(scenario), "--quiet", "--json", str(target)], capsys)
        assert code == 2
        assert err.strip() == f"testbed: error: {target}: cannot write: {problem}"


def test_a_file_that_cannot_be_made_names_itself_not_its_temporary(tmp_path):
    from testbed.outputs.export import write_json

    (tmp_path / "plain").write_text("a file, not a folder")
    target = tmp_path / "plain" / "r.json"
    with pytest.raises(OSError) as raised:
        write_json(target, {"a": 1})
    assert raised.value.filename == str(target)


def test_numbers_that_are_not_finite_are_written_as_null(tmp_path):
    import json

    from testbed.outputs.export import write_json

    target = tmp_path / "r.json"
    write_json(target, {"a": float("nan"), "b": [float("inf"), 1.5, 2], "c": {"d": -1e400}})

    def refuse(token: str) -> None:
        raise AssertionError(f"{token} is not JSON")

    assert json.loads(target.read_text(), parse_constant=refuse) == {
        "a": None, "b": [None, 1.5, 2], "c": {"d": None}}


@pytest.mark.parametrize("argv, problem", [
    (["run", "--seed", "abc"], "argument --seed: invalid int value: 'abc' "
                               "(see `testbed run --help`)"),
    (["frobnicate"], "argument COMMAND: invalid choice: 'frobnicate'"),
    (["compare", "a", "b", "--alpha", "x"], "argument --alpha: invalid float value: 'x'"),
])
def test_a_command_line_argparse_refuses_is_one_line(capsys, argv, problem):
    with pytest.raises(SystemExit) as raised:
        main(argv)
    assert raised.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"testbed: error: {problem}"), err


def test_a_viewer_address_that_is_not_a_url_is_one_line(capsys):
    code, _, err = _run(["run", "--connect", "garbage://", "--quiet"], capsys)
    assert code == 2
    assert err.strip().startswith("testbed: error: --connect: 'garbage://' is not a Rerun "
                                  "viewer's URL, such as rerun+http://")


def test_a_sweep_s_tum_folder_that_is_a_file_is_refused_before_it_runs(tmp_path, capsys):
    (tmp_path / "F").write_text("a file")
    code, _, err = _run(["sweep", "paper", "--runs", "1", "--out", str(tmp_path / "o"),
                         "--tum", str(tmp_path / "F")], capsys)
    assert code == 2
    assert err.strip() == f"testbed: error: {tmp_path / 'F'}: cannot write: it is a file, not a "\
                          "directory"
    assert not (tmp_path / "o").exists()


def test_a_goal_where_the_robot_starts_is_reached_where_it_stands(write, capsys):
    import json

    write("world.toml", GOOD_WORLD)
    scenario = write("scenario.toml", _replace(GOOD_SCENARIO, "goal = [0.5, 0.8]",
                                               "goal = [0.3, 0.3]"))
    out = scenario.parent / "r.json"
    code, _, err = _run(["run", str(scenario), "--quiet", "--json", str(out)], capsys)
    assert code == 0, err
    results = json.loads(out.read_text())
    assert results["goal_reached"] and results["distance_m"] < 0.01
