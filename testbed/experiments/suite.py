"""``testbed check``: every scenario under some paths, at some seeds, run in parallel and
judged by its own ``[expect]``; a JUnit XML report, which every CI system reads, and a table.

A case is one scenario at one seed. It fails when an expectation of the scenario's does not
hold for the run's results (each failed expectation a line: field, value, bound), and is an
error when the run could not be made (its error's line). A scenario without ``[expect]``
passes when it runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from testbed.core.errors import TestbedError
from testbed.evaluation.expect import check
from testbed.experiments.sweep import RunRecord, Task, _run_local
from testbed.outputs.export import atomic_text
from testbed.outputs.report import UNCALIBRATED, UNCALIBRATED_NOTE
from testbed.scenario.loading import find_scenario, load_scenario


@dataclass(frozen=True)
class Case:
    """One scenario at one seed, judged."""

    scenario: str  # its name
    path: Path
    seed: int
    seconds: float  # [s] the run's wall time
    failures: list[str] = field(default_factory=list)  # expectations that did not hold
    error: str | None = None  # the run could not be made
    calibration: str = UNCALIBRATED  # what the estimators were told by (the results' field)

    @property
    def passed(self) -> bool:
        return not self.failures and self.error is None


def scenario_files(paths: list[str]) -> list[Path]:
    """The scenario files under ``paths``: each a file, a folder (its ``*.toml``, not its
    subfolders: the calibration files live in one), or a shipped scenario's name."""
    found: list[Path] = []
    for name in paths:
        path = Path(name)
        if path.is_dir():
            files = sorted(path.glob("*.toml"))
            if not files:
                raise TestbedError(f"{path}: holds no scenario (*.toml)")
            found += files
        elif path.suffix or "/" in name:
            if not path.is_file():
                raise TestbedError(f"{path}: no such scenario file")
            found.append(path)
        else:
            found.append(find_scenario(name))
    return list(dict.fromkeys(p.resolve() for p in found))


def run_suite(paths: list[str], seeds: int, jobs: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> list[Case]:
    """Every scenario under ``paths`` at seeds 0 .. ``seeds`` - 1, ``jobs`` runs at a time;
    each scenario is loaded (and so checked) first, so a bad one stops the suite before any
    run, in one line."""
    files = scenario_files(paths)
    scenarios = {path: load_scenario(path) for path in files}
    tasks: list[Task] = [(str(path), seed, None, False) for path in files
                         for seed in range(seeds)]
    records: dict[tuple[str, int], RunRecord] = {}

    def done(task: Task, record: RunRecord) -> None:
        records[(task[0], task[1])] = record
        if progress is not None:
            progress(len(records), len(tasks))

    _run_local(tasks, jobs, done)
    cases = []
    for path in files:
        scenario = scenarios[path]
        for seed in range(seeds):
            results = records[(str(path), seed)].results
            if "error" in results:
                cases.append(Case(scenario.name, path, seed, 0.0, error=results["error"]))
                continue
            failed = [f.line() for f in check(scenario.expect, results, "run")]
            cases.append(Case(scenario.name, path, seed, float(results.get("wall_s", 0.0)),
                              failed, calibration=str(results.get("calibration",
                                                                  UNCALIBRATED))))
    return cases


def junit_xml(cases: list[Case], elapsed_s: float) -> str:
    """The cases as a JUnit XML report: one test suite, a test case per scenario and seed."""
    failures = sum(1 for c in cases if c.failures and c.error is None)
    errors = sum(1 for c in cases if c.error is not None)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<testsuites name="testbed check" tests="{len(cases)}" failures="{failures}" '
             f'errors="{errors}" time="{elapsed_s:.3f}">',
             f'  <testsuite name="testbed check" tests="{len(cases)}" failures="{failures}" '
             f'errors="{errors}" time="{elapsed_s:.3f}" '
             f'timestamp={quoteattr(time.strftime("%Y-%m-%dT%H:%M:%S"))}>']
    for case in cases:
        head = (f'    <testcase classname={quoteattr(case.scenario)} '
                f'name={quoteattr(f"seed {case.seed}")} file={quoteattr(str(case.path))} '
                f'time="{case.seconds:.3f}"')
        note = ([f"      <system-out>{escape(UNCALIBRATED_NOTE)}</system-out>"]
                if case.error is None and case.calibration == UNCALIBRATED else [])
        if case.passed and not note:
            lines.append(head + "/>")
            continue
        lines.append(head + ">")
        lines += note
        if case.passed:
            lines.append("    </testcase>")
            continue
        if case.error is not None:
            lines.append(f"      <error message={quoteattr(case.error.splitlines()[0][:500])}>"
                         f"{escape(case.error)}</error>")
        else:
            lines.append(f"      <failure message={quoteattr(case.failures[0])}>"
                         f"{escape(chr(10).join(case.failures))}</failure>")
        lines.append("    </testcase>")
    lines += ["  </testsuite>", "</testsuites>"]
    return "\n".join(lines) + "\n"


def write_junit(target: Path, cases: list[Case], elapsed_s: float) -> None:
    with atomic_text(target) as handle:
        handle.write(junit_xml(cases, elapsed_s))


def suite_table(cases: list[Case]) -> str:
    """A line per scenario: its seeds passed, and the first failure or error."""
    by: dict[str, list[Case]] = {}
    for case in cases:
        by.setdefault(case.scenario, []).append(case)
    width = max([len("scenario"), *(len(name) for name in by)])
    lines = [f"{'scenario':<{width}}  passed  first failure", f"{'-' * width}  ------  "
             f"{'-' * 13}"]
    for name, runs in by.items():
        passed = sum(c.passed for c in runs)
        first = next((c for c in runs if not c.passed), None)
        why = "" if first is None else (f"seed {first.seed}: "
                                        + (first.error.splitlines()[-1] if first.error
                                           else first.failures[0]))
        lines.append(f"{name:<{width}}  {passed:>2}/{len(runs):<3}  {why}"[:100].rstrip())
    total = sum(c.passed for c in cases)
    lines += ["", f"{total} of {len(cases)} cases passed"]
    uncalibrated = [name for name, runs in by.items()
                    if any(c.error is None and c.calibration == UNCALIBRATED for c in runs)]
    if uncalibrated:
        lines += [f"{UNCALIBRATED_NOTE}: {', '.join(uncalibrated)}"]
    return "\n".join(lines)

