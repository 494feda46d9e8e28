"""Sweep throughput: runs per minute with one and two local worker processes and with Ray on two
CPUs, side by side in this one run.

Run on demand: ``python benchmarks/sweep.py [--runs N] [--scenario NAME]`` (the Ray lines need
``pip install '.[ray]'``). Runs the same N seeds (default 40) each way and prints the rates,
the local speed-up with two workers (goal: at least 1.8 on a two-core machine) and Ray's time
against the local pool's at two workers (goal: within 10%), with Ray's start-up and shut-down
counted, as a user waits for them, and without (a cluster already running). It also prints the
mean time of one run, planning excluded, in the pool's workers and in Ray's: what the
machine's cores give each run once Ray's own processes take their share.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from testbed.experiments.sweep import sweep
from testbed.scenario.loading import find_scenario


def _timed(run: Callable[[Path], object]) -> tuple[float, float]:
    """Wall time of a sweep, and the mean wall time of its runs without their planning."""
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        began = time.perf_counter()
        run(out)
        seconds = time.perf_counter() - began
        runs = [json.loads(p.read_text()) for p in out.glob("run-seed*.json")]
        per_run = sum(r["wall_s"] - r["planning_s"] for r in runs) / len(runs)
    return seconds, per_run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--scenario", default="paper")
    args = parser.parse_args()
    path = find_scenario(args.scenario)
    seconds, per_run = {}, {}

    def report(label: str, took: float, run_s: float) -> None:
        seconds[label], per_run[label] = took, run_s
        print(f"{label}: {took:.1f} s for {args.runs} runs of {args.scenario}, "
              f"{60 * args.runs / took:.1f} runs a minute (a run, planning excluded, "
              f"{run_s:.2f} s)", flush=True)

    report("1 local worker", *_timed(lambda out: sweep(path, args.runs, out, jobs=1)))
    report("2 local workers", *_timed(lambda out: sweep(path, args.runs, out, jobs=2)))
    if importlib.util.find_spec("ray") is None:
        print("Ray: skipped (pip install '.[ray]')")
    else:
        import ray

        began = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                 configure_logging=False)
        start = time.perf_counter() - began
        took, run_s = _timed(lambda out: sweep(path, args.runs, out, executor="ray"))
        began = time.perf_counter()
        ray.shutdown()
        stop = time.perf_counter() - began
        report("Ray, 2 CPUs, running already", took, run_s)
        print(f"Ray's start-up {start:.1f} s, shut-down {stop:.1f} s")
        seconds["Ray, 2 CPUs"] = took + start + stop
    speedup = seconds["1 local worker"] / seconds["2 local workers"]
    print(f"local speed-up with two workers: {speedup:.2f} (goal >= 1.8: "
          f"{'ok' if speedup >= 1.8 else 'SHORT'})")
    if "Ray, 2 CPUs" in seconds:
        for label in ("Ray, 2 CPUs", "Ray, 2 CPUs, running already"):
            ratio = seconds[label] / seconds["2 local workers"]
            print(f"{label}, against the local pool at two workers: {ratio:.2f} the time "
                  f"(goal <= 1.10: {'ok' if ratio <= 1.10 else 'OVER'})")


if __name__ == "__main__":
    main()
