"""Planning: paths that keep clear of the inflated footprint, reproducible from the seed, and
start/goal problems reported before anything moves."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from testbed.cli.main import main
from testbed.config import registry, resources
from testbed.config.registry import PLANNERS
from testbed.core.geometry import path_length
from testbed.loop.navigation import configuration_space
from testbed.loop.run import run_scenario
from testbed.planning.base import TAUT_SLACK, PlannerSetup, plan_seed, pull_taut
from testbed.planning.cspace import ConfigurationSpace
from testbed.planning.visibility import shortest_path_length
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.worlds.footprint import Circle, Footprint, Rectangle, world_footprint

from .conftest import shipped_run
from .test_cli import recording_entities

ROBOT_RADIUS = 0.0427  # [m] what PyBullet reports for diffbot (tests/test_robot.py)


def plan(cspace, start, goal, spec, seed):
    """One plan with the planner a scenario names, as the navigation stage makes it."""
    return registry.build(spec.factory, PlannerSetup(cspace), spec.params).plan(start, goal, seed)


def _sample(path: np.ndarray, step: float = 0.001) -> np.ndarray:
    points = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        points.append(a + np.linspace(0, 1, n + 1)[1:, None] * (b - a))
    return np.concatenate(points)


@pytest.mark.parametrize("name", resources.shipped_names("scenario"))
def test_planned_paths_keep_out_of_the_inflated_footprint(name):
    run = shipped_run(name, 0)  # its first plan is the one the planner makes at the start
    scenario, cspace, result = run.scenario, run.cspace, run.plans[0].plan
    assert cspace is not None and cspace.inflation == pytest.approx(
        ROBOT_RADIUS + scenario.planner.margin, abs=1e-4)
    assert result.exact
    np.testing.assert_allclose(result.path[0], scenario.start[:2])
    np.testing.assert_allclose(result.path[-1], scenario.goal)
    points = _sample(result.path)  # every millimetre along the path
    footprint = world_footprint(scenario.world)
    assert footprint.distance(points).min() > cspace.inflation
    assert footprint.inside_bounds(points, cspace.inflation).all()
    assert result.length <= result.raw_length + 1e-9
    assert len(result.tree) > 100


@pytest.mark.slow
def test_the_same_seed_gives_the_same_path_and_another_seed_another():
    scenario = load_scenario(find_scenario("paper"))
    cspace = configuration_space(scenario, ROBOT_RADIUS)
    runs = [plan(cspace, scenario.start[:2], scenario.goal, scenario.planner.spec, seed)
            for seed in (plan_seed(3, 0), plan_seed(3, 0), plan_seed(4, 0))]
    np.testing.assert_array_equal(runs[0].path, runs[1].path)
    np.testing.assert_array_equal(runs[0].tree, runs[1].tree)
    assert runs[0].path.shape != runs[2].path.shape or not np.allclose(runs[0].path, runs[2].path)


@pytest.mark.parametrize("name", sorted(PLANNERS.shipped))
def test_every_shipped_planner_finds_a_clear_path(name):
    scenario = load_scenario(find_scenario("paper_route4"))
    spec = scenario.planner.spec
    found = PLANNERS.resolve(name, None, scenario.path.parent)
    spec = dataclasses.replace(spec, name=name, factory=found.factory,
                               params=dataclasses.replace(spec.params, iterations=1500))
    cspace = configuration_space(scenario, ROBOT_RADIUS)
    result = plan(cspace, scenario.start[:2], scenario.goal, spec, plan_seed(1, 0))
    assert result.exact and result.iterations == 1500
    assert world_footprint(scenario.world).distance(_sample(result.path)).min() > cspace.inflation
    straight = float(np.linalg.norm(np.subtract(scenario.goal, scenario.start[:2])))
    assert straight <= result.length < 2.0 * straight  # quality is benchmarks/planning.py's


def test_rrtstar_samples_informed_and_rewires_by_radius_as_its_settings_say():
    # each setting reaches OMPL: the four combinations grow four different trees
    scenario = load_scenario(find_scenario("paper"))
    spec = scenario.planner.spec
    assert not spec.params.informed and spec.params.k_nearest  # the defaults: as OMPL's
    cspace = configuration_space(scenario, ROBOT_RADIUS)
    trees = {}
    for informed, k_nearest in itertools.product((True, False), repeat=2):
        params = dataclasses.replace(spec.params, iterations=3000, informed=informed,
                                     k_nearest=k_nearest)
        result = plan(cspace, scenario.start[:2], scenario.goal,
                      dataclasses.replace(spec, params=params), plan_seed(2, 0))
        assert result.exact and result.iterations == 3000
        trees[informed, k_nearest] = result.tree
    for a, b in itertools.combinations(trees.values(), 2):
        assert a.shape != b.shape or not np.array_equal(a, b)


def test_informed_rrtstar_plans_a_goal_where_it_starts():
    # OMPL's informed sampler has no ellipse when start and goal are one point: not asked for
    scenario = load_scenario(find_scenario("paper"))
    spec = scenario.planner.spec
    params = dataclasses.replace(spec.params, iterations=50, informed=True)
    cspace = configuration_space(scenario, ROBOT_RADIUS)
    start = (float(scenario.start[0]), float(scenario.start[1]))
    result = plan(cspace, start, start, dataclasses.replace(spec, params=params), plan_seed(0, 0))
    assert result.exact and result.length == 0.0


@pytest.mark.slow
def test_rrtstar_comes_within_two_percent_of_the_shortest_path_on_the_hardest_route():
    # paper_route4 threads between poles; with 4000 iterations and OMPL's simplification only
    # (before the taut pass), RRT*'s paths at these seeds were 8.5% and 3.5% longer
    scenario = load_scenario(find_scenario("paper_route4"))
    cspace = configuration_space(scenario, ROBOT_RADIUS)
    shortest = shortest_path_length(cspace, scenario.start[:2], scenario.goal)
    for run in range(2):
        result = plan(cspace, scenario.start[:2], scenario.goal, scenario.planner.spec,
                      plan_seed(run, 0))
        assert shortest <= result.length <= 1.02 * shortest


@pytest.mark.slow
def test_taut_false_leaves_the_path_as_ompl_simplified_it():
    scenario = load_scenario(find_scenario("paper_route2"))
    cspace = configuration_space(scenario, ROBOT_RADIUS)
    spec = scenario.planner.spec
    loose = dataclasses.replace(spec, params=dataclasses.replace(spec.params, taut=False))
    taut, simplified = (plan(cspace, scenario.start[:2], scenario.goal, s, plan_seed(0, 0))
                        for s in (spec, loose))
    np.testing.assert_array_equal(taut.raw, simplified.raw)  # the same tree and solution
    np.testing.assert_allclose(pull_taut(simplified.path, cspace), taut.path)
    assert taut.length < simplified.length - 0.02


POLE = Footprint((0.0, 0.0), (4.0, 2.0), rectangles=(), circles=(Circle((2.0, 1.0), 0.2),))


def _around_pole(distance: float, radius: float) -> float:
    """The shortest way past a disc of ``radius`` between two points ``distance`` from its
    centre on opposite sides: a tangent, an arc, a tangent."""
    return (2.0 * math.sqrt(distance**2 - radius**2)
            + radius * (math.pi - 2.0 * math.acos(radius / distance)))


def test_the_visibility_graph_finds_the_shortest_way_past_a_pole_and_none_through_a_wall():
    cspace = ConfigurationSpace(POLE, 0.1)
    exact = _around_pole(1.5, 0.2 + cspace.inflation + cspace.margin)
    # tangent, arc, tangent: exactly
    assert shortest_path_length(cspace, (0.5, 1.0), (3.5, 1.0)) == pytest.approx(exact, 1e-12)
    assert shortest_path_length(cspace, (0.5, 0.3), (3.5, 0.3)) == pytest.approx(3.0)
    wall = Rectangle((2.0, 1.0), (0.05, 1.0), 0.0)  # from the bottom edge to the top
    walled = Footprint((0.0, 0.0), (4.0, 2.0), rectangles=(wall,), circles=())
    assert shortest_path_length(ConfigurationSpace(walled, 0.1), (0.5, 1.0),
                                (3.5, 1.0)) == math.inf


def test_a_path_pulled_taut_wraps_a_pole_as_tightly_as_the_shortest_way_past_it():
    cspace = ConfigurationSpace(POLE, 0.1)
    detour = np.array([[0.5, 1.0], [1.2, 1.7], [2.0, 1.8], [2.9, 1.6], [3.5, 1.0]])
    taut = pull_taut(detour, cspace)
    np.testing.assert_array_equal(taut[[0, -1]], detour[[0, -1]])
    need = 0.2 + cspace.inflation + cspace.margin
    assert _around_pole(1.5, need) <= path_length(taut)
    assert path_length(taut) <= 1.001 * _around_pole(1.5, need + TAUT_SLACK)
    assert (taut[:, 1] >= 1.0).all()  # still over the pole, the side it was given
    for a, b in itertools.pairwise(map(tuple, taut)):
        assert cspace.segment_free(a, b) and cspace.segment_free(b, a)


def test_pulling_taut_leaves_a_straight_path_and_the_ends_alone():
    cspace = ConfigurationSpace(POLE, 0.1)
    straight = np.array([[0.5, 0.3], [2.0, 0.3], [3.5, 0.3]])
    np.testing.assert_allclose(pull_taut(straight, cspace), straight[[0, -1]])
    pulled = pull_taut(np.array([[0.5, 0.3], [3.5, 0.3]]), cspace)
    np.testing.assert_array_equal(pulled, [[0.5, 0.3], [3.5, 0.3]])


DIVIDED = """
[bounds]
min = [0.0, 0.0]
max = [2.0, 1.0]
[[walls]]
from = [1.0, 0.0]
to = [1.0, 1.0]
[[landmarks]]
id = 1
position = [0.5, 0.8]
"""


@pytest.mark.parametrize("start, goal, field, problem", [
    ([0.5, 0.5, 0.0], [1.5, 0.5], "goal", "cannot be reached from the start"),
    ([0.95, 0.5, 0.0], [0.3, 0.3], "start",  # touches the wall
     "too close to an obstacle or the edge: clearance 0.025 m, needs more than 0.043 m (the "
     "robot's radius"),
    ([0.9, 0.5, 0.0], [0.3, 0.3], "start",  # the margin
     "too close to an obstacle or the edge: clearance 0.075 m, needs more than 0.130 m (the "
     "robot's radius plus planner.margin_m)"),
    ([0.5, 0.5, 0.0], [0.85, 0.5], "goal", "clearance 0.125 m, needs more than 0.130 m"),
])
def test_start_and_goal_problems_are_one_line_before_anything_moves(write, capsys, start, goal,
                                                                       field, problem):
    write("world.toml", DIVIDED)
    scenario = write("scenario.toml", f'world = "world.toml"\nduration_s = 5.0\n'
                                      f"start = {start}\ngoal = {goal}\n")
    code = main(["run", str(scenario), "--quiet", "--json", str(scenario.parent / "r.json")])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"testbed: error: {scenario}: {field}: ")
    assert problem in lines[0]
    assert not (scenario.parent / "r.json").exists()


@pytest.mark.slow
def test_a_planned_run_reports_the_plan_and_records_it(tmp_path):
    out = tmp_path
    done = subprocess.run([sys.executable, "-m", "testbed", "run", "paper_route3", "--quiet",
                           "--json", str(out / "r.json"), "--record", str(out / "r.rrd")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # no OMPL log lines, no nanobind "leaked" complaints
    result = json.loads((out / "r.json").read_text())
    assert result["planner"] == "rrtstar" and result["replans"] == 0
    assert result["goal_reached"] is True and result["collisions"] == 0
    assert 0 < result["time_to_goal_s"] <= result["sim_s"]
    assert 3.2 <= result["path_length_m"] <= result["path_length_raw_m"] < 3.5
    assert result["planning_s"] > 0
    assert ROBOT_RADIUS < result["min_clearance_m"] < 0.5
    rows = recording_entities(out / "r.rrd")
    for entity in ("/world/plan/footprint", "/world/plan/tree", "/world/route"):
        assert rows.get(entity) == 1, entity
    assert rows.get("/world/controller/target") == round(result["sim_s"] * 50) + 1


@pytest.mark.slow
def test_a_robot_thrown_off_its_path_replans_and_still_arrives():
    # on the wet corner the slip throws this run off its path; it replans from its estimate
    result = run_scenario(load_scenario(find_scenario("slippery")), seed=3)
    s = result.summary
    assert s.replans >= 1 and len(result.plans) == s.replans + 1
    assert all(r.t > 0 for r in result.plans[1:])
    assert s.goal_reached and s.collisions == 0
