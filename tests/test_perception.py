"""Perception as a robot has it: the scan detector in the loop, every estimator pairing its
detections with the map, the perception's errors measured against the truth, furniture and
people."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed import models
from testbed.config.types import Person
from testbed.evaluation.summary import RunSummary
from testbed.loop.estimation import Estimation, LandmarkMap, Pairing, paired
from testbed.loop.navigation import in_the_way, unmapped_returns
from testbed.loop.run import ClosedLoop, run_scenario
from testbed.loop.watchdog import Relocaliser
from testbed.models import RANGE_BEARING, UNIDENTIFIED, Measurement
from testbed.outputs.recording import detection_marks
from testbed.scenario.loading import load_scenario
from testbed.sensors.base import Reading
from testbed.sensors.lidar import NO_OBSERVATIONS, Observations, ScanRecord
from testbed.sim.people import Walk, draw_walks, legs_at, pose_at
from testbed.worlds.footprint import world_footprint
from testbed.worlds.loading import load_world

GRID = np.array([[x, y] for x in (0.2, 0.6, 1.0) for y in (0.2, 0.6, 1.0)])
R = np.diag([0.01**2, math.radians(0.5) ** 2])


def _detections(pose: np.ndarray, points: np.ndarray, t: float = 0.0) -> Measurement:
    z = models.measure(pose, points)
    return Measurement(RANGE_BEARING, z, np.full((len(z), 2), np.nan), R,
                       np.full(len(z), UNIDENTIFIED, dtype=np.int64), t)


# -- pairing detections with the map ------------------------------------------------------------

@pytest.mark.parametrize("method", ["nearest", "jcbb"])
def test_an_estimator_is_given_its_detections_paired_with_the_map(method):
    pose = np.array([0.55, 0.45, 0.3])
    landmarks = LandmarkMap(np.arange(10, 19), GRID)
    seen = GRID[[4, 5, 7]]
    clutter = np.array([[0.8, 0.45]])  # a chair's leg: no pole there
    measurement = _detections(pose, np.vstack([seen, clutter]), t=1.5)
    used, pairing = paired(measurement, method, pose, np.diag([1e-4, 1e-4, 1e-3]), R,
                           landmarks, 0.999, 2000)
    assert pairing.ids.tolist() == [14, 15, 17, UNIDENTIFIED]
    assert used.ids.tolist() == [14, 15, 17]
    assert used.args == pytest.approx(seen)
    assert used.z == pytest.approx(measurement.z[:3])
    assert used.t == 1.5 and used.identified and not measurement.identified


def test_known_association_passes_the_sensors_names_through():
    pose = np.zeros(3)
    z = models.measure(pose, GRID[:2])
    measurement = Measurement(RANGE_BEARING, z, GRID[:2], R, np.array([3, 4]), 0.0)
    used, pairing = paired(measurement, "known", pose, np.eye(3), R,
                           LandmarkMap(np.arange(9), GRID), 0.999, 10)
    assert used is measurement and pairing.ids.tolist() == [3, 4]


def test_an_estimator_that_pairs_for_itself_is_given_the_detections_as_they_came():
    class OwnPairing:
        associates = True

        def __init__(self) -> None:
            self.x, self.P, self.seen = np.zeros(3), np.eye(3), []

        def predict(self, u: np.ndarray) -> None:
            pass

        def update(self, measurement: Measurement) -> None:
            self.seen.append(measurement)

    own = OwnPairing()
    estimation = Estimation({"own": own}, "own", landmarks=LandmarkMap(np.arange(9), GRID),
                            associations={"own": "jcbb"})
    measurement = _detections(np.array([0.55, 0.45, 0.3]), GRID[[4, 5]])
    estimation.process(1, [Reading("lidar", 0.0, measurement=measurement)])
    assert own.seen == [measurement] and not own.seen[0].identified
    assert estimation.associations["own"] == "own" and "own" not in estimation.pairings


def test_a_scan_none_of_whose_detections_pair_counts_as_lost():
    pose = np.array([0.55, 0.45, 0.3])

    class Estimate:
        def __init__(self, x: np.ndarray) -> None:
            self.x, self.P = x, np.diag([1e-4, 1e-4, 1e-4])

    estimation = Estimation({"e": Estimate(pose)}, "e",  # type: ignore[dict-item]
                            landmarks=LandmarkMap(np.arange(9), GRID))
    seen = _detections(pose, GRID[[4, 5]])
    used, _ = paired(seen, "jcbb", pose, np.diag([1e-4, 1e-4, 1e-4]), R,
                     estimation.landmarks, 0.999, 2000)
    assert estimation._prior_nis(Estimate(pose), seen, used) < 1.0
    far = Estimate(pose + np.array([0.15, -0.1, 0.4]))
    none, _ = paired(seen, "jcbb", far.x, far.P, R, estimation.landmarks, 0.999, 2000)
    assert len(none) == 0 and estimation._prior_nis(far, seen, none) == math.inf


def test_the_relocaliser_finds_a_pose_from_detections_that_name_no_pole():
    rng = np.random.default_rng(4)
    landmarks = rng.uniform(0.1, 1.9, (40, 2))
    truth = np.array([1.0, 1.0, 0.4])
    relocaliser = Relocaliser(0.05, R, 0.999, min_observations=6, landmarks=landmarks)
    relocaliser.begin(0.0)
    pose, fix = truth.copy(), None
    for step in range(16):
        z = models.measure(pose, landmarks)
        visible = (z[:, 0] < 0.5) & (np.abs(z[:, 1]) < math.pi / 4)
        if visible.any():
            seen = z[visible] + rng.normal(0.0, [0.005, math.radians(0.3)], (visible.sum(), 2))
            relocaliser.observe(Measurement(
                RANGE_BEARING, seen, np.full((len(seen), 2), np.nan), R,
                np.full(len(seen), UNIDENTIFIED, dtype=np.int64), step * 0.2))
            fix = relocaliser.fix()
            if fix is not None:
                break
        u = np.array([-0.01, 0.01])  # turning on the spot to look
        relocaliser.move(u, step * 0.2 + 0.1)
        pose = models.motion(pose, u, 0.05)
    assert fix is not None
    assert fix[0][:2] == pytest.approx(pose[:2], abs=0.01)
    assert abs(models.wrap_angle(fix[0][2] - pose[2])) < math.radians(1.5)


# -- the scan detector in a run ---------------------------------------------------------------

@pytest.fixture(scope="module")
def scan_run():
    scenario = load_scenario("paper")
    scenario = dataclasses.replace(
        scenario, duration_s=4.0, lidar=dataclasses.replace(scenario.lidar, detector="scan"),
        estimators=dataclasses.replace(scenario.estimators, association=tuple(
            (spec.name, "jcbb" if spec.name != "ekf" else "nearest")
            for spec in scenario.estimators.run)))
    return run_scenario(scenario, seed=2)


def test_the_scan_detector_names_no_pole_and_every_estimator_pairs_its_own(scan_run):
    lidar = scan_run.readings["lidar"]
    seen = [r for r in lidar if r.measurement is not None and len(r.measurement)]
    assert seen and all(not r.measurement.identified for r in seen)
    assert all(np.isnan(r.measurement.args).all() for r in seen)
    summary = scan_run.summary
    p = summary.perception
    assert p.detector == "scan"
    assert p.detections == p.true_detections + p.false_detections
    assert p.true_detections >= 10
    assert p.missed <= p.true_detections  # most poles in view are found
    for name, estimator in summary.estimators.items():
        a = estimator.association
        assert a.method == ("nearest" if name == "ekf" else "jcbb")
        assert a.correct + a.wrong + a.missed == p.true_detections
        assert a.correct >= 0.9 * p.true_detections
        assert a.wrong <= 1
        assert len(scan_run.pairings[name]) == len(lidar)


def test_the_perception_counts_read_back_from_the_results_json(scan_run):
    back = RunSummary.from_json(scan_run.summary.to_json())
    assert back.perception == scan_run.summary.perception
    assert back.estimators["faukf"].association == scan_run.summary.estimators[
        "faukf"].association


def test_a_same_seed_scan_run_is_the_same_run():
    scenario = load_scenario("paper")
    scenario = dataclasses.replace(scenario, duration_s=1.5, lidar=dataclasses.replace(
        scenario.lidar, detector="scan"), estimators=dataclasses.replace(
        scenario.estimators, association=tuple((s.name, "jcbb")
                                               for s in scenario.estimators.run)))
    a, b = run_scenario(scenario, seed=3), run_scenario(scenario, seed=3)
    assert np.array_equal(a.estimates["faukf"], b.estimates["faukf"])
    assert a.summary.perception == b.summary.perception


def test_the_recording_marks_each_detection_by_how_it_was_paired():
    record = ScanRecord(0.0, None, Observations(  # type: ignore[arg-type]
        np.full(4, UNIDENTIFIED), np.ones(4), np.zeros(4), np.array([3, 4, 5, UNIDENTIFIED])))
    pairing = Pairing(0.0, np.array([3, 7, UNIDENTIFIED, 8]))
    _, labels = detection_marks(record, pairing)
    assert labels == ["L3", "L4 as L7", "L5 unpaired", "false as L8"]
    assert detection_marks(dataclasses.replace(record, observations=NO_OBSERVATIONS),
                           None) == ([], [])


# -- scenario files ---------------------------------------------------------------------------

def test_association_is_set_for_all_and_for_one(write):
    path = write("s.toml", f"""
        extends = "{load_scenario('paper').path.as_posix()}"
        name = "s"
        [lidar]
        detector = "scan"
        [estimators]
        association = "nearest"
        [estimators.faukf]
        association = "jcbb"
        """)
    chosen = dict(load_scenario(path).estimators.association)
    assert chosen == {"odometry": "nearest", "ekf": "nearest", "ukf": "nearest",
                      "faukf": "jcbb", "aukf": "nearest", "amcl": "nearest"}
    assert dict(load_scenario("paper").estimators.association)["faukf"] == "known"
    assert dict(load_scenario("clutter", calibrated=False).estimators.association)[
        "faukf"] == "jcbb"


# -- furniture ----------------------------------------------------------------------------------

ROOM = """
name = "room"
[bounds]
min = [0.0, 0.0]
max = [3.0, 3.0]
"""


def test_a_chair_is_four_legs_that_are_obstacles_and_a_seat_above_the_robot(write):
    world = load_world(write("w.toml", ROOM + """
        [[furniture]]
        kind = "chair"
        center = [1.5, 1.5]
        yaw_deg = 90
        """))
    (chair,) = world.furniture
    legs = world.cylinders
    assert len(legs) == 4 and all(leg.radius == 0.012 for leg in legs)
    corners = sorted((round(leg.center[0], 3), round(leg.center[1], 3)) for leg in legs)
    assert corners == [(1.29, 1.29), (1.29, 1.71), (1.71, 1.29), (1.71, 1.71)]
    footprint = world_footprint(world)
    assert footprint.distance([[1.29, 1.29]])[0] < 0
    assert footprint.distance([[1.5, 1.5]])[0] > 0.1  # under the seat is free
    assert chair.height == 0.45


# -- people -------------------------------------------------------------------------------------

def _walker(**changes) -> Person:
    person = Person("p", ((0.0, 0.0), (2.0, 0.0)), 1.0, speed_variation=0.0, pause_s=1.0)
    return dataclasses.replace(person, **changes)


def test_a_person_walks_there_rests_and_walks_back():
    walk = Walk(_walker(), 1.0, 0.5)
    assert pose_at(walk, 0.0)[:2] == (0.0, 0.0)  # not begun
    assert pose_at(walk, 1.5)[:2] == pytest.approx((1.0, 0.0))
    x, y, heading, walked, moving = pose_at(walk, 3.0)  # resting at the far end
    assert (x, y, walked, moving) == pytest.approx((2.0, 0.0, 2.0, False))
    x, _, heading, _, moving = pose_at(walk, 4.0)
    assert x == pytest.approx(1.5) and heading == pytest.approx(math.pi) and moving
    assert pose_at(walk, 6.0)[:2] == pytest.approx((0.0, 0.0))  # home, resting
    assert not pose_at(walk, 6.0)[4]
    assert pose_at(walk, 7.5)[0] == pytest.approx(1.0)  # the next cycle


def test_a_person_on_a_loop_walks_on_from_the_last_waypoint_to_the_first():
    person = _walker(waypoints=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), loop=True, pause_s=0.0)
    walk = Walk(person, 1.0, 0.0)
    assert pose_at(walk, 2.5)[:2] == pytest.approx((1.0 - 0.5 / math.sqrt(2),
                                                   1.0 - 0.5 / math.sqrt(2)))


def test_the_legs_swing_while_walking_and_stand_together_at_rest():
    walk = Walk(_walker(), 1.0, 0.0)
    walking = legs_at(walk, 0.33)
    assert abs(walking[0][0] - walking[1][0]) > 0.2  # one foot ahead of the other
    assert walking[0][1] == pytest.approx(0.09) and walking[1][1] == pytest.approx(-0.09)
    resting = legs_at(walk, 2.5)
    assert resting[0][0] == pytest.approx(resting[1][0])


def test_each_person_draws_from_the_people_stream_apart_from_the_others():
    people = (_walker(speed_variation=0.2, start_jitter_s=3.0),
              _walker(speed_variation=0.2, start_jitter_s=3.0))
    walks = draw_walks(people, np.random.default_rng(7))
    fewer = draw_walks(people[:1], np.random.default_rng(7))
    assert walks[0] == fewer[0]
    assert walks[0].speed != walks[1].speed and 0.0 <= walks[1].begins <= 3.0


def test_what_the_scan_sees_off_the_map_in_the_way_blocks_it():
    world = load_world("paper_room")
    footprint = world_footprint(world)
    angles = np.linspace(-math.pi / 4, math.pi / 4, 91)
    ranges = np.full(91, 0.5)
    hit = np.zeros(91, dtype=bool)
    ranges[45], hit[45] = 0.3, True  # something 0.3 m straight ahead, in open floor
    pose = np.array([0.4, 0.4, 0.0])
    points = unmapped_returns(angles, ranges, hit, pose, (0.0, 0.0), footprint)
    assert np.allclose(points, [[0.7, 0.4]])
    route = np.array([[0.4, 0.4], [1.0, 0.4]])
    assert len(in_the_way(points, route, 0.12, 0.4)) == 1
    assert len(in_the_way(points, route, 0.12, 0.1)) == 0  # beyond the look ahead
    assert len(in_the_way(points, np.array([[0.4, 0.4], [0.4, 1.0]]), 0.12, 0.4)) == 0
    facing_the_wall = np.array([0.4, 0.4, math.pi])  # the wall along x = 0 is on the map
    ranges[45] = 0.39
    assert len(unmapped_returns(angles, ranges, hit, facing_the_wall, (0.0, 0.0),
                                footprint)) == 0


def test_the_robot_waits_for_a_person_in_its_way_and_counts_bumping_one_apart(write):
    # a person walks across the robot's straight route and back, resting on it
    path = write("s.toml", """
        name = "s"
        world = "paper_room"
        start = [0.4, 0.4, 0.0]
        goal = [1.6, 0.4]
        waypoints = [[1.6, 0.4]]
        duration_s = 12.0
        [controller]
        speed_m_s = 0.5
        [estimators]
        run = ["ekf"]
        in_loop = "ekf"
        [[people]]
        waypoints = [[1.2, 1.0], [1.2, 0.4]]
        speed_m_s = 1.0
        pause_s = 2.0
        speed_variation_pct = 0
        """)
    scenario = load_scenario(path)
    assert scenario.replan.stop_for_unmapped
    with ClosedLoop(scenario) as loop:
        loop.run()
        result = loop.result()
        waits = loop.navigation.waits
    assert waits, "the robot never stopped for the person"
    summary = result.summary
    assert summary.collisions == 0
    assert summary.people_collisions == 0
    assert summary.goal_reached
