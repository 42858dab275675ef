"""A recorded bag read into arrays: :func:`load_flight` gives a :class:`Flight` of :class:`Series`.

A bag of either mode (direct loop or node graph; both write the same rosbag2 MCAP layout) is read
once into numpy arrays, the contract topics found under any namespace. The columns of each series
are wire fields of its topic's layout (:data:`quad_common.layouts.LAYOUTS`), decoded by
:mod:`quad_common.cdr` without rclpy; :mod:`quadsim.study.metrics` reduces a flight to metrics.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from quad_common.cdr import DECODE_PADDED, CdrDecodeError, leading_stamp_ns
from quad_common.frames import euler_from_quat
from quad_common.layouts import LAYOUTS, wire_slots
from quad_common.topics import CONTRACT
from quadsim.bags.format import BagFormatError
from quadsim.bags.info import LoadProgress
from quadsim.bags.reader import BagReader, TopicInfo
from quadsim.sim.scenario import Scenario, ScenarioError, scenario_from_mapping

__all__ = ["SERIES", "Flight", "Series", "decode", "load_flight"]

_PREFERRED_NAMESPACE = "/quad"


@dataclass(frozen=True, eq=False)
class Series:
    """Samples of one signal: ``t`` (s, shape (n,), sorted) and ``values`` (shape (n, k))."""

    t: np.ndarray
    values: np.ndarray
    topic: str
    """The bag topic the samples come from."""

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass(frozen=True, eq=False)
class Flight:
    """One recorded run, as arrays. A signal whose topic the bag lacks (or holds no message on)
    is ``None``. Columns of each :class:`Series`:

    - ``position``: true x, y, z (m, world); ``attitude``: true phi, theta, psi (rad, ZYX).
    - ``ref_position``: x_d, y_d, z_d (m); ``ref_yaw``: psi_d of the reference's quaternion (rad).
    - ``setpoint``: phi_d, theta_d, psi_d (rad). ``thrust``: U1 setpoint (N).
    - ``wrench``: U1 (N), U2, U3, U4 (N m), attitude-loop output before saturation.
    - ``motor_cmd``, ``rotor_speeds``: commanded and actual rotor speeds 1..4 (rad/s).
    - ``pos_estimate`` (m/s^2), ``att_estimate`` (rad/s^2): adaptive bound estimates per axis.
    - ``dist_force`` (N, world), ``dist_torque`` (N m, body): applied disturbance.
    """

    path: Path
    namespace: str | None
    """Vehicle namespace the contract topics were found under (``""``: the root)."""
    recovered: bool
    """The bag was truncated (writer did not close it) and was read up to where it ends."""
    scenario: Scenario | None
    scenario_yaml: str | None
    scenario_name: str | None
    controller: str | None
    mode: str | None
    lockstep_timeouts: int | None = None
    """Lockstep timeouts the launcher reported for the run (bag custom data
    ``quadsim.lockstep_timeouts``); None when not recorded (direct mode has no lockstep; a bag from
    ``ros2 bag record`` carries no run data)."""
    position: Series | None = None
    attitude: Series | None = None
    ref_position: Series | None = None
    ref_yaw: Series | None = None
    setpoint: Series | None = None
    thrust: Series | None = None
    wrench: Series | None = None
    motor_cmd: Series | None = None
    rotor_speeds: Series | None = None
    pos_estimate: Series | None = None
    att_estimate: Series | None = None
    dist_force: Series | None = None
    dist_torque: Series | None = None
    stamps: dict[str, np.ndarray] = field(default_factory=dict)
    """Topic name -> every message's stamp, ns (int64, in bag order)."""
    topic_types: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    """What the reader noticed (an unreadable scenario, several vehicles in one bag...)."""
    damage: tuple[str, ...] = ()
    """One line per damaged part of the bag that could not be used (:class:`quadsim.bags.reader.Damage`)."""
    lost: int | None = None
    """Messages the bag's summary counts that could not be read (None: not known)."""

    @property
    def name(self) -> str:
        """The bag's name: the directory name, or a file's stem."""
        return self.path.stem if self.path.is_file() else self.path.name

    @property
    def start_s(self) -> float:
        """Earliest stamp in the bag, s (0 for an empty bag)."""
        firsts = [int(s.min()) for s in self.stamps.values() if s.size]
        return min(firsts) * 1e-9 if firsts else 0.0

    @property
    def end_s(self) -> float:
        """Latest stamp in the bag, s (0 for an empty bag)."""
        lasts = [int(s.max()) for s in self.stamps.values() if s.size]
        return max(lasts) * 1e-9 if lasts else 0.0

    @property
    def step_s(self) -> float:
        """The shortest median stamp interval of any topic (the simulation step), s; 0 if unknown."""
        periods = [p for p in (_period_ns(s) for s in self.stamps.values()) if p > 0]
        return min(periods) * 1e-9 if periods else 0.0

    @property
    def duration_s(self) -> float:
        """Time the bag covers: last stamp - first stamp + one step, s."""
        if not any(s.size for s in self.stamps.values()):
            return 0.0
        return self.end_s - self.start_s + self.step_s


