"""What one physics step costs in each shipped world, against the bare robot on a floor.

Run on demand: ``python benchmarks/stepping.py``. Prints microseconds per step and the ratio
to the bare robot, measured side by side in this one run (medians of several repeats), and the
real-time factor of a whole closed-loop run of each shipped scenario.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

from testbed.config import resources
from testbed.loop.run import run_scenario
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.sim.physics import pybullet
from testbed.sim.simulation import Simulation

STEPS = 2000
REPEATS = 5


def step_cost(scenario, start) -> float:
    """Median microseconds per physics step with the robot driving slowly forward."""
    p = pybullet()
    with Simulation(scenario, start=start) as sim:
        sim.robot.command(0.2, 0.2)
        samples = []
        for _ in range(REPEATS):
            began = time.perf_counter()
            for _ in range(STEPS):
                p.stepSimulation(physicsClientId=sim.client)
            samples.append((time.perf_counter() - began) / STEPS * 1e6)
    return statistics.median(samples)


def main() -> None:
    paper = load_scenario(find_scenario("paper"))
    bare_world = dataclasses.replace(paper.world, walls=(), boxes=(), cylinders=(), landmarks=(),
                                     zones=())
    bare = step_cost(dataclasses.replace(paper, world=bare_world), paper.start)
    print(f"{'world':<12} {'bodies':>6} {'landmarks':>9} {'us/step':>8} {'x bare':>7}")
    print(f"{'(bare)':<12} {0:>6} {0:>9} {bare:>8.1f} {1.0:>7.2f}")
    seen: set[str] = set()
    for name in resources.shipped_names("scenario"):
        scenario = load_scenario(find_scenario(name))
        world = scenario.world
        if world.name in seen:
            continue
        seen.add(world.name)
        cost = step_cost(scenario, scenario.start)
        bodies = -(-len(world.landmarks) // 16) + -(-(len(world.walls) + len(world.boxes)
                                                       + len(world.cylinders)) // 16)
        print(f"{world.name:<12} {bodies:>6} {len(world.landmarks):>9} {cost:>8.1f} "
              f"{cost / bare:>7.2f}")
    print()
    print(f"{'scenario':<12} {'sim s':>6} {'wall s':>7} {'x real time':>11}")
    for name in resources.shipped_names("scenario"):
        result = run_scenario(load_scenario(find_scenario(name)))
        s = result.summary
        print(f"{name:<12} {s.sim_s:>6.2f} {s.wall_s:>7.2f} {s.sim_s / s.wall_s:>11.1f}")


if __name__ == "__main__":
    main()
