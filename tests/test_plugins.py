"""Plug-ins: a user's estimator, planner and controller, by import path, by entry point and by
registration, run in the same loop as ours and get the same outputs; a plug-in that is not
there or does not fit is one line naming the file and the field."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from testbed.cli.main import main
from testbed.config.registry import ESTIMATORS
from testbed.experiments.sweep import sweep
from testbed.loop.estimation import state_problem
from testbed.loop.run import run_scenario
from testbed.scenario.loading import load_scenario

from .test_cli import recording_entities

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "plugins"


@pytest.fixture(scope="module")
def outside(tmp_path_factory):
    """The example copied to a folder outside the repository, run there as a user would."""
    folder = tmp_path_factory.mktemp("mine")
    for item in EXAMPLE.iterdir():
        if item.suffix in (".py", ".toml"):
            shutil.copy(item, folder / item.name)
    done = subprocess.run([sys.executable, "-m", "testbed", "run", "plugins.toml", "--quiet",
                           "--json", "r.json", "--tum", "tum", "--record", "r.rrd"],
                          cwd=folder, capture_output=True, text=True, timeout=300)
    return folder, done


def test_the_example_runs_from_a_folder_outside_the_repository(outside):
    folder, done = outside
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert "complementary" in done.stdout and "fix_offset_m" in done.stdout
    result = json.loads((folder / "r.json").read_text())
    assert result["planner"] == "astar" and result["planning_s"] > 0
    assert result["goal_reached"] and result["collisions"] == 0
    assert list(result["estimators"])[-1] == "complementary"
    mine = result["estimators"]["complementary"]
    assert mine["updates"] > 20 and 0 < mine["rmse_pos"] < 0.05
    assert mine["nees_mean"] > 0 and mine["final_error_m"] > 0
    assert set(mine["diagnostics"]) == {"fix_offset_m"}
    assert (folder / "tum" / "complementary.tum").is_file()
    rows = recording_entities(folder / "r.rrd")
    ticks = round(result["sim_s"] * 50) + 1
    for series in ("/world/complementary/pose", "/world/complementary/covariance",
                   "/errors/position/complementary", "/nees/complementary"):
        assert rows.get(series) == ticks, series
    assert rows.get("/world/complementary/path") == 1
    # one diagnostic row per scan that saw a landmark
    assert rows.get("/diagnostics/complementary/fix_offset_m") == \
        result["lidar"]["scans_with_landmark"]


def test_the_example_planner_keeps_clear_of_the_inflated_footprint(outside):
    folder, _ = outside
    scenario = load_scenario(folder / "plugins.toml")
    assert scenario.planner.spec.name == "astar"
    assert scenario.planner.spec.params.cell_m == 0.05
    result = run_scenario(scenario)
    plan = result.plans[0].plan
    assert plan.exact and plan.length <= plan.raw_length
    np.testing.assert_allclose(plan.path[0], scenario.start[:2])
    np.testing.assert_allclose(plan.path[-1], scenario.goal)
    cspace = result.cspace
    for a, b in zip(plan.path[:-1], plan.path[1:], strict=True):
        assert cspace.segment_free(tuple(a), tuple(b))


def test_a_plug_in_estimator_can_be_the_one_in_the_loop(outside):
    folder, _ = outside
    scenario = folder / "in_loop.toml"
    scenario.write_text(textwrap.dedent("""
        extends = "paper"
        name = "in_loop"
        [estimators]
        run = ["odometry", "faukf", "complementary"]
        in_loop = "complementary"
        [estimators.complementary]
        class = "complementary:ComplementaryFilter"
        """), encoding="utf-8")
    result = run_scenario(load_scenario(scenario))
    s = result.summary
    assert s.estimator_in_loop == "complementary"
    assert s.goal_reached and s.collisions == 0


@pytest.mark.slow
def test_a_sweep_compares_the_plug_in_with_ours(outside, tmp_path):
    folder, _ = outside
    summary = sweep(folder / "plugins.toml", runs=2, out=tmp_path, jobs=2)
    assert summary.runs == 2
    mine = summary.estimators["complementary"]
    assert np.isfinite(mine.anees) and mine.rmse_pos_mean > 0
    assert set(mine.diagnostics) == {"fix_offset_m"}
    assert "faukf_vs_complementary" in summary.comparisons


PLAIN = """
world = "paper_room"
duration_s = 8.0
start = [0.4, 0.4, 0.0]
goal = [1.6, 0.8]
waypoints = [[1.6, 0.4]]
"""

ENTRY_FILTER = '''
from testbed.estimators import ekf


def make(setup):
    """An installed package's estimator: our EKF under another name."""
    return ekf(setup)
