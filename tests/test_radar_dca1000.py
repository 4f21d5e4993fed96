"""DCA1000 packet stream: frame reassembly, loss/duplicate/reorder detection, and a real-rate loopback sender."""

from __future__ import annotations

import socket
import struct
import threading

import numpy as np
import pytest

from activevital.common.errors import DriverError
from activevital.common.messages import RadarFrameFlags
from activevital.services.radar_ingest.drivers.dca1000 import (
    MAX_PAYLOAD_BYTES,
    Dca1000Receiver,
    FrameAssembler,
    dca1000_packets,
    parse_packet,
)
from activevital.services.radar_ingest.drivers.ti_cfg import parse_ti_cfg
from activevital.services.radar_ingest.drivers.ti_layout import frame_bytes, pack_frame, unpack_frame

# xWR16xx, 4 RX, complex, 64 samples, 8 chirps per frame, 20 Hz: 4 * 8 * 64 * 2 * 2 B = 8192 B per frame,
# 5.63 packets of 1456 B, so frames start and end mid-packet.
CFG_TEXT = """\
dfeDataOutputMode 1
channelCfg 15 1 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
profileCfg 0 60 7 6 30 0 0 30 1 64 4000 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
frameCfg 0 0 8 0 50 1 0
lvdsStreamCfg -1 0 1 0
"""
CFG = parse_ti_cfg(CFG_TEXT, "loopback.cfg")
DEVICE = "xwr16xx"
F = frame_bytes(CFG, DEVICE)


def push_all(assembler: FrameAssembler, packets: list[bytes]):
    out = []
    for packet in packets:
        seq, count, payload = parse_packet(packet)
        out += assembler.push(seq, count, payload)
    return out + assembler.flush()


def test_packets_carry_sequence_and_byte_count() -> None:
    packets = list(dca1000_packets(bytes(range(256)) * 12, start_seq=1))
    assert len(packets) == 3  # 3072 B = 1456 + 1456 + 160
    assert [len(p) for p in packets] == [1466, 1466, 170]
    assert struct.unpack("<I", packets[2][:4])[0] == 3
    assert int.from_bytes(packets[2][4:10], "little") == 2 * MAX_PAYLOAD_BYTES
    assert parse_packet(packets[1])[2].tobytes() == (bytes(range(256)) * 12)[1456:2912]


@pytest.mark.parametrize("size", [100, 1456, 1457, 8192, 20000])
def test_frames_reassembled_whatever_the_frame_size(size: int) -> None:
    stream = np.random.default_rng(size).integers(0, 256, 4 * size, dtype=np.uint8).tobytes()
    frames = push_all(FrameAssembler(size), list(dca1000_packets(stream)))
    assert [f.frame_index for f in frames] == [0, 1, 2, 3]
    assert b"".join(f.data.tobytes() for f in frames) == stream
    assert all(f.missing_bytes == 0 and not f.reordered for f in frames)


def test_lost_packet_zero_fills_exactly_its_bytes_in_each_frame_it_touches() -> None:
    stream = np.random.default_rng(1).integers(1, 256, 3 * F, dtype=np.uint8).tobytes()
    packets = list(dca1000_packets(stream))
    lost = 5  # bytes 7280..8736: the last 912 B of frame 0 and the first 544 B of frame 1
    assembler = FrameAssembler(F)
    frames = push_all(assembler, packets[:lost] + packets[lost + 1 :])
    assert [(f.frame_index, f.missing_bytes) for f in frames] == [(0, 912), (1, 544), (2, 0)]
    expected = bytearray(stream)
    expected[lost * 1456 : (lost + 1) * 1456] = bytes(1456)
    assert b"".join(f.data.tobytes() for f in frames) == bytes(expected)
    assert assembler.counters["lost_packets"] == 1
    assert assembler.counters["incomplete_frames"] == 2


def test_whole_lost_frame_is_skipped_and_counted() -> None:
    size = 1000
    stream = bytes(range(250)) * 4 * 6  # 6 frames of 1000 B
    packets = list(dca1000_packets(stream, payload=500))
    del packets[4:6]  # frame 2 entirely
    assembler = FrameAssembler(size, reorder_window_packets=1)
    frames = push_all(assembler, packets)
    assert [f.frame_index for f in frames] == [0, 1, 3, 4, 5]
    assert assembler.counters["lost_frames"] == 1
    assert assembler.counters["lost_packets"] == 2


def test_late_packet_after_release_is_dropped_and_counted() -> None:
    stream = bytes(4 * F)
    packets = list(dca1000_packets(stream))
    late = packets.pop(1)
    assembler = FrameAssembler(F, reorder_window_packets=2)
    out = []
    for p in [*packets, late]:
        out += assembler.push(*parse_packet(p))
    assert out[0].frame_index == 0 and out[0].missing_bytes == 1456
    assert assembler.counters["late_packets"] == 1
    assert assembler.counters["lost_packets"] == 0  # it did arrive, too late


def test_byte_count_mismatch_is_counted() -> None:
    packets = list(dca1000_packets(bytes(3000)))
    bad = packets[1][:4] + (1000).to_bytes(6, "little") + packets[1][10:]
    assembler = FrameAssembler(3000)
    push_all(assembler, [packets[0], bad, packets[2]])
    assert assembler.counters["byte_count_mismatches"] == 2  # against packet 1's end and packet 3's start


