"""``activevital bench bus``: round-trip time of the typed bus beside raw zenoh-python, in one run.

Three processes on loopback: a Zenoh router (a Python session in router mode), an echo process and
this one, the pinger. The echo process answers five pairs of keys through the same router:

- ``raw_zenoh``: plain zenoh-python, written as zenoh-python's own ``z_ping``/``z_pong`` are: the
  pinger puts the encoded bytes of a RadarFrame with a publisher of default options; the echo's
  callback puts the received payload (a ``ZBytes``, never copied into Python) on another key; the
  pinger's callback takes the reply's bytes. No codec anywhere: the floor for the same bytes through
  the same router.
- ``raw_bus_options``: the same with the bus's publisher options (congestion control BLOCK, reliable),
  so the difference to ``raw_zenoh`` is what those options cost.
- ``raw_bytes_in_python``: plain zenoh-python whose echo copies the payload into a Python ``bytes`` and
  puts that: the least any Python-level typed layer must do per hop (take the bytes out of Zenoh, hand
  new ones back), with no parsing at all.
- ``raw_with_codec``: plain zenoh-python with the codec called by hand (the pinger encodes and decodes,
  the echo decodes and encodes again): the difference to ``raw_bytes_in_python`` is the codec.
- ``typed_bus``: the bus. :class:`~activevital.common.bus.Publisher` encodes the RadarFrame, the echo's
  :func:`~activevital.common.bus.subscribe` decodes and validates it and its handler publishes the
  decoded message again with a typed publisher; the pinger's typed subscriber decodes the reply. Two
  encodes and two decodes per round trip, the price of typed, validated messages; the difference to
  ``raw_with_codec`` is what the bus adds around the codec.

Each payload size (RadarFrames of 1 KB, 24 KB and 256 KB by default) is measured in rounds: in every
round each kind runs one short block (a few unscored warm-up pings, then the scored ones), in an order
that rotates from round to round, so that the machine's load, which changes over seconds on a shared
computer, falls on every kind alike. The JSON shows that it did: the raw p50 of single rounds may
wander while the typed/raw ratio of the same rounds stays put. The codec's own cost (two encodes and
two decodes, warm, in a tight loop) is measured in the same run, and so is the same codec work after a
100 us pause and after walking 8 MB (more than a core's L2 cache), which is how it runs in a ping-pong:
each message lands on a core that went idle and whose caches the other processes used meanwhile.
The ``raw_with_codec`` kind also times each of its codec calls where it runs (the pinger's encode and
decode, the echo's decode and encode, which the echo reports when it stops): ``codec_in_place_us``,
beside the codec's share of the round trips (``extra_p50_breakdown_us``) to tell the calls' own cost
from what they cost the code around them.

All sessions use :func:`activevital.common.bus.zenoh_config`, the configuration of every service.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

from activevital.common import bus, codec
from activevital.common.errors import BusError, ConfigError
from activevital.common.keys import key
from activevital.common.messages import Header, RadarFrame

ROBOT_ID = "bench"
READY = "ready"
TARGET_RATIO = 1.2
KINDS = ("raw_zenoh", "raw_bus_options", "raw_bytes_in_python", "raw_with_codec", "typed_bus")
RAW_KINDS = KINDS[:4]
# Payload sizes: (rx, chirps, samples) of an int16 RadarFrame; 24KB is the frame of issue 17.
SIZES: dict[str, tuple[int, int, int]] = {"1KB": (1, 8, 64), "24KB": (3, 32, 128), "256KB": (4, 64, 512)}


def _keys(kind: str) -> tuple[str, str]:
    return key(ROBOT_ID, f"bus/{kind}/ping"), key(ROBOT_ID, f"bus/{kind}/pong")


def _frame(shape: tuple[int, int, int]) -> RadarFrame:
    adc = np.random.default_rng(0).integers(-2048, 2048, shape).astype(np.int16)
    return RadarFrame(
        header=Header(stamp_ns=1, frame_id="radar", seq=1), config_id="abc", frame_index=1, adc=adc
    )


def _settings(endpoint: str, router: bool = False) -> bus.BusSettings:
    if router:
        return bus.BusSettings(robot_id=ROBOT_ID, mode="router", connect=[], listen=[endpoint])
    return bus.BusSettings(robot_id=ROBOT_ID, connect=[endpoint])


def _serve_router(endpoint: str) -> None:
    s = bus.open_session(_settings(endpoint, router=True))
    try:
        print(READY, flush=True)
        sys.stdin.read()  # until the pinger closes our stdin
    finally:
        s.close()


def _serve_echo(endpoint: str) -> None:
    import zenoh

    s = bus.open_session(_settings(endpoint))
    # (payload bytes, decode ns, encode ns) of every raw_with_codec echo: the codec timed where it runs
    timed: list[tuple[int, int, int]] = []
    try:
        declared = []
        for kind in RAW_KINDS:
            ping, pong = _keys(kind)
            pub = s.declare_publisher(pong, **_raw_options(kind, zenoh))
            if kind == "raw_with_codec":

                def echo(sample, pub=pub) -> None:
                    data = sample.payload.to_bytes()
                    t0 = time.perf_counter_ns()
                    message = codec.decode(data, RadarFrame)
                    t1 = time.perf_counter_ns()
                    out = codec.encode(message)
                    timed.append((len(data), t1 - t0, time.perf_counter_ns() - t1))
                    pub.put(out)

            elif kind == "raw_bytes_in_python":

                def echo(sample, pub=pub) -> None:
                    pub.put(sample.payload.to_bytes())

            else:

                def echo(sample, pub=pub) -> None:
                    pub.put(sample.payload)

            declared.append(s.declare_subscriber(ping, echo))
        typed_ping, typed_pong = _keys("typed_bus")
        typed_pub = bus.Publisher(s, typed_pong, RadarFrame)
        declared.append(bus.subscribe(s, typed_ping, RadarFrame, lambda _k, message: typed_pub.put(message)))
        print(READY, flush=True)
        sys.stdin.read()
        for d in declared:
            d.undeclare()
        print(json.dumps(timed), flush=True)  # the pinger reads it when it stops us
    finally:
        s.close()


def _raw_options(kind: str, zenoh: Any) -> dict[str, Any]:
    if kind == "raw_bus_options":
        return {
            "congestion_control": zenoh.CongestionControl.BLOCK,
            "reliability": zenoh.Reliability.RELIABLE,
        }
    return {}


def _spawn(role: str, endpoint: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "activevital.benchmarks.bus_bench", "--role", role, "--endpoint", endpoint],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    if line != READY:
        proc.kill()
        proc.wait()
        raise BusError(f"the bus benchmark's {role} process did not start (it printed {line!r})")
    return proc


def _stop(proc: subprocess.Popen) -> str:
    """Close the helper's stdin (its signal to stop), wait for it and return what else it printed."""
    try:
        out, _ = proc.communicate(timeout=10)  # closes stdin first
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


