"""What ``import testbed`` costs, against a bare interpreter and against importing what a run
needs (``testbed.run`` resolved: the loop, the physics, the filters, numpy and scipy).

Run on demand: ``python benchmarks/imports.py``. Each figure is the median wall time of a
fresh interpreter doing it, over several repeats, measured side by side in this one run; the
ratios are what to compare across machines.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

REPEATS = 15
COMMANDS = {
    "python -c pass": "pass",
    "import testbed": "import testbed",
    "testbed.run resolved": "import testbed; testbed.run",
}


def wall_time(code: str) -> float:
    """Median seconds for a fresh interpreter to run ``code``."""
    samples = []
    for _ in range(REPEATS):
        began = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        samples.append(time.perf_counter() - began)
    return statistics.median(samples)


def main() -> None:
    times = {label: wall_time(code) for label, code in COMMANDS.items()}
    bare = times["python -c pass"]
    for label, seconds in times.items():
        print(f"{label:24s} {seconds * 1e3:8.1f} ms   {seconds / bare:5.2f} x bare")
    extra = times["import testbed"] - bare
    full = times["testbed.run resolved"] - bare
    added = (f"adds {extra * 1e3:.1f} ms" if extra > 0
             else "adds nothing beyond the noise of a bare interpreter")
    print(f"import testbed {added}; resolving testbed.run adds {full * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
