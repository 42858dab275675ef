"""What ``quadsim run --mode processes`` does to start quickly (issue 15), each piece on its own.

- the command decides from its words alone to start the node server first, and its module
  imports nothing heavy before that (checked in a fresh interpreter);
- the recorder's topics and message type support are prepared before its context exists, and
  preparing is idempotent (the recorder made afterwards declares the same topics);
- the recorder marks the moment simulated time started (the plant's first ground truth), which
  the launcher waits on instead of polling;
- the launcher's forking thread hands back what the forking raised.

The start-up figure itself (beside its bare rclpy anchor) is in ``benchmarks/run_startup.py``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from quad_common.topics import CONTRACT, resolve
from quad_ros import msgs
from quadsim.cli import _may_fork_nodes
from quadsim.graph import launch
from quadsim.graph.nodes import FORKED_MODULES, MODULES
from quadsim.graph.recorder import Recorder, prepare
from quadsim.sim.config import NODE_NAMES
from quadsim.sim.record import CONTRACT_QOS_PROFILE, open_bag
from quadsim.sim.scenario import load_scenario


@pytest.mark.parametrize(
    ("words", "fork"),
    [
        (["run", "hover"], True),
        (["run", "hover", "--mode", "processes", "--duration", "0.2"], True),
        (["run", "hover", "--mode=processes"], True),
        (["run", "hover", "--plant", "quadsim"], True),
        (["run", "hover", "--mode", "single"], False),
        (["run", "hover", "--mode=direct"], False),
        (["run", "hover", "--plant", "rotorpy"], False),
        (["run", "hover", "--plant=rotorpy", "--mode", "processes"], False),
        (["run", "--help"], False),
        (["run", "hover", "-h"], False),
        (["play", "bag"], False),
        (["info", "run"], False),
        ([], False),
    ],
)
def test_the_command_starts_the_node_server_only_for_a_processes_run_on_our_plant(
    words: list[str], fork: bool
) -> None:
    assert _may_fork_nodes(words) is fork


def test_the_command_module_imports_nothing_heavy_before_the_server_starts() -> None:
    """``quadsim.cli`` and ``quadsim.graph.nodes`` are all the command imports before it starts
    the server: no numpy, no rclpy, no scenario, no live view (each delays the server)."""
    heavy = ("numpy", "rclpy", "quadsim.sim.scenario", "quadsim.live", "quadsim.graph.launch", "yaml")
    code = (
        "import sys, quadsim.cli, quadsim.graph.nodes\n"
        f"print(','.join(m for m in {heavy!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_the_server_forks_exactly_our_five_nodes() -> None:
    assert tuple(MODULES[n] for n in NODE_NAMES) == FORKED_MODULES
    assert launch.MODULES is MODULES  # one table, for the launcher and the server


@pytest.fixture
def writer(tmp_path: Path):
    w = open_bag(tmp_path / "bag", load_scenario("hover"), mode="processes")
    yield w
    w.close()


def test_preparing_declares_every_contract_topic_and_the_recorder_finds_them(writer) -> None:
    names = {resolve(t.name, "/quad") for t in CONTRACT}
    assert set(writer.topic_counts) == set()
    prepare(writer)
    assert set(writer.topic_counts) == names
    assert all(type(msgs.message_class(t.key))._TYPE_SUPPORT is not None for t in CONTRACT)
    ids = {
        t.name: writer.add_topic(resolve(t.name, "/quad"), t.type_name, CONTRACT_QOS_PROFILE)
        for t in CONTRACT
    }
    prepare(writer)  # again: nothing changes
    assert set(writer.topic_counts) == names
    assert {
        t.name: writer.add_topic(resolve(t.name, "/quad"), t.type_name, CONTRACT_QOS_PROFILE)
        for t in CONTRACT
    } == ids
    ctx = Context()
    rclpy.init(context=ctx, domain_id=81)
    try:
        rec = Recorder(writer, namespace="/quad", context=ctx)
        try:
            assert set(rec.keys) == {resolve(t.name, "/quad") for t in CONTRACT}
        finally:
            rec.destroy_node()
    finally:
        ctx.try_shutdown()


def test_the_recorder_marks_when_time_started(writer) -> None:
    """Nothing before the plant's first ground truth; its arrival sets the event and the time."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=82)
    rec = Recorder(writer, namespace="/quad", context=ctx)
    plant = rclpy.create_node("dynamics_node", namespace="quad", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    try:
        from quad_ros.rosnode import CONTRACT_QOS

        pub = plant.create_publisher(Odometry, "ground_truth/odom", CONTRACT_QOS)
        executor.add_node(rec)
        executor.add_node(plant)
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "the recorder's subscription never matched"
            executor.spin_once(timeout_sec=0.05)
        assert not rec.time_started.is_set() and rec.started_at is None
        before = time.monotonic()
        msg = Odometry()
        msg.header.frame_id = "world"
        msg.child_frame_id = "base_link"
        msg.pose.pose.orientation.w = 1.0
        pub.publish(msg)  # stamp 0: step 0
        while not rec.time_started.is_set():
            assert time.monotonic() < deadline, "the first ground truth never arrived"
            executor.spin_once(timeout_sec=0.05)
        assert rec.clock_ns == 0
        assert rec.started_at is not None and before <= rec.started_at <= time.monotonic()
    finally:
        executor.shutdown()
        plant.destroy_node()
        rec.destroy_node()
        ctx.try_shutdown()


def test_the_forking_thread_hands_back_what_the_forking_raised(monkeypatch, tmp_path: Path) -> None:
    from quad_ros import forkstart

    started: list[str] = []

    def start(module: str, args, env, log_path):
        if len(started) == 2:
            raise OSError("no more processes")
        started.append(module)
        return module

    monkeypatch.setattr(forkstart, "start", start)
    children: dict[str, object] = {}
    argv = {n: [MODULES[n]] for n in NODE_NAMES}
    forking = launch._ForkAll(argv, [], {}, tmp_path, children)
    with pytest.raises(OSError, match="no more processes"):
        forking.join()
    assert list(children) == list(NODE_NAMES[:2])  # what was forked is there, to be stopped


def test_a_processes_run_reports_each_nodes_cpu_and_when_time_started(tmp_path: Path) -> None:
    """Across processes: the nodes forked from the server are not this process's children, so
    their CPU comes from their lines at exit; the run's wall clock starts at the recorder's mark."""
    from quadsim.graph.launch import run_graph

    scenario = load_scenario("hover", duration=0.2)
    writer = open_bag(tmp_path / "bag", scenario, mode="processes")
    starts: list[float] = []
    try:
        run = run_graph(
            scenario, writer, mode="processes", on_start=lambda r: starts.append(time.monotonic())
        )
    finally:
        writer.close()
    assert run.exit_code == 0, run.reason
    assert set(run.node_cpu) == set(NODE_NAMES)
    assert all(0.0 < cpu < 60.0 for cpu in run.node_cpu.values()), run.node_cpu
    assert len(starts) == 1 and run.wall_time > 0.0


def test_a_node_with_no_first_input_says_so_once_ready() -> None:
    """One process: the reference node with no plant (no /clock). Its lockstep wait counts from
    its first input, so it has nothing to time out from; after lockstep_timeout s ready it says
    what it has had nothing on, once, and /diagnostics warns."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.parameter import Parameter

    from quad_reference.reference_node import ReferenceNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=83)
    node = ReferenceNode(
        context=ctx,
        parameter_overrides=[
            Parameter("lockstep_timeout", value=0.2),
            Parameter("wait_for_readers", value=False),
        ],
    )
    executor = SingleThreadedExecutor(context=ctx)
    try:
        executor.add_node(node)
        assert node.no_first_input == []
        deadline = time.monotonic() + 20.0
        while not node.no_first_input:
            assert time.monotonic() < deadline, "the node never said it had no input"
            executor.spin_once(timeout_sec=0.05)
        assert node.no_first_input == ["/clock (0 publishers)"]
        st = node.diagnostic_status()
        assert st.level == DiagnosticStatus.WARN
        assert "no input yet: /clock (0 publishers)" in st.message
        assert node.steps == 0 and node.timeouts == 0  # it waits: nothing is forced
    finally:
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
