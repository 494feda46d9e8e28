"""How close the planners come to the shortest path, and how long they take.

Run on demand: ``python benchmarks/planning.py [--runs N] [--budget S | --iterations N]
[--planners A,B]``. For every shipped route it computes the shortest collision-free path in
the same inflated footprint with a visibility graph
(:func:`testbed.planning.visibility.shortest_path_length` says how), then plans each route ``runs``
times with each planner, simplified and pulled taut as the planner's settings say, and prints
the planned length divided by the shortest, and the planning time (the forked planning
process's, as a run waits for it), per planner: median over runs and routes, and the worst,
with where it was.

By default every planner plans with the scenario's own settings, as a run does; ``--budget``
gives each plan a wall-clock budget instead (not reproducible), ``--iterations`` a number of
iterations. One more row, ``rrtstar-fast``, is RRT* with informed sampling, rewired by radius
and with 6,000 iterations (``informed = true``, ``k_nearest = false``, ``iterations = 6000``);
the last line gives its median time against the default RRT*'s. Goals for RRT*: within 0.5% of
the shortest at the median and 3% at worst.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from pathlib import Path

from testbed.config import registry, resources
from testbed.config.registry import PLANNERS
from testbed.loop.navigation import configuration_space
from testbed.planning.base import PlannerSetup, plan_seed
from testbed.planning.visibility import shortest_path_length
from testbed.scenario.loading import find_scenario, load_scenario

ROBOT_RADIUS = 0.0427  # [m] diffbot's, as PyBullet reports it
FAST = "rrtstar-fast"  # RRT* sampling informed, rewired by radius, with fewer iterations
FAST_SETTINGS = {"iterations": 6000, "k_nearest": False, "informed": True}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--budget", type=float, default=0.0,
                        help="> 0: seconds per plan instead of the scenario's iterations")
    parser.add_argument("--iterations", type=int, default=0,
                        help="> 0: this many iterations a plan instead of the scenario's")
    parser.add_argument("--planners", default=",".join([*PLANNERS.shipped, FAST]),
                        help=f"comma-separated (default: every shipped planner and {FAST})")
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
    budget = (f"{args.budget:g} s budget" if args.budget > 0 else
              f"{args.iterations} iterations" if args.iterations > 0 else
              "the scenarios' own settings")
    print(f"\n{args.runs} runs a route, {budget}, simplified and pulled taut")
    print(f"{'planner':<17} {'median ratio':>12} {'worst ratio':>11} {'median s':>9}  worst")
    medians: dict[str, float] = {}
    for name in args.planners.split(","):
        ratios, seconds, where = [], [], []
        factory = PLANNERS.resolve("rrtstar" if name == FAST else name, None,
                                   Path.cwd()).factory
        for route, scenario, cspace, best in routes:
            params = scenario.planner.spec.params
            if name == FAST:
                params = dataclasses.replace(params, **FAST_SETTINGS)
            elif args.budget > 0:
                params = dataclasses.replace(params, time_s=args.budget)
            elif args.iterations > 0:
                params = dataclasses.replace(params, time_s=0.0, iterations=args.iterations)
            planner = registry.build(factory, PlannerSetup(cspace), params)
            for run in range(args.runs):
                began = time.perf_counter()
                result = planner.plan(scenario.start[:2], scenario.goal, plan_seed(run, 0))
                seconds.append(time.perf_counter() - began)
                ratios.append(result.length / best if result.exact else math.inf)
                where.append(f"{route} run {run}")
        worst = max(range(len(ratios)), key=ratios.__getitem__)
        medians[name] = statistics.median(seconds)
        print(f"{name:<17} {statistics.median(ratios):>12.4f} {ratios[worst]:>11.4f} "
              f"{medians[name]:>9.2f}  {where[worst]}", flush=True)
    if "rrtstar" in medians and FAST in medians:
        print(f"\n{FAST}'s median time against rrtstar's: "
              f"{medians['rrtstar'] / medians[FAST]:.1f} times faster")


if __name__ == "__main__":
    main()
