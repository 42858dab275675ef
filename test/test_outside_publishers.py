"""The nodes meet any ROS 2 publisher, and none can stall or change a run (across processes).

- Standard QoS: ``position_ctrl_node`` and ``attitude_ctrl_node``, started by hand free-running from
  ``quadsim params --rtf 1``, fly on an outside rclpy node that publishes ``/clock``, ``odom`` and
  ``reference`` with rclpy's default QoS, or with sensor-data QoS (best effort) plus the standard
  override parameter; their setpoints and motor commands reach a default-QoS subscriber. Without
  the override the best-effort publisher is incompatible: the node says so on /diagnostics as
  ERROR, naming the topic, the policy and the other node.
- Outside junk (``test/outside_publisher.py``, its own process) on six contract topics while
  ``hover`` flies in processes mode, the outside node starting before, at and after the start of
  time: the bag equals the direct loop's byte for byte, no lockstep timeout, no message missing,
  and the junk is counted by every node that reads the topic and by the recorder. Free-running,
  the junk is dropped and counted and the vehicle keeps flying.
- The launcher prints the ERROR a node reports on /diagnostics (incompatible QoS).
- A clean stop: every node, the recorder and the player stopped with SIGINT print no error.
"""

from __future__ import annotations

import ast
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from functools import partial
from pathlib import Path
from typing import Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Transform, Twist, Vector3Stamped, WrenchStamped
from graph_helpers import QUADSIM, payloads, run_cli
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_common.topics import LOCKSTEP_READERS, by_key
from quadsim.graph.launch import DomainLease, run_graph
from quadsim.sim.record import BagSink, open_bag
from quadsim.sim.scenario import load_scenario

HERE = Path(__file__).resolve().parent
NS = 1_000_000_000
JUNK_TOPICS = ("odom", "imu", "reference", "attitude_setpoint", "thrust_setpoint", "motor_cmd")


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def _graph_readers() -> list[str]:
    """``--matched TOPIC=N`` for each junk topic: the graph's lockstep readers of it plus the
    recorder, every subscription a running graph has on it."""
    readers = {by_key(key).name: len(nodes) for key, nodes in LOCKSTEP_READERS.items()}
    return [f"--matched={t}={readers.get(t, 0) + 1}" for t in JUNK_TOPICS]


def _start_outside(
    domain: int, qos: str = "contract", rate: float = 50.0, *, matched: bool = False, wait: bool = True
) -> subprocess.Popen:
    """The outside publisher in its own process; it dies with this one (PR_SET_PDEATHSIG), so a test
    that fails or is killed cannot leave it publishing on a domain the next test leases. ``matched``:
    it is ready once every subscription of a running graph has matched it (at most 5 s, within
    the graph's lockstep timeout); ``wait``: return when it is ready (else call :func:`_ready`)."""
    from quad_ros.forkstart import die_with_parent

    extra = _graph_readers() if matched else []
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "outside_publisher.py"), "--qos", qos, "--rate", str(rate), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(domain),
        preexec_fn=partial(die_with_parent, os.getpid()),
    )
    if wait:
        _ready(proc)
    return proc


def _ready(proc: subprocess.Popen) -> None:
    """Block until the outside publisher says ``ready``."""
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    assert line == "ready", (line, proc.poll())


def _stop_outside(proc: subprocess.Popen) -> dict[str, int]:
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()  # not left publishing on a domain the next test leases
        proc.communicate()
        raise
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])["sent"]


def _rejected(log: Path) -> dict[str, dict[str, int]]:
    """The ``input messages rejected`` of a node's last log line (topic -> reason -> count)."""
    line = [x for x in log.read_text().splitlines() if "steps computed" in x][-1]
    m = re.search(r"input messages rejected: (\{.*\})", line)
    return {} if m is None else ast.literal_eval(m.group(1))


# --- outside junk during a run -----------------------------------------------------------------