'''


def test_an_installed_package_registers_an_estimator_through_an_entry_point(tmp_path):
    package = tmp_path / "site"
    (package / "my_filters").mkdir(parents=True)
    (package / "my_filters" / "__init__.py").write_text(ENTRY_FILTER, encoding="utf-8")
    info = package / "my_filters-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-filters\nVersion: 1.0\n",
                                   encoding="utf-8")
    (info / "entry_points.txt").write_text("[testbed.estimators]\nmine = my_filters:make\n",
                                           encoding="utf-8")
    scenario = tmp_path / "s.toml"
    scenario.write_text(PLAIN + '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n',
                        encoding="utf-8")
    done = subprocess.run([sys.executable, "-m", "testbed", "run", str(scenario), "--quiet",
                           "--json", str(tmp_path / "r.json")], capture_output=True,
                          text=True, timeout=300, env={"PYTHONPATH": str(package),
                                                       "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "r.json").read_text())
    assert list(result["estimators"]) == ["ekf", "mine"]
    # the same filter on the same stream gives the same numbers, whatever its name
    assert result["estimators"]["mine"]["rmse_pos"] == result["estimators"]["ekf"]["rmse_pos"]


def test_a_script_registers_an_estimator_by_name(write):
    from testbed.estimators import ukf

    path = write("s.toml", PLAIN + '[estimators]\nrun = ["ekf", "scripted"]\nin_loop = "ekf"\n')
    ESTIMATORS.register("scripted", ukf)
    try:
        result = run_scenario(load_scenario(path))
    finally:
        ESTIMATORS.unregister("scripted")
    assert list(result.estimates) == ["ekf", "scripted"]
    assert result.summary.estimators["scripted"].updates > 0


SLOW_CONTROLLER = '''
from dataclasses import dataclass, replace

from testbed.config.types import FollowerParams
from testbed.control.follower import WaypointFollower
from testbed.plugins import param


@dataclass(frozen=True)
class Cautious:
    speed_m_s: float = param(0.4, positive=True)


class CautiousFollower(WaypointFollower):
    """Our follower, at a speed of its own."""

    def __init__(self, setup, params: Cautious) -> None:
        super().__init__(setup, replace(FollowerParams(), speed_m_s=params.speed_m_s))
'''


def test_a_plug_in_s_diagnostics_may_be_numpy_numbers():
    import numpy as np

    from testbed.loop.estimation import diagnostics_of

    class Reporting:
        def diagnostics(self):
            return {"gain": np.float32(0.5), "steps": np.int64(3), "spent": float("nan")}

    assert diagnostics_of(Reporting()) == {"gain": 0.5, "steps": 3.0}


def test_a_plug_in_beside_the_loop_that_is_lost_to_nan_is_null_in_the_results(write):
    import json

    write("filters.py", NOT_A_FILTER)
    scenario = write("scenario.toml", PLAIN.replace("waypoints = [[1.6, 0.4]]\n", "")
                     + '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n'
                     '[estimators.mine]\nclass = "filters:Lost"\n')
    out = scenario.parent / "r.json"
    assert main(["run", str(scenario), "--quiet", "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results["estimators"]["mine"]["rmse_pos"] is None
    assert results["estimators"]["ekf"]["rmse_pos"] < 0.05


def test_a_plug_in_controller_drives_the_robot(write):
    write("cautious.py", SLOW_CONTROLLER)
    fast = run_scenario(load_scenario(write("fast.toml", PLAIN)))
    slow = run_scenario(load_scenario(write("slow.toml", PLAIN + textwrap.dedent("""
        [controller]
        class = "cautious:CautiousFollower"
        speed_m_s = 0.3
        """))))
    assert slow.scenario.controller.spec.name == "CautiousFollower"
    assert slow.summary.goal_reached and fast.summary.goal_reached
    # at 0.3 m/s against 1 m/s, on a 1.6 m route the follower spends speeding up and braking
    assert slow.summary.time_to_goal_s > 1.3 * fast.summary.time_to_goal_s


NOT_A_FILTER = '''
class Halfway:
    """Has predict but no update."""

    def __init__(self, setup):
        self.x = setup.x0

    def predict(self, u):
        pass


