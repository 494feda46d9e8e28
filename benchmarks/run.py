"""What one ``testbed run`` costs, from the command to the results file, and where it goes.

Run on demand: ``python benchmarks/run.py [--scenario NAME] [--repeats N] [--against DIR]``.

- **End to end**: ``testbed run NAME --quiet --json FILE`` as a user types it, each time in a
  fresh process: its wall time, and the CPU time of it and its children (the planning
  process's too), the median of ``repeats``.
- **Where the time goes**, in a fresh process with the same code: the imports of the run's
  code, the set-up (the world, the robot, the sensors and the estimators), the first plan (its
  forked process, as the run waits for it), the loop, the summary, and writing the results
  file. What is left of the end-to-end time is the interpreter's own start and exit.

With ``--against DIR``, a checkout of another version of the project (today's main, say: ``git
worktree add /tmp/main main``), each measurement is also made with that checkout's code,
interleaved with ours, and the ratios are printed: both are measured in the one run, on the
one machine. Each version first runs once untimed, which compiles its bytecode as a user's
first run does (even where ``PYTHONDONTWRITEBYTECODE`` is set). Each runs in its own
checkout's folder (``python -m`` and ``-c`` put the working folder first on the path, ahead
of ``PYTHONPATH``), and each phase run says which ``testbed`` it imported, which must be its
checkout's.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PHASES = ("imports", "set-up", "planning", "loop", "summary", "results file")
HERE = Path(__file__).resolve().parent.parent  # this checkout

# the phases, timed in a fresh interpreter: printed as one JSON line
PHASE_SCRIPT = """
import json, sys, time
from pathlib import Path
began = time.perf_counter()
import testbed
from testbed.cli.jobs import run_job  # noqa: F401  (the run's imports, as the CLI makes them)
from testbed.loop.run import ClosedLoop
from testbed.outputs.export import write_json
from testbed.scenario.loading import find_scenario, load_scenario
imported = time.perf_counter()
scenario = load_scenario(find_scenario(sys.argv[1]))
with ClosedLoop(scenario) as loop:
    set_up = time.perf_counter()
    loop.run()
    ran = time.perf_counter()
    result = loop.result()
    summed = time.perf_counter()
write_json(Path(sys.argv[2]), result.summary.to_json())
written = time.perf_counter()
planning = result.summary.planning_s
print(json.dumps({"testbed": testbed.__file__, "imports": imported - began,
                  "set-up": set_up - imported - planning, "planning": planning,
                  "loop": ran - set_up, "summary": summed - ran, "results file": written - summed}))
"""


def _environment(checkout: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's runs import compiled bytecode
    env["PYTHONPATH"] = os.pathsep.join([str(checkout), env.get("PYTHONPATH", "")])
    return env


def _end_to_end(scenario: str, checkout: Path, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds of one ``testbed run``, in a fresh process."""
    command = [sys.executable, "-m", "testbed", "run", scenario, "--quiet", "--json", str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    began = time.perf_counter()
    subprocess.run(command, env=_environment(checkout), cwd=checkout, check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - began
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _phases(scenario: str, checkout: Path, out: Path) -> dict[str, float]:
    done = subprocess.run([sys.executable, "-c", PHASE_SCRIPT, scenario, str(out)],
                          env=_environment(checkout), cwd=checkout, check=True,
                          capture_output=True, text=True)
    phases = json.loads(done.stdout.strip().splitlines()[-1])
    imported = Path(phases.pop("testbed")).resolve()
    if not imported.is_relative_to(checkout):
        sys.exit(f"benchmarks/run.py: the run in {checkout} imported {imported}")
    return {phase: float(seconds) for phase, seconds in phases.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--against", type=Path, default=None,
                        help="a checkout of another version, measured beside this one")
    args = parser.parse_args()
    versions: dict[str, Path] = {"this": HERE}
    if args.against is not None:
        versions["against"] = args.against.resolve()
    walls: dict[str, list[float]] = {v: [] for v in versions}
    cpus: dict[str, list[float]] = {v: [] for v in versions}
    phases: dict[str, list[dict[str, float]]] = {v: [] for v in versions}
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "results.json"
        for checkout in versions.values():  # untimed: each writes its bytecode, as a user's
            _phases(args.scenario, checkout, out)  # first run does
        for _ in range(args.repeats):  # interleaved, so that a drift in the machine's speed
            for version, checkout in versions.items():  # falls on both alike
                wall, cpu = _end_to_end(args.scenario, checkout, out)
                walls[version].append(wall)
                cpus[version].append(cpu)
                phases[version].append(_phases(args.scenario, checkout, out))
    print(f"testbed run {args.scenario}, median of {args.repeats} fresh processes each")
    header = f"{'':<26}" + "".join(f"{v:>10}" for v in versions)
    if args.against is not None:
        header += f"{'against/this':>14}"
    print(header)

    def row(label: str, values: dict[str, float]) -> None:
        line = f"{label:<26}" + "".join(f"{values[v]:>10.3f}" for v in versions)
        if args.against is not None and values["this"] > 0:
            line += f"{values['against'] / values['this']:>14.2f}"
        print(line)

    row("end to end, wall [s]", {v: statistics.median(walls[v]) for v in versions})
    row("end to end, CPU [s]", {v: statistics.median(cpus[v]) for v in versions})
    for phase in PHASES:
        row(f"  {phase} [s]", {v: statistics.median(p[phase] for p in phases[v])
                               for v in versions})


if __name__ == "__main__":
    main()
