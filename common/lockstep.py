"""Lock-step simulation: sensor time advances one step at a time, each only when every service has
handled the step before, so that a scenario and seed give the same results on an idle or a loaded
machine (what robotics simulators call lock-step; a real-time run lets each process fall behind the
simulated world by its own amount).

The protocol, on two keys of the robot:

- ``sim/step`` (:class:`SimStep`): the clock owner (the simulated radar) announces step ``k``, sensor
  time (``start_ns``, ``end_ns``], and the participating services in the order data flows through a
  step (``arm, radar_ingest, camera, vision, controller, vitals``). It announces ``k`` only when every
  participant acknowledged ``k - 1``, and repeats it until they have (a late subscriber catches up).
- ``sim/ack`` (:class:`SimAck`): ``service`` has handled every step up to ``index`` and published what
  they produced (acknowledgements are cumulative).

A participant releases step ``k`` to its service only when, besides the announcement, each *upstream*
participant (the producer of a stream it subscribes to, :data:`PRODUCERS`) has acknowledged ``k``, or
``k - 1`` for a producer later in the order (feedback: the arm steps on the controller's commands of
the step before), and every message that acknowledgement counts has arrived: an acknowledgement
carries the producer's cumulative count per stream, and the participant counts what it received (a
Python subscriber's callbacks do not keep the publisher's order across keys, so arrival order proves
nothing). The released batch is then complete; its messages come sorted by stamp (then stream), never
in arrival order, and the step is acknowledged at the service's next :meth:`LockstepGate.poll`, that
is once the service has handled the batch and published its outputs. Services keep computing from
message stamps; nothing here reads a wall clock except to bound waits. A participant must subscribe
before its upstream publishes (the demo starts the clock owner last); a sample that fails to decode is
not counted, so it stalls the step (a simulation publishes none); so would a sample dropped under
congestion, which is why the simulated camera's images, dropped when congested in real time, are
published by blocking publishers in lock-step. A stall the demo sees names the participant whose
acknowledgements stopped.

``ServiceContext.poll`` goes through the gate once a ``sim/step`` names the service, so services need
no code for it; the simulated drivers ask for each step with :meth:`LockstepGate.next_step` and
produce their samples of that step's sensor time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from . import codec
from .errors import DecodeError
from .keys import Stream
from .messages import Header, Message, SimAck, SimStep

if TYPE_CHECKING:
    from .service import ServiceContext

PRODUCERS: dict[str, str] = {
    Stream.ARM_STATE.value: "arm",
    Stream.ARM_COMMAND.value: "controller",
    Stream.CONTROLLER_STATUS.value: "controller",
    Stream.RADAR_CONFIG.value: "radar_ingest",
    Stream.RADAR_FRAMES.value: "radar_ingest",
    "radar/slowtime": "radar_ingest",
    Stream.SIM_TRUTH.value: "radar_ingest",
    Stream.CAMERA_INFO.value: "camera",
    Stream.CAMERA_COLOR.value: "camera",
    Stream.CAMERA_DEPTH.value: "camera",
    Stream.VISION_KEYPOINTS.value: "vision",
    Stream.VISION_CHEST.value: "vision",
}
"""Which service publishes each stream a participant may subscribe to (its upstream in a step)."""

PARTICIPANTS: tuple[str, ...] = ("arm", "radar_ingest", "camera", "vision", "controller", "vitals")
"""The demo's participants, in the order data flows through one step."""

REPEAT_S = 0.5
"""[s] wall time between repeats of an announcement not yet acknowledged by every participant."""


@dataclass
class Step:
    """A released range of steps: the messages stamped up to ``end_ns``, sorted by stamp."""

    index: int
    start_ns: int
    end_ns: int
    messages: list[tuple[str, str, Message]]


def upstream_offsets(service: str, streams: Iterable[str], participants: list[str]) -> dict[str, int]:
    """For each upstream participant of ``service`` (the producers of ``streams``): the step offset its
    acknowledgement must reach, 0 if it comes earlier in ``participants``, -1 if later (feedback)."""
    if service not in participants:
        return {}
    mine = participants.index(service)
    out: dict[str, int] = {}
    for stream in streams:
        producer = PRODUCERS.get(stream)
        if producer is None or producer == service or producer not in participants:
            continue
        out[producer] = 0 if participants.index(producer) < mine else -1
    return out


