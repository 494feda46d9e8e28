"""A recorded sensor stream replayed through a scenario's estimators, outside any simulation:
the library call behind ``testbed replay``.

The stream is a sequence of :class:`Arrival`: what reached the robot's software at one time,
the wheel encoders' reading and the lidar's scans, in the order a run reads them. The
estimators are the scenario's, built as a run builds them (:func:`~testbed.loop.estimation.
scenario_estimation`: the same start, streams and watchdog, the in-loop one relocalised once
lost), and each arrival is processed as a run processes a control tick's readings. So a
stream recorded from a run (``testbed run --bag``) replays to that run's estimates, bit for
bit, with the scenario and seed it was run with. Nothing drives: the estimate steers no one,
and the stream's ground truth, where it has one, only judges the estimators.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from testbed.config.types import Scenario
from testbed.core import palette
from testbed.core.errors import TestbedError
from testbed.core.geometry import path_length
from testbed.evaluation.summary import ReplaySummary
from testbed.loop.estimation import (
    DiagnosticSeries,
    Pairing,
    Relocalisation,
    scenario_estimation,
)
from testbed.loop.trace import (
    SensorReadings,
    estimator_colours,
    estimator_summaries,
    fault_summaries,
    lidar_summary,
    relocalisation_summaries,
)
from testbed.models import wrap_angle
from testbed.sensors.base import Reading

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Arrival:
    """What reached the robot's software at time ``t`` [s]: the encoders' reading (its
    ``odometry``: the wheel distances since the last) and the lidar's, in that order."""

    t: float
    readings: list[Reading]

    @property
    def odometry(self) -> bool:
        """Whether the encoders read at this arrival (a row of the replay's trace)."""
        return has_odometry(self.readings)


def has_odometry(readings: Iterable[Reading]) -> bool:
    """Whether any of ``readings`` is the encoders' (wheel distances for the predict)."""
    return any(r.odometry is not None for r in readings)


@dataclass
class ReplayResult(SensorReadings):
    """What a replay produced: one row per encoder reading, and what the estimators said."""

    scenario: Scenario
    seed: int
    source: str  # what was replayed (the bag's folder)
    times: Array  # (k,) [s] each encoder reading's
    truth: Array  # (k, 3) the true pose at each, from the recording
    estimates: dict[str, Array]  # name -> (k, 3)
    covariances: dict[str, Array]  # name -> (k, 3, 3)
    diagnostics: dict[str, dict[str, DiagnosticSeries]]
    colours: dict[str, palette.Colour]
    readings: dict[str, list[Reading]]  # sensor name -> its readings, in order
    pairings: dict[str, list[Pairing]] = field(default_factory=dict)
    relocalisations: list[Relocalisation] = field(default_factory=list)
    base_height: float = 0.0  # [m] the base frame above the floor, for drawing the robot
    summary: ReplaySummary = field(init=False)


def truth_at(times: Array, truth_times: Array, truth: Array) -> Array:
    """The true pose (k, 3) at each of ``times`` [s], from poses recorded at ``truth_times``:
    a recorded pose where the times agree, else the two around it interpolated (the heading
    the short way round). ``times`` must lie within the recording's."""
    heading = np.unwrap(truth[:, 2])
    return np.column_stack([np.interp(times, truth_times, truth[:, 0]),
                            np.interp(times, truth_times, truth[:, 1]),
                            wrap_angle(np.interp(times, truth_times, heading))])


def _check_truth_spans(times: Array, truth_times: Array, source: str, topic: str) -> None:
    """Refuse a truth that does not cover the encoders' readings (to within its own spacing):
    an estimate beyond it would be judged against a truth held still."""
    spacing = float(np.max(np.diff(truth_times))) if len(truth_times) > 1 else 0.0
    slack = max(spacing, 1e-6)
    if len(times) and (times[0] < truth_times[0] - slack or times[-1] > truth_times[-1] + slack):
        raise TestbedError(f"{source}: {topic or 'the truth'}: covers {truth_times[0]:.9g} to "
                           f"{truth_times[-1]:.9g} s, and the encoders read from {times[0]:.9g} "
                           f"to {times[-1]:.9g} s: each estimate needs the truth at its time")


def replay(scenario: Scenario, seed: int, wheel_base: float, noise: Mapping[str, Array],
           arrivals: Iterable[Arrival], truth_times: Array, truth: Array,
           source: str = "", truth_source: str = "", base_height: float = 0.0) -> ReplayResult:
    """Run ``scenario``'s estimators with ``seed`` on the ``arrivals``, in order, with the
    ``wheel_base`` [m] the robot's software knows and the R of each measurement model
    (``noise``), and judge them against the poses ``truth`` (n, 3) recorded at
    ``truth_times`` (n,) [s], which must span the encoders' readings."""
    began = time.perf_counter()
    estimation = scenario_estimation(scenario, seed, wheel_base, noise)
    times: list[float] = []
    rows: dict[str, list[Array]] = {name: [] for name in estimation.estimators}
    covariances: dict[str, list[Array]] = {name: [] for name in estimation.estimators}
    readings: dict[str, list[Reading]] = {}
    k = 0  # encoder readings so far: the first is the rest before the clock started
    for arrival in arrivals:
        estimation.process(k, arrival.readings)
        for reading in arrival.readings:
            readings.setdefault(reading.sensor, []).append(reading)
        if arrival.odometry:
            k += 1
            times.append(arrival.t)
            for name, estimator in estimation.estimators.items():
                rows[name].append(np.array(estimator.x, dtype=float))
                covariances[name].append(np.array(estimator.P, dtype=float))
    at = np.array(times)
    _check_truth_spans(at, truth_times, source, truth_source)
    result = ReplayResult(
        scenario=scenario, seed=seed, source=source, times=at,
        truth=truth_at(at, truth_times, truth),
        estimates={name: np.array(r).reshape(-1, 3) for name, r in rows.items()},
        covariances={name: np.array(c).reshape(-1, 3, 3) for name, c in covariances.items()},
        diagnostics=estimation.diagnostics, colours=estimator_colours(estimation),
        readings=readings, pairings=estimation.pairings,
        relocalisations=list(estimation.relocalisations), base_height=base_height)
    told = scenario.estimators.calibration
    result.summary = ReplaySummary(
        source=source, scenario=scenario.name, world=scenario.world.name, seed=seed,
        sim_s=float(at[-1] - at[0]), wall_s=time.perf_counter() - began,
        distance_m=path_length(result.truth), estimator_in_loop=estimation.in_loop_name,
        lidar=lidar_summary(result.scans, float(at[-1])),
        estimators=estimator_summaries(result.truth, result.estimates, result.covariances,
                                       estimation, None),
        calibration=told.stem if told is not None else "none", truth=truth_source,
        faults=fault_summaries(result),
        relocalisations=relocalisation_summaries(result.relocalisations))
    return result