class NoCovariance:
    def __init__(self, setup):
        self.x = setup.x0

    def predict(self, u):
        pass

    def update(self, measurement):
        pass


class Broken:
    def __init__(self, setup):
        raise RuntimeError("the filter could not find its calibration")

    def predict(self, u):
        pass

    def update(self, measurement):
        pass


def untyped(setup, params):
    return None


class NoPlan:
    def __init__(self, setup):
        pass

    def plan(self, start, goal, seed):
        return None


class GivesUp:
    def __init__(self, setup):
        self.x = setup.x0
        self.P = setup.P0
        self.ticks = 0

    def predict(self, u):
        self.ticks += 1
        if self.ticks > 20:
            raise ValueError("the filter gave up")

    def update(self, measurement):
        pass


class Reshaped(GivesUp):
    def predict(self, u):
        self.ticks += 1
        if self.ticks > 20:
            self.x = [0.0] * 5


class Lost(GivesUp):
    def predict(self, u):
        self.ticks += 1
        if self.ticks > 20:
            self.x = self.x * float("nan")


class Certain(GivesUp):
    def predict(self, u):
        self.ticks += 1
        if self.ticks > 20:
            self.P = self.P * 0.0


class Talkative(GivesUp):
    def predict(self, u):
        pass

    def diagnostics(self):
        return 5


class Unmapped(NoPlan):
    def plan(self, start, goal, seed):
        raise RuntimeError("no map today")


class EmptyPlan(NoPlan):
    def plan(self, start, goal, seed):
        from testbed.planning.base import Plan

        return Plan(path=[[0.5, float("nan")]])