SERIES: dict[str, tuple[str, tuple[str, ...], str | None]] = {
    "position": ("gt_odom", ("position",), None),
    "attitude": ("gt_odom", ("orientation",), "euler"),
    "ref_position": ("reference", ("position",), None),
    "ref_yaw": ("reference", ("orientation",), "yaw"),
    "setpoint": ("attitude_sp", ("angles",), None),
    "thrust": ("thrust_sp", ("thrust",), None),
    "wrench": ("wrench_cmd", ("thrust", "torque"), None),
    "motor_cmd": ("motor_cmd", ("speeds",), None),
    "rotor_speeds": ("gt_rotors", ("speeds",), None),
    "pos_estimate": ("pos_adapt", ("estimate",), None),
    "att_estimate": ("att_adapt", ("estimate",), None),
    "dist_force": ("gt_disturbance", ("force",), None),
    "dist_torque": ("gt_disturbance", ("torque",), None),
}
""":class:`Flight` series -> (contract key, the wire fields its columns are, in order, and what
is made of them: ``None`` the values as they are, ``"euler"`` ZYX angles of a quaternion (rad),
``"yaw"`` its yaw alone)."""

_MADE = {"euler": ("*euler_from_quat({})", 3), "yaw": ("euler_from_quat({})[2]", 1)}


def _width(key: str, wire_field: str) -> int:
    return sum(1 for f, _ in wire_slots(LAYOUTS[key].items) if f == wire_field)


def _columns() -> dict[str, tuple[tuple[str, int], ...]]:
    """Contract key -> (Flight fields filled from it, number of columns of each)."""
    out: dict[str, list[tuple[str, int]]] = {}
    for name, (key, wire_fields, made) in SERIES.items():
        width = _MADE[made][1] if made else sum(_width(key, f) for f in wire_fields)
        out.setdefault(key, []).append((name, width))
    return {k: tuple(v) for k, v in out.items()}


_FIELDS = _columns()

_Decoder = Callable[[Any], tuple[int, tuple[float, ...]]]


def _values_of(key: str) -> Callable[[Any], tuple[int, tuple[float, ...]]]:
    """wire tuple -> ``(stamp ns, the key's columns)``, generated from :data:`SERIES`."""
    wire = LAYOUTS[key].wire
    assert wire is not None
    parts = []
    for key_of, wire_fields, made in SERIES.values():
        if key_of != key:
            continue
        for f in wire_fields:
            item = f"w[{wire._fields.index(f)}]"
            if made:
                parts.append(_MADE[made][0].format(item))
            elif (f, None) in wire_slots(LAYOUTS[key].items):
                parts.append(item)
            else:
                parts.append("*" + item)
    return eval(f"lambda w: (w[0], ({', '.join(parts)},))", {"euler_from_quat": euler_from_quat})


_VALUES = {key: _values_of(key) for key in _FIELDS}


Reference = Callable[[str, str, "bytes | memoryview"], tuple[int, tuple[float, ...]]]
"""A decoder ``(key, type name, CDR bytes) -> (stamp ns, values)`` used instead of the layouts' (e.g.
:func:`quadsim.bags.rosmsg.contract_values`, through the rclpy message: the reference the ROS-free
path is tested against)."""


