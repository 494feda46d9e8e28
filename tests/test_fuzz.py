"""Property-based fuzzing of the loaders: scenarios and worlds, valid and hostile, written as
TOML files; ROS maps; ROS 2 bags for ``testbed replay``, damaged or holding any values.
Whatever they hold, loading either succeeds or raises the project's own error (one line on
the command line, exit 2), never anything else. The examples are drawn from a fixed seed
(``derandomize``) and few enough for CI."""

from __future__ import annotations

import math
import string
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testbed.core.errors import TestbedError
from testbed.scenario.loading import load_scenario
from testbed.worlds.loading import load_world

from .conftest import DATA

SETTINGS = settings(max_examples=120, derandomize=True, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _toml_key(key: str) -> str:
    return key if key and all(c.isalnum() or c in "_-" for c in key) else _toml_string(key)


def _toml_string(text: str) -> str:
    escaped = "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}"
                      for c in text)
    return f'"{escaped}"'


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def to_toml(document: dict[str, Any]) -> str:
    """A document as TOML, every table inline (enough for a fuzzer)."""
    return "\n".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in document.items()) + "\n"


HOSTILE_NUMBERS = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e200, -1e200, 1e-320, 2**63, 2**64, 16384, 10**12, 360.0, 1e9]))
HOSTILE_STRINGS = st.one_of(
    st.text(max_size=40), st.sampled_from(["", "../../x/pwned", "/etc/passwd", "a\x00b",
                                           "a" * 300, "paper", "none", "module:Class"]),
    st.text(alphabet=string.printable, max_size=300))
SCALARS = st.one_of(HOSTILE_NUMBERS, HOSTILE_STRINGS, st.booleans())
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=12), inner, max_size=4)),
    max_leaves=12)

SCENARIO_KEYS = {
    "": ["name", "seed", "duration_s", "start", "goal", "waypoints", "world", "extends",
         "description"],
    "rates": ["physics_hz", "control_hz", "lidar_hz", "solver_iterations", "cone_friction"],
    "robot": ["wheel_friction", "max_wheel_speed_m_s", "stall_torque_nm", "no_load_speed_rpm",
              "encoder_ticks_per_rev", "settle_s", "motor_time_constant_s"],
    "lidar": ["fov_deg", "range_m", "rays", "min_hits", "ray_range_sigma_m", "ray_dropout",
              "scan_time_s", "latency_s"],
    "estimators": ["run", "in_loop", "initial_sigma", "gate_probability", "range_sigma_m",
                   "bearing_sigma_deg", "calibration", "initial"],
    "estimators.faukf": ["window", "output_points", "r_min_factor", "r_max_factor", "dom",
                         "input_range", "S"],
    "estimators.sigma_points": ["alpha", "beta", "kappa"],
    "estimators.watchdog": ["window_scans", "probability", "lost_nis", "spin_deg_s"],
    "planner": ["name", "margin_m", "resolution_m", "iterations", "time_s", "range_m"],
    "controller": ["speed_m_s", "goal_tolerance_m", "max_turn_rate_deg_s"],
}
FAULT_KEYS = ["kind", "from_s", "to_s", "at_s", "wheel", "rate_hz", "range_m", "bearing_deg",
              "offset"]
FAULT_KINDS = st.sampled_from(["lidar_blackout", "spurious_landmarks", "lidar_bias",
                               "encoder_freeze", "wheel_stall", "kidnap", "gremlins"])


@st.composite
def scenarios(draw) -> dict[str, Any]:
    """A scenario that starts from the valid short one and then has a few keys set to
    anything, a few keys made up, and perhaps some faults."""
    document: dict[str, Any] = {"extends": str(DATA / "short.toml"), "name": "fuzzed"}
    for _ in range(draw(st.integers(0, 4))):
        table = draw(st.sampled_from(sorted(SCENARIO_KEYS)))
        key = draw(st.one_of(st.sampled_from(SCENARIO_KEYS[table]), st.text(max_size=8)))
        value = draw(VALUES)
        if table:
            target = document
            for part in table.split("."):
                inner = target.get(part)
                if not isinstance(inner, dict):
                    inner = target[part] = {}
                target = inner
            target[key] = value
        else:
            document[key] = value
    if draw(st.booleans()):
        faults = []
        for _ in range(draw(st.integers(1, 3))):
            fault = {"kind": draw(FAULT_KINDS), "from_s": draw(HOSTILE_NUMBERS),
                     "to_s": draw(HOSTILE_NUMBERS)}
            for key in draw(st.lists(st.sampled_from(FAULT_KEYS), max_size=3)):
                fault[key] = draw(VALUES)
            faults.append(fault)
        document["faults"] = faults
    return document


