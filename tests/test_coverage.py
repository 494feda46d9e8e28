"""Landmark coverage along a route (``testbed worlds check`` and ``worlds show --scenario``):
the poses along a route, which poles the lidar sees from them, the window statistics, the
poles the robot may brush, and the commands."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import textwrap

import numpy as np
import pytest

from testbed.cli.jobs import first_route, route_check
from testbed.cli.main import main
from testbed.config.types import LidarConfig
from testbed.evaluation.coverage import (
    MAX_GAP_S,
    MIN_SHARE,
    CoverageLimits,
    LidarMount,
    coverage_lines,
    coverage_problems,
    near_poles,
    poles_in_view,
    pose_times,
    route_coverage,
    route_poses,
    window_coverage,
)
from testbed.worlds.loading import load_world

from .conftest import RERUN, recording_entities, shipped_run

LIDAR = LidarConfig(math.radians(90.0), 0.5, 91, ())  # the paper's: 90 degrees, 0.5 m, 91 rays
AT_AXLE = LidarMount(0.0, 0.0, 0.045)
RADIUS = 0.0427  # [m] about the shipped robot's


def _world(write, body: str, bounds: str = "min = [-1.0, -1.0]\nmax = [11.0, 3.0]"):
    return load_world(write("w.toml", f"[bounds]\n{bounds}\n" + textwrap.dedent(body)))


def _poles(*where: tuple[float, float]) -> str:
    return "".join(f"[[landmarks]]\nid = {i + 1}\nposition = [{x}, {y}]\n"
                   for i, (x, y) in enumerate(where))


# -- the poses along a route ----------------------------------------------------------------


def test_poses_run_along_each_segment_and_turn_on_the_spot_at_corners():
    poses, along = route_poses([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], spacing=0.1)
    assert len(poses) == 10 + 45 + 10 + 1  # 10 a segment, the 90 degree turn in 2 degree steps
    assert np.allclose(poses[-1], [1.0, 1.0, math.pi / 2]) and along[-1] == pytest.approx(2.0)
    corner = poses[10:55]
    assert np.allclose(corner[:, :2], [1.0, 0.0]) and np.allclose(along[10:55], 1.0)
    assert np.all(np.diff(corner[:, 2]) > 0) and corner[0, 2] == 0.0
    assert np.all(np.diff(along) >= 0)


def test_turns_take_time_at_the_turn_rate():
    poses, along = route_poses([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], spacing=0.1,
                               start_heading=math.pi)  # half a turn first
    times = pose_times(poses, along, 0.5, math.pi / 2)
    assert times[-1] == pytest.approx(2 / 0.5 + 1.5 * math.pi / (math.pi / 2))
    assert np.all(np.diff(times) > 0)
    assert pose_times(poses, along, 0.5)[-1] == pytest.approx(4.0)  # no turn rate: no time


def test_a_stretch_without_a_pole_through_a_turn_is_timed_with_it(write):
    # an L-shaped route through an empty world: the whole route is one stretch, 2 m long
    world = _world(write, _poles((9.0, 2.5)))
    c = route_coverage([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], world, LIDAR, AT_AXLE, RADIUS, 1.0,
                       turn_rate=math.radians(90.0))
    assert c.duration_s == pytest.approx(3.0) and c.longest_gap_s == pytest.approx(3.0)
    assert c.longest_gap_m == pytest.approx(2.0) and c.gap_to_xy == (1.0, 1.0)
    assert c.share == 0.0 and c.poles_seen == ()
    assert "3.00 s, 2.00 m from (0.00, 0.00) to (1.00, 1.00)" in coverage_lines(c)[2]
    turning = dataclasses.replace(c, gap_from_m=1.0, gap_to_m=1.0, gap_from_xy=(1.0, 0.0))
    assert "3.00 s, turning on the spot at (1.00, 0.00)" in coverage_lines(turning)[2]


def test_poses_begin_with_the_turn_from_the_start_heading_the_short_way():
    poses, _ = route_poses([(0.0, 0.0), (1.0, 0.0)], spacing=0.5, start_heading=math.radians(80))
    turn = poses[:40, 2]
    assert turn[0] == pytest.approx(math.radians(80)) and np.all(np.diff(turn) < 0)
    assert np.allclose(poses[40:, 2], 0.0) and len(poses) == 40 + 2 + 1


# -- which poles the lidar sees ---------------------------------------------------------------


@pytest.mark.parametrize("pole, seen", [
    ((0.3, 0.1), True),  # 18 degrees off the heading, 0.3 m away
    ((0.0, 0.3), False),  # beside the robot, outside the 90 degree field of view
    ((0.3, 0.3), False),  # on the edge of the field of view: not whole in it
    ((0.3, 0.25), True),  # its edge 2 degrees inside it
    ((0.25, 0.23), False),  # its edge at 46 degrees: cut by the edge
    ((0.51, 0.0), True),  # its surface 0.49 m away: in range
    ((0.55, 0.0), False),  # 0.53 m: out of range
    ((-0.3, 0.0), False),  # behind
])
def test_a_pole_is_seen_whole_in_the_field_of_view_and_in_range(write, pole, seen):
    world = _world(write, _poles(pole))
    assert poles_in_view(world, LIDAR, [(0.0, 0.0)], [0.0], 0.045)[0, 0] == seen


def test_a_pole_behind_a_wall_a_box_or_another_pole_is_not_seen(write):
    pole = _poles((0.4, 0.0))
    wall = "[[walls]]\nfrom = [0.2, -0.5]\nto = [0.2, 0.5]\n"
    box = "[[boxes]]\ncenter = [0.2, 0.0]\nsize = [0.05, 0.3]\nyaw_deg = 30\n"
    low_box = "[[boxes]]\ncenter = [0.2, 0.0]\nsize = [0.05, 0.3]\nheight = 0.03\n"
    for body, seen in ((pole, True), (pole + wall, False), (pole + box, False),
                       (pole + low_box, True)):  # the rays pass over a box lower than the lidar
        assert poles_in_view(_world(write, body), LIDAR, [(0.0, 0.0)], [0.0], 0.045)[0, 0] == seen
    both = _world(write, _poles((0.4, 0.0), (0.2, 0.0)))
    assert poles_in_view(both, LIDAR, [(0.0, 0.0)], [0.0], 0.045)[0].tolist() == [False, True]


def test_a_pole_partly_hidden_is_not_seen(write):
    # a wall's end covers the pole's left edge: the lidar would bend its bearing; not seen
    world = _world(write, _poles((0.4, 0.0)) + "[[walls]]\nfrom = [0.2, 0.008]\nto = [0.2, 1.0]"
                   "\nthickness = 0.01\n")
    assert not poles_in_view(world, LIDAR, [(0.0, 0.0)], [0.0], 0.045)[0, 0]


def test_the_prediction_sees_what_the_real_lidar_saw_in_a_shipped_run():
    run = shipped_run("paper", 0)
    origins = np.array([record.scan.origin for record in run.scans])
    headings = np.array([record.scan.heading for record in run.scans])
    world = run.scenario.world
    seen = poles_in_view(world, run.scenario.lidar, origins[:, :2], headings,
                         float(origins[0, 2]))
    ids = np.array([m.id for m in world.landmarks])
    same = [set(ids[row].tolist()) == set(record.observations.ids.tolist())
            for row, record in zip(seen, run.scans, strict=True)]
    assert sum(len(record.observations) for record in run.scans) > 30
    assert np.mean(same) >= 0.9  # ray noise and dropouts may lose a pole on the edge of view


# -- the statistics ---------------------------------------------------------------------------


def test_window_statistics_by_hand():
    w = window_coverage([0.5, 3.0], 4.0)
    assert w.windows == 15  # windows begin at 0, 0.2, ... 2.8
    assert w.share == pytest.approx(7 / 15)  # 0.5 in those from 0, 0.2, 0.4; 3.0 from 2.2 on
    assert (w.longest_gap_s, w.gap_from_s, w.gap_to_s) == pytest.approx((2.5, 0.5, 3.0))
    never = window_coverage([], 4.0)
    assert never.share == 0.0 and (never.gap_from_s, never.gap_to_s) == (0.0, 4.0)
    short = window_coverage([0.3], 0.8)
    assert short.windows == 1 and short.share == 1.0 and short.longest_gap_s == 0.5


def test_window_statistics_are_those_the_shipped_test_computed():
    rng = np.random.default_rng(4)
    for _ in range(20):
        end = float(rng.uniform(2.0, 30.0))
        seen = np.sort(rng.uniform(0.0, end, rng.integers(0, 40)))
        w = window_coverage(seen, end)
        gaps = np.diff(np.concatenate([[0.0], seen, [end]]))  # the test's own code, before
        starts = np.arange(0.0, end - 1.0, 0.2)
        covered = [np.any((seen >= a) & (seen < a + 1.0)) for a in starts]
        assert w.longest_gap_s == pytest.approx(gaps.max())
        assert w.share == pytest.approx(np.mean(covered))


def test_coverage_of_a_straight_route_past_one_pole_by_hand(write):
    # a 360 degree lidar that needs one ray on a pole, on the axle: the pole 0.3 m beside the
    # route is seen while its centre is within range + radius = 0.52 m, from x = 4 - 0.4247 to
    # 4 + 0.4247 (sqrt(0.52^2 - 0.3^2)); at 1 m/s that is 3.575 s to 4.425 s of 10 s
    world = _world(write, _poles((4.0, 1.3)))
    lidar = LidarConfig(2 * math.pi, 0.5, 721, (), min_hits=1)
    c = route_coverage([(0.0, 1.0), (10.0, 1.0)], world, lidar, AT_AXLE, RADIUS, 1.0)
    times = c.along_m[c.in_view]
    assert times.min() == pytest.approx(3.575, abs=0.03)
    assert times.max() == pytest.approx(4.425, abs=0.03)
    assert c.windows.windows == 45 and c.share == pytest.approx(10 / 45)  # from 2.6 to 4.4
    assert c.longest_gap_s == pytest.approx(10.0 - 4.425, abs=0.03)
    assert c.gap_to_xy == (10.0, 1.0) and c.gap_from_xy[0] == pytest.approx(4.425, abs=0.03)
    assert c.poles_seen == (1,) and c.near == ()
    slow = route_coverage([(0.0, 1.0), (10.0, 1.0)], world, lidar, AT_AXLE, RADIUS, 0.5)
    assert slow.duration_s == 20.0 and slow.longest_gap_s == pytest.approx(2 * c.longest_gap_s)
    assert slow.longest_gap_m == pytest.approx(c.longest_gap_m)
    problems = coverage_problems(c)
    assert len(problems) == 2 and "22% of the 1 s windows" in problems[0]
    assert coverage_problems(c, CoverageLimits(min_share=0.2, max_gap_s=6.0)) == []


def test_the_lidar_sees_from_where_it_is_mounted(write):
    # a pole 0.55 m ahead is out of range from the axle, in range from a lidar 0.1 m forward
    world = _world(write, _poles((0.55, 0.0)))
    assert not poles_in_view(world, LIDAR, [(0.0, 0.0)], [0.0])[0, 0]
    forward = route_coverage([(0.0, 0.0), (0.01, 0.0)], world, LIDAR,
                             LidarMount(0.1, 0.0, 0.045), RADIUS, 1.0)
    assert forward.seen[0, 0] and np.allclose(forward.lidar_xy[0], [0.1, 0.0])


def test_a_pole_beside_the_route_may_be_brushed(write):
    route = [(0.0, 0.0), (2.0, 0.0)]
    world = _world(write, _poles((1.0, 0.1), (1.5, 0.2), (0.5, -0.07)))
    c = route_coverage(route, world, LIDAR, AT_AXLE, RADIUS, 1.0)
    assert [p.id for p in c.near] == [3, 1]  # nearest first; pole 2 is 0.18 m clear
    assert c.near[1].distance_m == pytest.approx(0.08) and c.near[1].along_m == pytest.approx(1.0)
    assert c.near[0].position == (0.5, -0.07) and c.brush_within_m == pytest.approx(RADIUS + 0.04)
    assert any("may brush pole 1 at (1.00, 0.10)" in line for line in coverage_problems(c))
    on = near_poles(route, world.landmarks[:1], 0.01)  # the route's line runs 0.08 m clear
    assert on == ()


# -- the commands -----------------------------------------------------------------------------

CORRIDOR = """
name = "corridor"
[bounds]
min = [0.0, 0.0]
max = [6.0, 2.0]
"""


def _corridor(make_scenario, poles: list[tuple[float, float]], extra: str = ""):
    return make_scenario(CORRIDOR + _poles(*poles), start=(0.5, 1.0, 0.0), goal=(5.5, 1.0),
                         extra="waypoints = [[3.0, 1.0]]\n" + extra)


def test_worlds_check_prints_the_report_and_exits_0_on_a_good_route(make_scenario, capsys):
    scenario = _corridor(make_scenario, [(0.8 + 0.4 * i, 1.25) for i in range(13)])
    assert main(["worlds", "check", str(scenario.path)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    lines = out.splitlines()
    assert lines[0] == "test (world corridor, seed 0): the fixed route"
    assert "route: 5.00 m, 5.0 s at 1 m/s, turning at 79.5 deg/s" in lines[1]
    assert "a pole in view: in 100% of 20 windows of 1 s (needs >= 60%)" in lines[2]
    assert "poles seen: 12 of 13" in out  # the first is cut by the edge of the view
    assert "may brush (surface within 0.083 m of the route): none" in out
    assert lines[-1].startswith("ok: ")


def test_worlds_check_exits_1_on_a_poor_route_and_says_why(make_scenario, capsys):
    scenario = _corridor(make_scenario, [(3.8, 1.3), (5.0, 1.07)])
    assert main(["worlds", "check", str(scenario.path), "--max-gap-s", "2.5"]) == 1
    out, err = capsys.readouterr()
    assert out.splitlines()[-1] == ("poor: a pole is in view too seldom; too long a stretch "
                                    "without one; the robot may brush 1 pole")
    problems = err.splitlines()
    assert len(problems) == 3 and all(p.startswith("testbed: coverage: ") for p in problems)
    assert "in 50% of the 1 s windows" in problems[0]
    assert "no pole is in view for 2.86 s, 2.86 m from (0.50, 1.00) to (3.36, 1.00)" in problems[1]
    assert "may brush pole 2 at (5.00, 1.07), 4.50 m along the route" in problems[2]
    # the thresholds are the user's to change; a pole it may brush still fails it
    assert main(["worlds", "check", str(scenario.path), "--min-share", "0",
                 "--max-gap-s", "10"]) == 1
    assert len(capsys.readouterr().err.splitlines()) == 1


def test_worlds_check_plans_the_route_the_run_plans(capsys):
    run = shipped_run("paper", 0)  # the shipped run the prediction test reads too
    checked = route_check(run.scenario, 0)
    route = checked.coverage.route
    assert np.array_equal(route, run.plans[0].plan.path) and checked.planned
    assert route[0].tolist() == list(run.scenario.start[:2]) and route[-1].tolist() == [3.6, 3.6]
    assert checked.coverage.brush_within_m == pytest.approx(0.0427 + 0.04, abs=1e-4)
    assert main(["worlds", "check", "paper"]) == 0  # the same seed: the same route and report
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "paper (world paper_room, seed 0): the planned route"
    assert [line.strip() for line in out[1:]] == coverage_lines(checked.coverage)


def test_a_fixed_route_is_the_start_its_waypoints_and_the_goal(make_scenario):
    scenario = make_scenario(CORRIDOR, start=(0.5, 1.0, 0.0), goal=(5.5, 1.0),
                             extra="waypoints = [[2.0, 1.5], [4.0, 0.5]]\n")
    route, nominal = first_route(scenario, 0)
    assert route.tolist() == [[0.5, 1.0], [2.0, 1.5], [4.0, 0.5], [5.5, 1.0]]
    assert nominal.radius == pytest.approx(0.0427, abs=1e-4)


@pytest.mark.parametrize("argv, problem", [
    (["worlds", "check", "no_such_scenario"], "no_such_scenario"),
    (["worlds", "check", "paper", "--seed", "-1"], "--seed: must be a non-negative integer"),
    (["worlds", "check", "paper", "--min-share", "1.5"], "--min-share: must be from 0 to 1"),
    (["worlds", "check", "paper", "--max-gap-s", "nan"], "--max-gap-s: must be a positive"),
    (["worlds", "show", "--record", "x.rrd"], "name a world FILE, or a scenario"),
    (["worlds", "show", "office", "--scenario", "office", "--record", "x.rrd"], "not both"),
    (["worlds", "show", "office", "--seed", "1", "--record", "x.rrd"], "it needs --scenario"),
    (["worlds", "show", "--scenario", "nope", "--record", "x.rrd"], "nope"),
])
def test_bad_input_is_one_line_and_exit_2(argv, problem, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("testbed: error: ")
    assert problem in lines[0] and not list(tmp_path.iterdir())


def test_argparse_errors_exit_2(capsys):
    for argv in (["worlds", "check", "paper", "--max-gap-s", "x"], ["worlds", "check"]):
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("testbed: error: ")


def test_a_start_no_robot_fits_at_is_one_line(make_scenario, capsys):
    scenario = _corridor(make_scenario, [(0.52, 1.0)])
    assert main(["worlds", "check", str(scenario.path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "start" in err[0] and err[0].startswith("testbed: error: ")


def test_worlds_show_records_a_scenarios_route_and_what_it_sees(make_scenario, tmp_path, capsys):
    scenario = _corridor(make_scenario, [(3.0, 1.3), (5.0, 1.07), (1.0, 0.2)])
    rrd = tmp_path / "out" / "corridor.rrd"
    assert main(["worlds", "show", "--scenario", str(scenario.path), "--record", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"wrote recording {rrd} of scenario test (world corridor, seed 0): "
                          "the fixed route 5.00 m")
    subprocess.run([RERUN, "rrd", "verify", str(rrd)], check=True, capture_output=True,
                   timeout=120)
    rows = recording_entities(rrd)
    for entity in ("/world/map/landmarks", "/world/start", "/world/goal", "/world/route/in_view",
                   "/world/route/blind", "/world/route/longest_blind", "/world/coverage/poles",
                   "/world/coverage/sight_lines", "/world/coverage/may_brush", "/coverage"):
        assert rows.get(entity) == 1, entity
    assert [p.name for p in rrd.parent.iterdir()] == ["corridor.rrd"]  # no temporary left


def test_worlds_show_never_writes_over_an_input(make_scenario, tmp_path, capsys):
    scenario = _corridor(make_scenario, [(3.0, 1.3)])
    world = scenario.world.path
    before = world.read_bytes(), scenario.path.read_bytes()
    for argv, what in ((["--scenario", str(scenario.path), "--record", str(world)],
                        "is the world file"),
                       (["--scenario", str(scenario.path), "--record", str(scenario.path)],
                        "is the scenario file"),
                       ([str(world), "--record", str(world)], "is the world file")):
        assert main(["worlds", "show", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0]
    assert (world.read_bytes(), scenario.path.read_bytes()) == before


def test_the_help_gives_the_default_limits(capsys):
    with pytest.raises(SystemExit):
        main(["worlds", "check", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"default {MIN_SHARE:g}," in text and f"default {MAX_GAP_S:g}," in text
    assert CoverageLimits() == CoverageLimits(0.6, 4.5)  # the shipped scenarios' test's