@pytest.fixture(scope="module")
def direct_hover(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from quadsim.sim.flight import fly

    path = tmp_path_factory.mktemp("direct") / "hover"
    scenario = load_scenario("hover", duration=3.0)
    with BagSink(path, scenario) as sink:
        fly(scenario, sink)
    return path


def _fly_with_outside(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    when: str,
    *,
    lockstep: bool = True,
    mode: str = "processes",
) -> tuple[Any, dict[str, int]]:
    """Fly 3 s of hover in ``mode`` with the outside publisher (its own process) starting ``when``
    (``before`` the graph, ``at start`` of time, ``mid-run`` at 1 s); return the run and what it
    sent."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    scenario = load_scenario("hover", duration=3.0)
    outside: list[subprocess.Popen] = []
    with DomainLease() as lease:
        # Processes in lockstep: whenever it joins, the run waits (its recorder's acknowledgements
        # do) until every subscription of the graph has matched it, so that the run does not end
        # before the junk is discovered. (Free-running, the plant would fly on meanwhile.)
        matched = mode == "processes" and lockstep
        if when == "before":
            outside.append(_start_outside(lease.domain_id, matched=matched, wait=False))
            if not matched:
                _ready(outside[0])

        def on_start(run: Any) -> None:
            if when == "before" and matched:
                _ready(outside[0])  # time has started: the graph is up, and waits here
            if when == "at start":
                outside.append(_start_outside(lease.domain_id, matched=matched))

        def progress(info: dict[str, Any]) -> None:
            if when == "mid-run" and not outside and info["t"] >= 1.0:
                outside.append(_start_outside(lease.domain_id, matched=matched))

        writer = open_bag(tmp_path / "bag", scenario, mode="processes")
        try:
            run = run_graph(
                scenario,
                writer,
                mode=mode,
                domain_id=lease.domain_id,
                lockstep=lockstep,
                # Free-running, the plant does not wait for the controllers: at half real time
                # they keep up on this shared 2-core machine with the junk's deliveries besides.
                realtime_factor=0.5,
                log_dir=tmp_path / "logs",
                on_start=on_start,
                progress=progress,
            )
        finally:
            writer.close()
            sent = _stop_outside(outside[0]) if outside else {}
    return run, sent


@pytest.mark.parametrize(
    ("mode", "when"),
    [
        ("processes", "before"),
        ("processes", "at start"),
        ("processes", "mid-run"),
        # serial: one process runs the five nodes and takes the junk; on a loaded machine beside
        # other tests it stood still past the 10 s lockstep timeout (two timeouts, issue 28)
        pytest.param("single", "before", marks=pytest.mark.serial),
    ],
)
def test_an_outside_publisher_cannot_stall_or_change_a_lockstep_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, direct_hover: Path, mode: str, when: str
) -> None:
    run, sent = _fly_with_outside(tmp_path, monkeypatch, when, mode=mode)
    assert (run.exit_code, run.status, run.timeouts, run.missing) == (0, "completed", 0, {}), run.reason
    assert set(sent) == {f"/quad/{t}" for t in JUNK_TOPICS} and min(sent.values()) > 0
    # Nothing of it is in the bag, and nothing of the flight is lost or changed.
    assert payloads(tmp_path / "bag") == payloads(direct_hover)
    # The recorder left out the junk of every topic it heard, never more than was sent.
    assert set(run.foreign) == set(sent)
    for topic, by_reason in run.foreign.items():
        assert 0 < sum(by_reason.values()) <= sent[topic], (topic, by_reason)
    # ... and every node that heard the junk dropped and counted it, never more than was sent. A
    # node may not have heard a topic's junk at all: Fast DDS can be seconds late to deliver from
    # a participant that joined after it (seen here for the plant on motor_cmd even once the
    # outside publisher had matched every subscription). The recorder heard and left out every
    # junk topic (above), and the bag is the direct loop's.
    reads = {
        "position_ctrl_node": ("odom", "reference"),
        "attitude_ctrl_node": ("odom", "attitude_setpoint", "thrust_setpoint"),
        "dynamics_node": ("motor_cmd",),
    }
    if mode == "single":  # one process: the nodes' logs are this process's; their counts are here
        return
    heard: dict[str, int] = {}
    for node, topics in reads.items():
        rejected = _rejected(tmp_path / "logs" / f"{node}.log")
        assert set(rejected) <= set(topics), (node, rejected)  # nothing else was rejected
        for topic in topics:
            n = sum(rejected.get(topic, {}).values())
            assert n <= sent[f"/quad/{topic}"], (node, topic, rejected)
            heard[topic] = heard.get(topic, 0) + n
    assert sum(heard.values()) > 0, heard


def test_free_running_drops_and_counts_outside_junk_and_keeps_flying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run, sent = _fly_with_outside(tmp_path, monkeypatch, "before", lockstep=False)
    assert (run.exit_code, run.status, run.timeouts) == (0, "completed", 0), run.reason
    truth = payloads(tmp_path / "bag")["/quad/ground_truth/odom"]
    from rclpy.serialization import deserialize_message

    last = deserialize_message(truth[-1][1], Odometry).pose.pose.position
    assert math.dist((last.x, last.y, last.z), (0.0, 0.0, 1.0)) < 0.1  # still hovering at 1 m
    for node, topic in (("position_ctrl_node", "odom"), ("attitude_ctrl_node", "thrust_setpoint")):
        rejected = _rejected(tmp_path / "logs" / f"{node}.log")
        assert 0 < sum(rejected[topic].values()) <= sent[f"/quad/{topic}"], (node, rejected)
    assert set(run.foreign) == set(sent)  # ... and left out of the bag


# --- the controllers on an outside publisher, free-running ---------------------------------------


@pytest.fixture()
def domain() -> Iterator[int]:
    with DomainLease() as lease:
        yield lease.domain_id


def _controllers(
    tmp_path: Path, domain: int, extra: list[str], overrides: dict[str, list[str]] | None = None
) -> dict[str, subprocess.Popen]:
    """The two controller nodes started by hand, free-running, from ``quadsim params --rtf 1``, with
    ``extra`` ROS arguments for both and ``overrides[name]`` for one (a node refuses an override of
    a topic it does not have, as it refuses any parameter it does not declare). They die with this
    process, and :func:`_stop` kills one that outlives its SIGINT: a free-running node left behind
    publishes motor commands into whatever graph next leases its domain."""
    from quad_ros.forkstart import die_with_parent

    params = tmp_path / "free.yaml"
    done = run_cli("params", "hover", "--rtf", "1", "--out", str(params))
    assert done.returncode == 0, done.stderr
    procs = {}
    for name, module in (
        ("position_ctrl_node", "quad_position_ctrl.position_ctrl_node"),
        ("attitude_ctrl_node", "quad_attitude_ctrl.attitude_ctrl_node"),
    ):
        procs[name] = subprocess.Popen(
            [
                sys.executable,
                "-m",
                module,
                "--ros-args",
                "--params-file",
                str(params),
                "-r",
                "__ns:=/quad",
                *extra,
                *(overrides or {}).get(name, []),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=_env(domain),
            preexec_fn=partial(die_with_parent, os.getpid()),
        )
    return procs


def _stop(procs: dict[str, subprocess.Popen]) -> dict[str, str]:
    out = {}
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    late = []
    for name, proc in procs.items():
        try:
            out[name] = proc.communicate(timeout=30)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            out[name] = proc.communicate()[0]
            late.append(name)
    assert not late, f"{late} did not exit within 30 s of SIGINT (killed)"
    return out


class _Outside:
    """The outside rclpy node of the test: it plays the plant and the reference (``/clock`` with
    rclpy's default QoS, ``odom`` and ``reference`` with ``qos``) and listens to the controllers with
    rclpy's default QoS, and to /diagnostics."""

    def __init__(self, domain: int, qos: QoSProfile) -> None:
        self.ctx = Context()
        saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read when the context starts
        try:
            rclpy.init(context=self.ctx, domain_id=domain)
        finally:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved or "OFF"
        self.node = rclpy.create_node("outside_sim", namespace="quad", context=self.ctx)
        n = self.node
        self.clock = n.create_publisher(Clock, "/clock", 10)
        self.odom = n.create_publisher(Odometry, "odom", qos)
        self.ref = n.create_publisher(MultiDOFJointTrajectory, "reference", qos)
        self.got: dict[str, list[Any]] = {"attitude_setpoint": [], "thrust_setpoint": [], "motor_cmd": []}
        for topic, cls in (
            ("attitude_setpoint", Vector3Stamped),
            ("thrust_setpoint", WrenchStamped),
            ("motor_cmd", JointState),
        ):
            n.create_subscription(cls, topic, self.got[topic].append, 10)
        self.diagnostics: list[DiagnosticStatus] = []
        n.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.diagnostics.extend(m.status), 100
        )
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(n)

    def step(self, k: int) -> None:
        """Publish the clock, the vehicle 0.1 m below its 1 m reference, and the reference, at step k."""
        ns = k * 1_000_000
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(ns, NS)
        self.clock.publish(c)
        o = Odometry()
        o.header.stamp = c.clock
        o.header.frame_id, o.child_frame_id = "world", "base_link"
        o.pose.pose.position.z = 0.9
        o.pose.pose.orientation.w = 1.0
        self.odom.publish(o)
        if k % 10 == 0:
            r = MultiDOFJointTrajectory()
            r.header.stamp, r.header.frame_id = c.clock, "world"
            t = Transform()
            t.translation.z = 1.0
            t.rotation.w = 1.0
            r.points = [
                MultiDOFJointTrajectoryPoint(transforms=[t], velocities=[Twist()], accelerations=[Twist()])
            ]
            self.ref.publish(r)

    def fly_until(self, done: Any, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        k = 0
        while not done():
            assert time.monotonic() < deadline, {t: len(v) for t, v in self.got.items()}
            self.step(k)
            k += 1
            self.executor.spin_once(timeout_sec=0.002)

    def close(self) -> None:
        self.node.destroy_node()
        self.ctx.try_shutdown()


@pytest.mark.parametrize("qos", ["default", "sensor data + override"])
def test_the_controllers_fly_on_an_outside_publisher(tmp_path: Path, domain: int, qos: str) -> None:
    overrides: dict[str, list[str]] = {}
    if qos == "default":
        profile = QoSProfile(depth=10)
    else:
        profile = qos_profile_sensor_data
        odom = ["-p", "qos_overrides./quad/odom.subscription.reliability:=best_effort"]
        ref = ["-p", "qos_overrides./quad/reference.subscription.reliability:=best_effort"]
        overrides = {"position_ctrl_node": odom + ref, "attitude_ctrl_node": odom}
    procs = _controllers(tmp_path, domain, [], overrides)
    outside = _Outside(domain, profile)
    got = outside.got

    def lifting() -> list[JointState]:
        """The motor commands from the first that spins every rotor on (before the first setpoint
        reaches the attitude loop, free-running, that loop has no setpoint and idles)."""
        for i, m in enumerate(got["motor_cmd"]):
            if all(w > 0 for w in m.velocity):
                return got["motor_cmd"][i:]
        return []

    try:
        outside.fly_until(lambda: len(got["attitude_setpoint"]) >= 20 and len(lifting()) >= 20)
    finally:
        outside.close()
        logs = _stop(procs)
    thrust = [m.wrench.force.z for m in got["thrust_setpoint"]]
    speeds = [w for m in lifting() for w in m.velocity]
    # 0.1 m below the reference, at rest, level: the position law asks for more than the weight.
    mass = load_scenario("hover").controller.effective().nominal.mass
    assert all(math.isfinite(u) and u > mass * 9.81 for u in thrust), thrust[:3]
    assert all(math.isfinite(w) and w > 0 for w in speeds), speeds[:8]
    assert all(abs(m.vector.x) < 1e-9 and abs(m.vector.y) < 1e-9 for m in got["attitude_setpoint"])
    for name, text in logs.items():
        assert "incompatible QoS" not in text, (name, text)


def test_an_incompatible_publisher_is_an_error_on_diagnostics_naming_topic_and_policy(
    tmp_path: Path, domain: int
) -> None:
    procs = _controllers(tmp_path, domain, ["-p", "diagnostics_period:=0.2"])
    outside = _Outside(domain, qos_profile_sensor_data)  # best effort, no override on the nodes

    def reported() -> bool:  # (the first report may come before the graph has this node's name)
        return any(
            s.level == DiagnosticStatus.ERROR
            and s.name == "/quad/position_ctrl_node"
            and "/quad/outside_sim" in s.message
            for s in outside.diagnostics
        )

    try:
        outside.fly_until(reported)
    finally:
        outside.close()
        logs = _stop(procs)
    errors = [s.message for s in outside.diagnostics if s.level == DiagnosticStatus.ERROR]
    text = next(e for e in errors if "/quad/odom" in e and "/quad/outside_sim" in e)
    assert "incompatible QoS on /quad/odom" in text and "RELIABILITY" in text and "/quad/outside_sim" in text
    assert "qos_overrides./quad/odom.subscription.reliability" in text  # how to accept it
    assert not outside.got["thrust_setpoint"]  # nothing can flow
    assert "incompatible QoS on /quad/odom" in logs["position_ctrl_node"]


def test_the_launcher_prints_the_errors_the_nodes_report(tmp_path: Path, domain: int) -> None:
    outside = _start_outside(domain, qos="sensor")  # best effort: incompatible with every input
    try:
        done = subprocess.run(
            [*QUADSIM, "run", "hover", "--duration", "3", "--domain-id", str(domain), "--quiet",
             "--bag", str(tmp_path / "bag")],
            capture_output=True, text=True, timeout=240, env=_env(domain), check=False,
        )  # fmt: skip
    finally:
        _stop_outside(outside)
    assert done.returncode == 0, done.stderr
    lines = [x for x in done.stderr.splitlines() if "ERROR: incompatible QoS on /quad/odom" in x]
    assert any("RELIABILITY" in x and "/quad/outside_publisher" in x for x in lines), done.stderr


# --- a clean stop ----------------------------------------------------------------------------------


def test_nodes_recorder_and_player_stop_on_sigint_without_an_error_line(tmp_path: Path, domain: int) -> None:
    params = tmp_path / "hover.yaml"
    assert run_cli("params", "hover", "--out", str(params)).returncode == 0
    bag = tmp_path / "played"  # under another vehicle's namespace: the player feeds nobody here
    sink_scenario = load_scenario("hover", duration=0.2)
    from quadsim.sim.flight import fly

    with BagSink(bag, sink_scenario, namespace="/elsewhere") as sink:
        fly(sink_scenario, sink)
    ros = ["--ros-args", "--params-file", str(params), "-r", "__ns:=/quad"]
    commands = {
        "dynamics_node": [sys.executable, "-m", "quad_dynamics.dynamics_node", *ros],
        "sensors_node": [sys.executable, "-m", "quad_sensors.sensors_node", *ros],
        "reference_node": [sys.executable, "-m", "quad_reference.reference_node", *ros],
        "position_ctrl_node": [sys.executable, "-m", "quad_position_ctrl.position_ctrl_node", *ros],
        "attitude_ctrl_node": [sys.executable, "-m", "quad_attitude_ctrl.attitude_ctrl_node", *ros],
        "recorder": [
            sys.executable,
            "-m",
            "quadsim.graph.recorder",
            "--ros-args",
            "-p",
            f"bag:={tmp_path / 'rec'}",
        ],
        "player": [
            sys.executable,
            "-m",
            "quadsim.graph.player",
            "--ros-args",
            "-p",
            f"bag:={bag}",
            "-p",
            "loop:=true",
            "-p",
            "topics:=[/elsewhere/odom]",
        ],
    }
    # Missing nodes keep the plant from starting time: each waits, idle, until stopped.
    commands.pop("attitude_ctrl_node")
    procs = {
        name: subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(domain)
        )
        for name, cmd in commands.items()
    }
    ctx = Context()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    try:
        rclpy.init(context=ctx, domain_id=domain)
    finally:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    probe = rclpy.create_node("probe", context=ctx)
    try:
        deadline = time.monotonic() + 60
        want = {n for n in commands}
        while not want <= {n for n, _ns in probe.get_node_names_and_namespaces()}:
            assert time.monotonic() < deadline, probe.get_node_names_and_namespaces()
            time.sleep(0.05)  # polling the graph for the nodes to appear, not a synchronisation
    finally:
        probe.destroy_node()
        ctx.try_shutdown()
    for proc in procs.values():
        proc.send_signal(signal.SIGINT)
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, (name, proc.returncode, out, err)
        text = out + err
        for bad in ("Failed to publish", "Traceback", "[ERROR]", "Exception", "context is invalid"):
            assert bad not in text, (name, text)


# --- the params file of a free-running graph, and an incompatible subscriber -------------------------


def test_params_rtf_writes_the_free_running_file_that_run_rtf_uses(tmp_path: Path) -> None:
    import yaml

    from quadsim.graph.launch import node_parameters

    out = tmp_path / "free.yaml"
    assert run_cli("params", "hover", "--rtf", "2", "--out", str(out)).returncode == 0
    doc = yaml.safe_load(out.read_text())

    def flat(d: dict, prefix: str = "") -> dict:
        out: dict = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    params = {name.rsplit("/", 1)[1]: flat(v["ros__parameters"]) for name, v in doc.items()}
    assert {n: p["lockstep"] for n, p in params.items()} == dict.fromkeys(params, False)
    assert params["dynamics_node"]["realtime_factor"] == 2.0
    # The same values as the launcher's for `quadsim run hover --rtf 2`, but for what a graph by hand
    # lacks (a recorder to wait for, the launcher to stop the nodes).
    launcher = node_parameters(load_scenario("hover"), lockstep=False, realtime_factor=2.0)
    by_hand = {"wait_for_recorder", "exit_when_done", "wait_for_nodes", "recorder_window"}
    for name, values in launcher.items():
        assert {k: v for k, v in values.items() if k not in by_hand} == {
            k: v for k, v in params[name].items() if k not in by_hand
        }, name
    bad = run_cli("params", "hover", "--rtf", "0")
    assert bad.returncode == 2 and "--rtf" in bad.stderr


def test_an_incompatible_subscriber_is_an_error_naming_topic_and_policy() -> None:
    """One process: a subscription that asks a deadline the reference node's publisher does not offer."""
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor

    from quad_reference.reference_node import ReferenceNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=79)
    node = ReferenceNode(context=ctx)
    other = rclpy.create_node("strict_viewer", namespace="quad", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    try:
        other.create_subscription(
            MultiDOFJointTrajectory,
            "reference",
            lambda m: None,
            QoSProfile(depth=1, deadline=Duration(seconds=0.01)),
        )
        executor.add_node(node)
        executor.add_node(other)
        deadline = time.monotonic() + 20.0
        while not node.incompatible:
            assert time.monotonic() < deadline, "no incompatible-QoS event"
            executor.spin_once(timeout_sec=0.05)
        assert node.incompatible == {("/quad/reference", "publisher"): "DEADLINE"}
        st = node.diagnostic_status()
        assert st.level == DiagnosticStatus.ERROR
        assert "incompatible QoS on /quad/reference: /quad/strict_viewer requests" in st.message
        assert "(DEADLINE)" in st.message
    finally:
        executor.shutdown()
        other.destroy_node()
        node.destroy_node()
        ctx.try_shutdown()


def test_an_override_changes_its_own_endpoint_only() -> None:
    """rclpy writes an endpoint's QoS overrides into the profile object it is handed. One process
    with two nodes, as single mode runs them: a best-effort override of the position controller's
    odom subscription and a volatile one of its attitude_setpoint publisher reach those two
    endpoints and nothing else, neither the node's other endpoints nor the next node's nor the
    shared profiles (they all did before each endpoint got its own copy: an override for one input
    made every later input in the process lossy)."""
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from quad_attitude_ctrl.attitude_ctrl_node import AttitudeCtrlNode
    from quad_position_ctrl.position_ctrl_node import PositionCtrlNode
    from quad_ros.rosnode import CONTRACT_QOS, SUBSCRIPTION_QOS

    shared = (SUBSCRIPTION_QOS.reliability, CONTRACT_QOS.durability)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=78)
    overrides = {
        "qos_overrides./quad/odom.subscription.reliability": "best_effort",
        "qos_overrides./quad/attitude_setpoint.publisher.durability": "volatile",
    }
    pos = PositionCtrlNode(
        context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]
    )
    att = AttitudeCtrlNode(context=ctx)
    try:
        subs = {s.topic_name: s.qos_profile for s in pos.subscriptions}
        pubs = {p.topic_name: p.qos_profile for p in pos.publishers}
        assert subs["/quad/odom"].reliability == ReliabilityPolicy.BEST_EFFORT
        assert subs["/quad/reference"].reliability == ReliabilityPolicy.RELIABLE
        assert pubs["/quad/attitude_setpoint"].durability == DurabilityPolicy.VOLATILE
        assert pubs["/quad/thrust_setpoint"].durability == DurabilityPolicy.TRANSIENT_LOCAL
        att_subs = {s.topic_name: s.qos_profile.reliability for s in att.subscriptions}
        assert att_subs["/quad/odom"] == ReliabilityPolicy.RELIABLE, att_subs
        assert (SUBSCRIPTION_QOS.reliability, CONTRACT_QOS.durability) == shared
    finally:
        pos.destroy_node()
        att.destroy_node()
        ctx.try_shutdown()