def _echo_timings(printed: str) -> list[tuple[int, int, int]]:
    """The echo's (payload bytes, decode ns, encode ns) per raw_with_codec message, from its last line."""
    lines = printed.strip().splitlines()
    try:
        return [(int(n), int(d), int(e)) for n, d, e in json.loads(lines[-1])]
    except (IndexError, ValueError, TypeError):
        raise BusError(
            f"the bus benchmark's echo process ended without its timings: {printed[-200:]!r}"
        ) from None


def _in_place_us(
    encodes: list[tuple[int, int]],
    decodes: list[tuple[int, int]],
    echo: list[tuple[int, int, int]],
    payload_bytes: int,
) -> dict[str, float] | None:
    """Median microseconds of each codec call of a raw_with_codec round trip of ``payload_bytes``, timed
    inside the ping-pong where it runs: the pinger's encode and decode (``(bytes, ns)`` each), the echo's
    decode and encode (``(bytes, decode ns, encode ns)``)."""
    mine_e = [ns for n, ns in encodes if n == payload_bytes]
    mine_d = [ns for n, ns in decodes if n == payload_bytes]
    theirs = [(d, e) for n, d, e in echo if n == payload_bytes]
    if not mine_e or not mine_d or not theirs:
        return None
    figures = {
        "ping_encode": statistics.median(mine_e) / 1e3,
        "echo_decode": statistics.median(d for d, _ in theirs) / 1e3,
        "echo_encode": statistics.median(e for _, e in theirs) / 1e3,
        "ping_decode": statistics.median(mine_d) / 1e3,
    }
    figures["round_trip"] = sum(figures.values())
    return {k: round(v, 1) for k, v in figures.items()}


