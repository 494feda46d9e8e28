"""Peak resident memory of a long run: ten simulated minutes of laps round the open test floor.

Run on demand: ``python benchmarks/memory.py [--minutes M]``. The run holds its trace in arrays
allocated for the whole run (``testbed/loop/trace.py``), so its memory is known from its start;
this prints the process's resident memory before the run and its peak after it (goal: the
peak under 500 MB), and how long the run took.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import time
from pathlib import Path

from testbed.loop.run import run_scenario
from testbed.scenario.loading import load_scenario

ROOT = Path(__file__).resolve().parent.parent
LAP = [(5.0, 1.0), (5.0, 5.0), (1.0, 5.0), (1.0, 1.0)]  # [m] a 4 m square on the open floor


def _resident_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    args = parser.parse_args()
    base = load_scenario(ROOT / "tests" / "data" / "umbmark_ccw.toml")
    laps = int(args.minutes * 60 / 20) + 2  # a lap takes about 20 s: more than enough laps
    route = LAP * laps
    scenario = dataclasses.replace(
        base, duration_s=60.0 * args.minutes, waypoints=tuple(route[:-1]), goal=route[-1],
        lidar=dataclasses.replace(base.lidar, max_range=1.5))  # poles along the walls in sight
    before = _resident_mb()
    began = time.perf_counter()
    result = run_scenario(scenario, seed=0)
    wall = time.perf_counter() - began
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux
    print(f"{result.times[-1]:.0f} s simulated ({len(result.times)} control ticks, "
          f"{result.summary.distance_m:.0f} m driven) in {wall:.0f} s")
    print(f"resident memory before the run {before:.0f} MB, peak {peak:.0f} MB "
          f"(goal < 500 MB: {'ok' if peak < 500 else 'OVER'})")


if __name__ == "__main__":
    main()
