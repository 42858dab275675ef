"""``quadsim play BAG``: publish a bag's messages again, with their timing, QoS and (on request)
the clock.

    quadsim play BAG [--rate R] [--topics T ...] [--start S] [--duration D] [--loop] [--clock]
                     [--domain-id N] [--remap FROM:=TO ...] [--wait-for-subscribers S]
    ros2 run quadsim player --ros-args -p bag:=BAG [-p rate:=R] [-p clock:=true] ...

Messages go out as recorded (the CDR bytes, not re-encoded), each at its log time relative to the
first one played, divided by ``rate``, on a publisher with the QoS the bag recorded for the topic
(its first offered profile; rclpy's default where none is recorded). With ``--clock`` the player
publishes ``/clock`` with the log time of the messages as it plays them (unless the bag's own
``/clock`` is being played), so that nodes with ``use_sim_time`` run against the replay.
``--start`` and ``--duration`` select a window (s, relative to the bag's first message);
``--loop`` repeats it. ``--wait-for-subscribers S`` holds the start until every played topic
has a subscriber (at most S seconds). Ctrl-C stops cleanly.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadsim.bags.format import QosProfile
from quadsim.bags.reader import BagReader

__all__ = ["PlayOptions", "PlayStats", "parse_remaps", "play"]


@dataclass(frozen=True)
class PlayOptions:
    """What to play and how."""

    rate: float = 1.0
    """Speed factor (2 = twice as fast), > 0."""
    topics: tuple[str, ...] = ()
    """Only these topics (empty: all)."""
    start: float = 0.0
    """Skip the first ``start`` seconds of the bag, s."""
    duration: float | None = None
    """Play at most this long (bag time), s."""
    loop: bool = False
    clock: bool = False
    """Publish /clock from the bag's log times."""
    remaps: dict[str, str] = field(default_factory=dict)
    """Topic -> topic to publish it on."""
    wait_for_subscribers: float = 0.0
    """Before playing, wait up to this long (wall s) until every topic has a subscriber."""

    def __post_init__(self) -> None:
        if not self.rate > 0.0 or self.rate != self.rate or self.rate == float("inf"):
            raise ValueError(f"--rate: must be a finite number > 0, got {self.rate}")
        if not self.start >= 0.0:
            raise ValueError(f"--start: must be >= 0 s, got {self.start}")
        if self.duration is not None and not self.duration > 0.0:
            raise ValueError(f"--duration: must be > 0 s, got {self.duration}")


@dataclass
class PlayStats:
    """What was published."""

    counts: dict[str, int] = field(default_factory=dict)
    """Topic (as published) -> messages."""
    clock: int = 0
    """/clock messages published by the player."""
    interrupted: bool = False
    damage: list[str] = field(default_factory=list)
    """One line per damaged part of the bag not played (:class:`quadsim.bags.reader.Damage`), and per topic
    whose type is not installed (not played)."""


def parse_remaps(items: Iterable[str]) -> dict[str, str]:
    """``FROM:=TO`` pairs; ValueError naming a malformed one."""
    out = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src.startswith("/") or not dst.startswith("/"):
            raise ValueError(f"--remap: {item!r} is not FROM:=TO with absolute topic names")
        out[src] = dst
    return out


def _qos(profile: QosProfile | None) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if profile is None:
        return QoSProfile(depth=10)
    history = {"keep_all": HistoryPolicy.KEEP_ALL}.get(profile.history, HistoryPolicy.KEEP_LAST)
    reliability = {
        "best_effort": ReliabilityPolicy.BEST_EFFORT,
        "system_default": ReliabilityPolicy.SYSTEM_DEFAULT,
    }.get(profile.reliability, ReliabilityPolicy.RELIABLE)
    durability = {
        "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
        "system_default": DurabilityPolicy.SYSTEM_DEFAULT,
    }.get(profile.durability, DurabilityPolicy.VOLATILE)
    return QoSProfile(
        history=history, depth=max(profile.depth, 1), reliability=reliability, durability=durability
    )


