"""AMCL and the maps it weighs scans against: the occupancy grid of every world, the likelihood
field against a brute-force distance, KLD sampling's count against its formula, consistency on a
stream drawn from AMCL's own models, determinism, and the scan reaching it through the loop."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2, norm

from testbed.config.types import AmclParams
from testbed.estimators.amcl import (
    AMCL,
    beam_indices,
    histogram_bins,
    kld_count,
    kld_limit,
    odometry_move,
    sample_odometry_motion,
    weighted_estimate,
)
from testbed.evaluation.metrics import nees
from testbed.models import LaserScan, motion, wrap
from testbed.worlds.grid import OccupancyGrid, likelihood_field, rasterised, world_grid
from testbed.worlds.loading import load_world
from testbed.worlds.occupancy import FREE, OCCUPIED, UNKNOWN

ROOT = Path(__file__).resolve().parents[1]


# -- the grid and the likelihood field --------------------------------------------------------

def test_the_likelihood_field_is_the_brute_force_distance_to_the_nearest_occupied_cell():
    rng = np.random.default_rng(3)
    cells = np.where(rng.random((9, 13)) < 0.12, OCCUPIED, FREE).astype(np.int8)
    cells[0, 0] = UNKNOWN  # unknown cells attract no beam
    grid = OccupancyGrid(cells, 0.05, (-0.3, 0.2))
    field = likelihood_field(grid, 0.25)
    occupied = np.argwhere(cells == OCCUPIED)  # (row, col)
    for row in range(cells.shape[0]):
        for col in range(cells.shape[1]):
            nearest = np.min(np.hypot(occupied[:, 0] - row, occupied[:, 1] - col)) * 0.05
            assert field.distance[row, col] == pytest.approx(min(nearest, 0.25), abs=1e-12)
    # a point is its cell's value; off the grid (and NaN) the cap
    x = np.array([-0.3 + 0.05 * 4.5, -5.0, np.nan, 10.0])
    y = np.array([0.2 + 0.05 * 2.2, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(field.at(x, y), [field.distance[2, 4], 0.25, 0.25, 0.25])


def test_a_world_file_is_rasterised_with_its_walls_boxes_poles_and_furniture_legs():
    world = load_world(ROOT / "worlds" / "cafe.toml")
    grid = rasterised(world, 0.01)
    assert grid.cells.shape == (400, 500) and grid.origin == world.bounds_min
    for leg in world.cylinders[:5]:  # a chair's or a table's leg: its centre's cell
        col = int((leg.center[0] - grid.origin[0]) / 0.01)
        row = int((leg.center[1] - grid.origin[1]) / 0.01)
        assert grid.cells[row, col] == OCCUPIED
    for pole in world.landmarks:
        col = int((pole.position[0] - grid.origin[0]) / 0.01)
        row = int((pole.position[1] - grid.origin[1]) / 0.01)
        assert grid.cells[row, col] == OCCUPIED
    # a cell is occupied exactly where something comes nearer than half a cell to its centre
    from testbed.worlds.footprint import world_footprint

    rows, cols = np.nonzero(np.ones(grid.cells.shape, dtype=bool))
    pick = np.random.default_rng(0).choice(len(rows), 4000, replace=False)
    centres = grid.centres(rows[pick] * grid.cells.shape[1] + cols[pick])
    near = world_footprint(world).distance(centres) < 0.005 - 1e-9
    np.testing.assert_array_equal(grid.cells[rows[pick], cols[pick]] == OCCUPIED, near)


def test_an_imported_world_keeps_its_map_s_own_grid_and_grids_are_made_once():
    world = load_world(ROOT / "worlds" / "rooms.toml")
    grid = world_grid(world, 0.01)
    assert grid.resolution == 0.05 and grid.cells.shape == (84, 124)
    assert world_grid(world, 0.01) is grid  # kept
    assert grid.field(0.2) is grid.field(0.2)
    paper = load_world(ROOT / "worlds" / "paper_room.toml")
    assert world_grid(paper, 0.02).cells.shape == (200, 200)
    assert world_grid(paper, 0.02) is not world_grid(paper, 0.01)


# -- the pieces of AMCL -----------------------------------------------------------------------

def test_kld_sampling_s_count_is_fox_s_bound_as_nav2_computes_it():
    # by hand: k = 2 bins, err 0.05, z 0.99 (Nav2 uses the 0.99 as the quantile itself)
    b = 2 / 9
    assert kld_limit(2, 0.05, 0.99, 1, 10**6) == math.ceil(1 / 0.1 * (1 - b + math.sqrt(b) * 0.99)
                                                           ** 3)
    assert kld_limit(1, 0.05, 0.99, 10, 500) == 500  # one bin: the most
    assert kld_limit(3, 0.05, 0.99, 100, 500) == 100  # within the bounds
    assert kld_limit(10**5, 0.05, 0.99, 100, 500) == 500
    # Wilson-Hilferty's cube is the chi-square quantile Fox's bound takes, (k - 1) dof:
    # with z the normal quantile of 0.99, within 1% from 10 bins on
    z = float(norm.ppf(0.99))
    for k in (10, 50, 300, 2000):
        exact = chi2.ppf(0.99, k - 1) / (2 * 0.05)
        assert kld_limit(k, 0.05, z, 1, 10**9) == pytest.approx(exact, rel=0.01)


def test_kld_sampling_stops_at_the_first_count_beyond_the_limit_of_the_bins_filled():
    params = AmclParams(min_particles=3, max_particles=100, pf_err=0.05, pf_z=0.99)
    bins = np.array([0, 0, 1, 1, 2, 2, 2, 3] + [3] * 92)
    expected = next(n for n in range(1, 101)
                    if n > kld_limit(len(set(bins[:n].tolist())), 0.05, 0.99, 3, 100))
    assert kld_count(bins, params) == expected == 53  # 4 bins: a limit of 52
    assert kld_count(np.zeros(100, dtype=np.int64), params) == 100  # one bin: all
    # distinct cells get distinct bins, one cell one bin
    particles = np.array([[0.01, 0.01, 0.0], [0.02, 0.04, 0.05], [0.06, 0.0, 0.0],
                          [0.0, 0.0, math.radians(11)]])
    b = histogram_bins(particles, 0.05, math.radians(10))
    assert b[0] == b[1] and len(set(b.tolist())) == 3


def test_the_motion_model_draws_nav2_s_variances_and_is_exact_without_noise():
    start = np.array([[0.3, -0.2, 0.4]])
    before, after = np.array([1.0, 2.0, 0.1]), np.array([1.2, 2.1, 0.5])
    move = odometry_move(before, after)
    # noiseless: the particle moves as the odometry did, in its own frame
    moved = sample_odometry_motion(start, move, (0.0, 0.0, 0.0, 0.0), np.random.default_rng(0))
    c, s = math.cos(0.4 - 0.1), math.sin(0.4 - 0.1)
    d = after[:2] - before[:2]
    np.testing.assert_allclose(moved[0, :2], start[0, :2] + [c * d[0] - s * d[1],
                                                             s * d[0] + c * d[1]], atol=1e-12)
    assert moved[0, 2] == pytest.approx(0.8)
    # with noise: the translation's spread is sqrt(a3 trans^2 + a4 (rot1^2 + rot2^2))
    many = sample_odometry_motion(np.zeros((20000, 3)), (0.0, 0.5, 0.0), (0.0, 0.0, 0.04, 0.0),
                                  np.random.default_rng(1))
    assert np.std(many[:, 0]) == pytest.approx(0.2 * 0.5, rel=0.03)
    # backwards is not a half turn: rot1 counts from the nearer of forward and backward
    back = odometry_move(np.zeros(3), np.array([-0.2, 0.0, 0.0]))
    assert abs(wrap(back[0] - math.pi)) < 1e-12 and back[1] == pytest.approx(0.2)


def test_beams_are_spread_evenly_and_the_estimate_is_the_weighted_cloud():
    assert beam_indices(91, 60).tolist()[:3] == [0, 2, 3] and len(beam_indices(91, 60)) == 60
    assert beam_indices(10, 60).tolist() == list(range(10))
    particles = np.array([[0.0, 0.0, math.pi - 0.1], [1.0, 2.0, -math.pi + 0.1]])
    x, P = weighted_estimate(particles, np.array([1.0, 3.0]))
    assert x[:2] == pytest.approx([0.75, 1.5])
    assert abs(wrap(x[2] - (-math.pi + 0.05))) < 0.01  # across the wrap, not through zero
    assert P[0, 0] == pytest.approx(0.25 * 0.75) and P[2, 2] == pytest.approx(0.0075, rel=0.01)


# -- AMCL on a stream drawn from its own models ----------------------------------------------

ROOM = (0.0, 0.0, 1.2, 0.9)  # [m] an empty room's walls, inside: x0, y0, x1, y1
RESOLUTION = 0.005  # [m] the walls run through the centres of a row of occupied cells
RAY_SIGMA = 0.02  # [m] each beam's end lies this far off the wall, along the wall's normal
ALPHAS = (0.02, 0.02, 0.02, 0.02)
BEAMS = 12


def _room_grid(outside: int = 40) -> OccupancyGrid:
    """ROOM's walls, one cell thick, through the centres of their cells, with ``outside``
    cells of unknown beyond them (where a beam's end may land)."""
    x0, y0, x1, y1 = ROOM
    n, m = round((x1 - x0) / RESOLUTION), round((y1 - y0) / RESOLUTION)
    cells = np.full((m + 1 + 2 * outside, n + 1 + 2 * outside), UNKNOWN, dtype=np.int8)
    inside = cells[outside:outside + m + 1, outside:outside + n + 1]
    inside[:] = FREE
    inside[0], inside[-1], inside[:, 0], inside[:, -1] = OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED
    corner = (x0 - (outside + 0.5) * RESOLUTION, y0 - (outside + 0.5) * RESOLUTION)
    return OccupancyGrid(cells, RESOLUTION, corner)


def _ranges_in_room(pose: np.ndarray, angles: np.ndarray,
                    rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Ranges from ``pose`` to the walls of ROOM along each ray, and which rays return (not
    those that meet a wall at less than 20 degrees). With ``rng``, each end is moved off its
    wall by a normal draw of RAY_SIGMA along the wall's normal: the noise the likelihood-field
    model assumes (a range error divided by the cosine of the incidence)."""
    x0, y0, x1, y1 = ROOM
    a = pose[2] + angles
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.abs(np.where(c > 0, (x1 - pose[0]) / c, (x0 - pose[0]) / c))
        ty = np.abs(np.where(s > 0, (y1 - pose[1]) / s, (y0 - pose[1]) / s))
    ranges = np.minimum(tx, ty)
    incidence = np.where(tx < ty, np.abs(c), np.abs(s))  # the cosine of the incidence
    returned = incidence > math.sin(math.radians(20))
    if rng is not None:
        ranges = ranges + RAY_SIGMA * rng.standard_normal(len(angles)) / np.maximum(
            incidence, 0.1)
    return ranges, returned


def _amcl_run(seed: int, particles: int = 1000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robot driving a loop in ROOM: its true motion drawn from AMCL's own motion model,
    its rays' ranges with Gaussian noise of AMCL's sigma_hit; the truth, estimates and
    covariances after each scan."""
    rng = np.random.default_rng(seed)
    params = AmclParams(alpha1=ALPHAS[0], alpha2=ALPHAS[1], alpha3=ALPHAS[2], alpha4=ALPHAS[3],
                        sigma_hit=RAY_SIGMA, z_hit=1.0, z_rand=0.0, update_min_d=0.0,
                        update_min_a=0.0, min_particles=particles, max_particles=particles,
                        laser_likelihood_max_dist=0.3, max_beams=BEAMS)
    truth = np.array([0.6, 0.2, 0.0])  # a circle of 0.25 m about the room's middle
    P0 = np.diag([0.01**2, 0.01**2, math.radians(2) ** 2])
    x0 = truth + rng.multivariate_normal(np.zeros(3), P0)
    amcl = AMCL(x0, P0, 0.05, _room_grid(), params, np.random.default_rng(seed + 1000))
    angles = np.linspace(-math.pi, math.pi, BEAMS, endpoint=False)
    odom = np.zeros(3)
    truths, estimates, covariances = [], [], []
    for _scan in range(30):
        before = odom.copy()
        for _ in range(10):  # 10 ticks a scan, 4 cm
            u = np.array([0.0036, 0.0044])
            odom = motion(odom, u, 0.05)
            amcl.predict(u)
        # the truth moves as the odometry did, less the model's noise
        truth = sample_odometry_motion(truth[None], odometry_move(before, odom), ALPHAS, rng)[0]
        ranges, returned = _ranges_in_room(truth, angles, rng)
        scan = LaserScan(0.0, angles, ranges, returned, 4.0, np.zeros((len(angles), 3)))
        amcl.update_scan(scan)
        truths.append(truth.copy())
        estimates.append(amcl.x.copy())
        covariances.append(amcl.P.copy())
    return np.array(truths), np.array(estimates), np.array(covariances)


@pytest.mark.slow
def test_amcl_is_consistent_on_a_stream_drawn_from_its_own_models():
    runs = 20  # 3000 particles: with 1000 the ANEES is 3.8, at the interval's edge
    per_run = [nees(*_amcl_run(seed, particles=3000), 3) for seed in range(runs)]
    anees = float(np.mean(per_run))
    steps = len(per_run[0])
    # the 95% interval of the mean of runs x steps NEES of 3 dof (the steps of a run are
    # correlated: the interval of the runs alone, which is wider, is the one held to)
    low, high = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    assert low < anees < high, (anees, low, high, steps)


def test_same_seed_same_particles_bit_for_bit():
    a, b = _amcl_run(5, particles=300), _amcl_run(5, particles=300)
    for left, right in zip(a, b, strict=True):
        np.testing.assert_array_equal(left, right)
    assert not np.array_equal(_amcl_run(6, particles=300)[1], a[1])


def test_global_localisation_spreads_over_free_cells_and_finds_the_robot():
    params = AmclParams(initial="global", min_particles=500, max_particles=10000,
                        sigma_hit=0.05, update_min_d=0.0, update_min_a=0.0, max_beams=30)
    grid = _room_grid()
    amcl = AMCL(np.zeros(3), np.eye(3), 0.05, grid, params, np.random.default_rng(0))
    cols = grid.cells.shape[1]
    flat = np.floor((amcl.particles[:, 1] - grid.origin[1]) / RESOLUTION).astype(int) * cols \
        + np.floor((amcl.particles[:, 0] - grid.origin[0]) / RESOLUTION).astype(int)
    assert (grid.cells.ravel()[flat] == FREE).all() and len(amcl.particles) == 10000
    truth = np.array([0.3, 0.6, 0.5])  # the room is symmetric: either of two poses fits
    angles = np.linspace(-math.pi, math.pi, 120, endpoint=False)
    rng = np.random.default_rng(1)
    for _ in range(15):
        ranges, returned = _ranges_in_room(truth, angles)
        ranges = ranges + 0.004 * rng.standard_normal(len(angles))
        amcl.predict(np.array([1e-5, 1e-5]))  # it weighs a scan only once it has moved
        amcl.update_scan(LaserScan(0.0, angles, ranges, returned, 4.0,
                                   np.zeros((len(angles), 3))))
    mirrored = np.array([1.2 - truth[0], 0.9 - truth[1], wrap(truth[2] + math.pi)])
    errors = [np.linalg.norm(amcl.particles[:, :2] - p[:2], axis=1) for p in (truth, mirrored)]
    near = np.minimum(*errors) < 0.03
    assert near.mean() > 0.95  # every particle at one of the two
    assert len(amcl.particles) < 1000  # and KLD sampling shrank the set


def test_random_particles_are_drawn_when_the_likelihood_falls():
    params = AmclParams(min_particles=500, max_particles=500, recovery_alpha_slow=0.001,
                        recovery_alpha_fast=0.1, update_min_d=0.0, update_min_a=0.0,
                        sigma_hit=0.01)
    truth = np.array([0.6, 0.45, 0.0])
    amcl = AMCL(truth, np.diag([1e-6, 1e-6, 1e-6]), 0.05, _room_grid(), params,
                np.random.default_rng(2))
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)

    def weigh(pose):
        amcl.predict(np.array([1e-5, 1e-5]))  # it weighs a scan only once it has moved
        ranges, returned = _ranges_in_room(pose, angles)
        amcl.update_scan(LaserScan(0.0, angles, ranges, returned, 4.0,
                                   np.zeros((len(angles), 3))))

    for _ in range(20):
        weigh(truth)
    assert amcl.injected == 0
    kidnapped = np.array([0.3, 0.3, 1.0])
    for _ in range(40):
        weigh(kidnapped)
    assert amcl.injected > 0
    assert np.linalg.norm(amcl.x[:2] - kidnapped[:2]) < 0.05 or np.linalg.norm(
        amcl.x[:2] - (np.array([1.2, 0.9]) - kidnapped[:2])) < 0.05


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="min_particles"):
        AmclParams(min_particles=10, max_particles=5)
    grid = OccupancyGrid(np.full((3, 3), OCCUPIED, dtype=np.int8), 0.1, (0.0, 0.0))
    with pytest.raises(ValueError, match="no free cell"):
        AMCL(np.zeros(3), np.eye(3), 0.05, grid, AmclParams(initial="global"),
             np.random.default_rng(0))


