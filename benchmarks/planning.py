"""How close the planners come to the shortest path, and how long they take.

Run on demand: ``python benchmarks/planning.py [--runs N] [--budget S]``. For every shipped
route it computes the shortest collision-free path in the same inflated footprint with a
visibility graph (:func:`testbed.visibility.shortest_path_length` says how), then plans each
route ``runs`` times with each registered planner under a wall-clock budget (default 1 s),
simplified and pulled taut as the planner's settings say, and prints the planned length
divided by the shortest, and the planning time, per planner: median over runs and routes, and
the worst. Goal for RRT*: within 2% of the shortest at the median, 5% at worst.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from pathlib import Path

from testbed import registry, resources
from testbed.loop.navigation import configuration_space
from testbed.planning import PlannerSetup, plan_seed
from testbed.registry import PLANNERS
from testbed.scenario import find_scenario, load_scenario
from testbed.visibility import shortest_path_length

ROBOT_RADIUS = 0.0427  # [m] diffbot's, as PyBullet reports it


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--budget", type=float, default=1.0, help="seconds per plan")
    args = parser.parse_args()
    routes = []
    for name in resources.shipped_names("scenario"):
        scenario = load_scenario(find_scenario(name))
        cspace = configuration_space(scenario, ROBOT_RADIUS)
        began = time.perf_counter()
        best = shortest_path_length(cspace, scenario.start[:2], scenario.goal)
        print(f"{name:<13} shortest {best:.3f} m (visibility graph, "
              f"{time.perf_counter() - began:.1f} s)", flush=True)
        routes.append((name, scenario, cspace, best))
    print(f"\n{args.runs} runs a route, {args.budget:g} s budget, simplified and pulled taut")
    print(f"{'planner':<17} {'median ratio':>12} {'worst ratio':>11} {'median s':>9}")
    for name in PLANNERS.shipped:
        ratios, seconds = [], []
        factory = PLANNERS.resolve(name, None, Path.cwd()).factory
        for _, scenario, cspace, best in routes:
            params = dataclasses.replace(scenario.planner.spec.params, time_s=args.budget)
            planner = registry.build(factory, PlannerSetup(cspace), params)
            for run in range(args.runs):
                began = time.perf_counter()
                result = planner.plan(scenario.start[:2], scenario.goal, plan_seed(run, 0))
                seconds.append(time.perf_counter() - began)
                ratios.append(result.length / best if result.exact else math.inf)
        print(f"{name:<17} {statistics.median(ratios):>12.4f} {max(ratios):>11.4f} "
              f"{statistics.median(seconds):>9.2f}", flush=True)


if __name__ == "__main__":
    main()
