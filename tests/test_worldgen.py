"""Generated worlds: connected by construction, drawn from their seed alone, with a scenario
across them, inline in a scenario, and drawn anew per seed in a sweep."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import label

from testbed.cli.main import main
from testbed.planning.visibility import shortest_path
from testbed.scenario.loading import load_scenario
from testbed.worlds.footprint import world_footprint
from testbed.worlds.generate import KINDS, ROBOT_CLEARANCE, endpoints, generate, world_document
from testbed.worlds.loading import world_from_document


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_one_free_space_with_its_poles_clear(kind, tmp_path):
    for seed in range(4):
        drawn = generate(kind, seed)
        free = drawn.cells == 0
        assert label(free)[1] == 1, (kind, seed)  # one connected free space
        world = world_from_document(tomllib.loads(world_document(drawn, "w")),
                                    tmp_path / "w.toml")
        assert len(world.landmarks) >= 10 and len(world.boxes) >= 4
        poles = world.landmark_positions()
        obstacles = world_footprint(world, poles=False)
        assert np.min(obstacles.clearance(poles)) >= 0.35 - 1e-9
        start, goal = endpoints(drawn, world, ROBOT_CLEARANCE)
        # the robot, with the planner's margin, gets from one room to the other
        length, _ = shortest_path(world_footprint(world), 0.0427 + 0.08 + 0.01, start[:2], goal)
        assert math.isfinite(length) and length >= math.dist(start[:2], goal)
        assert drawn.regions[0] != drawn.regions[-1]


def test_a_seed_draws_one_world_and_another_seed_another():
    for kind in KINDS:
        assert world_document(generate(kind, 7), "w") == world_document(generate(kind, 7), "w")
        assert world_document(generate(kind, 7), "w") != world_document(generate(kind, 8), "w")
    assert generate("rooms", 0, (12.0, 9.0)).size == (12.0, 9.0)
    assert generate("maze", 0, (6.0, 6.0)).size == pytest.approx((5.1, 5.1))  # whole cells


@pytest.mark.slow
def test_generate_writes_a_world_and_a_scenario_that_drives_to_the_goal(tmp_path, capsys):
    world, scenario = tmp_path / "w" / "rooms.toml", tmp_path / "s" / "across.toml"
    assert main(["worlds", "generate", "--kind", "rooms", "--seed", "1", "--out", str(world),
                 "--scenario", str(scenario)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {world}: a rooms world, 8 x 6 m, ")
    assert 'world = "../w/rooms.toml"' in scenario.read_text()
    out = tmp_path / "r.json"
    assert main(["run", str(scenario), "--quiet", "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results["goal_reached"] and results["collisions"] == 0
    assert results["spl"] > 0.8


@pytest.mark.parametrize("argv, problem", [
    (["--kind", "rooms", "--size", "2", "6"], "--size: each side must be from 3 to 30 m, not 2"),
    (["--kind", "maze", "--seed", "-1"], "--seed: must be a non-negative integer"),
    (["--kind", "maze", "--size", "nan", "6"], "--size: each side must be from 3 to 30 m"),
])
def test_bad_generate_arguments_are_one_line(tmp_path, capsys, argv, problem):
    out = tmp_path / "w.toml"
    assert main(["worlds", "generate", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and problem in err[0], err
    assert not out.exists()


def test_a_scenario_can_ask_for_a_generated_world(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('name = "s"\nworld = { generate = "maze", seed = 2 }\nduration_s = 60\n')
    scenario = load_scenario(path)
    assert scenario.world.name == "maze-seed2"
    start, goal = scenario.start, scenario.goal
    assert math.dist(start[:2], goal) > 2.0  # far apart, in different cells
    again = load_scenario(path, world_seed=5)
    assert again.world.name == "maze-seed5" and again.start != start


@pytest.mark.parametrize("world, extra, field, problem", [
    ('{ generate = "castle" }', "", "world.generate", "must be one of rooms, maze, warehouse"),
    ('{ generate = "rooms", size = [100, 6] }', "", "world.size[0]", "must be from 3 to 30 m"),
    ('{ generate = "rooms", colour = 1 }', "", "world.colour", "unknown key"),
    ('{ generate = "rooms" }', "start = [1, 1, 0]\n", "goal", "give both start and goal"),
])
def test_a_bad_generated_world_is_one_line(tmp_path, capsys, world, extra, field, problem):
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\nworld = {world}\nduration_s = 60\n{extra}')
    assert main(["run", str(path), "--quiet", "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"testbed: error: {path}: {field}: "), err
    assert problem in err[0]


@pytest.mark.slow
def test_a_sweep_can_draw_a_world_per_seed(tmp_path, capsys):
    path = tmp_path / "any.toml"
    path.write_text('name = "any"\nworld = { generate = "warehouse" }\nduration_s = 60\n')
    out = tmp_path / "runs"
    assert main(["sweep", str(path), "--runs", "2", "--jobs", "2", "--out", str(out),
                 "--vary", "world"]) == 0
    worlds = [json.loads((out / f"run-seed{s}.json").read_text())["world"] for s in range(2)]
    assert worlds == ["warehouse-seed0", "warehouse-seed1"]
    fixed = tmp_path / "fixed.toml"
    fixed.write_text(path.read_text() + "start = [1, 1, 0]\ngoal = [8, 5]\n")
    assert main(["sweep", str(fixed), "--runs", "2", "--out", str(tmp_path / "f"),
                 "--vary", "world"]) == 2
    assert "must be left to its generator" in capsys.readouterr().err
    assert main(["sweep", "paper", "--runs", "2", "--out", str(tmp_path / "p"),
                 "--vary", "world"]) == 2
    assert "world: a world drawn anew for every seed (--vary world) must be generated" in \
        capsys.readouterr().err
    assert Path(out / "summary.json").is_file()


def test_a_world_written_to_a_long_or_odd_file_name_takes_a_name_a_world_may_have(tmp_path):
    from testbed.worlds.loading import load_world

    out = tmp_path / ("m" * 150 + "\t.toml")
    assert main(["worlds", "generate", "--kind", "maze", "--out", str(out)]) == 0
    assert load_world(out).name == ("m" * 150 + "_")[:128]


def test_a_scenario_file_whose_name_cannot_name_a_scenario_is_refused_before_anything_is_written(
        tmp_path, capsys):
    out, scenario = tmp_path / "maze.toml", tmp_path / "my maze.toml"
    assert main(["worlds", "generate", "--kind", "maze", "--out", str(out), "--scenario",
                 str(scenario)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"testbed: error: --scenario {scenario}: its file's name names the scenario: "
                   "'my maze' is not a usable name: letters, digits and _ . + -, starting with a "
                   "letter or digit, at most 128 characters (it names the results files)"]
    assert list(tmp_path.iterdir()) == []
