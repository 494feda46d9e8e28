"""A run as a ROS 2 bag (``testbed run --bag``), read back with readers we did not write: the
``mcap`` package with its ROS 2 decoder, and Rerun's MCAP loader. Counts match the run's ticks
and scans, time only goes forwards, the frames chain as REP 105 has them, and the numbers are
the run's."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from testbed.outputs.bag import TOPICS, write_bag

from .conftest import shipped_run


class Found(NamedTuple):
    log_time_ns: int
    schema: str
    ros_msg: Any


@pytest.fixture(scope="module")
def paper_bag(tmp_path_factory):
    result = shipped_run("paper", 0)
    folder = tmp_path_factory.mktemp("bags") / "paper"
    write_bag(result, folder)
    messages = defaultdict(list)
    with (folder / "paper.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            messages[channel.topic].append(Found(message.log_time, schema.name, decoded))
    return result, folder, messages


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def test_the_bag_is_a_rosbag2_folder_with_mcap_storage(paper_bag):
    _, folder, _ = paper_bag
    assert sorted(p.name for p in folder.iterdir()) == ["metadata.yaml", "paper.mcap"]
    metadata = (folder / "metadata.yaml").read_text()
    assert "storage_identifier: mcap" in metadata and "version: 8" in metadata
    assert "relative_file_paths:\n  - paper.mcap" in metadata


def test_each_topic_has_a_message_per_tick_or_scan_in_time_order(paper_bag):
    result, _, messages = paper_bag
    counts = Counter({topic: len(found) for topic, found in messages.items()})
    ticks = len(result.times)
    for topic in ("/clock", "/tf", "/odom", "/joint_states", "/cmd_vel", "/truth",
                  *(f"/estimates/{name}" for name in result.estimates)):
        assert counts[topic] == ticks, topic
    scans = sum(r.scan is not None for r in result.readings["lidar"])
    assert counts["/scan"] == scans == 100
    assert counts["/landmarks"] == len(result.readings["lidar"])
    assert counts["/tf_static"] == counts["/map"] == 1
    assert counts["/plan"] == len(result.plans) >= 1
    for topic, found in messages.items():
        logged = [f.log_time_ns for f in found]
        assert logged == sorted(logged), topic
        kind = TOPICS["/estimates/NAME" if topic.startswith("/estimates/") else topic][0]
        assert found[0].schema == kind, topic


def test_the_frames_chain_map_odom_base_link_and_the_truth_beside_them(paper_bag):
    result, _, messages = paper_bag
    pairs = {(t.header.frame_id, t.child_frame_id) for t in messages["/tf"][0].ros_msg.transforms}
    assert pairs == {("odom", "base_link"), ("map", "odom"), ("map", "base_link_truth"),
                     ("base_link", "left_wheel"), ("base_link", "right_wheel")}
    static = messages["/tf_static"][0].ros_msg.transforms[0]
    assert (static.header.frame_id, static.child_frame_id) == ("base_link", "lidar_link")
    assert messages["/scan"][0].ros_msg.header.frame_id == "lidar_link"
    # map -> odom composed with odom -> base_link is the in-loop estimator's pose
    in_loop = result.estimates[result.summary.estimator_in_loop]
    for k in (0, 500, len(result.times) - 1):
        frames = {(t.header.frame_id, t.child_frame_id): t.transform
                  for t in messages["/tf"][k].ros_msg.transforms}
        outer, inner = frames["map", "odom"], frames["odom", "base_link"]
        a, b = _yaw(outer.rotation), _yaw(inner.rotation)
        dx, dy = inner.translation.x, inner.translation.y
        x = outer.translation.x + math.cos(a) * dx - math.sin(a) * dy
        y = outer.translation.y + math.sin(a) * dx + math.cos(a) * dy
        assert (x, y) == pytest.approx(tuple(in_loop[k, :2]), abs=1e-9)
        assert math.remainder(a + b - in_loop[k, 2], 2 * math.pi) == pytest.approx(0, abs=1e-9)


def test_the_numbers_are_the_run_s(paper_bag):
    result, _, messages = paper_bag
    nominal = result.summary.robot.nominal
    truth = np.array([[m.ros_msg.pose.position.x, m.ros_msg.pose.position.y,
                       _yaw(m.ros_msg.pose.orientation)] for m in messages["/truth"]])
    np.testing.assert_allclose(truth[:, :2], result.truth[:, :2], rtol=0, atol=1e-12)
    stamps = [m.ros_msg.header.stamp.sec + 1e-9 * m.ros_msg.header.stamp.nanosec
              for m in messages["/estimates/faukf"]]
    np.testing.assert_allclose(stamps, result.times, rtol=0, atol=1e-9)
    first = messages["/estimates/faukf"][10].ros_msg.pose
    covariance = np.asarray(first.covariance).reshape(6, 6)
    np.testing.assert_allclose(covariance[np.ix_([0, 1, 5], [0, 1, 5])],
                               result.covariances["faukf"][10], rtol=1e-12)
    scan = messages["/scan"][0].ros_msg
    reading = next(r for r in result.readings["lidar"] if r.scan is not None)
    assert len(scan.ranges) == len(reading.scan.ranges)
    returned = np.isfinite(np.asarray(scan.ranges))
    np.testing.assert_array_equal(returned, reading.scan.returned)
    np.testing.assert_allclose(np.asarray(scan.ranges)[returned],
                               reading.scan.ranges[reading.scan.returned], rtol=1e-6)
    assert scan.range_max == pytest.approx(reading.scan.range_max)
    # the wheels' joint angles are what the encoders counted: their differences, times the
    # radii the encoders know, are the wheel distances the estimators were given, exactly
    joints = np.array([m.ros_msg.position for m in messages["/joint_states"]])
    assert list(messages["/joint_states"][0].ros_msg.name) == ["left_wheel_joint",
                                                               "right_wheel_joint"]
    radii = np.array(result.scenario.estimators.kinematics.radii(
        (nominal.wheel_radius_l_m + nominal.wheel_radius_r_m) / 2))
    assert np.array_equal(np.diff(joints, axis=0) * radii, result.encoders[1:])
    grid = messages["/map"][0].ros_msg
    cells = np.asarray(grid.data).reshape(grid.info.height, grid.info.width)
    assert set(np.unique(cells)) <= {0, 100} and 0.02 < np.mean(cells == 100) < 0.5


def test_rerun_s_own_mcap_loader_reads_every_channel(paper_bag):
    _, folder, _ = paper_bag
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent))
    assert rerun is not None, "the rerun command comes with rerun-sdk"
    checked = subprocess.run([rerun, "mcap", "check", str(folder / "paper.mcap")],
                             capture_output=True, text=True, timeout=120)
    assert checked.returncode == 0, checked.stderr
    assert checked.stdout.count("ok") >= len(TOPICS) - 1 + 5  # every estimator's own topic


def test_a_bag_folder_that_is_there_is_refused_before_the_run_and_kept(tmp_path, capsys):
    from testbed.cli.main import main

    folder = tmp_path / "taken"
    folder.mkdir()
    (folder / "mine.txt").write_text("the user's")
    json_path = tmp_path / "results.json"
    assert main(["run", "paper", "--quiet", "--bag", str(folder), "--json", str(json_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bag" in err[0] and "is there already" in err[0]
    assert (folder / "mine.txt").read_text() == "the user's" and not json_path.exists()


def test_a_failed_write_leaves_no_bag_behind(tmp_path, monkeypatch):
    import testbed.outputs.bag as bag

    def broken(result, folder):
        folder.mkdir()
        (folder / "half.mcap").write_bytes(b"\x89MCAP")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bag, "_write", broken)
    with pytest.raises(OSError):
        bag.write_bag(shipped_run("paper", 0), tmp_path / "bag")
    assert list(tmp_path.iterdir()) == []


def test_a_bag_folder_that_cannot_be_made_is_refused_before_the_run(tmp_path, capsys):
    from testbed.cli.main import main

    json_path = tmp_path / "results.json"
    missing = tmp_path / "no such folder" / "bag"
    assert main(["run", "paper", "--quiet", "--bag", str(missing), "--json", str(json_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot make it" in err[0] and not json_path.exists()


def test_without_rosbags_the_bag_is_one_line_that_says_what_to_install(tmp_path, capsys,
                                                                        monkeypatch):
    import testbed.outputs.bag as bag
    from testbed.cli.main import main

    monkeypatch.setattr(bag, "ros_available", lambda: False)
    json_path = tmp_path / "results.json"
    assert main(["run", "paper", "--quiet", "--bag", str(tmp_path / "bag"), "--json",
                 str(json_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'testbed[ros]'" in err[0]
    assert not json_path.exists() and not (tmp_path / "bag").exists()


def test_sweep_writes_one_bag_per_run_and_refuses_one_that_is_there(tmp_path, capsys):
    from testbed.cli.main import main

    from .conftest import DATA

    scenario = str(DATA / "short.toml")
    out, bags = tmp_path / "sweep", tmp_path / "bags"
    (bags / "seed1").mkdir(parents=True)
    assert main(["sweep", scenario, "--runs", "2", "--jobs", "1", "--out", str(out),
                 "--bag", str(bags)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed1" in err[0] and "is there already" in err[0]
    assert not out.exists()
    (bags / "seed1").rmdir()
    main(["sweep", scenario, "--runs", "2", "--jobs", "1", "--out", str(out), "--bag", str(bags)])
    assert "one ROS 2 bag each" in capsys.readouterr().out
    for seed in (0, 1):
        with (bags / f"seed{seed}" / f"seed{seed}.mcap").open("rb") as stream:
            summary = make_reader(stream).get_summary()
        assert summary is not None and summary.statistics.message_count > 100


def _evo_ape() -> str | None:
    """evo's APE command, if it is installed (it is GPL: never a dependency of ours). Looked
    for on PATH, or named by TESTBED_EVO_APE."""
    import os

    return os.environ.get("TESTBED_EVO_APE") or shutil.which("evo_ape")


@pytest.mark.skipif(_evo_ape() is None, reason="evo is not installed (pip install evo, beside "
                    "the testbed, or name its evo_ape in TESTBED_EVO_APE)")
def test_evo_measures_the_ape_the_results_hold(paper_bag, tmp_path):
    import os
    import re

    result, folder, _ = paper_bag
    command = _evo_ape()
    assert command is not None
    env = {**os.environ, "HOME": str(tmp_path), "MPLBACKEND": "Agg"}
    done = subprocess.run([command, "bag2", str(folder), "/truth", "/estimates/faukf"],
                          capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    found = re.search(r"rmse\s+([0-9.eE+-]+)", done.stdout)
    assert found is not None, done.stdout
    assert float(found.group(1)) == pytest.approx(result.summary.estimators["faukf"].rmse_pos,
                                                  rel=1e-3)
