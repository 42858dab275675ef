"""The lockstep rule of the node graph, as a pure object every node holds (no rclpy).

The schedule (:mod:`quad_common.schedule`): the base step is ``step_ns``; a node with decimation
``n`` computes at the steps k with ``k % n == 0`` and stamps what it publishes ``k * step_ns``;
each of its inputs comes from a producer with its own decimation ``m`` that publishes at every
one of its due steps. At step k the value of an input is the producer's message stamped
``m * floor(k / m) * step_ns`` (the latest one due at or before k: zero-order hold).

:class:`Gate` applies that rule to the messages as they arrive, in any order and from any
number of processes:

- :meth:`Gate.offer` buffers a message by its stamp (messages of one input arrive in stamp
  order: one publisher, reliable QoS);
- :meth:`Gate.ready` is true when, for every input, the message required by the next due step
  has arrived (or a later one: then the required one was never sent, and the latest one at or
  before the required stamp is used);
- :meth:`Gate.take` returns that step and the value of each input at it, and moves on to the
  next due step.

A node may therefore compute a step before the plant has reached it, when every input it
needs is already held (the attitude loop between two measured-state samples): its result is
the same, because it depends only on those inputs and on the node's own past. The plant never
runs ahead: it needs the motor command of every step.

A missing producer never deadlocks the graph: :meth:`Gate.force` proceeds with what is held,
counting the inputs it had to do without, and marks them *lost*; a lost input is not waited for
again until a message of it arrives. The node decides when to force (a wall-clock timeout).

An *invalid* message (one that fails ``quad_common.validate``: NaN, out of range, wrong frame)
whose stamp is trustworthy is not dropped silently: :meth:`Gate.offer_unusable` records that its
producer reached that stamp, with the input's previous value held for it (zero-order hold of the
last valid message; None if there was none). A step whose only message of an input was invalid
therefore proceeds as soon as its other inputs are there, with the previous value, instead of
waiting for the timeout. A message whose stamp itself is invalid (behind, far ahead) says nothing
about the producer's progress and must not be offered at all.

:class:`StampSequence` says which message of a topic is its producer's next one. In lockstep a
producer publishes every one of its due stamps, once, in order (one publisher, reliable QoS), so
of the messages that reach a subscription only the one stamped exactly one period after the last
one taken can be the producer's next: a stamp behind it, ahead of it, or repeating it comes from
another publisher (an outside node, a ``ros2 topic pub``, a stale bag being played) and is not
offered to the gate, whatever its content. What it cannot tell: a message from another publisher
stamped exactly the producer's next stamp that arrives before the producer's own (rclpy gives a
subscription no publisher identity); the producer's message then arrives as a *conflict* (same
stamp, other bytes), which the node counts and reports, so such a change is never silent.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

__all__ = ["Arrival", "Gate", "InputSpec", "StampSequence", "Step"]


class InputSpec(NamedTuple):
    """One input of a node."""

    name: str
    """Identifier (the contract key, e.g. ``"odom"``)."""
    decimation: int
    """Decimation of its producer (it publishes at steps ``k % decimation == 0``)."""


class Step(NamedTuple):
    """A step a node may compute now."""

    k: int
    """Step index."""
    stamp_ns: int
    """``k * step_ns``, ns."""
    values: dict[str, Any]
    """Input name -> the value of that input at k (None if nothing was ever received)."""
    missing: tuple[str, ...]
    """Inputs whose required message had not arrived (only after :meth:`Gate.force`)."""


class _Input:
    __slots__ = ("buf", "lost", "n", "name")

    def __init__(self, name: str, n: int) -> None:
        self.name = name
        self.n = n
        self.buf: deque[tuple[int, Any]] = deque()
        self.lost = False


class Gate:
    """When a node with decimation ``decimation`` may compute its next step.

    Args:
        step_ns: base step, ns (> 0).
        decimation: the node's own decimation (>= 1).
        inputs: the node's inputs with their producers' decimations.
        start_k: first step to compute (a multiple of ``decimation``).
        end_k: last step that may be computed (inclusive), None for no end.

    Raises:
        ValueError: a non-positive step or decimation, a duplicate input name, or ``start_k``
            not a due step.
    """

    def __init__(
        self,
        step_ns: int,
        decimation: int,
        inputs: Iterable[InputSpec],
        *,
        start_k: int = 0,
        end_k: int | None = None,
    ) -> None:
        if step_ns <= 0:
            raise ValueError(f"step_ns must be > 0, got {step_ns}")
        if decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {decimation}")
        if start_k < 0 or start_k % decimation:
            raise ValueError(f"start_k {start_k} is not a due step of decimation {decimation}")
        self.step_ns = step_ns
        self.decimation = decimation
        self.next_k = start_k
        """The next step to compute."""
        self.end_k = end_k
        self._inputs: dict[str, _Input] = {}
        for spec in inputs:
            if spec.name in self._inputs:
                raise ValueError(f"input {spec.name!r} given twice")
            if spec.decimation < 1:
                raise ValueError(f"input {spec.name!r}: decimation must be >= 1, got {spec.decimation}")
            self._inputs[spec.name] = _Input(spec.name, spec.decimation)
        self._list = tuple(self._inputs.values())
        self.forced = 0
        """Steps computed by :meth:`force` with an input missing."""
        self.missed: dict[str, int] = {name: 0 for name in self._inputs}
        """Input name -> steps computed without its required message."""
        self.late: dict[str, int] = {name: 0 for name in self._inputs}
        """Input name -> messages that arrived after the step that needed them was forced."""
        self.unusable: dict[str, int] = {name: 0 for name in self._inputs}
        """Input name -> invalid messages offered with :meth:`offer_unusable`."""

    @property
    def finished(self) -> bool:
        """True when the last step (``end_k``) has been computed."""
        return self.end_k is not None and self.next_k > self.end_k

    def required_ns(self, name: str, k: int | None = None) -> int:
        """Stamp of the message of input ``name`` that step k (default: the next) needs, ns."""
        inp = self._inputs[name]
        k = self.next_k if k is None else k
        return (k - k % inp.n) * self.step_ns

    def offer(self, name: str, stamp_ns: int, value: Any) -> None:
        """Buffer a message of input ``name`` stamped ``stamp_ns``.

        A message older than what the next step needs (it arrived after that step was forced)
        is counted in :attr:`late` and dropped; a message clears its input's *lost* mark.

        Raises:
            KeyError: ``name`` is not an input.
        """
        inp = self._inputs[name]
        inp.lost = False
        if stamp_ns < self.required_ns(name) and inp.buf and inp.buf[-1][0] >= stamp_ns:
            self.late[name] += 1
            return
        inp.buf.append((stamp_ns, value))

    def offer_unusable(self, name: str, stamp_ns: int) -> None:
        """Record an invalid message of input ``name`` stamped ``stamp_ns`` (its content is not
        used): its producer has reached that stamp, and the input's value there is its previous
        one (the newest buffered message's; None if none). It clears the *lost* mark as any
        message does. A stamp at or before the newest buffered one changes nothing (a valid
        message of that step, or a later one, is already held).

        Raises:
            KeyError: ``name`` is not an input.
        """
        inp = self._inputs[name]
        inp.lost = False
        self.unusable[name] += 1
        buf = inp.buf
        if buf:
            last_ns, last = buf[-1]
            if stamp_ns > last_ns:
                buf.append((stamp_ns, last))
        else:
            buf.append((stamp_ns, None))

    def ready(self) -> bool:
        """True when the next step may be computed with every required message held."""
        if self.end_k is not None and self.next_k > self.end_k:
            return False
        k = self.next_k
        step = self.step_ns
        for inp in self._list:
            if inp.lost:
                continue
            buf = inp.buf
            if not buf or buf[-1][0] < (k - k % inp.n) * step:
                return False
        return True

    def waiting_for(self) -> tuple[str, ...]:
        """Inputs whose required message for the next step has not arrived (not lost ones)."""
        k = self.next_k
        out = []
        for inp in self._list:
            if inp.lost:
                continue
            buf = inp.buf
            if not buf or buf[-1][0] < (k - k % inp.n) * self.step_ns:
                out.append(inp.name)
        return tuple(out)

    def take(self) -> Step:
        """The next step and each input's value at it (call only when :meth:`ready`)."""
        return self._advance(())

    def force(self) -> Step:
        """The next step with what is held: inputs still missing are counted, marked lost (not
        waited for until they speak again) and given their latest held value (or None)."""
        missing = self.waiting_for()
        for name in missing:
            self._inputs[name].lost = True
            self.missed[name] += 1
        if missing:
            self.forced += 1
        return self._advance(missing)

    def _advance(self, missing: tuple[str, ...]) -> Step:
        k = self.next_k
        step = self.step_ns
        values: dict[str, Any] = {}
        for inp in self._list:
            req = (k - k % inp.n) * step
            buf = inp.buf
            # Keep the latest message stamped at or before the required stamp, and later ones.
            while len(buf) > 1 and buf[1][0] <= req:
                buf.popleft()
            values[inp.name] = buf[0][1] if buf and buf[0][0] <= req else None
        self.next_k = k + self.decimation
        return Step(k, k * step, values, missing)

    def is_lost(self, name: str) -> bool:
        """True when input ``name`` was forced past (:meth:`force`) and has not spoken since."""
        return self._inputs[name].lost

    def held(self) -> Mapping[str, int | None]:
        """Input name -> stamp of the newest buffered message (None if none), for diagnostics."""
        return {inp.name: (inp.buf[-1][0] if inp.buf else None) for inp in self._list}


class Arrival(enum.Enum):
    """Where a message's stamp lies in its producer's sequence (:meth:`StampSequence.classify`)."""

    NEXT = "next"
    """The stamp the producer sends next: the message may be taken."""
    REPEATED = "repeated"
    """The stamp of the message taken last, with the same bytes (a duplicate)."""
    CONFLICT = "conflict"
    """The stamp of the message taken last, with other bytes: two publishers sent that stamp."""
    PAST = "past"
    """Behind the producer's next stamp (and not the last one taken)."""
    AHEAD = "ahead"
    """Ahead of the producer's next stamp: the producer has not sent the messages in between."""


class StampSequence:
    """The stamps one producer sends on one topic in lockstep: ``first_ns``, then one every
    ``period_ns`` (see the module docstring).

    Args:
        period_ns: the producer's period, ns (its decimation times the base step; > 0).
        first_ns: the stamp of its first message, ns (>= 0).

    Raises:
        ValueError: a non-positive period or a negative first stamp.
    """

    __slots__ = ("expected", "last_data", "last_ns", "period")

    def __init__(self, period_ns: int, first_ns: int = 0) -> None:
        if period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns}")
        if first_ns < 0:
            raise ValueError(f"first_ns must be >= 0, got {first_ns}")
        self.period = period_ns
        self.expected = first_ns
        """The stamp the producer sends next, ns."""
        self.last_ns = -1
        """Stamp of the message taken last, ns (-1: none yet)."""
        self.last_data: Any = None
        """Its content (bytes, or what the reader reads of it: to tell a duplicate from a conflict)."""

    @property
    def started(self) -> bool:
        """True once a message has been taken."""
        return self.last_ns >= 0

    def classify(self, stamp_ns: int, data: Any) -> Arrival:
        """Where ``stamp_ns`` (with the message's content ``data``, compared by ``==`` with the
        last one taken) lies; changes nothing."""
        expected = self.expected
        if stamp_ns == expected:
            return Arrival.NEXT
        if stamp_ns > expected:
            return Arrival.AHEAD
        if stamp_ns == self.last_ns:
            return Arrival.REPEATED if data == self.last_data else Arrival.CONFLICT
        return Arrival.PAST

    def on_grid(self, stamp_ns: int) -> bool:
        """True when ``stamp_ns`` is one of the producer's stamps (a whole number of periods after
        the next one)."""
        return (stamp_ns - self.expected) % self.period == 0

    def restart_at(self, stamp_ns: int) -> None:
        """Expect ``stamp_ns`` next (after a lockstep timeout: the stamp the node needs now)."""
        self.expected = stamp_ns

    def take(self, stamp_ns: int, data: Any) -> None:
        """Take the message stamped ``stamp_ns``: the producer's next stamp is one period later.
        Taking a stamp ahead of :attr:`expected` (on the grid) resynchronises the sequence (after a
        lockstep timeout, when the messages in between will never come)."""
        self.last_ns = stamp_ns
        self.last_data = data
        self.expected = stamp_ns + self.period
