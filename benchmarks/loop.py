"""What the closed loop costs against bare physics, for every shipped scenario.

Run on demand: ``python benchmarks/loop.py``. For each shipped scenario at seed 0 it times,
side by side in this one process (medians of ``REPEATS`` interleaved repeats):

- **bare**: PyBullet stepping the same world with the same robot and contact settings, the
  motors set once, for as many physics steps as the run took;
- **loop**: the run's ticks (sensors, every estimator, control, monitoring, the motors each
  physics step), the set-up and every plan excluded;
- **+ recording**: the loop with its Rerun recording streamed to a file as it runs.

It prints both ratios to bare physics: the budget is 1.5 for the loop and 2.0 with the
recording (issue 11, P2), and the loop against the floor below, whose budget is 1.3 (issue 30:
the floor alone is 1.6-1.8 times bare, so 1.5 times bare cannot be met). One more loop, with
every PyBullet call timed, says where the loop's time goes: **stepping**, the **other PyBullet
calls** the loop needs (the motors' torque-speed line each physics step, the encoders, the
monitor's contact queries, the lidar's rays), and the **Python** around them. ``floor`` is
stepping plus the other calls over bare: what the loop would cost if all of its Python took no
time at all.

Two more columns say what perception costs of the loop: **detect**, the scan detector's share
(finding poles in each scan, with ``detector = "scan"``), and **pair**, the share spent
pairing detections with the map for every estimator (JCBB or nearest neighbour; with known
association, the pass-through).

Bare stepping drives the robot slowly straight on, and a step costs more while the robot
launches, turns and brakes. So one more baseline, **moving**: the loop's own motion replayed
(every call the loop made that sets the physics' state, each before the step it came before)
with only the steps timed. ``loop/moving`` is the loop against bare physics doing the same
work; the budget is still judged against bare, as issue 11 has it.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from testbed.config import resources
from testbed.loop import estimation
from testbed.loop.run import ClosedLoop
from testbed.outputs.recording import RunRecorder
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.sensors import lidar
from testbed.sim.physics import pybullet
from testbed.sim.simulation import Simulation

REPEATS = 5
LOOP_BUDGET, RECORDING_BUDGET = 1.5, 2.0
FLOOR_BUDGET = 1.3  # loop / floor (issue 30: the floor alone is 1.6-1.8 times bare)


# the calls of the loop that change the physics' state (the others read it)
SETTERS = frozenset({"setJointMotorControlArray", "setJointMotorControl2", "changeDynamics",
                     "resetBasePositionAndOrientation", "resetBaseVelocity"})


class TimedPyBullet:
    """The pybullet module with every function call timed: seconds in ``stepSimulation`` and
    in all the others. Constants pass through. ``script`` keeps the calls that set the
    physics' state and the steps, in order, for :func:`moving_cost` to replay."""

    def __init__(self, module) -> None:
        self._module = module
        self.stepping_s = self.calls_s = 0.0
        self.script: list[tuple[str, tuple, dict]] = []

    def __getattr__(self, name: str):
        value = getattr(self._module, name)
        if not callable(value):
            return value

        def timed(*args, **kwargs):
            if name in SETTERS or name == "stepSimulation":
                self.script.append((name, args, kwargs))
            began = time.perf_counter()
            try:
                return value(*args, **kwargs)
            finally:
                if name == "stepSimulation":
                    self.stepping_s += time.perf_counter() - began
                else:
                    self.calls_s += time.perf_counter() - began
        return timed


def pybullet_share(scenario) -> tuple[float, float, list[tuple[str, tuple, dict]]]:
    """Seconds the loop spends stepping and in its other PyBullet calls (set-up and
    planning excluded, as in :func:`loop_cost`), and its script (:class:`TimedPyBullet`)."""
    module = sys.modules["pybullet"]
    with ClosedLoop(scenario, seed=0) as loop:
        timer = TimedPyBullet(module)
        sys.modules["pybullet"] = timer  # testbed.sim.physics.pybullet() hands out this module
        try:
            loop.run()
        finally:
            sys.modules["pybullet"] = module
        return timer.stepping_s, timer.calls_s, timer.script


def moving_cost(scenario, script: list[tuple[str, tuple, dict]]) -> float:
    """Seconds of the physics steps of ``script`` replayed on the scenario's world and robot
    (seed 0, as the loop), its calls that set the state made between them untimed: bare
    physics in the loop's own motion."""
    p = pybullet()
    with Simulation(scenario, seed=0) as sim:  # the same bodies as the loop's
        stepping_s = 0.0
        for name, args, kwargs in script:
            call = getattr(p, name)
            kwargs = {**kwargs, "physicsClientId": sim.client}
            if name != "stepSimulation":
                call(*args, **kwargs)
                continue
            began = time.perf_counter()
            call(*args, **kwargs)
            stepping_s += time.perf_counter() - began
        return stepping_s


class Stopwatch:
    """A function of a module, replaced by one that adds the seconds spent in it to
    :attr:`seconds` while the stopwatch is in use (``with``)."""

    def __init__(self, module, name: str) -> None:
        self.module, self.name, self.seconds = module, name, 0.0

    def __enter__(self) -> Stopwatch:
        self.original = original = getattr(self.module, self.name)

        def timed(*args, **kwargs):
            began = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - began

        setattr(self.module, self.name, timed)
        return self

    def __exit__(self, *exc) -> None:
        setattr(self.module, self.name, self.original)