def play(
    bag: str | Path,
    options: PlayOptions,
    node: Any,
    *,
    should_stop: Callable[[], bool] = lambda: False,
    on_message: Callable[[str, int, bytes], None] | None = None,
) -> PlayStats:
    """Play ``bag`` through ``node`` (an rclpy node that owns the publishers). ``on_message`` is
    given each message as it is published, ``(topic as in the bag, log time ns, CDR bytes)``
    (the live view of ``quadsim play --foxglove``).

    Raises:
        quadsim.bags.format.BagError: the bag is missing or unreadable.
        ValueError: a requested topic is not in the bag.
    """
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from quad_ros.rosnode import create_publisher

    stats = PlayStats()
    with BagReader(bag) as reader:
        infos = {t.name: t for t in reader.topics()}
        wanted = set(options.topics) if options.topics else set(infos)
        unknown = wanted - set(infos)
        if unknown:
            raise ValueError(f"--topics: not in {bag}: {', '.join(sorted(unknown))}")
        from quadsim.bags import schemas

        pubs = {}
        skipped = []
        for name in sorted(wanted):
            info = infos[name]
            out = options.remaps.get(name, name)
            try:
                cls = schemas.message_class(info.type)
            except schemas.UnknownMessageTypeError as exc:
                if options.topics:  # asked for by name: an error
                    raise
                skipped.append(f"{bag}: topic {name}: {exc}: not played")
                continue
            pubs[name] = (out, create_publisher(node, cls, out, _qos(info.qos)))
            stats.counts[out] = 0
        wanted = set(pubs)
        clock_pub = None
        if options.clock and "/clock" not in wanted:
            from rclpy.qos import QoSProfile

            clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        clock_msg = Clock()
        if options.wait_for_subscribers > 0:
            deadline = time.monotonic() + options.wait_for_subscribers
            everyone = [pub for _out, pub in pubs.values()] + ([clock_pub] if clock_pub else [])
            while any(p.get_subscription_count() == 0 for p in everyone):
                if time.monotonic() > deadline or should_stop():
                    break
                time.sleep(0.01)  # discovery has no event to wait on from here
        first = reader.start_ns
        t_lo = first + round(options.start * 1e9)
        t_hi = None if options.duration is None else t_lo + round(options.duration * 1e9)
        while True:
            wall0 = time.monotonic()
            last_clock = -1
            for topic, _type, stamp, data in reader.messages(wanted, check=True):
                if stamp < t_lo:
                    continue
                if t_hi is not None and stamp > t_hi:
                    break
                due = wall0 + (stamp - t_lo) * 1e-9 / options.rate
                while True:
                    if should_stop():
                        stats.interrupted = True
                        stats.damage = skipped + [str(d) for d in reader.damage]
                        return stats
                    wait = due - time.monotonic()
                    if wait <= 0:
                        break
                    time.sleep(min(wait, 0.1))  # pacing the replay is this tool's job
                if clock_pub is not None and stamp > last_clock:
                    clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(stamp, 1_000_000_000)
                    clock_pub.publish(serialize_message(clock_msg))
                    stats.clock += 1
                    last_clock = stamp
                out, pub = pubs[topic]
                data = bytes(data)
                pub.publish(data)
                stats.counts[out] += 1
                if on_message is not None:
                    on_message(topic, stamp, data)
            if not options.loop:
                _flush(pub for _out, pub in pubs.values())
                stats.damage = skipped + [str(d) for d in reader.damage]
                return stats


def _flush(publishers: Iterable[Any], timeout: float = 5.0) -> None:
    """Wait until reliable subscribers acknowledged what was published (nothing lost at exit)."""
    from rclpy.duration import Duration

    for pub in publishers:
        # A best-effort publisher or a context already shut down: nothing to wait for.
        with contextlib.suppress(Exception):
            pub.wait_for_all_acked(Duration(seconds=timeout))


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run quadsim player --ros-args -p bag:=PATH [-p rate:=R] [-p clock:=true]
    [-p loop:=true] [-p start:=S] [-p duration:=D] [-p topics:=[...]]``."""
    import rclpy
    from rclpy.parameter import Parameter

    from quad_ros.rosnode import init, stop_requested
    from quadsim.bags.format import BagError

    init(argv)
    node = rclpy.create_node("player")
    try:
        bag = node.declare_parameter("bag", "").value
        duration = node.declare_parameter("duration", 0.0).value
        options = PlayOptions(
            rate=node.declare_parameter("rate", 1.0).value,
            topics=tuple(node.declare_parameter("topics", Parameter.Type.STRING_ARRAY).value or ()),
            start=node.declare_parameter("start", 0.0).value,
            duration=duration if duration > 0 else None,
            loop=node.declare_parameter("loop", False).value,
            clock=node.declare_parameter("clock", False).value,
        )
        if not bag:
            print("error: bag: give the bag with -p bag:=PATH", flush=True)
            return 2
        stats = play(bag, options, node, should_stop=stop_requested)
        if stats.interrupted:
            return 0
    except (BagError, ValueError) as exc:
        print(f"error: {exc}", flush=True)
        return 2
    except KeyboardInterrupt:
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"played {sum(stats.counts.values())} messages", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