WORLD_BASE = {"name": "w", "bounds": {"min": [0.0, 0.0], "max": [2.0, 2.0]},
              "landmarks": [{"id": 1, "position": [1.0, 1.0]}]}
WORLD_KEYS = {"": ["name", "description"], "bounds": ["min", "max"], "floor": ["friction"]}


@st.composite
def worlds(draw) -> dict[str, Any]:
    document: dict[str, Any] = {k: (dict(v) if isinstance(v, dict) else v)
                                for k, v in WORLD_BASE.items()}
    for _ in range(draw(st.integers(0, 4))):
        table = draw(st.sampled_from(sorted(WORLD_KEYS)))
        key = draw(st.one_of(st.sampled_from(WORLD_KEYS[table]), st.text(max_size=8)))
        target = document.setdefault(table, {}) if table else document
        if isinstance(target, dict):
            target[key] = draw(VALUES)
    for kind in draw(st.lists(st.sampled_from(["walls", "boxes", "cylinders", "landmarks",
                                               "zones"]), max_size=3)):
        keys = {"walls": ["from", "to", "thickness"], "boxes": ["center", "size"],
                "cylinders": ["center", "radius"], "landmarks": ["id", "position", "radius"],
                "zones": ["min", "max", "friction"]}[kind]
        document.setdefault(kind, [])
        if isinstance(document[kind], list):
            document[kind].append({key: draw(VALUES) for key in keys})
    return document


def _loads_or_says_why(load: Any, folder: Path, document: dict[str, Any]) -> None:
    """Write ``document`` as TOML and load it: it loads, or the error is one line."""
    path = folder / "document.toml"
    path.write_text(to_toml(document), encoding="utf-8")
    try:
        load(path)
    except TestbedError as err:
        message = str(err)
        assert message and "\n" not in message, message  # one line
        assert "Traceback" not in message


@SETTINGS
@given(document=scenarios())
def test_any_scenario_loads_or_fails_with_one_line(tmp_path_factory, document):
    _loads_or_says_why(load_scenario, tmp_path_factory.mktemp("fuzz"), document)


@SETTINGS
@given(document=worlds())
def test_any_world_loads_or_fails_with_one_line(tmp_path_factory, document):
    _loads_or_says_why(load_world, tmp_path_factory.mktemp("fuzz"), document)


def test_the_fuzzer_writes_toml_the_loader_reads_back(tmp_path):
    """The serializer is the fuzzer's own: what it writes must parse to what it was given."""
    import tomllib

    document = {"a": 1, "b": [1.5, "x\\"], "c": {"d": True, "e b": float("inf")}}
    assert tomllib.loads(to_toml(document)) == document


MAP_KEYS = ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"]
MAP_BASE = {"image": "m.pgm", "resolution": 0.05, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196}
BOMB_LEVELS = 7


def _alias_bomb(levels: int) -> str:
    """YAML anchors each naming nine of the one before: a few hundred bytes that stand for
    9 ** levels strings, if anything writes them out."""
    lines = ["b1: &b1 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lines += [f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 9)}]" for i in range(2, levels + 1)]
    return "\n".join(lines) + "\n"


HOSTILE_YAML = st.one_of(  # a value as YAML text that no dumper writes
    st.sampled_from([".nan", ".inf", "-.inf", "1e400", "-1e-400", "1" + "0" * 400,
                     "-" + "9" * 401, "9" * 5000, "!!int abc", "!!float x", "2001-13-45",
                     "!!binary '!!!'", "!!python/object/apply:os.system ['true']", "*nowhere",
                     "~", "0x1F", "1_000", "[[[[0.0]]], 0.0, 0.0]", "[.nan, .inf, 1e400]",
                     "{a: [1, {b: 2}]}", "[" * 3000 + "]" * 3000, "!!set {a, b}"]),
    st.integers(1_000, 300_000).map(lambda n: "x" * n),
    st.integers(min_value=-(10**450), max_value=10**450).map(str),
    st.integers(2, BOMB_LEVELS).map(lambda level: f"*b{level}"),
)