'''

PLUGIN_CASES = {
    "unknown name": ('[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n',
                     "estimators.run[1]",
                     "no estimator named 'mine' (known: odometry, ekf, ukf, faukf, aukf, amcl); "
                     'for a plug-in, set estimators.mine.class = "module:Class"'),
    "no such module": ('[estimators]\nrun = ["mine"]\nin_loop = "mine"\n'
                       '[estimators.mine]\nclass = "nowhere:Filter"\n',
                       "estimators.mine.class", "no module named 'nowhere' in "),
    "no such class": ('[estimators]\nrun = ["mine"]\nin_loop = "mine"\n'
                      '[estimators.mine]\nclass = "filters:Nothing"\n',
                      "estimators.mine.class", "has no attribute 'Nothing'"),
    "not an import path": ('[estimators]\nrun = ["mine"]\nin_loop = "mine"\n'
                           '[estimators.mine]\nclass = "filters.Halfway"\n',
                           "estimators.mine.class", "is not an import path of the form"),
    "missing a method": ('[estimators]\nrun = ["mine"]\nin_loop = "mine"\n'
                         '[estimators.mine]\nclass = "filters:Halfway"\n',
                         "estimators.mine.class",
                         "class Halfway does not meet the estimator protocol: it has no "
                         "update()"),
    "missing its covariance": ('[estimators]\nrun = ["mine"]\nin_loop = "mine"\n'
                               '[estimators.mine]\nclass = "filters:NoCovariance"\n',
                               "estimators.mine", "is not an estimator: it has no P"),
    "failing to build": ('[estimators]\nrun = ["mine"]\nin_loop = "mine"\n'
                         '[estimators.mine]\nclass = "filters:Broken"\n', "estimators.mine",
                         "RuntimeError: the filter could not find its calibration"),
    "params without a dataclass": ('[estimators]\nrun = ["mine"]\nin_loop = "mine"\n'
                                   '[estimators.mine]\nclass = "filters:untyped"\n',
                                   "estimators.mine.class", "needs a dataclass type annotation"),
    "a key its parameters lack": ('[estimators.faukf]\nwindwo = 10\n', "estimators.faukf.windwo",
                                  "unknown key (did you mean 'window'?)"),
    "a parameter of the wrong type": ('[estimators.faukf]\ndom = 3\n', "estimators.faukf.dom",
                                      "must be a string"),
    "a parameter's own check": ('[estimators.faukf]\nZE = [1.0, 0.6, 1.0, 1.6]\n',
                                "estimators.faukf.ZE", "corners must be ordered"),
    "a hostile estimator name": ('[estimators]\nrun = ["../../x"]\nin_loop = "../../x"\n',
                                 "estimators.run[0]", "is not a usable name"),
    "an unknown planner": ('[planner]\nname = "dijkstra"\n', "planner.name",
                           "no planner named 'dijkstra' (known: rrtstar, informed_rrtstar, "
                           "bitstar, prmstar)"),
    "a planner without plan()": ('[planner]\nclass = "filters:NoCovariance"\n', "planner.class",
                                 "does not meet the planner protocol: it has no plan()"),
    "a planner that returns no plan": ('[planner]\nclass = "filters:NoPlan"\n', "planner",
                                       "NoPlan's plan() returned NoneType, not a "
                                       "testbed.planning.base.Plan"),
    "a planner whose path is not finite": ('[planner]\nclass = "filters:EmptyPlan"\n',
                                           "planner", "EmptyPlan's plan() returned a path with a "
                                           "point that is not finite"),
    "an estimator that raises in the run": (
        '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n[estimators.mine]\n'
        'class = "filters:GivesUp"\n', "estimators.mine", "the plug-in mine raised ValueError: "
        "the filter gave up (in GivesUp.predict, "),
    "an estimator whose x changes shape": (
        '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n[estimators.mine]\n'
        'class = "filters:Reshaped"\n', "estimators.mine", "the plug-in mine: after predict(), "
        "its x and P must have shapes (3,) and (3, 3), not (5,) and (3, 3)"),
    "an estimator in the loop that is lost to NaN": (
        '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "mine"\n[estimators.mine]\n'
        'class = "filters:Lost"\n', "estimators.mine", "the plug-in mine: after predict(), "
        "its estimate is not finite, and the robot drives on it"),
    "an estimator whose P is no covariance": (
        '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n[estimators.mine]\n'
        'class = "filters:Certain"\n', "estimators.mine", "the plug-in mine: after predict(), "
        "its P is not a covariance (symmetric and positive definite)"),
    "diagnostics that are not a table": (
        '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n[estimators.mine]\n'
        'class = "filters:Talkative"\n', "estimators.mine", "the plug-in mine: its "
        "diagnostics() must return a table of numbers by name, not 5"),
    "a planner that raises": ('[planner]\nclass = "filters:Unmapped"\n', "planner",
                              "the plug-in Unmapped raised RuntimeError: no map today (in "
                              "Unmapped.plan, "),
    "a controller's unknown key": ('[controller]\nlookahed_m = 0.3\n', "controller.lookahed_m",
                                   "did you mean 'lookahead_m'?"),
}


@pytest.mark.parametrize("case", sorted(PLUGIN_CASES))
def test_a_plug_in_that_is_not_there_or_does_not_fit_is_one_clear_line(case, write, capsys):
    extra, field, problem = PLUGIN_CASES[case]
    write("filters.py", NOT_A_FILTER)
    # a planner's case plans; the others drive the fixed route, which plans nothing
    plain = PLAIN.replace("waypoints = [[1.6, 0.4]]\n", "") if "planner" in extra else PLAIN
    scenario = write("scenario.toml", plain + extra)
    code = main(["run", str(scenario), "--quiet", "--json", str(scenario.parent / "r.json")])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"testbed: error: {scenario}: {field}: "), lines[0]
    assert problem in lines[0]
    assert not (scenario.parent / "r.json").exists()


def test_a_covariance_asymmetric_only_in_its_round_off_is_a_covariance():
    P = np.diag([1e-4, 1e-4, 3e-4])
    P[0, 2], P[2, 0] = 3.1e-26, 2.2e-26  # what F P F^T leaves where the terms meet
    assert state_problem(SimpleNamespace(x=np.zeros(3), P=P), False) is None
    P[0, 2] = 1e-6  # asymmetry a thousandth of the entries
    assert state_problem(SimpleNamespace(x=np.zeros(3), P=P), False) == (
        "its P is not a covariance (symmetric and positive definite)")
