"""Sweep throughput: runs per minute with one and two local worker processes and with Ray on two
CPUs, side by side in this one run.

Run on demand: ``python benchmarks/sweep.py [--runs N] [--scenario NAME]`` (the Ray line needs
``pip install '.[ray]'``). Runs the same N seeds (default 40) each way and prints the rates,
the local speed-up with two workers (goal: at least 1.8 on a two-core machine) and Ray's time
against the local pool's at two workers (goal: within 10%). Ray's start-up is counted, as a
user waits for it.
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from testbed.scenario import find_scenario
from testbed.sweep import sweep


def _timed(run: Callable[[Path], object]) -> float:
    with tempfile.TemporaryDirectory() as out:
        began = time.perf_counter()
        run(Path(out))
        return time.perf_counter() - began


def _on_ray(path: Path, runs: int, out: Path) -> None:
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        sweep(path, runs, out, executor="ray")
    finally:
        ray.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--scenario", default="paper")
    args = parser.parse_args()
    path = find_scenario(args.scenario)
    seconds = {}
    for label, run in (
            ("1 local worker", lambda out: sweep(path, args.runs, out, jobs=1)),
            ("2 local workers", lambda out: sweep(path, args.runs, out, jobs=2)),
            ("Ray, 2 CPUs", lambda out: _on_ray(path, args.runs, out))):
        if label.startswith("Ray") and importlib.util.find_spec("ray") is None:
            print(f"{label}: skipped (pip install '.[ray]')")
            continue
        seconds[label] = _timed(run)
        print(f"{label}: {seconds[label]:.1f} s for {args.runs} runs of {args.scenario}, "
              f"{60 * args.runs / seconds[label]:.1f} runs a minute", flush=True)
    speedup = seconds["1 local worker"] / seconds["2 local workers"]
    print(f"local speed-up with two workers: {speedup:.2f} (goal >= 1.8: "
          f"{'ok' if speedup >= 1.8 else 'SHORT'})")
    if "Ray, 2 CPUs" in seconds:
        ratio = seconds["Ray, 2 CPUs"] / seconds["2 local workers"]
        print(f"Ray against the local pool at two workers: {ratio:.2f} the time (goal <= 1.10: "
              f"{'ok' if ratio <= 1.10 else 'OVER'})")


if __name__ == "__main__":
    main()