def test_the_scan_reaches_amcl_with_each_ray_s_pose_through_the_loop():
    from testbed.loop.run import ClosedLoop
    from testbed.scenario.loading import find_scenario, load_scenario

    scenario = load_scenario(find_scenario("paper"))
    lidar = dataclasses.replace(scenario.lidar, scan_time=0.1)
    scenario = dataclasses.replace(scenario, lidar=lidar, duration_s=3.0)
    loop = ClosedLoop(scenario, 0)
    seen = []
    try:
        sensing = loop.sensing
        original = sensing.read

        def read(k, t):
            readings = original(k, t)
            seen.extend(r for r in readings if r.scan is not None)
            return readings

        sensing.read = read  # type: ignore[method-assign]
        loop.run()
    finally:
        loop.close()
    moving = [r for r in seen if np.ptp(r.scan.poses[:, 0]) > 0.02]
    assert moving, "the robot moved during some scan"
    for reading in moving:
        scan, truth = reading.scan, reading.raw.scan
        # each ray's pose from the encoders against the true one, both from the first ray's
        first = truth.origins[0, :2]
        heading = truth.headings[0]
        c, s = math.cos(heading), math.sin(heading)
        d = truth.origins[:, :2] - first
        true_local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
        from_mount = scan.poses[:, :2] - scan.poses[0, :2]
        assert np.max(np.abs(from_mount - true_local)) < 0.003
        # the ranges that returned in single precision, as a lidar's driver gives them
        assert np.array_equal(scan.ranges, np.where(
            truth.hit, truth.ranges.astype(np.float32).astype(float), truth.ranges))
        assert not np.array_equal(scan.ranges, truth.ranges)