def _decoder(key: str, type_name: str, reference: Reference | None = None) -> _Decoder:
    """The decoder of one topic: bytes -> ``(stamp ns, values)`` (see :func:`decode`)."""
    if reference is not None:
        return lambda data: reference(key, type_name, data)
    if type_name != LAYOUTS[key].type_name:
        raise CdrDecodeError(type_name, f"not the type of contract topic {key} ({LAYOUTS[key].type_name})")
    cdr_decode, values = DECODE_PADDED[key], _VALUES[key]
    return lambda data: values(cdr_decode(data))


def decode(
    key: str, type_name: str, data: bytes | memoryview, *, reference: Reference | None = None
) -> tuple[int, tuple[float, ...]]:
    """The one decoder of the analysis: ``(header stamp ns, values)`` of one message of contract
    topic ``key``, the values in the column order of :data:`SERIES` (see :class:`Flight`).

    By default with :data:`quad_common.cdr.DECODE_PADDED` (struct unpacking, no message object, no
    rclpy; a JointState with fewer than 4 velocities gives NaN for the missing ones); with
    ``reference`` (a :data:`Reference`, e.g. :func:`quadsim.bags.rosmsg.contract_values`, through
    the rclpy message) by that function instead. Both give the same numbers bit for bit.

    Raises:
        CdrDecodeError: the bytes are not the CDR of the contract topic's type (the default).
        UnknownMessageTypeError, CdrError: the type is not installed / the bytes are not its CDR
            (``contract_values``).
    """
    return _decoder(key, type_name, reference)(data)


def _find_namespace(topics: Sequence[TopicInfo], namespace: str | None) -> tuple[str | None, dict, list]:
    """(namespace, contract key -> topic name, notes). The namespace is the one under which most
    contract topics (name and type) are found; ``/quad`` wins a tie, then the first in order."""
    relative = [t for t in CONTRACT if not t.name.startswith("/")]
    votes: dict[str, dict[str, str]] = {}
    for info in topics:
        # The longest contract name that ends the topic's name claims it: /a/ground_truth/odom is
        # ground_truth/odom under /a, not odom under /a/ground_truth.
        matches = [t for t in relative if info.name.endswith("/" + t.name) and info.type == t.type_name]
        if matches:
            t = max(matches, key=lambda t: len(t.name))
            votes.setdefault(info.name[: -len(t.name) - 1], {})[t.key] = info.name
    notes = []
    if namespace is not None:
        ns = namespace.rstrip("/")
        return ns, votes.get(ns, {}), notes
    if not votes:
        return None, {}, notes
    best = max(len(v) for v in votes.values())
    tied = sorted(ns for ns, v in votes.items() if len(v) == best)
    ns = _PREFERRED_NAMESPACE if _PREFERRED_NAMESPACE in tied else tied[0]
    if len(tied) > 1:
        notes.append(
            f"the bag holds vehicles under {', '.join(n or '/' for n in tied)}; analysed {ns or '/'}"
        )
    return ns, votes[ns], notes


def _stamp_of(data: bytes | memoryview, log_time: int) -> int:
    """Leading builtin_interfaces/Time of a little-endian CDR contract message, ns (log time if
    the bytes are not that)."""
    try:
        return leading_stamp_ns(data)
    except CdrDecodeError:
        return log_time



