"""quadsim play: every message comes back, byte for byte, on the recorded (or remapped) topics,
with its timing scaled by the rate; /clock from the bag's times when asked."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from quad_ros import msgs
from quadsim.bags.reader import BagReader
from quadsim.graph.launch import DomainLease
from quadsim.graph.player import PlayOptions, parse_remaps
from quadsim.sim.flight import fly
from quadsim.sim.record import BagSink
from quadsim.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("play") / "hover"
    scenario = load_scenario("hover", duration=0.5)
    with BagSink(path, scenario) as sink:
        fly(scenario, sink=sink)
    return path


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """10 s of hover: long enough that a moment in which the shared machine holds the listener
    back (0.2 s seen in CI) is a small part of every quarter of the play, even at rate 4."""
    path = tmp_path_factory.mktemp("play-long") / "hover"
    scenario = load_scenario("hover", duration=10.0)
    with BagSink(path, scenario) as sink:
        fly(scenario, sink=sink)
    return path


def test_play_publishes_every_message_with_its_bytes_and_timing(bag: Path, monkeypatch) -> None:
    topics = ["/quad/ground_truth/odom", "/quad/motor_cmd", "/quad/reference"]
    with BagReader(bag) as reader:
        recorded = {t: [bytes(d) for _t, _ty, _s, d in reader.messages({t})] for t in topics}
    with DomainLease() as lease:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        ctx = Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        node = rclpy.create_node("listener", context=ctx)
        got: dict[str, list[bytes]] = {t: [] for t in [*topics, "/clock"]}
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip
        out_names = {"/quad/reference": "/other/reference"}
        for t in [*topics, "/clock"]:
            key = {"/quad/ground_truth/odom": "gt_odom", "/quad/motor_cmd": "motor_cmd",
                   "/quad/reference": "reference", "/clock": "clock"}[t]  # fmt: skip
            node.create_subscription(
                msgs.message_class(key), out_names.get(t, t), got[t].append, qos, raw=True
            )
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        cmd = [sys.executable, "-m", "quadsim.cli", "play", str(bag), "--rate", "2", "--clock",
               "--domain-id", str(lease.domain_id), "--topics", *topics,
               "--remap", "/quad/reference:=/other/reference", "--wait-for-subscribers", "30"]  # fmt: skip
        t0 = time.monotonic()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, check=False)
        wall = time.monotonic() - t0
        assert proc.returncode == 0, proc.stdout + proc.stderr
        deadline = time.monotonic() + 20
        while any(len(got[t]) < len(recorded[t]) for t in topics):
            assert time.monotonic() < deadline, {t: len(v) for t, v in got.items()}
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
        ctx.try_shutdown()
    for t in topics:
        assert got[t] == recorded[t], t
    assert "500 messages" not in proc.stdout  # three topics, not everything
    assert f"{sum(len(v) for v in recorded.values())} messages on 3 topics" in proc.stdout
    assert wall > 0.5 / 2 * 0.9  # 0.5 s of bag at rate 2 takes at least about 0.25 s


def test_bad_options_are_refused() -> None:
    with pytest.raises(ValueError, match="--rate"):
        PlayOptions(rate=0.0)
    with pytest.raises(ValueError, match="--start"):
        PlayOptions(start=-1.0)
    with pytest.raises(ValueError, match="--remap"):
        parse_remaps(["a:=b"])
    assert parse_remaps(["/a:=/b"]) == {"/a": "/b"}


def test_cli_names_a_missing_bag_or_topic(bag: Path, tmp_path: Path, capsys) -> None:
    from quadsim.cli import main

    assert main(["play", str(tmp_path / "none")]) == 2
    assert str(tmp_path / "none") in capsys.readouterr().err
    assert main(["play", str(bag), "--topics", "/nope", "--domain-id", "0"]) == 2
    assert "/nope" in capsys.readouterr().err


@pytest.mark.serial
@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_play_timing_follows_the_bag_scaled_by_the_rate(long_bag: Path, monkeypatch, rate: float) -> None:
    """Arrival times against recorded stamps: paced at 1/rate (the earliest arrivals drift by under
    5 % of the run), 90 % of the messages within 50 ms of the pace, order kept; /clock carries the
    bag's times."""
    import numpy as np

    topic = "/quad/reference"  # 100 Hz: a Python listener keeps up at rate 4 (an odom at 4 kHz would not)
    with BagReader(long_bag) as reader:
        stamps = [s for _t, _ty, s, _d in reader.messages({topic})]
    with DomainLease() as lease:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        ctx = Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        node = rclpy.create_node("timing_listener", context=ctx)
        arrivals: list[tuple[float, int]] = []
        clocks: list[int] = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip
        node.create_subscription(
            msgs.message_class("reference"),
            topic,
            lambda m: arrivals.append((time.monotonic(), msgs.stamp_ns(m.header.stamp))),
            qos,
        )
        node.create_subscription(
            msgs.message_class("clock"), "/clock", lambda m: clocks.append(msgs.stamp_ns(m.clock)), 10
        )
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        proc = subprocess.Popen(
            [sys.executable, "-m", "quadsim.cli", "play", str(long_bag), "--rate", str(rate), "--clock",
             "--domain-id", str(lease.domain_id), "--topics", topic, "--wait-for-subscribers", "30"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        deadline = time.monotonic() + 60
        while len(arrivals) < len(stamps) or proc.poll() is None:
            assert time.monotonic() < deadline, len(arrivals)
            executor.spin_once(timeout_sec=0.01)
        out = proc.stdout.read()
        node.destroy_node()
        ctx.try_shutdown()
    assert proc.returncode == 0, out
    got = [s for _t, s in arrivals]
    assert got == stamps  # every message, in order
    t = np.array([a for a, _s in arrivals])
    x = np.array(got) * 1e-9
    # Arrival minus the paced schedule: a constant plus each message's delivery delay (>= 0). A
    # listener that falls behind for a moment (the machine is shared) delays a burst; the player's
    # pacing is the lower envelope, so compare the earliest arrivals of the first and last quarter
    # (a slope of 1/rate within 5 %) and ask most messages to be on time (50 ms).
    d = t - x / rate
    q = max(len(d) // 4, 1)
    span = (x[-1] - x[0]) / rate
    drift = d[-q:].min() - d[:q].min()
    assert abs(drift) < 0.05 * span, (drift, span)
    assert np.percentile(d - d.min(), 90) < 0.05
    assert clocks == sorted(clocks) and clocks[-1] == stamps[-1]
