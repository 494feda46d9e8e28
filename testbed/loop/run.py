"""``run_scenario``: one closed-loop run of a scenario, the library call behind ``testbed run``.

The estimators start at one draw from P0 around the true start. Per control tick ``k`` (time
``t_k = k / control_hz``): read the sensors that are due (the wheel encoders every tick: the
motion since ``t_{k-1}``; the lidar at its rate); predict every
estimator with the wheel distances and update every one with the same measurements; record
the truth and every estimate at ``t_k``; let the controller choose wheel speeds from the
in-loop estimator's estimate, replanning first if the policy says so; step the physics to
``t_{k+1}``. The run ends when the robot is at rest at the goal or the time limit is reached.
The stages are :mod:`testbed.loop`'s; :class:`ClosedLoop` holds them, so that the set-up (the
world, the robot settling, the first plan) and the ticks can be timed apart
(``benchmarks/loop.py``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

from testbed.config.types import Scenario
from testbed.loop.actuation import Actuation
from testbed.loop.estimation import scenario_estimation
from testbed.loop.navigation import Navigation
from testbed.loop.sensing import Sensing, sensors_for
from testbed.loop.trace import RunResult, Trace
from testbed.sim.simulation import Simulation

__all__ = ["ClosedLoop", "Progress", "RunResult", "Status", "run_scenario"]


@dataclass(frozen=True)
class Status:
    """Where a run is, for a progress display."""

    phase: str  # "planning" (the first plan or a replan), "driving" or "relocalising"
    t: float  # [s] simulated
    limit_s: float  # [s] the scenario's time limit
    along_m: float  # [m] how far the robot (truly) is along the route
    route_m: float  # [m] the route's length as it stands: along so far plus the latest plan


Progress = Callable[[Status], None]


class ClosedLoop:
    """One run of ``scenario`` with ``seed`` (default: the scenario's), set up: the simulation
    with the robot settled, the sensors, the estimators at their start, the first plan.
    :meth:`run` then drives it tick by tick and :meth:`result` gathers what it produced.

    With ``steer_by_truth`` the controller and the replanning follow the true pose, as in a
    lab with motion capture (``testbed calibrate``); the estimators still run beside it.
    ``progress``, if given, gets a :class:`Status` as each plan begins (the first one while
    the loop is set up) and at every tick."""

    def __init__(self, scenario: Scenario, seed: int | None = None,
                 steer_by_truth: bool = False, progress: Progress | None = None) -> None:
        self.began = time.perf_counter()
        self.scenario = scenario
        self.seed = seed = scenario.seed if seed is None else seed
        self.steer_by_truth = steer_by_truth
        self.progress = progress
        self.dt = dt = 1.0 / scenario.rates.control_hz
        self.ticks = math.floor(scenario.duration_s * scenario.rates.control_hz + 1e-9)
        self.sim = sim = Simulation(scenario, seed)
        try:
            geometry = sim.robot.nominal  # the robot's software knows its drawing
            self.sensing = Sensing(sensors_for(scenario, sim, seed))
            wheel_base = scenario.estimators.kinematics.base(geometry.wheel_base)
            self.estimation = scenario_estimation(scenario, seed, wheel_base,
                                                  self.sensing.noise,
                                                  relocalise=not steer_by_truth)
            self.navigation = Navigation(scenario, geometry.radius, geometry.wheel_base, dt, seed,
                                         None if progress is None else self._planning)
            self.navigation.lidar_offset = (float(geometry.lidar_offset[0]),
                                            float(geometry.lidar_offset[1]))
            self.actuation = Actuation(sim)
            self.trace = Trace(scenario, seed, self.ticks + 1, self.estimation.estimators,
                               sim.crowd)
        except BaseException:
            sim.close()
            raise

    def _planning(self, t: float, along_m: float, route_m: float) -> None:
        assert self.progress is not None
        self.progress(Status("planning", t, self.scenario.duration_s, along_m, route_m))

    def run(self, on_row: Callable[[], None] | None = None) -> None:
        """Every tick, until the robot is at rest at the goal or the time limit; ``on_row`` is
        called each time a tick's row of the trace is complete (a recording streams them)."""
        scenario, dt, ticks = self.scenario, self.dt, self.ticks
        sensing, estimation, navigation = self.sensing, self.estimation, self.navigation
        actuation, trace, progress = self.actuation, self.trace, self.progress
        watching = scenario.replan.stop_for_unmapped and not self.steer_by_truth
        for k in range(ticks + 1):
            t = k * dt
            readings = sensing.read(k, t)
            estimation.process(k, readings)
            if watching:
                for reading in readings:
                    if reading.sensor == "lidar" and reading.raw is not None:
                        scan = reading.raw.scan
                        navigation.see(t, scan.angles, scan.ranges, scan.hit,
                                       estimation.in_loop.x)
                if navigation.stuck(t):
                    estimation.doubt(t)
            truth = actuation.monitor()
            trace.record(t, readings, truth, estimation)
            if progress is not None:
                progress(Status("relocalising" if estimation.holding else "driving", t,
                                scenario.duration_s, navigation.along(truth.pose),
                                navigation.route_m))
            if navigation.finished(t) or k == ticks:
                trace.command((0.0, 0.0), navigation.target)
                if on_row is not None:
                    on_row()
                break
            if estimation.holding:  # lost: turn on the spot, looking for landmarks
                wheels = navigation.hold(t, estimation.holding_since)
            else:
                wheels = navigation.step(t, truth.pose if self.steer_by_truth
                                         else estimation.in_loop.x)
            trace.command(actuation.drive(wheels), navigation.target)
            if on_row is not None:
                on_row()
            actuation.advance(t)

    def result(self) -> RunResult:
        """The run's result and summary; the wall time counts from the start of the set-up."""
        return self.trace.result(self.estimation, self.navigation, self.actuation,
                                 time.perf_counter() - self.began)

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


def run_scenario(scenario: Scenario, seed: int | None = None,
                 progress: Progress | None = None, steer_by_truth: bool = False) -> RunResult:
    """Run ``scenario`` headless with ``seed`` (default: the scenario's) and return the result
    (:class:`ClosedLoop`, set up, run and gathered)."""
    with ClosedLoop(scenario, seed, steer_by_truth, progress) as loop:
        loop.run()
        return loop.result()
