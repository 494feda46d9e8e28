"""What the tyres' force solve costs a run, replayed on the solves of a real one.

Run on demand: ``python benchmarks/tyre.py [--scenario NAME] [--repeats N] [--against DIR]``.

It runs the scenario once at seed 0 and keeps the arguments of every call the robot made to
:func:`testbed.sim.tyre.implicit_tread_forces` (one a wheel and physics step: about 10,000 on
``paper``). It then replays them all through the solve, ``repeats`` times, and prints the
median time of a replay and of one solve. With ``--against DIR``, a checkout of another
version of the project, the same calls are replayed through that checkout's
``testbed/sim/tyre.py`` too, interleaved with ours, and it prints the ratio and the largest
difference between the two versions' forces, as a share of the friction limit mu N of the
point it acts on.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import testbed.sim.robot as robot_module
from testbed.loop.run import run_scenario
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.sim import tyre

Call = tuple[tuple[Any, ...], dict[str, Any]]


def recorded_calls(scenario: str) -> list[Call]:
    """The arguments of every tread solve of the scenario's run at seed 0."""
    calls: list[Call] = []
    solve = robot_module.implicit_tread_forces

    def recording(*args: Any, **kwargs: Any) -> Any:
        calls.append((args, kwargs))
        return solve(*args, **kwargs)

    robot_module.implicit_tread_forces = recording
    try:
        run_scenario(load_scenario(find_scenario(scenario)), seed=0)
    finally:
        robot_module.implicit_tread_forces = solve
    return calls


def module_from(path: Path, name: str) -> ModuleType:
    """The Python file at ``path`` imported as a module of its own, ``name``."""
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"benchmarks/tyre.py: {path}: not a Python module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def replay(solve: Callable[..., Any], calls: list[Call]) -> float:
    """Seconds to make every call once."""
    began = time.perf_counter()
    for args, kwargs in calls:
        solve(*args, **kwargs)
    return time.perf_counter() - began


def largest_difference(ours: Callable[..., Any], theirs: Callable[..., Any],
                       calls: list[Call]) -> float:
    """The largest difference between two solves' forces over the calls, per mu N."""
    worst = 0.0
    for args, kwargs in calls:
        mu, load = args[3], args[4]  # implicit_tread_forces(slips, drifts, speed, mu, load, ..)
        for (ax, ay), (bx, by) in zip(ours(*args, **kwargs), theirs(*args, **kwargs),
                                      strict=True):
            worst = max(worst, abs(ax - bx) / (mu * load), abs(ay - by) / (mu * load))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--against", type=Path, default=None,
                        help="a checkout of another version, replayed beside this one")
    args = parser.parse_args()
    calls = recorded_calls(args.scenario)
    solves: dict[str, Callable[..., Any]] = {"this": tyre.implicit_tread_forces}
    if args.against is not None:
        other = module_from(args.against.resolve() / "testbed" / "sim" / "tyre.py",
                            "against_tyre")
        solves["against"] = other.implicit_tread_forces
    times: dict[str, list[float]] = {name: [] for name in solves}
    for _ in range(args.repeats):  # interleaved, so that a drift in speed falls on both alike
        for name, solve in solves.items():
            times[name].append(replay(solve, calls))
    print(f"{args.scenario}, seed 0: {len(calls)} tread solves, median of {args.repeats} "
          f"replays")
    for name in solves:
        seconds = statistics.median(times[name])
        print(f"{name:<8} {seconds:7.3f} s a replay, {1e6 * seconds / len(calls):6.1f} us a "
              f"solve")
    if "against" in solves:
        ratio = statistics.median(times["against"]) / statistics.median(times["this"])
        difference = largest_difference(solves["this"], solves["against"], calls)
        print(f"against / this: {ratio:.2f}; largest force difference {difference:.1e} of mu N")


if __name__ == "__main__":
    main()