# -- in the loop --------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3, 4])  # seeds 0 and 1: the golden runs and their [expect]
def test_amcl_in_the_loop_drives_a_map_without_poles_to_its_goal(seed):
    from .conftest import shipped_run

    result = shipped_run("rooms", seed)
    assert result.scenario.world.landmarks == () and result.scenario.estimators.in_loop == "amcl"
    assert result.summary.goal_reached and result.summary.collisions == 0
    assert result.summary.estimators["amcl"].rmse_pos < 0.05


def test_the_recording_shows_the_grid_the_field_the_particles_and_their_count(tmp_path):
    from testbed.cli.main import main

    from .conftest import recording_entities

    scenario = tmp_path / "short.toml"
    scenario.write_text(f'extends = "{(ROOT / "scenarios" / "rooms.toml").as_posix()}"\n'
                        'name = "short"\nduration_s = 2.0\n[expect]\n', encoding="utf-8")
    rrd = tmp_path / "r.rrd"
    assert main(["run", str(scenario), "--quiet", "--record", str(rrd), "--json",
                 str(tmp_path / "r.json")]) == 0
    rows = recording_entities(rrd)
    assert rows.get("/world/map/occupancy") == 1
    assert rows.get("/world/likelihood_field/amcl") == 1
    scans = rows.get("/world/amcl/particles", 0)
    assert scans >= 8 and rows.get("/world/amcl/beams") == scans
    assert rows.get("/diagnostics/amcl/particles", 0) >= 8  # the count over time, a plot
    paper = tmp_path / "paper.rrd"  # a world file's grid, rasterised, under every recording
    assert main(["worlds", "show", str(ROOT / "worlds" / "paper_room.toml"), "--record",
                 str(paper)]) == 0
    assert recording_entities(paper).get("/world/map/occupancy") == 1


