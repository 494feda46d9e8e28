"""The shipped scenarios: each runs, arrives without touching anything, and sees landmarks
about once a second along its route."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.config import resources
from testbed.evaluation.expect import check
from testbed.scenario.loading import find_scenario, load_scenario

from .conftest import shipped_run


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
    seen = np.array([record.t for record in shipped.scans if len(record.observations)])
    end = shipped.times[-1]
    gaps = np.diff(np.concatenate([[0.0], seen, [end]]))
    assert gaps.max() <= 2.5
    starts = np.arange(0.0, end - 1.0, 0.2)
    covered = [np.any((seen >= a) & (seen < a + 1.0)) for a in starts]
    assert np.mean(covered) >= 0.75  # ray dropouts and noise lose an observation now and then


@pytest.mark.parametrize("name, seed", [(name, seed) for name in resources.shipped_names("scenario")
                                        for seed in (0, 1)])
def test_shipped_scenario_meets_its_expectations(name, seed):
    # what `testbed check scenarios/ --seeds 2` judges, on the runs the golden comparison reads
    result = shipped_run(name, seed)
    assert result.scenario.expect, f"{name} says nothing of what its runs must show"
    failures = check(result.scenario.expect, result.summary.to_json(), "run")
    assert not failures, [failure.line() for failure in failures]
