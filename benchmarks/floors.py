"""What the floor and the tread do to dead reckoning, with the nominal robot.

Run on demand: ``python benchmarks/floors.py [--seeds 10] [--jobs 2]`` (about four minutes on
two cores). Three tables, each measured in this one run:

1. **Turns on the spot by floor friction**: two turns on the spot on uniform floors of 0.8 down
   to 0.2, the heading error as a share of the turn.
2. **The slippery floor**: the shipped ``slippery`` with its patch at the shipped friction and
   at others, and dried, the nominal robot, dead reckoning in the loop with the calibrated
   kinematics (what is left is the slip), over the seeds: the mean and worst drift per metre,
   and the wet patch's against the dry floor's.
3. **The tread's width**: the nominal robot on the fixed routes of ``tests/data`` and ten turns
   on the spot, dead reckoning with the nominal kinematics, its tyres meeting the floor across
   their 8 mm tread and, for comparison, at one point.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from testbed.config.types import NO_VARIATION, Scenario
from testbed.experiments.manoeuvres import (
    OdometryError,
    odometry_in_loop,
    route_error,
    spin_error,
    without_friction_zones,
)
from testbed.experiments.slip import on_uniform_floor
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.sim import robot as robot_module

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
SPIN_FLOORS = (0.8, 0.6, 0.4, 0.3, 0.25, 0.2)
PATCHES = (0.4, 0.3, 0.25, 0.2)  # the wet patch's friction; the shipped one is among them
ROUTES = ("straight", "turns", "umbmark_cw", "umbmark_ccw", "wet_corner")


def nominal(scenario: Scenario) -> Scenario:
    return dataclasses.replace(scenario, robot=dataclasses.replace(scenario.robot,
                                                                   variation=NO_VARIATION))


def spin_on(friction: float) -> OdometryError:
    return spin_error(on_uniform_floor(nominal(load_scenario(DATA / "spin.toml")), friction), 0,
                      turns=2.0)


def slippery(patch: float | None, seed: int) -> OdometryError:
    """``slippery`` with its patch at ``patch`` (None: dried)."""
    scenario = nominal(load_scenario(find_scenario("slippery")))
    if patch is None:
        scenario = without_friction_zones(scenario)
    else:
        scenario = dataclasses.replace(scenario, world=dataclasses.replace(
            scenario.world, zones=tuple(dataclasses.replace(zone, friction=patch)
                                        for zone in scenario.world.zones)))
    return route_error(odometry_in_loop(scenario, calibrated=True), seed)


MEASURED = robot_module.Robot._measure_geometry


def _pointed(self, joints):  # type: ignore[no-untyped-def]
    """The robot as if its wheels had no width: one contact point each."""
    return dataclasses.replace(MEASURED(self, joints), tread_width=0.0)


def tread(route: str, width: bool) -> OdometryError:
    """A route (or ten turns on the spot) with the tyres' tread, or with one contact point."""
    # a worker runs many jobs: set the geometry either way, never leave it as the last job's
    robot_module.Robot._measure_geometry = (  # type: ignore[method-assign]
        MEASURED if width else _pointed)
    scenario = nominal(load_scenario(DATA / f"{route}.toml"))
    if route == "spin":
        return spin_error(scenario, 0)
    return route_error(odometry_in_loop(scenario), 0)


def _call(job: tuple) -> OdometryError:
    function, *args = job
    return function(*args)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    seeds = range(args.seeds)
    shipped = load_scenario(find_scenario("slippery")).world.zones[0].friction
    patches = sorted({*PATCHES, shipped}, reverse=True)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        spins = list(pool.map(_call, [(spin_on, mu) for mu in SPIN_FLOORS]))
        print("Two turns on the spot, the nominal robot: heading error, share of the turn")
        for mu, error in zip(SPIN_FLOORS, spins, strict=True):
            print(f"  floor {mu:<5g} {error.heading_error_deg:+8.2f} deg  "
                  f"{error.heading_error_deg / 720.0:+.2%}")
        print()
        floors = [None, *patches]
        runs = list(pool.map(_call, [(slippery, patch, s) for patch in floors for s in seeds]))
        drift = {patch: [e.drift_pct for e in runs[i * len(seeds):(i + 1) * len(seeds)]]
                 for i, patch in enumerate(floors)}
        dry = statistics.fmean(drift[None])
        print(f"slippery, the nominal robot, calibrated dead reckoning in the loop, seeds "
              f"0-{args.seeds - 1}: drift per metre, mean and worst, and against the dry floor")
        for patch in floors:
            name = "dried (0.8)" if patch is None else (
                f"patch {patch:g}" + (" (shipped)" if patch == shipped else ""))
            mean = statistics.fmean(drift[patch])
            print(f"  {name:<22}{mean:8.3f}% {max(drift[patch]):8.3f}%   {mean / dry:5.2f}x")
        print()
        names = (*ROUTES, "spin")
        jobs = [(tread, name, width) for name in names for width in (False, True)]
        treads = list(pool.map(_call, jobs))
        print("The tread's width, the nominal robot, nominal dead reckoning: drift per metre / "
              "heading error at the end")
        print(f"  {'route':<13}{'one contact point':>24}{'8 mm tread':>24}")
        for i, name in enumerate(names):
            point, wide = treads[2 * i], treads[2 * i + 1]
            cells = [f"{e.drift_pct:7.3f}% / {e.heading_error_deg:+7.2f} deg" for e in
                     (point, wide)]
            print(f"  {name:<13}{cells[0]:>24}{cells[1]:>24}")


if __name__ == "__main__":
    main()
