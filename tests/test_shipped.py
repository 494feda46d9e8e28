"""The shipped scenarios: each runs, arrives without touching anything, and sees landmarks
about once a second along its route (and its planned route is predicted to)."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.cli.jobs import route_check
from testbed.config import resources
from testbed.evaluation.coverage import MAX_GAP_S, MIN_SHARE, CoverageLimits, window_coverage
from testbed.evaluation.expect import check
from testbed.scenario.loading import find_scenario, load_scenario

from .conftest import shipped_run
from .golden import tiered

SPARSE = "sparse"  # the shipped scenario whose poles are few on purpose


@pytest.fixture(params=resources.shipped_names("scenario"))
def shipped(request):
    return shipped_run(request.param, 0)


def test_every_world_has_a_shipped_scenario():
    worlds = {load_scenario(find_scenario(n)).world.name
              for n in resources.shipped_names("scenario")}
    assert worlds == set(resources.shipped_names("world"))
    assert "paper" in resources.shipped_names("scenario")


def test_shipped_scenario_runs_without_collisions(shipped):
    s = shipped.summary
    assert s.collisions == 0
    assert s.goal_distance_m < 0.3
    assert s.max_tilt_deg < 5.0
    assert s.distance_m > 3.0


def test_landmarks_are_seen_about_once_a_second(shipped):
    if shipped.scenario.faults:
        pytest.skip("its faults blind the lidar and stop the robot on purpose")
    if not shipped.scenario.world.landmarks:
        pytest.skip("a world without poles: it is localised on its map (AMCL)")
    seen = np.array([record.t for record in shipped.scans if len(record.observations)])
    windows = window_coverage(seen, float(shipped.times[-1]))  # as `worlds check` predicts it
    assert windows.longest_gap_s <= MAX_GAP_S, windows
    if shipped.scenario.name == SPARSE:
        return  # a pole every 1.7 m, on purpose: in view in fewer than MIN_SHARE of its seconds
    assert windows.share >= MIN_SHARE, windows  # ray dropouts and noise lose one now and then


@pytest.mark.parametrize("name", resources.shipped_names("scenario"))
@pytest.mark.slow
def test_the_planned_route_passes_worlds_check(name):
    # the geometric prediction `testbed worlds check NAME` makes, before anything runs, with
    # the limits the runs above are held to (and no pole the robot may brush)
    checked = route_check(load_scenario(find_scenario(name)))
    assert checked.limits == CoverageLimits(MIN_SHARE, MAX_GAP_S)
    assert checked.problems == [], checked.problems


@pytest.mark.parametrize("name, seed", tiered([(name, seed)
                                               for name in resources.shipped_names("scenario")
                                               for seed in (0, 1)]))
def test_shipped_scenario_meets_its_expectations(name, seed):
    # what `testbed check scenarios/ --seeds 2` judges, on the runs the golden comparison reads
    result = shipped_run(name, seed)
    assert result.scenario.expect, f"{name} says nothing of what its runs must show"
    failures = check(result.scenario.expect, result.summary.to_json(), "run")
    assert not failures, [failure.line() for failure in failures]
