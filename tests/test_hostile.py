"""The catalogue of hostile input: what a user (or a careless script) may point the command
line at, and what must come of it. Each case is named by what it feeds.

- No input is ever overwritten, and no output replaces a device, a named pipe or a socket:
  every command refuses such a path in one line before anything runs.
- Every file read is bounded: a named pipe does not block, a huge file is refused unread, and
  an error quotes a value in at most about 80 characters.
- A plug-in cannot end the program or hang it unnoticed: an exit, a KeyboardInterrupt of its
  own or a call past the scenario's ``plugin_timeout_s`` is one line naming it; ``check``
  writes its JUnit report whatever a plug-in does.

The map importer's cases are in ``test_maps.py``, ``compare``'s and ``sweep --resume``'s in
``test_compare_hostile.py``.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from testbed.cli.main import main

from .conftest import DATA

SHORT = DATA / "short.toml"

PLUGIN = '''
import os
import sys
import threading
import time

MODE = {mode!r}
if MODE == "exit on import":
    sys.exit(0)
if MODE == "_exit on import":
    os._exit(3)


class Filter:
    def __init__(self, setup):
        self.x = setup.x0
        self.P = setup.P0
        self.ticks = 0
        if MODE == "a thread left running":
            threading.Thread(target=time.sleep, args=(600,), name="forgotten").start()

    def predict(self, u):
        self.ticks += 1
        if self.ticks < 10:
            return
        if MODE == "exit in predict":
            sys.exit(0)
        if MODE == "KeyboardInterrupt in predict":
            raise KeyboardInterrupt
        if MODE == "_exit in predict":
            os._exit(3)
        if MODE == "an endless loop in predict":
            while True:
                try:
                    while True:
                        pass
                except Exception:  # a plug-in's own handler does not take the time limit
                    pass
        if MODE == "control characters in its error":
            raise ValueError("bad\\nline\\x1b[31m red\\x00")

    def update(self, measurement):
        pass
'''


def _plugin_scenario(folder: Path, mode: str, timeout_s: float = 30.0) -> Path:
    (folder / "hostile.py").write_text(PLUGIN.format(mode=mode), encoding="utf-8")
    path = folder / "plug.toml"
    path.write_text(f'extends = "{SHORT}"\nname = "plug"\nplugin_timeout_s = {timeout_s}\n'
                    '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "ekf"\n'
                    '[estimators.mine]\nclass = "hostile:Filter"\n', encoding="utf-8")
    return path


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("testbed: error: "), err[0]
    return err[0]


# -- outputs: nothing a command reads, and no device, is written over -------------------------

def _imported_world(folder: Path) -> Path:
    """A scenario on a world imported from a map (its YAML and PGM beside it)."""
    rows = ["0 " * 40] * 2 + ["0 " + "254 " * 38 + "0 "] * 26 + ["0 " * 40] * 2
    (folder / "rooms.pgm").write_text("P2\n40 30\n255\n" + "\n".join(rows) + "\n")
    (folder / "lab.yaml").write_text("image: rooms.pgm\nresolution: 0.05\n"
                                     "origin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    assert main(["worlds", "import", str(folder / "lab.yaml"), "--out", str(folder / "w.toml"),
                 "--landmarks", "grid"]) == 0
    path = folder / "on_map.toml"
    path.write_text('world = "w.toml"\nduration_s = 4.0\nstart = [0.5, 0.5, 0.0]\n'
                    'goal = [1.4, 1.0]\nwaypoints = [[1.4, 0.5]]\n')
    return path


def _socket(path: Path) -> Path:
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    server.close()
    return path


# (what is fed: the command's arguments in the test's folder, and the problem's words)
OUTPUT_CASES = {
    "check --junit onto the scenario it checks": (
        ["check", "mine.toml", "--junit", "mine.toml"], "--junit mine.toml: is the scenario file"),
    "check --junit onto the scenario's world": (
        ["check", "mine.toml", "--junit", "room.toml"], "--junit room.toml: is the world file"),
    "run --json onto the parent the scenario extends": (
        ["run", "child.toml", "--json", "mine.toml"],
        "--json mine.toml: is a scenario file it extends"),
    "run --json onto a plug-in's module": (
        ["run", "plug.toml", "--json", "hostile.py"],
        "--json hostile.py: is the module of the plug-in mine"),
    "run --csv onto an imported world's map": (
        ["run", "on_map.toml", "--csv", "lab.yaml"], "--csv lab.yaml: is the world's map"),
    "run --record onto an imported world's image": (
        ["run", "on_map.toml", "--record", "rooms.pgm"],
        "--record rooms.pgm: is the world's map image"),
    "run --json onto a TUM file it writes": (
        ["run", "mine.toml", "--tum", "t", "--json", "t/truth.tum"],
        "--tum t/truth.tum: is also --json's file"),
    "run --json onto a named pipe": (["run", "mine.toml", "--json", "fifo"],
                                     "--json fifo: is a named pipe, not a file"),
    "run --record onto a socket": (["run", "mine.toml", "--record", "sock"],
                                   "--record sock: is a socket, not a file"),
    "run --json onto /dev/full": (["run", "mine.toml", "--json", "/dev/full"],
                                  "--json /dev/full: is a character device, not a file"),
    "calibrate --out onto the scenario": (["calibrate", "mine.toml", "--out", "mine.toml"],
                                          "--out mine.toml: is the scenario file"),
    "worlds show --record onto the world": (["worlds", "show", "room.toml", "--record",
                                             "room.toml"], "--record room.toml: is the world"),
    "worlds import --out onto its own map": (["worlds", "import", "lab.yaml", "--out",
                                              "lab.yaml"], "--out lab.yaml: is the map"),
}


@pytest.mark.parametrize("case", sorted(OUTPUT_CASES))
def test_no_output_is_an_input_or_a_device(case, tmp_path, capsys, monkeypatch):
    argv, problem = OUTPUT_CASES[case]
    if "/dev/full" in argv and not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full here")
    monkeypatch.chdir(tmp_path)
    room = (DATA.parent.parent / "worlds" / "paper_room.toml").read_text()
    (tmp_path / "room.toml").write_text(room)
    (tmp_path / "mine.toml").write_text(SHORT.read_text().replace('"paper_room"',
                                                                  '"room.toml"'))
    (tmp_path / "child.toml").write_text('extends = "mine.toml"\nname = "child"\n')
    _plugin_scenario(tmp_path, "none")
    _imported_world(tmp_path)
    os.mkfifo(tmp_path / "fifo")
    _socket(tmp_path / "sock")
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(argv) == 2
    line = _one_line(capsys)
    assert problem in line, line
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before  # nothing written, nothing lost
    assert os.path.exists("/dev/full") is False or not Path("/dev/full").is_file()


def test_an_atomic_write_never_renames_over_a_device(tmp_path):
    from testbed.outputs.export import atomic_text

    target = tmp_path / "out.json"
    with pytest.raises(OSError, match="named pipe, not a file"), atomic_text(target) as handle:
        handle.write("{}")
        os.mkfifo(target)  # it became one while the file was written
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]  # no temporary left
    assert not target.is_file()


# -- reading: bounded, never blocking, never expanded into a message -----------------------

READ_CASES = {
    "a scenario that is a named pipe": ("fifo", None, "fifo: is a named pipe, not a file"),
    "a scenario larger than 64 MB": ("big.toml", 65_000_000, "big.toml: is larger than 64 MB"),
    "a number of 401 digits": (
        "huge.toml", f"extends = '{SHORT}'\nduration_s = 1{'0' * 400}\n",
        "duration_s: must be a finite number, not an integer of about 401 digits"),
    "a world named by hundreds of characters": (
        "long.toml", f"extends = '{SHORT}'\nworld = '{'w' * 400}'\n",
        "world: cannot look up the world 'wwww"),
    "a long string where a number goes": (
        "word.toml", f"extends = '{SHORT}'\nduration_s = '{'x' * 100_000}'\n",
        "duration_s: must be a number, not a string"),
    "a long word where a choice goes": (
        "choice.toml", f"extends = '{SHORT}'\n[estimators.faukf]\ndom = '{'x' * 100_000}'\n",
        "estimators.faukf.dom: must be one of"),
    "a key of a megabyte": ("key.toml", f"extends = '{SHORT}'\n{'k' * 1_000_000} = 1\n",
                            "unknown key"),
}


@pytest.mark.parametrize("case", sorted(READ_CASES))
def test_reading_a_file_is_bounded_and_its_errors_short(case, tmp_path, capsys):
    name, content, problem = READ_CASES[case]
    path = tmp_path / name
    if content is None:
        os.mkfifo(path)
    elif isinstance(content, int):
        with path.open("wb") as handle:
            handle.truncate(content)  # sparse: no disk used
    else:
        path.write_text(content)
    assert main(["run", str(path), "--quiet", "--json", str(tmp_path / "r.json")]) == 2
    line = _one_line(capsys)
    assert problem in line, line
    assert len(line) < 400, len(line)
    assert not (tmp_path / "r.json").exists()


def test_a_scenario_on_a_fifo_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "s.toml")
    done = subprocess.run([sys.executable, "-m", "testbed", "run", str(tmp_path / "s.toml")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().endswith("is a named pipe, not a file"), done.stderr


# -- plug-ins: no exit, no interrupt of their own, no hang ---------------------------------

PLUGIN_RUN_CASES = {
    "exit on import": "estimators.mine.class: the plug-in module hostile exited "
                      "(SystemExit(0)) in its import",
    "exit in predict": "estimators.mine: the plug-in mine exited (SystemExit(0)) in predict()",
    "KeyboardInterrupt in predict": "estimators.mine: the plug-in mine raised "
                                    "KeyboardInterrupt in predict()",
    "an endless loop in predict": "estimators.mine: the plug-in mine did not return from "
                                  "predict() within 0.5 s (the scenario's plugin_timeout_s)",
    "control characters in its error": "estimators.mine: the plug-in mine raised ValueError: "
                                       "bad\\nline\\x1b[31m red\\x00 (in Filter.predict, ",
}


@pytest.mark.parametrize("mode", sorted(PLUGIN_RUN_CASES))
def test_a_plug_in_that_exits_interrupts_or_hangs_is_one_line(mode, tmp_path, capsys):
    scenario = _plugin_scenario(tmp_path, mode, timeout_s=0.5)
    code = main(["run", str(scenario), "--quiet", "--json", str(tmp_path / "r.json")])
    line = _one_line(capsys)
    assert code == 2
    assert line.startswith(f"testbed: error: {scenario}: "), line
    assert PLUGIN_RUN_CASES[mode] in line, line
    assert "\x1b" not in line and "\x00" not in line
    assert not (tmp_path / "r.json").exists()


CHECK_CASES = {
    "exit on import": "the plug-in module hostile exited (SystemExit(0)) in its import",
    "_exit on import": "loading it failed: its worker process ended with exit code 3",
    "exit in predict": "the plug-in mine exited (SystemExit(0)) in predict()",
    "_exit in predict": "its worker process ended with exit code 3",
    "control characters in its error": "bad\\nline\\x1b[31m red\\x00",
}


@pytest.mark.parametrize("mode", sorted(CHECK_CASES))
def test_check_fails_a_plug_in_s_case_and_writes_its_junit_report(mode, tmp_path, capsys):
    folder = tmp_path / "suite"
    folder.mkdir()
    _plugin_scenario(folder, mode)
    (folder / "fine.toml").write_text(f'extends = "{SHORT}"\nname = "fine"\n')
    report = tmp_path / "junit.xml"
    assert main(["check", str(folder), "--jobs", "1", "--junit", str(report)]) == 1
    out = capsys.readouterr().out
    assert "1 of 2 cases passed" in out
    cases = {c.get("classname"): c for c in ET.parse(report).getroot().iter("testcase")}
    assert cases["fine"].find("error") is None
    error = cases["plug"]  # its name, or its file's when it did not load: the same here
    found = error.find("error")
    assert found is not None and CHECK_CASES[mode] in found.get("message", "") + (
        found.text or ""), ET.tostring(error)


def test_a_thread_a_plug_in_leaves_running_does_not_keep_the_process(tmp_path):
    scenario = _plugin_scenario(tmp_path, "a thread left running")
    done = subprocess.run([sys.executable, "-m", "testbed", "run", str(scenario), "--json",
                           str(tmp_path / "r.json")], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "r.json").read_text())["scenario"] == "plug"
    assert "threads a plug-in started were still running when the command ended " \
           "(forgotten); they were stopped" in done.stderr


# -- a recording that cannot be written whole --------------------------------------------------

def test_a_recording_that_fails_to_write_is_removed_and_the_results_kept(tmp_path, capsys,
                                                                         monkeypatch):
    import rerun

    def full_disk(self: object, *args: object, **kwargs: object) -> None:
        raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr(rerun.RecordingStream, "flush", full_disk)
    record, results = tmp_path / "r.rrd", tmp_path / "r.json"
    assert main(["run", str(SHORT), "--quiet", "--json", str(results), "--record",
                 str(record)]) == 2
    line = _one_line(capsys)
    assert line.startswith(f"testbed: error: {record}: cannot write: "), line
    assert line.endswith(f"the partial recording was removed; the results are in {results}")
    assert json.loads(results.read_text())["scenario"] == "short"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


# -- what a new user found, on a world of their own ---------------------------------------

OFFSET_FILTER = '''
import numpy as np

from testbed.estimators import ekf


class Offset:
    """Our EKF, its estimate 0.12 m off in y: the robot stops at the goal it believes in."""

    def __init__(self, setup):
        self.inner = ekf(setup)

    @property
    def x(self):
        return self.inner.x + np.array([0.0, -0.12, 0.0])

    @property
    def P(self):
        return self.inner.P

    def reset(self, x, P):
        self.inner.reset(np.asarray(x) - np.array([0.0, -0.12, 0.0]), P)

    def predict(self, u):
        self.inner.predict(u)

    def update(self, measurement):
        self.inner.update(measurement)
'''


def test_time_to_goal_is_null_when_the_goal_was_missed(tmp_path):
    from testbed.api import run

    (tmp_path / "offset.py").write_text(OFFSET_FILTER)
    path = tmp_path / "offset.toml"
    path.write_text(f'world = "{DATA / "open_floor.toml"}"\nduration_s = 12.0\n'
                    'start = [2.0, 3.0, 0.0]\ngoal = [3.0, 3.0]\nwaypoints = []\n'
                    '[estimators]\nrun = ["ekf", "mine"]\nin_loop = "mine"\n'
                    '[estimators.mine]\nclass = "offset:Offset"\n')
    result = run(path)
    summary = result.summary
    assert not summary.goal_reached and summary.goal_distance_m > 0.1
    assert summary.time_to_goal_s is None, (summary.time_to_goal_s, summary.sim_s)
