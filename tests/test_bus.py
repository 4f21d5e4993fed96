"""Two real Zenoh sessions on loopback through a real router: typed pub/sub, queries, liveliness, bad input."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from activevital.common import codec
from activevital.common import messages as m
from activevital.common.bus import BusSettings, Publisher, RejectLog, get, session, subscribe, zenoh_config
from activevital.common.errors import BusError, ConfigError
from activevital.common.keys import key, liveliness_key

from .conftest import header, sample_messages, wait_for


def _bus(endpoint: str) -> BusSettings:
    return BusSettings(robot_id="t1", connect=[endpoint])


def test_defaults_are_safe() -> None:
    s = BusSettings()
    assert (
        s.mode == "client"
        and s.connect == ["tcp/127.0.0.1:7447"]
        and s.listen == []
        and not s.multicast_scouting
    )
    config = zenoh_config(s)
    assert config.get_json("scouting/multicast/enabled") == "false"
    assert config.get_json("listen/endpoints") == "[]"
    with pytest.raises(ValueError):
        BusSettings(robot_id="bad/id")
    with pytest.raises(ConfigError, match="not found"):
        zenoh_config(BusSettings(zenoh_config="/nonexistent.json5"))


def test_typed_publish_subscribe_between_two_sessions(router_endpoint: str) -> None:
    bus = _bus(router_endpoint)
    received: list[tuple[str, m.RadarFrame]] = []
    rejects = RejectLog()
    frame = next(x for x in sample_messages() if isinstance(x, m.RadarFrame))
    with session(bus) as a, session(bus) as b:
        sub = subscribe(
            b, bus.key("radar/frames"), m.RadarFrame, lambda k, msg: received.append((k, msg)), rejects
        )
        pub = Publisher(a, bus.key("radar/frames"), m.RadarFrame)

        def deliver() -> bool:
            pub.put(frame)
            return bool(received)

        wait_for(deliver, 10.0, "the first frame across the router", interval_s=0.1)
        with pytest.raises(TypeError):
            pub.put(m.EStop(header=header(), engaged=True))  # type: ignore[arg-type]
        a.put(bus.key("radar/frames"), b"\x00garbage")
        a.put(bus.key("radar/frames"), codec.encode(m.EStop(header=header(), engaged=True)))
        wait_for(lambda: rejects.total == 2, 5.0, "two rejected samples")
        count = len(received)
        pub.put(frame)
        wait_for(lambda: len(received) > count, 5.0, "a valid frame after the bad ones")
        sub.undeclare()
    assert received[0][0] == key("t1", "radar/frames")
    assert np.array_equal(received[-1][1].adc, frame.adc)
    assert rejects.counts == {key("t1", "radar/frames"): 2}


def test_queryable_and_get(router_endpoint: str) -> None:
    bus = _bus(router_endpoint)
    estimate = next(x for x in sample_messages() if isinstance(x, m.VitalsEstimate))
    with session(bus) as a, session(bus) as b:
        q = a.declare_queryable(
            bus.key("vitals/latest"),
            lambda query: query.reply(bus.key("vitals/latest"), codec.encode(estimate)),
        )
        e = a.declare_queryable(bus.key("vitals/broken"), lambda query: query.reply_err("no window yet"))
        got: list[m.VitalsEstimate] = []
        wait_for(
            lambda: bool(got.extend(get(b, bus.key("vitals/latest"), m.VitalsEstimate, 1.0)) or got),
            10.0,
            "a query answer",
        )
        assert got[0].hr_bpm == estimate.hr_bpm
        with pytest.raises(BusError, match="no window yet"):
            wait_for(
                lambda: bool(get(b, bus.key("vitals/broken"), m.VitalsEstimate, 1.0)), 5.0, "an error reply"
            )
        q.undeclare()
        e.undeclare()


def test_liveliness_appears_and_disappears(router_endpoint: str) -> None:
    bus = _bus(router_endpoint)
    token_key = liveliness_key("t1", "vitals")

    def alive(s) -> set[str]:
        return {
            str(r.ok.key_expr)
            for r in s.liveliness().get(liveliness_key("t1", "*"), timeout=1.0)
            if r.ok is not None
        }

    with session(bus) as watcher:
        with session(bus) as service:
            token = service.liveliness().declare_token(token_key)
            wait_for(lambda: token_key in alive(watcher), 10.0, "the token")
            token.undeclare()
        wait_for(lambda: token_key not in alive(watcher), 10.0, "the token to go")


def test_subscriber_survives_a_handler_that_raises(router_endpoint: str) -> None:
    bus = _bus(router_endpoint)
    calls: list[int] = []
    done = threading.Event()
    rejects = RejectLog()

    def handler(k: str, msg: m.EStop) -> None:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("bug in a handler")
        done.set()

    with session(bus) as a, session(bus) as b:
        sub = subscribe(b, bus.key("arm/estop"), m.EStop, handler, rejects)
        pub = Publisher(a, bus.key("arm/estop"), m.EStop)
        wait_for(
            lambda: (pub.put(m.EStop(header=header(), engaged=True)), done.is_set())[1], 10.0, "a second call"
        )
        sub.undeclare()
    assert rejects.total >= 1