def _codec_us(frame: RadarFrame, calls: int, pause_s: float, evict: bool = False) -> float:
    """Median microseconds of two encodes plus two decodes (one round trip's codec work).

    ``pause_s`` sleeps before each call; ``evict`` first walks 8 MB, more than a core's L2
    cache (outside the timed part), so that the codec runs with cold caches, as it does in a ping-pong
    where the router, the other process and the machine's other work ran on the core in between.
    """
    junk = np.zeros(8 << 20, np.uint8) if evict else None
    samples = []
    for _ in range(calls):
        if pause_s:
            time.sleep(pause_s)
        if junk is not None:
            junk[::64] += 1  # one byte per 64-byte cache line
        t0 = time.perf_counter_ns()
        codec.decode(codec.encode(codec.decode(codec.encode(frame), RadarFrame)), RadarFrame)
        samples.append((time.perf_counter_ns() - t0) / 1e3)
    return statistics.median(samples)


def _summary(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples)
    return {k: round(float(np.percentile(a, q)), 1) for k, q in (("p10", 10), ("p50", 50), ("p90", 90))}


def _spread(values: list[float]) -> dict[str, float]:
    a = np.asarray(values)
    return {k: round(float(np.percentile(a, q)), 2) for k, q in (("p10", 10), ("p50", 50), ("p90", 90))}


