"""``testbed check``: every scenario under some paths, at some seeds, run in parallel and
judged by its own ``[expect]``; a JUnit XML report, which every CI system reads, and a table.

A case is one scenario at one seed. It fails when an expectation of the scenario's does not
hold for the run's results (each failed expectation a line: field, value, bound), and is an
error when the run could not be made (its error's line). A scenario without ``[expect]``
passes when it runs.
"""

from __future__ import annotations

import multiprocessing
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from testbed.config.types import Expectation
from testbed.core.errors import TestbedError, printable
from testbed.core.processes import end_with_parent
from testbed.evaluation.expect import check
from testbed.experiments.sweep import RunRecord, Task, _death, _run_local
from testbed.outputs.export import atomic_text
from testbed.outputs.report import UNCALIBRATED, UNCALIBRATED_NOTE
from testbed.scenario.loading import files_read, find_scenario, load_scenario

NOT_RUN = "not run: the suite was interrupted first"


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

    @property
    def ran(self) -> bool:
        return self.error != NOT_RUN


def scenario_files(paths: list[str]) -> list[tuple[Path, TestbedError | None]]:
    """The scenario files under ``paths``, each a file, a folder (its ``*.toml``, not its
    subfolders: the calibration files live in one), or a shipped scenario's name; with each,
    None, or the error of a name that finds none (its path then the name as given)."""
    found: list[tuple[Path, TestbedError | None]] = []
    for name in paths:
        path = Path(name)
        try:
            if path.is_dir():
                files = sorted(path.glob("*.toml"))
                if not files:
                    raise TestbedError(f"{path}: holds no scenario (*.toml)")
                found += [(file.resolve(), None) for file in files]
            elif path.suffix or "/" in name:
                if not path.is_file():
                    raise TestbedError(f"{path}: no such scenario file")
                found.append((path.resolve(), None))
            else:
                found.append((find_scenario(name).resolve(), None))
        except TestbedError as err:
            found.append((path, err))
        except OSError as err:  # a name the system refuses to look up
            found.append((path, TestbedError(f"{printable(name, 80)}: cannot be read: "
                                             f"{err.strerror or err}")))
    return list(dict((path, (path, err)) for path, err in found).values())


@dataclass(frozen=True)
class Entry:
    """One scenario of a suite, as loading it found it: its name, expectations and the files
    it reads, or the error that loading it ended in."""

    path: Path
    name: str
    expect: tuple[Expectation, ...] = ()
    files: tuple[tuple[str, Path], ...] = ()  # what each is, and its path (files_read)
    error: str | None = None


def load_entries(paths: list[str]) -> list[Entry]:
    """Every scenario under ``paths``, each loaded in a process of its own, so that a plug-in
    that ends its process as it is imported ends only that one: a scenario that does not
    load, or a name that finds none, is an entry with its error, and the others run."""
    return [_in_own_process(path) if err is None
            else Entry(path, printable(path.name or str(path), 80), error=str(err))
            for path, err in scenario_files(paths)]


def _describe(path: Path) -> Entry:
    try:
        scenario = load_scenario(path)
    except TestbedError as err:
        return Entry(path, path.stem, error=str(err))
    return Entry(path, scenario.name, scenario.expect, tuple(files_read(scenario)))


def _describe_to(connection: Connection, path: Path) -> None:
    end_with_parent()
    try:
        connection.send(_describe(path))
    except BaseException as err:  # a plug-in's exit, or a fault of ours: the entry's error
        problem = f"loading it raised {type(err).__name__}: {printable(str(err))}"
        connection.send(Entry(path, path.stem, error=problem))
    connection.close()
    os._exit(0)  # a thread a plug-in left running does not keep this process


def _in_own_process(path: Path) -> Entry:
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    process = context.Process(target=_describe_to, args=(send, path))
    process.start()
    send.close()
    try:
        try:
            entry: Entry = receive.recv()
        except (EOFError, OSError):
            process.join()
            entry = Entry(path, path.stem, error=f"loading it failed: {_death(process)}")
        return entry
    finally:
        receive.close()
        process.join()


def run_suite(entries: list[Entry], seeds: int, jobs: int | None = None,
              progress: Callable[[int, int], None] | None = None,
              cases: list[Case] | None = None) -> list[Case]:
    """Every scenario of ``entries`` (:func:`load_entries`) at seeds 0 .. ``seeds`` - 1,
    ``jobs`` runs at a time; each case is appended to ``cases`` (a new list if None) as it is
    judged, so that an interrupted suite keeps those it made. A scenario that did not load is
    an error case at each seed."""
    cases = [] if cases is None else cases
    loaded = [entry for entry in entries if entry.error is None]
    tasks: list[Task] = [(str(entry.path), seed, None, False, None) for entry in loaded
                         for seed in range(seeds)]
    records: dict[tuple[str, int], RunRecord] = {}

    def done(task: Task, record: RunRecord) -> None:
        records[(task[0], task[1])] = record
        if progress is not None:
            progress(len(records), len(tasks))

    try:
        _run_local(tasks, jobs, done)
    finally:  # interrupted too: the runs not made are cases "not run"
        cases += [judged(entry, seed, records.get((str(entry.path), seed)))
                  for entry in entries for seed in range(seeds)]
    return cases


def judged(entry: Entry, seed: int, record: RunRecord | None) -> Case:
    """The case of one scenario at one seed: its run's ``record`` judged by the scenario's
    expectations (None: the scenario did not load, or the run was not made)."""
    if entry.error is not None:
        return Case(entry.name, entry.path, seed, 0.0, error=entry.error)
    if record is None:
        return Case(entry.name, entry.path, seed, 0.0, error=NOT_RUN)
    results = record.results
    if "error" in results:
        return Case(entry.name, entry.path, seed, 0.0, error=str(results["error"]))
    failed = [f.line() for f in check(entry.expect, results, "run")]
    return Case(entry.name, entry.path, seed, float(results.get("wall_s", 0.0)), failed,
                calibration=str(results.get("calibration", UNCALIBRATED)))


_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _xml(text: str) -> str:
    """``text`` as XML 1.0 may hold it: each character it forbids (NUL, ESC and the other
    controls but tab and newlines) written out as ``\\x1b``, then escaped."""
    return escape(_NOT_XML.sub(lambda m: repr(m.group())[1:-1], text))


def _xml_attribute(text: str) -> str:
    return quoteattr(_NOT_XML.sub(lambda m: repr(m.group())[1:-1], text))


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
        head = (f'    <testcase classname={_xml_attribute(case.scenario)} '
                f'name={quoteattr(f"seed {case.seed}")} file={_xml_attribute(str(case.path))} '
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
            first = (case.error.splitlines() or [""])[0][:500]
            lines.append(f"      <error message={_xml_attribute(first)}>"
                         f"{_xml(case.error)}</error>")
        else:
            lines.append(f"      <failure message={_xml_attribute(case.failures[0])}>"
                         f"{_xml(chr(10).join(case.failures))}</failure>")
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