def perception_cost(scenario) -> tuple[float, float]:
    """Seconds the loop spends in the scan detector and in pairing detections with the map
    (every estimator's), set-up excluded."""
    with ClosedLoop(scenario, seed=0) as loop:
        with Stopwatch(lidar.detection, "detect_poles") as detect, \
                Stopwatch(estimation, "paired") as pair:
            loop.run()
        return detect.seconds, pair.seconds


def loop_cost(scenario, record: Path | None = None) -> tuple[float, int]:
    """Seconds in the ticks (replanning excluded), with the recording streamed to ``record``
    when given (its last chunk, paths and summary included), and the physics steps taken."""
    with ClosedLoop(scenario, seed=0) as loop:
        recorder = RunRecorder(loop, record) if record is not None else None
        began = time.perf_counter()
        loop.run(on_row=None if recorder is None else recorder.tick)
        ticks_s = time.perf_counter() - began
        if recorder is not None:  # the results' summary is not the recording's cost
            result = loop.result()
            began = time.perf_counter()
            recorder.finish(result)
            ticks_s += time.perf_counter() - began
        replanning_s = sum(plan.planning_s for plan in loop.navigation.plans[1:])
        return ticks_s - replanning_s, loop.sim.steps


def bare_cost(scenario, steps: int) -> float:
    """Seconds of ``steps`` bare physics steps of the scenario's world and robot."""
    p = pybullet()
    with Simulation(scenario, seed=0) as sim:
        sim.robot.command(0.2, 0.2)
        sim.robot.drive_motors()
        began = time.perf_counter()
        for _ in range(steps):
            p.stepSimulation(physicsClientId=sim.client)
        return time.perf_counter() - began


def main(names: list[str]) -> int:
    print(f"{'scenario':<14} {'steps':>6} {'bare s':>7} {'loop s':>7} {'+rec s':>6} "
          f"{'loop/bare':>9} {'+rec/bare':>9} {'stepping':>8} {'calls':>6} {'Python':>6} "
          f"{'floor':>5} {'loop/floor':>10} {'moving':>6} {'loop/moving':>11} {'detect':>6} "
          f"{'pair':>5}")
    worst_loop = worst_recorded = worst_floor = worst_moving = worst_over_floor = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for name in names or resources.shipped_names("scenario"):
            scenario = load_scenario(find_scenario(name))
            loops, recordings, bares, steppings, calls, movings = [], [], [], [], [], []
            detecting, pairing = [], []
            for _ in range(REPEATS):
                loop_s, steps = loop_cost(scenario)
                loops.append(loop_s)
                recordings.append(loop_cost(scenario, Path(folder) / "run.rrd")[0])
                bares.append(bare_cost(scenario, steps))
                stepping_s, calls_s, script = pybullet_share(scenario)
                steppings.append(stepping_s)
                calls.append(calls_s)
                movings.append(moving_cost(scenario, script))
                detect_s, pair_s = perception_cost(scenario)
                detecting.append(detect_s)
                pairing.append(pair_s)
            loop_s, recorded_s = statistics.median(loops), statistics.median(recordings)
            bare_s, moving_s = statistics.median(bares), statistics.median(movings)
            stepping_s, calls_s = statistics.median(steppings), statistics.median(calls)
            ratio, recorded = loop_s / bare_s, recorded_s / bare_s
            floor = (stepping_s + calls_s) / bare_s
            over_floor = loop_s / (stepping_s + calls_s)
            worst_over_floor = max(worst_over_floor, over_floor)
            worst_loop, worst_recorded = max(worst_loop, ratio), max(worst_recorded, recorded)
            worst_floor, worst_moving = max(worst_floor, floor), max(worst_moving,
                                                                     loop_s / moving_s)
            shares = [share / loop_s for share in (stepping_s, calls_s,
                                                   loop_s - stepping_s - calls_s)]
            print(f"{name:<14} {steps:>6} {bare_s:>7.3f} {loop_s:>7.3f} {recorded_s:>6.3f} "
                  f"{ratio:>9.2f} {recorded:>9.2f} "
                  + " ".join(f"{share:>{w}.0%}" for share, w in zip(shares, (8, 6, 6), strict=True))
                  + f" {floor:>5.2f} {over_floor:>10.2f} {moving_s / bare_s:>6.2f}"
                  f" {loop_s / moving_s:>11.2f}"
                  f" {statistics.median(detecting) / loop_s:>6.1%}"
                  f" {statistics.median(pairing) / loop_s:>5.1%}")
    verdict = "ok" if worst_loop <= LOOP_BUDGET else "OVER"
    print(f"\nworst loop / bare: {worst_loop:.2f} (budget {LOOP_BUDGET}: {verdict})")
    verdict = "ok" if worst_recorded <= RECORDING_BUDGET else "OVER"
    print(f"worst loop + recording / bare: {worst_recorded:.2f} (budget {RECORDING_BUDGET}: "
          f"{verdict})")
    print(f"worst floor (stepping and the other PyBullet calls, no Python) / bare: "
          f"{worst_floor:.2f}")
    verdict = "ok" if worst_over_floor <= FLOOR_BUDGET else "OVER"
    print(f"worst loop / floor (what the loop's Python adds): {worst_over_floor:.2f} "
          f"(budget {FLOOR_BUDGET}: {verdict})")
    print(f"worst loop / bare physics in the loop's own motion: {worst_moving:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