def test_an_estimate_that_starts_knowing_nothing_holds_the_robot_until_it_is_sure():
    from testbed.loop.estimation import Estimation

    params = AmclParams(initial="global", min_particles=500, max_particles=10000,
                        sigma_hit=0.05, update_min_d=0.0, update_min_a=0.0, max_beams=30)
    amcl = AMCL(np.zeros(3), np.eye(3), 0.05, _room_grid(), params, np.random.default_rng(0))
    estimation = Estimation({"amcl": amcl}, "amcl")
    assert estimation.holding
    from testbed.sensors.base import Reading

    truth = np.array([0.3, 0.6, 0.5])
    angles = np.linspace(-math.pi, math.pi, 120, endpoint=False)
    for k in range(1, 40):
        ranges, returned = _ranges_in_room(truth, angles)
        scan = LaserScan(k * 0.2, angles, ranges, returned, 4.0, np.zeros((len(angles), 3)))
        estimation.process(k, [Reading("encoders", k * 0.2, odometry=np.array([1e-5, 1e-5])),
                               Reading("lidar", k * 0.2, scan=scan)])
        if not estimation.holding:
            break
    assert not estimation.holding and k < 39
    sd = np.sqrt(np.diag(amcl.P))
    assert sd[0] <= 0.01 and sd[1] <= 0.01