class LockstepGate:
    """The lock-step side of one service: holds its inbox until a step is released (see module doc).

    Inactive (and invisible) until a ``sim/step`` names this service as a participant.
    """

    def __init__(self, ctx: ServiceContext) -> None:
        self.ctx = ctx
        self.active = False
        self.participants: list[str] = []
        self._steps: dict[int, SimStep] = {}
        self._acks: dict[str, SimAck] = {}
        self._received: dict[str, int] = {}
        self._released = -1
        self._acked = -1
        self._held: list[tuple[int, tuple[str, str, Message]]] = []
        self._arrivals = 0
        self._cond = threading.Condition()
        self._ack_pub: Any = None

    def declare(self) -> None:
        """Subscribe to ``sim/step`` and ``sim/ack`` (callbacks only note what arrived)."""
        self._ack_pub = self.ctx.publisher(Stream.SIM_ACK, SimAck)

        def on_step(sample) -> None:
            step = self._decode(sample, SimStep)
            if step is None or self.ctx.name not in step.participants:
                return
            with self._cond:
                self.active = True
                self.participants = list(step.participants)
                self._steps.setdefault(step.index, step)
                repeat = step.index <= self._acked
                self._cond.notify_all()
            if repeat:  # an announcement repeated: someone missed our acknowledgement
                self._publish_ack(self._acked)

        def on_ack(sample) -> None:
            ack = self._decode(sample, SimAck)
            if ack is None:
                return
            with self._cond:
                known = self._acks.get(ack.service)
                if known is None or ack.index > known.index:
                    self._acks[ack.service] = ack
                    self._cond.notify_all()

        for stream, callback in ((Stream.SIM_STEP, on_step), (Stream.SIM_ACK, on_ack)):
            self.ctx.track(self.ctx.session.declare_subscriber(self.ctx.bus.key(stream), callback))

    def _decode(self, sample, cls):
        try:
            return codec.decode(sample.payload.to_bytes(), cls)
        except DecodeError as exc:
            self.ctx.rejects.reject(str(sample.key_expr), exc)
            return None

    # -- what services call ------------------------------------------------------------------------
    def poll(self, timeout_s: float) -> list[tuple[str, str, Message]]:
        """``ServiceContext.poll`` in lock-step: acknowledge what was handled, then the messages of the
        next released steps (waiting up to ``timeout_s``), or ``[]``."""
        step = self.next_step(timeout_s)
        return step.messages if step is not None else []

    def next_step(self, timeout_s: float) -> Step | None:
        """Acknowledge the steps released before, then wait up to ``timeout_s`` for the next one(s):
        every step whose announcement and upstream acknowledgements have arrived is released at once."""
        self.ack_handled()
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                last = self._releasable()
                if last > self._released:
                    first = self._released + 1
                    self._released = last
                    return Step(
                        index=last,
                        start_ns=self._steps[first].start_ns,
                        end_ns=self._steps[last].end_ns,
                        messages=self._take(self._steps[last].end_ns),
                    )
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.ctx.stop.is_set():
                    return None
                self._cond.wait(min(remaining, 0.1))

    def hold(self, items: list[tuple[str, str, Message]]) -> None:
        """Keep ``items`` (taken from the inbox) for the steps they belong to."""
        with self._cond:
            for item in items:
                self._held.append((self._arrivals, item))
                self._arrivals += 1

    def ack_handled(self) -> None:
        """Acknowledge every step released so far (the service handled it and published its outputs)."""
        with self._cond:
            if self._released <= self._acked:
                return
            self._acked = self._released
            index = self._acked
        self._publish_ack(index)

    def received(self, tag: str, sample_key: str) -> None:
        """Count one sample of stream ``tag`` delivered to the inbox (our robot's keys only)."""
        if sample_key != self.ctx.bus.key(tag):
            return
        with self._cond:
            self._received[tag] = self._received.get(tag, 0) + 1
            if self.active:
                self._cond.notify_all()

    def acked(self, service: str) -> int:
        """The last step ``service`` acknowledged (-1: none)."""
        with self._cond:
            return self._index(service)

    def _index(self, service: str) -> int:
        ack = self._acks.get(service)
        return ack.index if ack is not None else -1

    def wait_acked(self, index: int, services: Iterable[str], timeout_s: float) -> bool:
        """Wait until every one of ``services`` acknowledged ``index``; False at the timeout or stop."""
        names = list(services)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not all(self._index(n) >= index for n in names):
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.ctx.stop.is_set():
                    return False
                self._cond.wait(min(remaining, 0.1))
        return True

    # -- internals ---------------------------------------------------------------------------------
    def _releasable(self) -> int:
        """The last step that may be released now (``self._released`` when none)."""
        upstream = upstream_offsets(self.ctx.name, self.ctx.subscribed, self.participants)
        k = self._released
        while k + 1 in self._steps and all(self._upstream_done(p, k + 1 + o) for p, o in upstream.items()):
            k += 1
        return k

    def _upstream_done(self, producer: str, index: int) -> bool:
        """``producer`` acknowledged ``index`` and everything it had published then has arrived here."""
        ack = self._acks.get(producer)
        if index < 0:
            return True
        if ack is None or ack.index < index:
            return False
        return all(
            self._received.get(tag, 0) >= n
            for tag, n in ack.published.items()
            if tag in self.ctx.subscribed and PRODUCERS.get(tag) == producer
        )

    def _take(self, end_ns: int) -> list[tuple[str, str, Message]]:
        """The held and waiting messages stamped up to ``end_ns``, in stamp order (stream and arrival
        break ties: one producer's samples keep their order, so the order is the same every run)."""
        # Checked after the acknowledgements: every upstream sample before them is in the inbox now.
        for item in self.ctx.drain_inbox():
            self._held.append((self._arrivals, item))
            self._arrivals += 1
        due = [h for h in self._held if h[1][2].header.stamp_ns <= end_ns]
        self._held = [h for h in self._held if h[1][2].header.stamp_ns > end_ns]
        due.sort(key=lambda h: (h[1][2].header.stamp_ns, h[1][0], h[1][1], h[0]))
        return [item for _, item in due]

    def _publish_ack(self, index: int) -> None:
        if self._ack_pub is None or index < 0:
            return
        from .bus import Publisher

        published: dict[str, int] = {}
        for declared in list(self.ctx._declared):
            if isinstance(declared, Publisher) and declared is not self._ack_pub:
                tag = declared.key.split("/", 2)[2]
                if not tag.startswith("sim/step"):
                    published[tag] = published.get(tag, 0) + declared.published
        self._ack_pub.put(
            SimAck(header=Header(stamp_ns=0), service=self.ctx.name, index=index, published=published)
        )


def make_step(index: int, step_ns: int, participants: list[str]) -> SimStep:
    """Step ``index`` of a run in steps of ``step_ns``: (index * step, (index + 1) * step], step 0 from
    -1 so that sensor time 0 belongs to it."""
    start = index * step_ns if index > 0 else -1
    end = (index + 1) * step_ns
    return SimStep(
        header=Header(stamp_ns=end, frame_id="sim"),
        index=index,
        start_ns=start,
        end_ns=end,
        participants=participants,
    )
