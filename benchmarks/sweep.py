"""How much faster a sweep runs with two worker processes than with one.

Run on demand: ``python benchmarks/sweep.py [--runs N] [--scenario NAME]``. Runs the same N
seeds twice, with one job and with two, side by side in this one run, and prints the wall
times and their ratio (goal: at least 1.8 on a two-core machine).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from testbed.scenario import find_scenario
from testbed.sweep import sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=12)  # fewer leave one job idle at the end
    parser.add_argument("--scenario", default="paper")
    args = parser.parse_args()
    path = find_scenario(args.scenario)
    seconds = {}
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory() as out:
            began = time.perf_counter()
            sweep(path, args.runs, Path(out), jobs=jobs)
            seconds[jobs] = time.perf_counter() - began
        print(f"{jobs} job{'s' if jobs > 1 else ''}: {seconds[jobs]:.1f} s for {args.runs} runs "
              f"of {args.scenario}", flush=True)
    speedup = seconds[1] / seconds[2]
    print(f"speed-up with two jobs: {speedup:.2f} (goal >= 1.8: "
          f"{'ok' if speedup >= 1.8 else 'SHORT'})")


if __name__ == "__main__":
    main()