@st.composite
def maps(draw) -> tuple[dict[str, Any], str, bytes]:
    """A map_server YAML document that starts from a valid one and has a few keys set to
    anything; a few more values (or keys) as YAML text that no dumper writes: alias bombs,
    strings of hundreds of kilobytes, integers of hundreds of digits, NaN and infinities, lists
    nested deep; and the bytes of its image: a valid PGM, a hostile header, or anything."""
    document = dict(MAP_BASE)
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.one_of(st.sampled_from(MAP_KEYS), st.text(max_size=8)))
        document[key] = draw(VALUES)
    lines = []
    for _ in range(draw(st.integers(0, 2))):
        value = draw(HOSTILE_YAML)
        if draw(st.integers(0, 3)):  # a key's value
            key = draw(st.sampled_from(MAP_KEYS))
            document.pop(key, None)
            lines.append(f"{key}: {value}\n")
        else:  # a key
            lines.append(f"? {value}\n: 1\n")
    hostile = "".join(lines)
    if "*b" in hostile:
        hostile = _alias_bomb(BOMB_LEVELS) + hostile
    width, height = draw(st.integers(0, 40)), draw(st.integers(0, 40))
    maxval = draw(st.sampled_from([0, 1, 255, 256, 65535, 70000]))
    header = draw(st.sampled_from([b"P5", b"P2", b"P6", b"\x89PNG\r\n\x1a\n", b""]))
    body = draw(st.binary(max_size=2000))
    image = header + f"\n{width} {height}\n{maxval}\n".encode() + body
    return document, hostile, image


@SETTINGS
@given(case=maps())
def test_any_map_imports_or_fails_with_one_line(tmp_path_factory, case):
    import yaml

    from testbed.cli.jobs import import_map_job

    document, hostile, image = case
    folder = tmp_path_factory.mktemp("map")
    (folder / "m.pgm").write_bytes(image)
    try:
        text = yaml.safe_dump(document, allow_unicode=True)
    except yaml.YAMLError:
        return
    (folder / "m.yaml").write_text(text + hostile, encoding="utf-8")
    try:
        import_map_job(folder / "m.yaml", folder / "out" / "w.toml")
    except TestbedError as err:
        message = str(err)
        assert message and "\n" not in message, message[:500]  # one line
        assert len(message) < 2 * len(str(folder)) + 600, message[:500]  # that quotes little
        assert not (folder / "out").exists()  # nothing written, no folder left


@pytest.fixture(scope="module")
def tiny_bag(tmp_path_factory):
    """A run's bag of a second and a half, for the bag fuzzers."""
    import dataclasses

    from testbed.loop.run import run_scenario
    from testbed.outputs.bag import write_bag

    scenario = load_scenario(DATA / "short.toml")
    result = run_scenario(dataclasses.replace(scenario, duration_s=1.5), seed=3)
    folder = tmp_path_factory.mktemp("fuzz") / "tiny"
    write_bag(result, folder)
    return folder


BAG_SETTINGS = settings(max_examples=30, derandomize=True, deadline=None,
                        suppress_health_check=[HealthCheck.too_slow,
                                               HealthCheck.function_scoped_fixture])


def _replays_or_one_line(bag: Path, json_path: Path) -> None:
    from testbed.cli.jobs import replay_job

    try:
        replay_job(bag, str(DATA / "short.toml"), json_path=json_path)
    except TestbedError as err:
        message = str(err)
        assert "\n" not in message and message, message
        assert not json_path.exists()


@BAG_SETTINGS
@given(damage=st.lists(st.tuples(st.floats(0.0, 1.0), st.binary(min_size=1, max_size=16)),
                       max_size=4),
       cut=st.one_of(st.none(), st.floats(0.0, 1.0)),
       metadata=st.one_of(st.none(), HOSTILE_YAML))
