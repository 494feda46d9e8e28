"""``testbed replay``: a ROS 2 bag's encoder and lidar streams run through a scenario's
estimators. A run's own bag replays to the run's estimates bit for bit (the oracle detector
and the scan detector, AMCL on the whole scan, scans taken while moving and delivered late);
a bag with other topic names is mapped by options; a bag that is not what a replay needs is
one line and exit 2, and nothing is written."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from testbed.cli.jobs import replay_job
from testbed.cli.main import main
from testbed.evaluation.summary import ReplaySummary
from testbed.loop.replay import replay
from testbed.loop.run import run_scenario
from testbed.outputs.bag import write_bag
from testbed.outputs.bag_replay import BagStream, BagTopics
from testbed.scenario.loading import load_scenario
from testbed.sim.simulation import Simulation

from .conftest import DATA, shipped_run

SHORT = DATA / "short.toml"


def _bag_of(result, folder: Path) -> Path:
    write_bag(result, folder)
    return folder


@pytest.fixture(scope="module")
def paper_bag(tmp_path_factory):
    return _bag_of(shipped_run("paper", 0), tmp_path_factory.mktemp("replay") / "paper")


@pytest.fixture(scope="module")
def sparse_bag(tmp_path_factory):
    return _bag_of(shipped_run("sparse", 0), tmp_path_factory.mktemp("replay") / "sparse")


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    result = run_scenario(load_scenario(SHORT), seed=3)
    return result, _bag_of(result, tmp_path_factory.mktemp("replay") / "short")


def _same_estimates(run, replayed) -> None:
    assert np.array_equal(replayed.times, run.times)
    assert list(replayed.estimates) == list(run.estimates)
    for name in run.estimates:
        assert np.array_equal(replayed.estimates[name], run.estimates[name]), name
        assert np.array_equal(replayed.covariances[name], run.covariances[name]), name


def test_a_run_s_bag_replays_to_the_run_s_estimates_bit_for_bit(paper_bag, tmp_path):
    run = shipped_run("paper", 0)
    assert "amcl" in run.estimates  # the whole scan's weighing, too
    replayed, _ = replay_job(paper_bag, json_path=tmp_path / "r.json")
    assert replayed.seed == 0 and replayed.scenario.name == "paper"  # as the bag names them
    _same_estimates(run, replayed)
    np.testing.assert_allclose(replayed.truth, run.truth, rtol=0, atol=1e-12)
    for name, row in run.summary.estimators.items():
        again = replayed.summary.estimators[name]
        assert again.rmse_pos == pytest.approx(row.rmse_pos, rel=1e-9, abs=1e-15), name
        assert again.nees_mean == pytest.approx(row.nees_mean, rel=1e-9), name
        assert (again.updates, again.rejected) == (row.updates, row.rejected), name
    assert replayed.summary.lidar == run.summary.lidar


def test_with_the_scan_detector_the_bag_s_observations_replay_bit_for_bit(sparse_bag, tmp_path):
    run = shipped_run("sparse", 0)
    assert run.scenario.lidar.detector == "scan"
    replayed, _ = replay_job(sparse_bag, json_path=tmp_path / "r.json")
    _same_estimates(run, replayed)
    # the poles found again in the scans the bag holds (their ranges in float32, the detector
    # having seen them in float64): the same to a few nanometres
    detected, _ = replay_job(sparse_bag, json_path=tmp_path / "d.json",
                             topics=BagTopics(detect=True))
    for name in run.estimates:
        np.testing.assert_allclose(detected.estimates[name][:, :2], run.estimates[name][:, :2],
                                   rtol=0, atol=1e-6, err_msg=name)


@pytest.mark.parametrize("lidar", [{"latency": 0.1}, {"scan_time": 0.1, "latency": 0.06}],
                         ids=["late", "moving_and_late"])
def test_scans_taken_while_moving_and_delivered_late_replay_bit_for_bit(tmp_path, lidar):
    base = load_scenario(SHORT)
    scenario = dataclasses.replace(base, lidar=dataclasses.replace(base.lidar, **lidar))
    run = run_scenario(scenario, seed=3)
    bag = _bag_of(run, tmp_path / "bag")
    sim = Simulation(scenario, 3)
    geometry = sim.robot.nominal
    sim.close()
    stream = BagStream(bag, scenario, geometry)
    replayed = replay(scenario, 3, stream.wheel_base, stream.noise, stream.arrivals(),
                      stream.truth_times, stream.truth)
    _same_estimates(run, replayed)


def test_the_command_writes_the_results_recording_and_trajectories(paper_bag, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["replay", str(paper_bag), "--json", str(out / "r.json"), "--record",
            str(out / "r.rrd"), "--tum", str(out / "tum")]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "replay of" in printed and "rmse pos" in printed and "faukf" in printed
    summary = ReplaySummary.from_json(json.loads((out / "r.json").read_text()))
    run = shipped_run("paper", 0).summary
    assert summary.source == str(paper_bag) and summary.truth == "/truth"
    assert summary.estimators["faukf"].rmse_pos == pytest.approx(
        run.estimators["faukf"].rmse_pos, rel=1e-9)
    assert sorted(p.name for p in (out / "tum").iterdir()) == sorted(
        [f"{n}.tum" for n in run.estimators] + ["truth.tum"])
    rerun = Path(sys.executable).with_name("rerun")
    if rerun.exists():
        checked = subprocess.run([str(rerun), "rrd", "verify", str(out / "r.rrd")],
                                 capture_output=True, text=True, timeout=120)
        assert checked.returncode == 0, checked.stderr


# bags made from a run's bag ---------------------------------------------------------------

def _rewrite(source: Path, target: Path,
             change: Callable[[str, Any, int], Any] = lambda topic, message, i: message,
             rename: dict[str, str] | None = None, keep: set[str] | None = None,
             retype: dict[str, str] | None = None) -> Path:
    """A copy of a bag, its topics renamed and thinned, each message as ``change`` returns
    it (None: left out); no custom data (another source's bag)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    rename, retype = rename or {}, retype or {}
    with Reader(source) as reader, Writer(target, version=8,
                                          storage_plugin=StoragePlugin.MCAP) as writer:
        made: dict[str, Any] = {}
        counts: dict[str, int] = {}
        for connection in reader.connections:  # every topic, even one left with no message
            if keep is None or connection.topic in keep:
                topic = rename.get(connection.topic, connection.topic)
                made[connection.topic] = writer.add_connection(
                    topic, retype.get(connection.topic, connection.msgtype), typestore=store)
        for connection, t, raw in reader.messages():
            if connection.topic not in made:
                continue
            i = counts.get(connection.topic, 0)
            counts[connection.topic] = i + 1
            message = change(connection.topic, store.deserialize_cdr(raw, connection.msgtype), i)
            if message is None:
                continue
            kind = made[connection.topic].msgtype
            writer.write(made[connection.topic], t, store.serialize_cdr(message, kind))
    return target


def test_a_bag_of_other_topic_names_is_mapped_by_options(sparse_bag, tmp_path, capsys):
    foreign = _rewrite(sparse_bag, tmp_path / "foreign", keep={"/odom", "/scan", "/truth"},
                       rename={"/odom": "/wheel/odometry", "/scan": "/base_scan",
                               "/truth": "/ground_truth"})
    json_path = tmp_path / "r.json"
    # named nowhere: the one line says which option names it
    assert main(["replay", str(foreign), "--json", str(json_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scenario" in err[0]
    assert main(["replay", str(foreign), "--scenario", "sparse", "--json", str(json_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/joint_states" in err[0] and "--encoders" in err[0]
    assert not json_path.exists()
    replayed, _ = replay_job(foreign, "sparse", 0, json_path, topics=BagTopics(
        encoders="/wheel/odometry", scan="/base_scan", truth="/ground_truth"))
    run = shipped_run("sparse", 0)
    # the wheel distances taken back out of the odometry's poses, the poles found in the
    # scans: the run's estimates to a few micrometres
    for name in ("ekf", "faukf"):
        np.testing.assert_allclose(replayed.estimates[name][:, :2], run.estimates[name][:, :2],
                                   rtol=0, atol=1e-4, err_msg=name)


def test_without_observations_an_oracle_scenario_is_one_line(paper_bag, tmp_path, capsys):
    json_path = tmp_path / "r.json"
    assert main(["replay", str(paper_bag), "--detect", "--json", str(json_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'lidar.detector is "scan"' in err[0] and not json_path.exists()


def _truncated(bag: Path, target: Path) -> Path:
    shutil.copytree(bag, target)
    mcap = target / f"{bag.name}.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    return target


def _stamp_back(topic, message, i):
    if topic == "/joint_states" and i == 40:
        message.header.stamp.sec, message.header.stamp.nanosec = 0, 1000
    return message


def _wheel_flies(topic, message, i):
    if topic == "/joint_states" and i == 30:
        message.position = np.array([1e300, message.position[1]])
    return message


def _not_finite(topic, message, i):
    if topic == "/joint_states" and i == 30:
        message.position = np.array([message.position[0], np.nan])
    return message


def _huge_scan(topic, message, i):
    if topic == "/scan" and i == 3:
        message.ranges = np.ones(200_000, dtype=np.float32)
    return message


def _no_encoders(topic, message, i):
    return None if topic == "/joint_states" else message


BAD_BAGS = {
    "truncated": (lambda bag, t: _truncated(bag, t), "cannot read"),
    "scan_of_another_type": (lambda bag, t: _rewrite(bag, t, keep={
        "/joint_states", "/scan", "/truth", "/observations"}, rename={"/scan": "/scan_old",
                                                                       "/truth": "/scan"}),
        "is geometry_msgs/msg/PoseStamped, not sensor_msgs/msg/LaserScan"),
    "no_encoder_messages": (lambda bag, t: _rewrite(bag, t, _no_encoders), "has no messages"),
    "time_goes_back": (lambda bag, t: _rewrite(bag, t, _stamp_back), "time goes back"),
    "a_wheel_flies": (lambda bag, t: _rewrite(bag, t, _wheel_flies), "out of all reason"),
    "not_finite": (lambda bag, t: _rewrite(bag, t, _not_finite), "not finite"),
    "huge_scan": (lambda bag, t: _rewrite(bag, t, _huge_scan), "200000 rays"),
    "not_a_bag": (lambda bag, t: (t.mkdir(), t)[1], "no metadata.yaml"),
    "nothing_there": (lambda bag, t: t, "no such bag"),
    "a_text_file": (lambda bag, t: (t.write_text("hello"), t)[1], "not a ROS 2 bag"),
}


@pytest.mark.parametrize("case", list(BAD_BAGS))
def test_a_bad_bag_is_one_line_exit_2_and_nothing_written(short_bag, tmp_path, capsys, case):
    _, bag = short_bag
    make, says = BAD_BAGS[case]
    bad = make(bag, tmp_path / "bad")
    out = tmp_path / "out"
    out.mkdir()
    assert main(["replay", str(bad), "--scenario", str(SHORT), "--json", str(out / "r.json"),
                 "--record", str(out / "r.rrd"), "--tum", str(out / "tum")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert list(out.iterdir()) == []


def test_a_named_pipe_in_the_bag_is_refused_not_read(short_bag, tmp_path, capsys):
    _, bag = short_bag
    copy = tmp_path / "bag"
    shutil.copytree(bag, copy)
    (copy / "metadata.yaml").unlink()
    os.mkfifo(copy / "metadata.yaml")
    assert main(["replay", str(copy), "--scenario", str(SHORT), "--json",
                 str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "named pipe" in err[0] and not (tmp_path / "r.json").exists()


def test_a_replay_never_writes_over_the_bag(short_bag, tmp_path, capsys):
    _, bag = short_bag
    copy = tmp_path / "bag"
    shutil.copytree(bag, copy)
    before = (copy / "metadata.yaml").read_bytes()
    assert main(["replay", str(copy), "--scenario", str(SHORT), "--json",
                 str(copy / "metadata.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the bag's file" in err[0]
    assert (copy / "metadata.yaml").read_bytes() == before


def test_without_rosbags_a_replay_is_one_line_that_says_what_to_install(paper_bag, tmp_path,
                                                                        capsys, monkeypatch):
    import testbed.outputs.bag as bag

    monkeypatch.setattr(bag, "ros_available", lambda: False)
    assert main(["replay", str(paper_bag), "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'testbed[ros]'" in err[0]


def test_the_library_call_replays_as_the_command_does(paper_bag):
    import testbed

    replayed = testbed.replay(paper_bag)
    assert isinstance(replayed.summary, testbed.ReplaySummary)
    _same_estimates(shipped_run("paper", 0), replayed)


def test_a_truth_that_does_not_cover_the_encoders_is_one_line(short_bag, tmp_path, capsys):
    _, bag = short_bag
    late = _rewrite(bag, tmp_path / "late", lambda topic, message, i:
                    None if topic == "/truth" and i < 100 else message)
    json_path = tmp_path / "r.json"
    assert main(["replay", str(late), "--scenario", str(SHORT), "--json", str(json_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/truth: covers 2 to" in err[0] and not json_path.exists()


def test_a_plug_in_s_estimator_replays_as_ours_do(tmp_path):
    example = Path(__file__).resolve().parent.parent / "examples" / "plugins"
    for item in example.iterdir():
        if item.suffix in (".py", ".toml"):
            shutil.copy(item, tmp_path / item.name)
    scenario = load_scenario(tmp_path / "plugins.toml")
    run = run_scenario(scenario, seed=0)
    bag = _bag_of(run, tmp_path / "bag")
    replayed, _ = replay_job(bag, str(tmp_path / "plugins.toml"), json_path=tmp_path / "r.json")
    assert "complementary" in replayed.estimates
    _same_estimates(run, replayed)
    assert replayed.summary.estimators["complementary"].diagnostics.keys() == {"fix_offset_m"}