def _sender(
    address: tuple[str, int], packets_per_frame: list[list[bytes]], period_s: float, stop: threading.Event
) -> None:
    """Send each frame's packets paced out over the frame period, as the DCA1000 does at the frame rate."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for packets in packets_per_frame:
            gap = period_s / max(len(packets), 1)
            for packet in packets:
                sock.sendto(packet, address)
                if stop.wait(gap):
                    return


def test_loopback_stream_at_frame_rate_with_drop_duplicate_and_reorder() -> None:
    rng = np.random.default_rng(7)
    n_frames = 8
    cubes = [rng.integers(-2048, 2048, size=(4, 8, 128), dtype=np.int16) for _ in range(n_frames)]
    stream = b"".join(pack_frame(c, CFG, DEVICE) for c in cubes)
    packets = list(dca1000_packets(stream))
    starts = [k * MAX_PAYLOAD_BYTES for k in range(len(packets))]

    def frames_touched(k: int) -> set[int]:
        return {starts[k] // F, (starts[k] + MAX_PAYLOAD_BYTES - 1) // F}

    # packet 12 (bytes 17472..18928) lies inside frame 2 (16384..24576): dropped;
    # packet 23 (33488..34944, frame 4) is duplicated;
    # packets 34 and 35 (49504..52416, both inside frame 6 = 49152..57344) are swapped
    drop, dup, swap = 12, 23, 34
    assert frames_touched(drop) == {2} and frames_touched(dup) == {4}
    assert frames_touched(swap) == frames_touched(swap + 1) == {6}
    sent = list(packets)
    sent[swap], sent[swap + 1] = sent[swap + 1], sent[swap]
    sent.insert(dup + 1, packets[dup])
    del sent[drop]
    # group the packets by the frame their first byte belongs to, to pace them at 20 Hz
    by_frame: list[list[bytes]] = [[] for _ in range(n_frames)]
    for packet in sent:
        by_frame[parse_packet(packet)[1] // F].append(packet)

    stop = threading.Event()
    with Dca1000Receiver(
        CFG, DEVICE, host="127.0.0.1", data_port=0, config_port=None, rcvbuf_bytes=4 << 20
    ) as rx:
        assert rx.rcvbuf_granted_bytes > 0 and rx.counters["rcvbuf_bytes"] == rx.rcvbuf_granted_bytes
        thread = threading.Thread(target=_sender, args=(rx.data_address, by_frame, 0.05, stop))
        thread.start()
        try:
            frames = list(rx.frames(timeout_s=0.5, idle_flush_s=0.2))
        finally:
            stop.set()
            thread.join()
        counters = rx.counters

    assert [f.frame_index for f in frames] == list(range(n_frames))
    expected_stream = bytearray(stream)
    expected_stream[starts[drop] : starts[drop] + 1456] = bytes(1456)
    for f in frames:
        expected = unpack_frame(
            bytes(expected_stream[f.frame_index * F : (f.frame_index + 1) * F]), CFG, DEVICE
        )
        np.testing.assert_array_equal(f.adc, expected)
        assert f.config_id == rx.config.config_id()
        incomplete = bool(f.flags & RadarFrameFlags.INCOMPLETE.value)
        reordered = bool(f.flags & RadarFrameFlags.OUT_OF_ORDER.value)
        assert incomplete == (f.frame_index == 2)
        assert f.missing_bytes == (1456 if f.frame_index == 2 else 0)
        assert reordered == (f.frame_index == 6)
    np.testing.assert_array_equal(frames[6].adc, cubes[6])
    np.testing.assert_array_equal(frames[4].adc, cubes[4])
    assert np.diff([f.header.stamp_ns for f in frames]).tolist() == [50_000_000] * (n_frames - 1)
    assert [f.header.seq for f in frames] == list(range(n_frames))
    assert counters["packets"] == len(sent)
    assert counters["lost_packets"] == 1
    assert counters["duplicate_packets"] == 1
    assert counters["reordered_packets"] == 1
    assert counters["incomplete_frames"] == 1
    assert counters["frames"] == n_frames


def test_record_commands_against_a_fake_dca1000() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fpga:
        fpga.bind(("127.0.0.1", 0))
        fpga.settimeout(2.0)
        with Dca1000Receiver(
            CFG,
            DEVICE,
            host="127.0.0.1",
            data_port=0,
            config_port=0,
            fpga_host="127.0.0.1",
            fpga_port=fpga.getsockname()[1],
        ) as rx:
            requests = []

            def answer(status: int) -> None:
                request, peer = fpga.recvfrom(64)
                requests.append(request)
                code = struct.unpack("<H", request[2:4])[0]
                fpga.sendto(struct.pack("<HHHH", 0xA55A, code, status, 0xEEAA), peer)

            for status in (0, 0, 1):
                thread = threading.Thread(target=answer, args=(status,))
                thread.start()
                if status == 1:
                    with pytest.raises(DriverError, match="RECORD_START refused with status 1"):
                        rx.start_record()
                elif len(requests) == 0:
                    rx.start_record()
                else:
                    rx.stop_record()
                thread.join()
            assert requests[0] == bytes.fromhex("5aa5 0500 0000 aaee")
            assert requests[1] == bytes.fromhex("5aa5 0600 0000 aaee")
            with pytest.raises(DriverError, match="no reply to command 0x05"):
                rx.send_command(0x05, timeout_s=0.05)