def test_a_whole_graph_params_file_written_the_ros_2_way_starts_every_node(tmp_path: Path) -> None:
    """A ``/**:`` section with QoS overrides of /quad/odom and /quad/reference beside the file
    ``quadsim params`` writes: the attitude controller, which has no reference subscription, ignores
    that override in one line (rclpy's rule for undeclared overrides) and takes the odom one; the
    reference node ignores both; a misspelt policy of the node's own topic is still refused."""
    import yaml
    from rclpy.qos import ReliabilityPolicy

    from quad_attitude_ctrl.attitude_ctrl_node import AttitudeCtrlNode
    from quad_reference.reference_node import ReferenceNode
    from quadsim.graph.launch import _init_context, node_parameters, write_params_file
    from quadsim.sim.scenario import load_scenario

    params = write_params_file(tmp_path / "graph.yaml", node_parameters(load_scenario("hover")))
    topics = ("/quad/odom", "/quad/reference")
    wild = {"qos_overrides": {q: {"subscription": {"reliability": "best_effort"}} for q in topics}}
    data = yaml.safe_load(params.read_text())
    data["/**"] = {"ros__parameters": wild}
    params.write_text(yaml.safe_dump(data))
    ctx = _init_context(["--ros-args", "--params-file", str(params)])
    try:
        att = AttitudeCtrlNode(context=ctx)
        ref = ReferenceNode(context=ctx)
        try:
            att.reject_unknown_parameters()
            ref.reject_unknown_parameters()
            subs = {s.topic_name: s.qos_profile.reliability for s in att.subscriptions}
            assert subs["/quad/odom"] == ReliabilityPolicy.BEST_EFFORT
        finally:
            att.destroy_node()
            ref.destroy_node()
    finally:
        ctx.try_shutdown()
    misspelt_policy = {"subscription": {"reliabilty": "best_effort"}}
    data["/**"]["ros__parameters"]["qos_overrides"]["/quad/odom"] = misspelt_policy
    params.write_text(yaml.safe_dump(data))
    ctx = _init_context(["--ros-args", "--params-file", str(params)])
    try:
        att = AttitudeCtrlNode(context=ctx)
        try:
            misspelt = r"unknown parameter\(s\) qos_overrides\./quad/odom\.subscription\.reliabilty"
            with pytest.raises(ValueError, match=misspelt):
                att.reject_unknown_parameters()
        finally:
            att.destroy_node()
    finally:
        ctx.try_shutdown()
