"""Sensors as plug-ins: the UWB example runs from outside the repository, the shipped filters
update on its ranges without a change, its estimator uses them alone, its stream is its own;
a sensor that does not fit is one line naming the file and the field."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import testbed
from testbed.cli.main import main
from testbed.config.registry import SENSORS
from testbed.loop.sensing import Sensing, sensors_for
from testbed.sim.simulation import Simulation

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "sensors"


@pytest.fixture(scope="module")
def outside(tmp_path_factory):
    """The example copied to a folder outside the repository and run there as a user would,
    from the command line (its results) and from Python (its readings)."""
    folder = tmp_path_factory.mktemp("mine")
    for item in EXAMPLE.iterdir():
        if item.suffix in (".py", ".toml"):
            shutil.copy(item, folder / item.name)
    done = subprocess.run([sys.executable, "-m", "testbed", "run", "uwb.toml", "--quiet",
                           "--json", "r.json"], cwd=folder, capture_output=True, text=True,
                          timeout=300)
    return folder, done


@pytest.fixture(scope="module")
def in_python(outside):
    """The example's run at seed 0 from Python, in the folder outside the repository."""
    folder, _ = outside
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(folder)
        return testbed.run("uwb.toml", seed=0)


def test_the_example_runs_from_a_folder_outside_the_repository(outside):
    folder, done = outside
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    result = json.loads((folder / "r.json").read_text())
    assert result["goal_reached"] and result["collisions"] == 0
    estimators = result["estimators"]
    assert list(estimators)[-1] == "uwb_only"
    # the UWB ranges alone, with the odometry, keep the pose within 2 cm, nearer than dead
    # reckoning alone (seed 0: 1.70 cm against 2.32 cm)
    assert estimators["uwb_only"]["rmse_pos"] < 0.02
    assert estimators["uwb_only"]["rmse_pos"] < 0.85 * estimators["odometry"]["rmse_pos"]
    assert not estimators["ekf"]["diverged"]


def test_the_shipped_filters_use_the_new_sensor_without_a_change(in_python):
    result = in_python
    uwb = result.readings["uwb"]
    # 10 Hz on a 50 Hz loop: every fifth tick from tick 0
    assert len(uwb) == len(result.times[::5])
    ranges = sum(len(r.measurement) for r in uwb)
    landmarks = sum(len(r.measurement) for r in result.readings["lidar"])
    ekf = result.summary.estimators["ekf"]
    assert ekf.updates + ekf.rejected == ranges + landmarks  # both sensors' items reached it
    uwb_only = result.summary.estimators["uwb_only"]
    assert uwb_only.updates + uwb_only.rejected == ranges  # the lidar's it ignored
    assert 0 < uwb_only.rejected < 0.1 * ranges  # the ranges through an obstacle, gated


def test_a_new_sensor_draws_from_a_stream_of_its_own(in_python, outside):
    # the first scan is taken at tick 0, before anything moves: the lidar's draws are the
    # same with or without the UWB sensor beside it
    paper = testbed.load_scenario("paper")
    with Simulation(paper, 0) as sim:
        alone = Sensing(sensors_for(paper, sim, 0)).read(0, 0.0)
    scans = [r.raw.scan for r in alone if r.sensor == "lidar"]  # every ray, its noise drawn
    assert len(scans) == 1 and scans[0].hit.any()
    np.testing.assert_array_equal(in_python.readings["lidar"][0].raw.scan.ranges,
                                  scans[0].ranges)
    # and the UWB's are its own: the command line's run gave the same results as Python's
    folder, _ = outside
    results = json.loads((folder / "r.json").read_text())
    assert results["estimators"]["uwb_only"]["rmse_pos"] == (
        in_python.summary.estimators["uwb_only"].rmse_pos)


SHORT_ROUTE = "duration_s = 1.0\ngoal = [1.3, 0.4]\nwaypoints = [[0.9, 0.4]]\n"  # plans nothing

SENSOR = """
import numpy as np
from testbed.plugins import Reading

class Mine:
    def __init__(self, setup):
        self.name = setup.name
        self.period = PERIOD
        self.noise = {}

    def read(self, t):
        return Reading(self.name, t)
"""


@pytest.mark.parametrize("table, module, problem", [
    ('name = "lidar"\nclass = "mine:Mine"', SENSOR.replace("PERIOD", "1"),
     "sensors[0].name: 'lidar' is already a sensor of the run"),
    ('class = "mine:Mine"\nrate = 3', SENSOR.replace("PERIOD", "1"),
     "sensors[0].rate: unknown key"),
    ("rate_hz = 3", SENSOR, "sensors[0].name: name a registered sensor, or give its class"),
    ('name = "sonar"', SENSOR, "sensors[0].name: no sensor named 'sonar'"),
    ('class = "mine:Mine"', SENSOR.replace("PERIOD", "0"),
     "sensors.Mine: Mine (mine:Mine): its period must be a whole number of control ticks"),
    ('class = "mine:Mine"', SENSOR.replace("PERIOD", "1").replace("    def read", "    def red"),
     "sensors[0].class: class Mine does not meet the sensor protocol: it has no read()"),
    ('class = "mine:Mine"', SENSOR.replace("PERIOD", "1").replace(
        "self.noise = {}", "self.noise = {'x': [[float('nan')]]}"),
     "its noise must be a table of square, finite R matrices"),
])
def test_a_sensor_that_does_not_fit_is_one_line(tmp_path, capsys, monkeypatch, table, module,
                                                 problem):
    (tmp_path / "mine.py").write_text(module)
    (tmp_path / "s.toml").write_text(textwrap.dedent(f"""
        extends = "paper"
        name = "s"
        {SHORT_ROUTE}
        [[sensors]]
        """) + table + "\n")
    monkeypatch.chdir(tmp_path)
    code = main(["run", "s.toml", "--quiet", "--json", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert problem in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.json").exists()


def test_a_sensor_registered_by_a_script_is_found_by_name(tmp_path, monkeypatch):
    namespace: dict[str, object] = {}
    exec(SENSOR.replace("PERIOD", "25"), namespace)
    SENSORS.register("ticker", namespace["Mine"])
    try:
        (tmp_path / "s.toml").write_text(textwrap.dedent("""
            extends = "paper"
            name = "s"
            duration_s = 2.0
            goal = [1.3, 0.4]
            waypoints = [[0.9, 0.4]]

            [[sensors]]
            name = "ticker"
            """))
        result = testbed.run(tmp_path / "s.toml", seed=0)
    finally:
        SENSORS.unregister("ticker")
    # every 25th tick of the 50 Hz loop, from tick 0 to the run's end
    end = float(result.times[-1])
    assert [r.t for r in result.readings["ticker"]] == pytest.approx(
        [0.5 * i for i in range(int(end / 0.5 + 1e-9) + 1)])
    assert len(result.readings["ticker"]) >= 2