def load_flight(
    bag: str | os.PathLike[str], *, namespace: str | None = None, reference: Reference | None = None
) -> Flight:
    """Read a bag (directory or ``.mcap`` file) into a :class:`Flight`.

    The contract topics are found under any namespace (``namespace`` forces one). The scenario
    is rebuilt from the bag's custom data ``quadsim.scenario`` (YAML); a bag without it, or with
    one this version cannot load (noted), gives ``scenario=None``. ``reference``: see :func:`decode`
    (every message through that decoder: the reference the default path is tested against).
    While reading, a progress bar is drawn on stderr when it is a terminal
    (:class:`quadsim.bags.info.LoadProgress`).

    Raises:
        BagError: missing or unreadable bag (:class:`quadsim.bags.format.BagPathError`,
            :class:`quadsim.bags.format.BagFormatError`).
        UnknownMessageTypeError, CdrError: a contract topic's message cannot be decoded.
    """
    path = Path(os.fspath(bag))
    with BagReader(path) as reader:
        infos = reader.topics()
        custom = reader.custom_data
        ns, names, notes = _find_namespace(infos, namespace)
        key_of = {name: key for key, name in names.items() if key in _FIELDS}
        rows: dict[str, list[tuple[int, tuple[float, ...]]]] = {key: [] for key in key_of.values()}
        stamps: dict[str, list[int]] = {info.name: [] for info in infos}
        # topic -> (its stamp list, its decoder and row list, or None: stamp only).
        topic_types = {info.name: info.type for info in infos}
        plan: dict[str, tuple[list[int], _Decoder | None, list | None]] = {}
        for info in infos:
            key = key_of.get(info.name)
            if key is None:
                plan[info.name] = (stamps[info.name], None, None)
            else:
                plan[info.name] = (stamps[info.name], _decoder(key, info.type, reference), rows[key])
        label = path.stem if path.suffix == ".mcap" else path.name
        undecodable: dict[str, list[Any]] = {}  # topic -> [count, first log time, reason]
        with LoadProgress(label, reader.message_count) as progress:
            at = progress.next_at
            count = 0
            for count, (topic, type_name, log_time, data) in enumerate(reader.messages(check=True), 1):
                if count == at:
                    at = progress.update(count)
                entry = plan.get(topic)
                if entry is None:  # a topic the summary does not list (cannot happen in a closed bag)
                    stamps[topic] = []
                    topic_types.setdefault(topic, type_name)
                    entry = plan[topic] = (stamps[topic], None, None)
                st, dec, out = entry
                if dec is None:
                    st.append(_stamp_of(data, log_time))
                    continue
                try:
                    row = dec(data)
                except Exception as exc:  # rclpy raises assorted errors on bytes that are not the type
                    entry = undecodable.setdefault(topic, [0, log_time, f"{type(exc).__name__}: {exc}"])
                    entry[0] += 1
                    continue
                st.append(row[0])
                out.append(row)  # type: ignore[union-attr]
            progress.close(count)
        recovered = reader.recovered
        damage = [str(d) for d in reader.damage]
        damage += [
            f"{path}: {n} message{'s' if n != 1 else ''} on {topic}: cannot be decoded ({why}; the first "
            f"at log time {t * 1e-9:.3f} s): not used"
            for topic, (n, t, why) in undecodable.items()
        ]
        lost = reader.lost
        if damage and not any(len(v) for v in stamps.values()):
            raise BagFormatError(f"no message readable: {damage[0]}")
    series: dict[str, Series] = {}
    for key, items in rows.items():
        if not items:
            continue
        items.sort(key=lambda r: r[0])
        t = np.array([r[0] for r in items], dtype=np.int64) * 1e-9
        v = np.array([r[1] for r in items], dtype=float)
        col = 0
        for name, width in _FIELDS[key]:
            series[name] = Series(t, v[:, col : col + width], names[key])
            col += width
    scenario = None
    text = custom.get("quadsim.scenario")
    if text:
        try:
            data = yaml.safe_load(text)
            if not isinstance(data, dict):
                raise ScenarioError(f"{path}:quadsim.scenario", "", "not a YAML mapping")
            scenario = scenario_from_mapping(data, f"{path}:quadsim.scenario")
        except (yaml.YAMLError, ValueError, TypeError) as exc:
            notes.append(f"the scenario stored in the bag cannot be loaded ({exc}); analysed without it")
    return Flight(
        path=path,
        namespace=ns,
        recovered=recovered,
        scenario=scenario,
        scenario_yaml=text or None,
        scenario_name=custom.get("quadsim.scenario_name") or (scenario.name if scenario else None),
        controller=custom.get("quadsim.controller") or (scenario.controller.type if scenario else None),
        mode=custom.get("quadsim.mode"),
        lockstep_timeouts=_int_or_none(custom.get("quadsim.lockstep_timeouts")),
        stamps={k: np.array(v, dtype=np.int64) for k, v in stamps.items()},
        topic_types=topic_types,
        notes=tuple(notes),
        damage=tuple(damage),
        lost=lost,
        **series,
    )



def _period_ns(stamps: np.ndarray) -> float:
    """Median interval of the distinct stamps, ns (0 with fewer than two)."""
    s = np.unique(stamps)
    return float(np.median(np.diff(s))) if s.size >= 2 else 0.0


def _int_or_none(text: str | None) -> int | None:
    try:
        return int(text) if text is not None else None
    except ValueError:
        return None

