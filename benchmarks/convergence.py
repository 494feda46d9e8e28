"""Contact convergence in the time step: does the odometry error come from the robot, or from
the integrator? And how much of it is the tyres' slip, how much the robot's drawn geometry?

Run on demand: ``python benchmarks/convergence.py [--rates 250,500,1000] [--iterations 50,100]
[--seeds 10]`` (about 20 minutes on two cores).

1. **Slip, by physics rate and solver iterations.** The nominal robot (no drawn deviation: its
   geometry is its drawing's, so what dead reckoning gets wrong is the tyres' slip and scrub)
   drives the fixed routes of ``tests/data`` (straight, turns, the wet corner wet and dried,
   short, the UMBmark square both ways) with odometry in the loop, and turns ten times on the
   spot, at each physics rate f and solver iteration count n. It measures the odometry drift
   per metre driven [%] and the absolute heading error at the end [deg]; the nominal robot's
   runs do not depend on the seed. A setting (f, n) *agrees* with another when, on every
   route, the slip differs by at most 10% of the other's, or 0.02 percentage points, whichever
   is larger: the drift per metre, and for the turns on the spot the heading error (0.02
   degrees). The heading error at the end of a route is the small difference of its turns'
   large errors, which partly cancel; where it differs by more, that is printed beside the
   verdict. A setting *passes* when it agrees with (2f, n) and, where it was run, with (f, 2n),
   with ``control_hz`` dividing f.
2. **Closed loop.** The default is the first passing setting (the lowest rate, then the fewest
   iterations) that agrees with (2f, n) also closed loop: every shipped scenario driven with
   the in-loop filter steering (odometry beside it) at the seeds, each seed its own drawn
   robot, runs with a collision left out, their mean drift within 5% (a closed loop's route
   changes with the last bit, so single scenarios scatter; pooled over all of them the mean is
   steady).
3. **Slip against geometry.** At the default, the fixed routes with each seed's drawn robot:
   the drift and heading error of the drawn robots beside the nominal robot's, and the share
   of the drawn robots' mean drift that the slip alone accounts for.
4. The routes at the default with cone friction on (the setting the testbed turns off), and
   each shipped scenario's figures closed loop at the default and its double.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from testbed.config import resources
from testbed.config.types import NO_VARIATION
from testbed.experiments.manoeuvres import (
    OdometryError,
    odometry_in_loop,
    route_error,
    spin_error,
    with_physics_rate,
    without_friction_zones,
)
from testbed.scenario.loading import find_scenario, load_scenario

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
ROUTES = ("straight", "turns", "wet_corner", "short", "umbmark_ccw", "umbmark_cw")
SPIN = "spin"  # ten turns on the spot
RELATIVE, DRIFT_FLOOR, HEADING_FLOOR = 0.10, 0.02, 0.02
POOLED = 0.05  # closed loop: the mean drift over every shipped scenario's runs


@dataclasses.dataclass(frozen=True)
class Job:
    path: str
    kind: str  # "route" (odometry in the loop), "spin", or "closed" (the scenario as shipped)
    physics_hz: int
    iterations: int | None
    seed: int
    cone_friction: bool = False
    dry: bool = False  # the world's friction zones dried
    nominal: bool = False  # the nominal robot, no drawn deviation: the slip alone


DRY = "wet_corner_dry"  # the wet corner with its patch dried, to compare


def run_job(job: Job) -> OdometryError:
    scenario = load_scenario(Path(job.path))
    scenario = with_physics_rate(scenario, job.physics_hz, job.iterations)
    if job.dry:
        scenario = without_friction_zones(scenario)
    if job.nominal:
        scenario = dataclasses.replace(scenario, robot=dataclasses.replace(
            scenario.robot, variation=NO_VARIATION))
    if job.cone_friction:
        scenario = dataclasses.replace(scenario, rates=dataclasses.replace(
            scenario.rates, cone_friction=True))
    if job.kind == "spin":
        return spin_error(scenario, job.seed)
    if job.kind == "route":
        scenario = odometry_in_loop(scenario)
    return route_error(scenario, job.seed)


def _means(errors: list[OdometryError]) -> tuple[float, float, float]:
    """Mean drift [%], mean |heading error| [deg] and mean collisions over seeds."""
    drifts = [e.drift_pct for e in errors]
    drift = statistics.fmean(drifts) if all(d == d for d in drifts) else float("nan")
    return (drift, statistics.fmean(abs(e.heading_error_deg) for e in errors),
            statistics.fmean(e.collisions for e in errors))


def _close(a: float, b: float, floor: float) -> bool:
    if a != a and b != b:  # NaN: no distance driven (turns on the spot)
        return True
    return abs(a - b) <= max(RELATIVE * abs(b), floor)


def closed_loop_scenarios() -> list[str]:
    """The shipped scenarios the closed-loop comparison drives: all but those with a kidnap,
    whose fixed offset sets the robot down wherever it has got to, which moves with the
    physics rate (at 500 Hz, faults' seed 0 would be set down inside a box)."""
    return [name for name in resources.shipped_names("scenario")
            if not any(f.kind == "kidnap" for f in load_scenario(find_scenario(name)).faults)]


def closed_loop(pool: ProcessPoolExecutor, hz: int, n: int, seeds: range,
                cache: dict[tuple[int, int], list[OdometryError]]) -> list[OdometryError]:
    """Every scenario of :func:`closed_loop_scenarios` closed loop at (hz, n): scenario by
    scenario, seed by seed."""
    if (hz, n) not in cache:
        jobs = [Job(str(find_scenario(name)), "closed", hz, n, s)
                for name in closed_loop_scenarios() for s in seeds]
        cache[hz, n] = list(pool.map(run_job, jobs, chunksize=2))
    return cache[hz, n]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rates", default="250,500,1000",
                        help="physics rates to compare, each against its double if listed")
    parser.add_argument("--iterations", default="50,100",
                        help="solver iteration counts, each against its double if listed")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    rates = sorted(int(r) for r in args.rates.split(","))
    counts = sorted(int(n) for n in args.iterations.split(","))
    settings = [(hz, n) for n in counts for hz in rates]
    seeds = range(args.seeds)
    closed: dict[tuple[int, int], list[OdometryError]] = {}
    routes = {name: str(DATA / f"{name}.toml") for name in (*ROUTES, SPIN)}
    routes[DRY] = routes["wet_corner"]

    def job(name: str, hz: int, n: int, seed: int = 0, cone: bool = False,
            nominal: bool = True) -> Job:
        return Job(routes[name], "spin" if name == SPIN else "route", hz, n, seed,
                   cone_friction=cone, dry=name == DRY, nominal=nominal)

    def agree(a: tuple[int, int], b: tuple[int, int]) -> list[str]:
        """The routes on which settings ``a`` and ``b`` differ in slip by more than the bound:
        the drift per metre, and the heading error of the turns on the spot, where there is
        no drift to judge."""
        return [name for name in routes
                if not (_close(table[name, a][0], table[name, b][0], DRIFT_FLOOR)
                        and (name != SPIN or _close(table[name, a][1], table[name, b][1],
                                                    HEADING_FLOOR)))]

    def heading_apart(a: tuple[int, int], b: tuple[int, int]) -> list[str]:
        """The routes whose heading error at the end differs by more than the bound."""
        return [f"{name} ({table[name, a][1]:.2f} against {table[name, b][1]:.2f} deg)"
                for name in routes
                if not _close(table[name, a][1], table[name, b][1], HEADING_FLOOR)]

    jobs = [job(name, hz, n) for name in routes for hz, n in settings]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = dict(zip(jobs, pool.map(run_job, jobs, chunksize=2), strict=True))
        table = {(name, (hz, n)): _means([results[job(name, hz, n)]])
                 for name in routes for hz, n in settings}
        print("Slip alone: the nominal robot, odometry in the loop: drift per metre [%] / "
              "|heading error| at the end [deg], by physics rate and solver iterations")
        print(f"{'route':<15}" + "".join(f"{f'{hz} Hz, {n} it':>17}" for hz, n in settings)
              + "  collisions")
        for name in routes:
            cells = "".join(f"{table[name, key][0]:>8.3f} /{table[name, key][1]:>7.3f}"
                            for key in settings)
            hits = max(table[name, key][2] for key in settings)
            print(f"{name:<15}{cells}  {hits:>6.1f}")
        print()
        candidates = []
        for hz, n in sorted(settings):  # the lowest rate first, then the fewest iterations
            compared = [key for key in ((hz * 2, n), (hz, n * 2)) if key in settings]
            if (hz * 2, n) not in compared:
                continue
            failing = {key: agree((hz, n), key) for key in compared}
            for key, names in failing.items():
                verdict = "agrees" if not names else f"differs on {', '.join(names)}"
                print(f"{hz} Hz, {n} iterations against {key[0]} Hz, {key[1]} iterations: "
                      f"{verdict}")
                apart = heading_apart((hz, n), key)
                if apart:
                    print(f"  the heading at the end, beyond the bound: {', '.join(apart)}")
            if not any(failing.values()):
                candidates.append((hz, n))
        print()
        default = None
        for hz, n in candidates:  # then closed loop, pooled, until one agrees
            pooled = [statistics.fmean(e.drift_pct for e in errors if e.collisions == 0)
                      for errors in (closed_loop(pool, hz * k, n, seeds, closed)
                                     for k in (1, 2))]
            close = abs(pooled[0] - pooled[1]) <= POOLED * pooled[1]
            print(f"closed loop, {hz} Hz against {2 * hz} Hz at {n} iterations: mean drift "
                  f"{pooled[0]:.3f}% against {pooled[1]:.3f}% over the shipped scenarios' "
                  f"runs without a collision: {'agrees' if close else 'differs'}")
            if close:
                default = (hz, n)
                break
        print(f"default: {f'{default[0]} Hz, {default[1]} iterations' if default else 'none'}")
        if default is None:
            return 1
        rate, iterations = default

        drawn = [job(name, rate, iterations, s, nominal=False) for name in routes
                 for s in seeds]
        drawn_results = list(pool.map(run_job, drawn, chunksize=4))
        print()
        print(f"At {rate} Hz, {iterations} iterations: the drawn robots of seeds 0-"
              f"{args.seeds - 1} (geometry and slip) against the nominal robot (slip alone)")
        print(f"{'route':<15}{'drawn':>17}{'nominal':>17}  slip's share of the drift")
        for i, name in enumerate(routes):
            total = _means(drawn_results[i * len(seeds):(i + 1) * len(seeds)])
            alone = table[name, default]
            share = (f"{alone[0] / total[0]:.0%}" if total[0] == total[0] and total[0] > 0
                     else "-")
            print(f"{name:<15}{total[0]:>8.3f} /{total[1]:>7.3f}{alone[0]:>8.3f} /"
                  f"{alone[1]:>7.3f}  {share}")

        cone = [job(name, rate, iterations, cone=True) for name in routes]
        cone_results = list(pool.map(run_job, cone))
        print()
        print(f"At {rate} Hz, {iterations} iterations, the nominal robot, cone friction off (the "
              f"testbed's setting) and on:")
        for i, name in enumerate(routes):
            on = _means([cone_results[i]])
            off = table[name, default]
            print(f"{name:<15}{off[0]:>8.3f} /{off[1]:>7.3f}   {on[0]:>8.3f} /{on[1]:>7.3f}")

        names = closed_loop_scenarios()
        print()
        print(f"Shipped scenarios but those with a kidnap, closed loop, odometry beside the "
              f"in-loop filter: {rate} Hz and {2 * rate} Hz, {iterations} iterations")
        runs = [closed_loop(pool, rate * k, iterations, seeds, closed) for k in (1, 2)]
        for i, name in enumerate(names):
            pair = [_means(errors[i * len(seeds):(i + 1) * len(seeds)]) for errors in runs]
            ok = (_close(pair[0][0], pair[1][0], DRIFT_FLOOR)
                  and _close(pair[0][1], pair[1][1], HEADING_FLOOR))
            print(f"{name:<15}{pair[0][0]:>8.3f} /{pair[0][1]:>7.3f}   {pair[1][0]:>8.3f} /"
                  f"{pair[1][1]:>7.3f}   {'within' if ok else 'outside'} the bound, "
                  f"collisions {pair[0][2]:.1f} / {pair[1][2]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