def test_any_damaged_bag_replays_or_fails_with_one_line(tiny_bag, tmp_path_factory, damage, cut,
                                                        metadata):
    """Bytes overwritten anywhere in the bag's MCAP file, the file cut short, a value of its
    metadata.yaml made hostile: the replay runs, or it is one line."""
    import shutil

    folder = tmp_path_factory.mktemp("damaged") / "tiny"
    shutil.copytree(tiny_bag, folder)
    mcap = folder / "tiny.mcap"
    data = bytearray(mcap.read_bytes())
    for where, junk in damage:
        at = int(where * (len(data) - 1))
        data[at:at + len(junk)] = junk
    if cut is not None:
        data = data[:int(cut * len(data))]
    mcap.write_bytes(bytes(data))
    if metadata is not None:
        text = (folder / "metadata.yaml").read_text()
        hostile = (_alias_bomb(BOMB_LEVELS) if "*b" in metadata else "") + text.replace(
            "message_count: ", f"message_count: {metadata} #", 1)
        (folder / "metadata.yaml").write_text(hostile)
    _replays_or_one_line(folder, folder.parent / "r.json")


HOSTILE_FLOATS = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0,
                                            -0.0, 5e-324, 1e6, -1e6]), st.floats())


@st.composite
def message_edits(draw) -> list[tuple[str, int, str, Any]]:
    """A few fields of a few of a bag's messages set to anything of their type."""
    edits = []
    for _ in range(draw(st.integers(1, 4))):
        topic, field = draw(st.sampled_from([
            ("/joint_states", "position"), ("/joint_states", "stamp"), ("/scan", "ranges"),
            ("/scan", "angle_increment"), ("/scan", "range_max"), ("/scan", "time_increment"),
            ("/scan", "stamp"), ("/truth", "x"), ("/truth", "stamp"), ("/observations", "width"),
            ("/observations", "data"), ("/joint_states", "name")]))
        value: Any
        if field == "stamp":
            value = (draw(st.integers(0, 2**31 - 1)), draw(st.integers(0, 10**9 - 1)))
        elif field == "width":
            value = draw(st.integers(0, 2**32 - 1))
        elif field == "data":
            value = draw(st.binary(max_size=200))
        elif field == "name":
            value = draw(st.lists(st.text(max_size=20), max_size=3))
        elif field in ("position", "ranges"):
            value = draw(st.lists(HOSTILE_FLOATS, max_size=5))
        else:
            value = draw(HOSTILE_FLOATS)
        edits.append((topic, draw(st.integers(0, 12)), field, value))
    return edits


def _edited(message: Any, field: str, value: Any) -> Any:
    import numpy as np

    if field == "stamp":
        message.header.stamp.sec, message.header.stamp.nanosec = value
    elif field == "position":
        message.position = np.array(value or [0.0], dtype=np.float64)
    elif field == "ranges":
        message.ranges = np.array(value, dtype=np.float32)
    elif field == "x":
        message.pose.position.x = value
    elif field == "data":
        message.data = np.frombuffer(value, dtype=np.uint8)
    elif field in ("name", "width"):
        setattr(message, field, value)
    else:  # the scan's limits: float32 fields, so a float beyond them is infinite
        setattr(message, field, float(np.float32(value)))
    return message


@BAG_SETTINGS
@given(edits=message_edits())
def test_a_bag_of_any_values_replays_or_fails_with_one_line(tiny_bag, tmp_path_factory, edits):
    """NaN, infinities and huge numbers in the encoders, the scans, the truth and the
    observations, stamps anywhere, joints of any names: the replay runs, or it is one line."""
    import warnings

    from .test_replay import _rewrite

    def change(topic: str, message: Any, i: int) -> Any:
        for where, index, field, value in edits:
            if where == topic and index == i:
                message = _edited(message, field, value)
        return message

    folder = tmp_path_factory.mktemp("edited") / "tiny"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # float32 of a huge float: inf
        _rewrite(tiny_bag, folder, change)
    _replays_or_one_line(folder, folder.parent / "r.json")
