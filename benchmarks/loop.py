"""What the closed loop costs against bare physics, for every shipped scenario.

Run on demand: ``python benchmarks/loop.py``. For each shipped scenario at seed 0 it times,
side by side in this one process (medians of ``REPEATS`` interleaved repeats):

- **bare**: PyBullet stepping the same world with the same robot and contact settings, the
  motors set once, for as many physics steps as the run took;
- **loop**: the run's ticks (sensors, every estimator, control, monitoring, the motors each
  physics step), the set-up and every plan excluded;
- **+ recording**: the loop with its Rerun recording streamed to a file as it runs.

It prints both ratios to bare physics: the budget is 1.5 for the loop and 2.0 with the
recording (issue 11, P2).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from testbed import resources
from testbed.physics import pybullet
from testbed.recording import RunRecorder
from testbed.run import ClosedLoop
from testbed.scenario import find_scenario, load_scenario
from testbed.sim import Simulation

REPEATS = 5
LOOP_BUDGET, RECORDING_BUDGET = 1.5, 2.0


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
          f"{'loop/bare':>9} {'+rec/bare':>9}")
    worst_loop = worst_recorded = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for name in names or resources.shipped_names("scenario"):
            scenario = load_scenario(find_scenario(name))
            loops, recordings, bares = [], [], []
            for _ in range(REPEATS):
                loop_s, steps = loop_cost(scenario)
                loops.append(loop_s)
                recordings.append(loop_cost(scenario, Path(folder) / "run.rrd")[0])
                bares.append(bare_cost(scenario, steps))
            loop_s, recorded_s = statistics.median(loops), statistics.median(recordings)
            bare_s = statistics.median(bares)
            ratio, recorded = loop_s / bare_s, recorded_s / bare_s
            worst_loop, worst_recorded = max(worst_loop, ratio), max(worst_recorded, recorded)
            print(f"{name:<14} {steps:>6} {bare_s:>7.3f} {loop_s:>7.3f} {recorded_s:>6.3f} "
                  f"{ratio:>9.2f} {recorded:>9.2f}")
    verdict = "ok" if worst_loop <= LOOP_BUDGET else "OVER"
    print(f"\nworst loop / bare: {worst_loop:.2f} (budget {LOOP_BUDGET}: {verdict})")
    verdict = "ok" if worst_recorded <= RECORDING_BUDGET else "OVER"
    print(f"worst loop + recording / bare: {worst_recorded:.2f} (budget {RECORDING_BUDGET}: "
          f"{verdict})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