def run(
    pings: int = 40,
    rounds: int = 12,
    warmup: int = 5,
    sizes: dict[str, tuple[int, int, int]] | None = None,
) -> dict[str, Any]:
    """Round trips of RadarFrames, raw zenoh-python and the typed bus side by side, per payload size.

    Parameters
    ----------
    pings
        Scored round trips per block (one block per kind, size and round).
    rounds
        Rounds; each runs one block of every kind for every size, the order of the kinds rotating.
    warmup
        Unscored round trips at the start of each block.
    sizes
        Name -> (rx, chirps, samples) of the int16 frame; default :data:`SIZES`.

    Returns
    -------
    dict
        Per size: ``rtt_us`` (p10/p50/p90 per kind) [us], ``ratio_p50`` and ``ratio_p90`` (typed over
        raw) [-], the breakdown of the extra p50 [us], the per-round spread of raw p50 [us] and of the
        ratio [-]; the codec's own cost [us] and the target.
    """
    from tqdm import tqdm

    from activevital.processes import free_port

    sizes = dict(SIZES if sizes is None else sizes)
    frames = {name: _frame(shape) for name, shape in sizes.items()}
    payloads = {name: codec.encode(frame) for name, frame in frames.items()}
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = _spawn("router", endpoint)
    echo = None
    rtts: dict[str, dict[str, list[float]]] = {name: {kind: [] for kind in KINDS} for name in sizes}
    per_round: dict[str, dict[str, list[float]]] = {name: {kind: [] for kind in KINDS} for name in sizes}
    received: dict[str, list[int]] = {kind: [] for kind in KINDS}
    echoed: dict[int, RadarFrame] = {}
    # the codec timed inside the raw_with_codec ping-pong: (payload bytes, ns) per call of the pinger
    encodes: list[tuple[int, int]] = []
    decodes: list[tuple[int, int]] = []
    echo_out = ""
    try:
        echo = _spawn("echo", endpoint)
        s = bus.open_session(_settings(endpoint))
        try:
            import zenoh

            arrived = threading.Event()
            declared = []
            pubs: dict[str, Any] = {}
            for kind in RAW_KINDS:
                ping, pong = _keys(kind)
                pubs[kind] = s.declare_publisher(ping, **_raw_options(kind, zenoh))
                got = received[kind]
                if kind == "raw_with_codec":

                    def on_reply(sample, got=got) -> None:
                        data = sample.payload.to_bytes()
                        t0 = time.perf_counter_ns()
                        message = codec.decode(data, RadarFrame)
                        decodes.append((len(data), time.perf_counter_ns() - t0))
                        got.append(message.adc.nbytes)
                        arrived.set()

                else:

                    def on_reply(sample, got=got) -> None:
                        got.append(len(sample.payload.to_bytes()))
                        arrived.set()

                declared.append(s.declare_subscriber(pong, on_reply))
            typed_ping, typed_pong = _keys("typed_bus")
            typed_pub = bus.Publisher(s, typed_ping, RadarFrame)

            def on_typed(_k: str, message: RadarFrame) -> None:
                received["typed_bus"].append(message.adc.nbytes)
                echoed.setdefault(message.adc.nbytes, message)
                arrived.set()

            declared.append(bus.subscribe(s, typed_pong, RadarFrame, on_typed))

            def sender(kind: str, name: str) -> Any:
                frame, payload = frames[name], payloads[name]
                if kind == "typed_bus":
                    return lambda: typed_pub.put(frame)
                pub = pubs[kind]
                if kind == "raw_with_codec":

                    def encode_and_put() -> None:
                        t0 = time.perf_counter_ns()
                        data = codec.encode(frame)
                        encodes.append((len(data), time.perf_counter_ns() - t0))
                        pub.put(data)

                    return encode_and_put
                return lambda: pub.put(payload)

            # Routes through the router take a moment: ping each pair until it answers.
            first = next(iter(sizes))
            for kind in KINDS:
                send = sender(kind, first)
                deadline = time.monotonic() + 10.0
                while True:
                    arrived.clear()
                    send()
                    if arrived.wait(0.2):
                        break
                    if time.monotonic() > deadline:
                        raise BusError(f"the {kind} echo did not answer within 10 s")
            for got in received.values():
                got.clear()
            echoed.clear()
            encodes.clear()
            decodes.clear()
            total = rounds * len(sizes) * len(KINDS) * (pings + warmup)
            with tqdm(total=total, desc="bus ping-pong", unit="rt", file=sys.stderr) as bar:
                for r in range(rounds):
                    order = KINDS[r % len(KINDS) :] + KINDS[: r % len(KINDS)]
                    for name in sizes:
                        for kind in order:
                            send = sender(kind, name)
                            block = []
                            for i in range(pings + warmup):
                                arrived.clear()
                                t0 = time.perf_counter_ns()
                                send()
                                if not arrived.wait(5.0):
                                    raise BusError(f"a {kind} round trip of {name} got no answer within 5 s")
                                if i >= warmup:
                                    block.append((time.perf_counter_ns() - t0) / 1e3)
                            rtts[name][kind] += block
                            per_round[name][kind].append(float(np.median(block)))
                            bar.update(pings + warmup)
            for d in declared:
                d.undeclare()
        finally:
            s.close()
    finally:
        if echo is not None:
            echo_out = _stop(echo)
        _stop(router)
    echo_timed = _echo_timings(echo_out)
    expected = {frame.adc.nbytes for frame in frames.values()}
    for frame in frames.values():
        back = echoed.get(frame.adc.nbytes)
        if back is None or not np.array_equal(back.adc, frame.adc) or back.header != frame.header:
            raise BusError("the typed echo returned a different message")
    for kind in KINDS:
        want = expected if kind in ("raw_with_codec", "typed_bus") else set(map(len, payloads.values()))
        if set(received[kind]) != want:
            raise BusError(f"the {kind} echo returned other bytes than were sent")
    per_size = {}
    met = True
    for name, shape in sizes.items():
        figures = {kind: _summary(samples) for kind, samples in rtts[name].items()}
        raw, typed = figures["raw_zenoh"], figures["typed_bus"]
        ratio = typed["p50"] / raw["p50"]
        met = met and ratio <= TARGET_RATIO
        rounds_raw = per_round[name]["raw_zenoh"]
        rounds_ratio = [t / r for t, r in zip(per_round[name]["typed_bus"], rounds_raw, strict=True)]
        per_size[name] = {
            "frame_shape": list(shape),
            "payload_bytes": len(payloads[name]),
            "rtt_us": figures,
            "ratio_p50": round(ratio, 2),
            "ratio_p90": round(typed["p90"] / raw["p90"], 2),
            "ratio_p50_vs_raw_bus_options": round(typed["p50"] / figures["raw_bus_options"]["p50"], 2),
            "extra_p50_us": round(typed["p50"] - raw["p50"], 1),
            # Where the typed bus's extra time goes, from the p50s of the same run [us].
            "extra_p50_breakdown_us": {
                "publisher_options": round(figures["raw_bus_options"]["p50"] - raw["p50"], 1),
                "bytes_in_python": round(figures["raw_bytes_in_python"]["p50"] - raw["p50"], 1),
                "codec": round(figures["raw_with_codec"]["p50"] - figures["raw_bytes_in_python"]["p50"], 1),
                "bus_around_codec": round(typed["p50"] - figures["raw_with_codec"]["p50"], 1),
            },
            # Interleaving check: per-round raw p50 [us] may wander with the load, the ratio should not.
            "per_round": {
                "raw_p50_us": {"min": round(min(rounds_raw), 1), "max": round(max(rounds_raw), 1)},
                "ratio_p50": _spread(rounds_ratio),
            },
            # The codec's calls timed where they run, against the difference of the round trips above.
            "codec_in_place_us": _in_place_us(encodes, decodes, echo_timed, len(payloads[name])),
            "target_met": ratio <= TARGET_RATIO,
        }
    middle = frames.get("24KB", next(iter(frames.values())))
    return {
        "benchmark": "bus",
        "message": "RadarFrame",
        "rounds": rounds,
        "round_trips_per_kind_and_size": rounds * pings,
        "sizes": per_size,
        "codec_us_per_round_trip": {
            "frame_shape": list(middle.adc.shape),
            "warm": round(_codec_us(middle, 2000, 0.0), 1),
            "after_100us_pause": round(_codec_us(middle, 500, 1e-4), 1),
            "after_cache_eviction": round(_codec_us(middle, 300, 0.0, evict=True), 1),
        },
        "target": {"ratio_p50_max": TARGET_RATIO, "met": met},
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``activevital bench bus``."""
    parser.add_argument("--pings", type=int, default=40, help="scored round trips per block")
    parser.add_argument(
        "--rounds", type=int, default=12, help="rounds, each one block of every kind and size (order rotates)"
    )
    parser.add_argument(
        "--sizes",
        default=",".join(SIZES),
        help=f"comma-separated payload sizes out of {', '.join(SIZES)} (default: all)",
    )


def run_benchmark(args: argparse.Namespace) -> dict[str, Any]:
    """``activevital bench bus``: :func:`run` with the parsed options."""
    if args.pings < 1 or args.rounds < 1:
        raise ConfigError("bench bus: --pings and --rounds must be at least 1")
    names = [n.strip() for n in args.sizes.split(",") if n.strip()]
    unknown = [n for n in names if n not in SIZES]
    if unknown or not names:
        raise ConfigError(f"bench bus: --sizes {args.sizes!r}: choose from {', '.join(SIZES)}")
    return run(pings=args.pings, rounds=args.rounds, sizes={n: SIZES[n] for n in names})


def main(argv: list[str] | None = None) -> int:
    """``python -m activevital.benchmarks.bus_bench``: one of the benchmark's helper processes."""
    parser = argparse.ArgumentParser(description="a helper process of `activevital bench bus`")
    parser.add_argument("--role", choices=["router", "echo"], required=True)
    parser.add_argument("--endpoint", required=True, help="the router's endpoint")
    args = parser.parse_args(argv)
    if args.role == "router":
        _serve_router(args.endpoint)
    else:
        _serve_echo(args.endpoint)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
