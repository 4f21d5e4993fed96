"""TI DCA1000EVM raw ADC capture: the UDP data stream, frame reassembly, and ``.bin`` capture files.

The DCA1000 sends the radar's LVDS stream as UDP datagrams to the host (192.168.33.30, data port
4098); it takes commands on port 4096 [S: DCA1000EVM Data Capture Card User's Guide]. Each data
packet (raw mode) is::

    uint32 LE  sequence number (1 for the first packet of a recording, +1 per packet)
    uint48 LE  byte count: ADC bytes sent in all the packets before this one
    payload    up to 1456 bytes of the stream

The byte count places every payload exactly in the stream, so frames (``frame_bytes`` long,
back to back from byte 0) are reassembled across packet boundaries whatever the frame size, and a lost
packet leaves a hole of known size and position instead of shifting the samples that follow.

Frame stamps: the DCA1000 carries no time stamps. A frame's stamp is the host wall time at the first
received packet plus ``(frame_index - first_frame_index) * frame_period`` [A]: evenly spaced in sensor
time, as the radar's frame timer is, and free of the host's receive jitter.
"""

from __future__ import annotations

import logging
import os
import socket
import struct
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

from activevital.common.errors import ConfigError, DriverError
from activevital.common.messages import Header, RadarConfig, RadarFrame, RadarFrameFlags
from activevital.services.radar_ingest.drivers.ti_cfg import TiCfg, radar_config_from_cfg
from activevital.services.radar_ingest.drivers.ti_layout import check_lvds_cfg, frame_bytes, unpack_frame

log = logging.getLogger(__name__)

DCA1000_HOST_IP = "192.168.33.30"  # the address the DCA1000 sends to (the PC's static address) [S]
DCA1000_FPGA_IP = "192.168.33.180"  # the DCA1000's own address [S]
DATA_PORT = 4098
CONFIG_PORT = 4096
HEADER_BYTES = 10
MAX_PAYLOAD_BYTES = 1456

# Command protocol on the config port [S: DCA1000 user guide, section "Ethernet commands"]:
# uint16 header 0xA55A, uint16 command code, uint16 data size, data, uint16 footer 0xEEAA;
# the reply is header, command code, uint16 status (0 = success), footer.
_CMD_HEADER = 0xA55A
_CMD_FOOTER = 0xEEAA
CMD_RECORD_START = 0x05
CMD_RECORD_STOP = 0x06
CMD_READ_FPGA_VERSION = 0x0E


def dca1000_packets(
    frame_stream: bytes, start_seq: int = 1, payload: int = MAX_PAYLOAD_BYTES
) -> Iterator[bytes]:
    """Cut a byte stream into DCA1000 data packets (the inverse of the receiver).

    Parameters
    ----------
    frame_stream
        The LVDS stream: frames back to back, e.g. ``b"".join(pack_frame(...))``.
    start_seq
        Sequence number of the first packet (the DCA1000 starts at 1).
    payload
        [B] payload bytes per packet, 1..1456.
    """
    if not 1 <= payload <= MAX_PAYLOAD_BYTES:
        raise ValueError(f"payload must be 1..{MAX_PAYLOAD_BYTES} bytes, got {payload}")
    if start_seq < 0:
        raise ValueError(f"start_seq must be >= 0, got {start_seq}")
    view = memoryview(frame_stream)
    for n, offset in enumerate(range(0, len(view), payload)):
        header = struct.pack("<I", (start_seq + n) & 0xFFFFFFFF) + offset.to_bytes(6, "little")
        yield header + bytes(view[offset : offset + payload])


def parse_packet(packet: bytes | bytearray | memoryview) -> tuple[int, int, memoryview]:
    """Split a DCA1000 data packet into (sequence number, byte count, payload)."""
    view = memoryview(packet)
    if len(view) < HEADER_BYTES:
        raise DriverError(
            f"DCA1000 packet of {len(view)} bytes: expected at least {HEADER_BYTES} header bytes"
        )
    seq = int.from_bytes(view[0:4], "little")
    byte_count = int.from_bytes(view[4:10], "little")
    return seq, byte_count, view[HEADER_BYTES:]


@dataclass
class AssembledFrame:
    """One frame of the stream, reassembled; missing bytes are zero."""

    frame_index: int
    data: np.ndarray  # (frame_bytes,) uint8
    missing_bytes: int
    reordered: bool


class _PendingFrame:
    __slots__ = ("data", "received", "received_mask", "reordered")

    def __init__(self, size: int) -> None:
        self.data = np.zeros(size, dtype=np.uint8)
        self.received_mask = np.zeros(size, dtype=bool)
        self.received = 0
        self.reordered = False


class FrameAssembler:
    """Reassemble DCA1000 packets into frames; pure (no sockets), one recording per assembler.

    Frames come out in order. A frame is released as soon as all its bytes are in, or, when bytes are
    missing, once the stream has moved ``reorder_window_packets`` packets past its end (a later packet
    can still fill it until then), or at :meth:`flush`. A frame of which no byte arrived is not
    released; it is counted in ``lost_frames`` and its index is skipped.

    Counters: ``packets`` (received), ``duplicate_packets`` (sequence number seen before, dropped),
    ``reordered_packets`` (arrived after a higher sequence number), ``lost_packets`` (sequence numbers
    between the lowest and highest seen that have not arrived), ``late_packets`` (arrived after their
    frame was released; dropped), ``byte_count_mismatches`` (byte count differs from the previous
    packet's end), ``frames``, ``incomplete_frames``, ``lost_frames``.
    """

    def __init__(self, frame_bytes: int, reorder_window_packets: int = 64) -> None:
        if frame_bytes <= 0:
            raise ValueError(f"frame_bytes must be > 0, got {frame_bytes}")
        if reorder_window_packets < 0:
            raise ValueError(f"reorder_window_packets must be >= 0, got {reorder_window_packets}")
        self.frame_bytes = frame_bytes
        self._window_bytes = reorder_window_packets * MAX_PAYLOAD_BYTES
        self._history = max(4 * reorder_window_packets, 1024)
        self._pending: dict[int, _PendingFrame] = {}
        self._next_index: int | None = None
        self._highest_end = 0
        self._min_seq: int | None = None
        self._max_seq: int | None = None
        self._unique = 0
        self._seen: set[int] = set()
        self._starts: dict[int, int] = {}
        self._ends: dict[int, int] = {}
        self._first_index = 0
        self.counters: dict[str, int] = dict.fromkeys(
            (
                "packets",
                "duplicate_packets",
                "reordered_packets",
                "lost_packets",
                "late_packets",
                "byte_count_mismatches",
                "frames",
                "incomplete_frames",
                "lost_frames",
            ),
            0,
        )

    @property
    def first_frame_index(self) -> int | None:
        """Index of the first frame of the stream this assembler saw (``None`` before any packet)."""
        return self._first_index if self._next_index is not None else None

    def push(self, seq: int, byte_count: int, payload: bytes | memoryview) -> list[AssembledFrame]:
        """Add one packet; returns the frames it completed or pushed out of the reorder window."""
        c = self.counters
        c["packets"] += 1
        if seq in self._seen:
            c["duplicate_packets"] += 1
            return []
        reordered = self._max_seq is not None and seq < self._max_seq
        if reordered:
            c["reordered_packets"] += 1
        self._track_sequence(seq, byte_count, len(payload))

        start, end = byte_count, byte_count + len(payload)
        if self._next_index is None:
            self._next_index = self._first_index = start // self.frame_bytes
        data = np.frombuffer(payload, dtype=np.uint8)
        late = False
        for k in range(start // self.frame_bytes, (max(end, start + 1) - 1) // self.frame_bytes + 1):
            lo, hi = max(start, k * self.frame_bytes), min(end, (k + 1) * self.frame_bytes)
            if hi <= lo:
                continue
            if k < self._next_index:
                late = True
                continue
            frame = self._pending.get(k)
            if frame is None:
                frame = self._pending[k] = _PendingFrame(self.frame_bytes)
            a, b = lo - k * self.frame_bytes, hi - k * self.frame_bytes
            frame.received += int(np.count_nonzero(~frame.received_mask[a:b]))
            frame.received_mask[a:b] = True
            frame.data[a:b] = data[lo - start : hi - start]
            frame.reordered |= reordered
        if late:
            c["late_packets"] += 1
        self._highest_end = max(self._highest_end, end)
        return self._release(final=False)

    def flush(self) -> list[AssembledFrame]:
        """Release every pending frame (end of stream, or the stream stalled)."""
        return self._release(final=True)

    def _track_sequence(self, seq: int, byte_count: int, length: int) -> None:
        self._seen.add(seq)
        self._unique += 1
        self._min_seq = seq if self._min_seq is None else min(self._min_seq, seq)
        self._max_seq = seq if self._max_seq is None else max(self._max_seq, seq)
        # Consecutive packets must abut: the previous packet's end is this one's byte count.
        previous_end = self._ends.get(seq - 1)
        next_start = self._starts.get(seq + 1)
        if previous_end is not None and previous_end != byte_count:
            self.counters["byte_count_mismatches"] += 1
        if next_start is not None and next_start != byte_count + length:
            self.counters["byte_count_mismatches"] += 1
        self._starts[seq] = byte_count
        self._ends[seq] = byte_count + length
        self.counters["lost_packets"] = self._max_seq - self._min_seq + 1 - self._unique
        if len(self._seen) > 2 * self._history:
            floor = self._max_seq - self._history
            self._seen = {s for s in self._seen if s >= floor}
            self._starts = {s: b for s, b in self._starts.items() if s >= floor}
            self._ends = {s: e for s, e in self._ends.items() if s >= floor}

    def _release(self, final: bool) -> list[AssembledFrame]:
        out: list[AssembledFrame] = []
        while self._next_index is not None and self._pending:
            k = self._next_index
            frame = self._pending.get(k)
            if frame is None:
                # No byte of frame k (and maybe of the frames after it) arrived: skip the frames whose
                # reorder window has passed, up to the next frame that has some bytes.
                first = min(self._pending)
                passed_through = (self._highest_end - self._window_bytes) // self.frame_bytes
                skip_to = first if final else min(first, passed_through)
                if skip_to <= k:
                    break
                self.counters["lost_frames"] += skip_to - k
                self._next_index = skip_to
                continue
            complete = frame.received == self.frame_bytes
            pushed_out = self._highest_end >= (k + 1) * self.frame_bytes + self._window_bytes
            if not (complete or pushed_out or final):
                break
            del self._pending[k]
            missing = self.frame_bytes - frame.received
            self.counters["frames"] += 1
            if missing:
                self.counters["incomplete_frames"] += 1
            out.append(AssembledFrame(k, frame.data, missing, frame.reordered))
            self._next_index = k + 1
        return out


def _saturation_limit(config: RadarConfig) -> int:
    return 2 ** (config.adc_bits - 1) - 1


def _flags(adc: np.ndarray, limit: int, missing_bytes: int, reordered: bool) -> int:
    flags = 0
    if missing_bytes:
        flags |= RadarFrameFlags.INCOMPLETE.value
    if reordered:
        flags |= RadarFrameFlags.OUT_OF_ORDER.value
    if adc.size and (int(adc.max()) >= limit or int(adc.min()) <= -limit - 1):
        flags |= RadarFrameFlags.SATURATED.value
    return flags


class Dca1000Receiver:
    """Receive a DCA1000 raw-mode UDP stream and yield :class:`RadarFrame` s.

    Parameters
    ----------
    cfg
        The radar's parsed ``.cfg`` (:func:`~.ti_cfg.parse_ti_cfg`): chirp parameters and sample layout.
    device
        Family: ``"xwr14xx"``, ``"xwr16xx"``, ``"xwr18xx"`` or ``"xwr68xx"``.
    host
        Local address to bind: the DCA1000 sends to 192.168.33.30 (give the capture NIC that static
        address); tests use 127.0.0.1.
    data_port, config_port
        UDP ports (4098 and 4096 on the DCA1000). ``config_port=None`` binds no command socket.
    rcvbuf_bytes
        [B] receive buffer requested with ``SO_RCVBUF``. The OS may grant less (Linux caps it at
        ``net.core.rmem_max``; raise it with ``sysctl -w net.core.rmem_max=...``); the granted size is
        :attr:`rcvbuf_granted_bytes` and a shortfall is logged.
    fpga_host, fpga_port
        The DCA1000's command address, for :meth:`start_record` / :meth:`stop_record`.
    radar_id
        Name of the radar in the messages.
    reorder_window_packets
        Packets the stream may run ahead of a frame that misses bytes before it is released incomplete.

    Notes
    -----
    A frame with missing bytes is published zero-filled with ``RadarFrameFlags.INCOMPLETE`` and
    ``missing_bytes`` set; a frame reassembled from reordered packets carries ``OUT_OF_ORDER``. One
    receiver serves one recording: the DCA1000 restarts its sequence numbers and byte counts at every
    record start, so open a new receiver for a new recording.
    """

    def __init__(
        self,
        cfg: TiCfg,
        device: str,
        host: str = DCA1000_HOST_IP,
        data_port: int = DATA_PORT,
        config_port: int | None = CONFIG_PORT,
        rcvbuf_bytes: int = 8 << 20,
        *,
        fpga_host: str = DCA1000_FPGA_IP,
        fpga_port: int = CONFIG_PORT,
        radar_id: str = "radar0",
        reorder_window_packets: int = 64,
    ) -> None:
        check_lvds_cfg(cfg, device)
        if rcvbuf_bytes <= 0:
            raise ConfigError(f"rcvbuf_bytes must be > 0, got {rcvbuf_bytes}")
        self.cfg = cfg
        self.device = device
        self.config = radar_config_from_cfg(cfg, device, radar_id=radar_id)
        self._config_id = self.config.config_id()
        self._period_ns = self.config.frame_period_s * 1e9
        self._limit = _saturation_limit(self.config)
        self._frame_bytes = frame_bytes(cfg, device)
        self._assembler = FrameAssembler(self._frame_bytes, reorder_window_packets)
        self._fpga = (fpga_host, fpga_port)
        self._closed = False
        self._epoch_ns: int | None = None
        self._seq = 0
        self._malformed = 0
        self._lock = threading.Lock()
        self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._command: socket.socket | None = None
        try:
            self._data.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
            self.rcvbuf_granted_bytes = self._data.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
            self._data.bind((host, data_port))
            self._data.settimeout(0.05)
            if config_port is not None:
                self._command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._command.bind((host, config_port))
        except OSError as exc:
            self.close()
            raise DriverError(
                f"DCA1000: cannot bind UDP {host}:{data_port}/{config_port} ({exc.strerror or exc}); "
                f"expected the capture NIC to have address {host} and the ports to be free"
            ) from exc
        if self.rcvbuf_granted_bytes < rcvbuf_bytes:
            log.warning(
                "DCA1000: asked for a %d B receive buffer, the OS granted %d B; raise net.core.rmem_max",
                rcvbuf_bytes,
                self.rcvbuf_granted_bytes,
            )

    @property
    def data_address(self) -> tuple[str, int]:
        """The bound (host, port) of the data socket (the port is the OS's choice when 0 was given)."""
        return self._data.getsockname()[:2]

    @property
    def config_address(self) -> tuple[str, int] | None:
        """The bound (host, port) of the command socket, ``None`` without one."""
        return None if self._command is None else self._command.getsockname()[:2]

    @property
    def frame_bytes(self) -> int:
        """[B] bytes of one frame in the stream."""
        return self._frame_bytes

    @property
    def counters(self) -> dict[str, int]:
        """packets, lost_packets, duplicate_packets, reordered_packets, late_packets, frames,
        incomplete_frames, lost_frames, byte_count_mismatches, malformed_packets, rcvbuf_bytes."""
        with self._lock:
            counters = dict(self._assembler.counters)
        counters["malformed_packets"] = self._malformed
        counters["rcvbuf_bytes"] = self.rcvbuf_granted_bytes
        return counters

    def frames(
        self, stop: threading.Event | None = None, timeout_s: float | None = None, idle_flush_s: float = 0.25
    ) -> Iterator[RadarFrame]:
        """Yield frames as they complete, in frame order.

        Parameters
        ----------
        stop
            Iteration ends (after releasing the pending frames) once this event is set.
        timeout_s
            [s] end the iteration after this long without a packet; ``None`` waits until ``stop``.
        idle_flush_s
            [s] after this long without a packet, pending frames are released (the last frame of a
            recording, or frames left incomplete by a stalled stream).
        """
        buffer = bytearray(HEADER_BYTES + MAX_PAYLOAD_BYTES + 64)
        view = memoryview(buffer)
        last_packet = time.monotonic()
        while not self._closed and (stop is None or not stop.is_set()):
            try:
                size = self._data.recv_into(buffer)
            except TimeoutError:
                idle = time.monotonic() - last_packet
                if idle >= idle_flush_s:
                    yield from self._publish(self._assembler.flush())
                if timeout_s is not None and idle >= timeout_s:
                    return
                continue
            except OSError as exc:
                if self._closed:
                    return
                raise DriverError(f"DCA1000: receive failed ({exc.strerror or exc})") from exc
            last_packet = time.monotonic()
            if size < HEADER_BYTES:
                self._malformed += 1
                continue
            if self._epoch_ns is None:
                self._epoch_ns = time.time_ns()
            seq, byte_count, payload = parse_packet(view[:size])
            with self._lock:
                released = self._assembler.push(seq, byte_count, payload)
            yield from self._publish(released)
        with self._lock:
            released = self._assembler.flush()
        yield from self._publish(released)

    def _publish(self, released: list[AssembledFrame]) -> Iterator[RadarFrame]:
        first = self._assembler.first_frame_index or 0
        for frame in released:
            adc = unpack_frame(frame.data, self.cfg, self.device)
            stamp = (self._epoch_ns or 0) + round((frame.frame_index - first) * self._period_ns)
            message = RadarFrame(
                header=Header(stamp_ns=stamp, frame_id="radar", seq=self._seq),
                radar_id=self.config.radar_id,
                config_id=self._config_id,
                frame_index=frame.frame_index,
                adc=adc,
                flags=_flags(adc, self._limit, frame.missing_bytes, frame.reordered),
                missing_bytes=frame.missing_bytes,
            )
            self._seq += 1
            yield message

    def send_command(self, code: int, data: bytes = b"", timeout_s: float = 1.0) -> int:
        """Send one command to the DCA1000's config port and return the status of its reply.

        Raises
        ------
        DriverError
            No command socket, no reply within ``timeout_s``, or a malformed reply.
        """
        if self._command is None:
            raise DriverError("DCA1000: no command socket (the receiver was opened with config_port=None)")
        request = struct.pack("<HHH", _CMD_HEADER, code, len(data)) + data + struct.pack("<H", _CMD_FOOTER)
        self._command.settimeout(timeout_s)
        try:
            self._command.sendto(request, self._fpga)
            reply, _ = self._command.recvfrom(2048)
        except TimeoutError:
            raise DriverError(
                f"DCA1000: no reply to command 0x{code:02x} from {self._fpga[0]}:{self._fpga[1]} within {timeout_s} s; "
                "expected the DCA1000 powered, cabled and configured (mmWave Studio or DCA1000EVM_CLI_Control fpga)"
            ) from None
        except OSError as exc:
            raise DriverError(f"DCA1000: command 0x{code:02x} failed ({exc.strerror or exc})") from exc
        if len(reply) < 8:
            raise DriverError(f"DCA1000: reply of {len(reply)} bytes to command 0x{code:02x}: expected 8")
        header, reply_code, status, footer = struct.unpack("<HHHH", reply[:8])
        if header != _CMD_HEADER or footer != _CMD_FOOTER or reply_code != code:
            raise DriverError(f"DCA1000: malformed reply to command 0x{code:02x}: {reply[:8].hex()}")
        return status

    def start_record(self) -> None:
        """Tell the DCA1000 to start streaming (``RECORD_START``); the FPGA must be configured already."""
        status = self.send_command(CMD_RECORD_START)
        if status != 0:
            raise DriverError(f"DCA1000: RECORD_START refused with status {status}; configure the FPGA first")

    def stop_record(self) -> None:
        """Tell the DCA1000 to stop streaming (``RECORD_STOP``)."""
        status = self.send_command(CMD_RECORD_STOP)
        if status != 0:
            raise DriverError(f"DCA1000: RECORD_STOP refused with status {status}")

    def close(self) -> None:
        """Close the sockets; idempotent. A :meth:`frames` loop in another thread ends."""
        self._closed = True
        for sock in (self._data, self._command):
            if sock is not None:
                sock.close()

    def __enter__(self) -> Dca1000Receiver:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def dca1000_bin_files(path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The files of one capture, in stream order.

    A single ``..._Raw_0.bin`` also takes its continuation files ``_Raw_1.bin``, ``_Raw_2.bin``, ...
    (mmWave Studio and the DCA1000 CLI split a capture at the maximum file size); a sequence of paths
    is taken as given.
    """
    if isinstance(path, (str, os.PathLike)):
        first = Path(path)
        files = [first]
        stem = first.name
        if stem.endswith("_Raw_0.bin"):
            prefix = stem[: -len("0.bin")]
            n = 1
            while (first.parent / f"{prefix}{n}.bin").exists():
                files.append(first.parent / f"{prefix}{n}.bin")
                n += 1
        return files
    return [Path(p) for p in path]


def read_dca1000_bin(
    path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    cfg: TiCfg,
    device: str,
    allow_partial: bool = False,
) -> Iterator[np.ndarray]:
    """Read a DCA1000 capture file (the ADC stream without packet headers) frame by frame.

    Parameters
    ----------
    path
        ``adc_data.bin`` (mmWave Studio after its packet reorder/zero-fill step) or the DCA1000 CLI's
        ``..._Raw_0.bin`` (its continuation files follow automatically), or a list of files to
        concatenate.
    cfg, device
        The ``.cfg`` the capture was made with, and the device family.
    allow_partial
        Drop a trailing partial frame (a capture stopped mid-frame) with a warning instead of refusing
        the file.

    Yields
    ------
    numpy.ndarray
        One frame per item, as :func:`~.ti_layout.unpack_frame` returns it.

    Raises
    ------
    DriverError
        A missing or empty file, or a total size that is not a whole number of frames (a truncated
        capture, or a ``.cfg`` that does not match the capture), naming the file and the sizes. Raised
        before the first frame is yielded.
    """
    files = dca1000_bin_files(path)
    size_f = frame_bytes(cfg, device)
    check_lvds_cfg(cfg, device)
    sizes = []
    for file in files:
        try:
            sizes.append(file.stat().st_size)
        except OSError as exc:
            raise DriverError(f"{file}: cannot read the DCA1000 capture ({exc.strerror or exc})") from exc
    total = sum(sizes)
    name = files[0] if len(files) == 1 else f"{files[0]} (+{len(files) - 1} continuation files)"
    shape = f"{cfg.num_rx} rx x {cfg.chirps_per_frame} chirps x {cfg.samples_per_chirp} samples"
    if total == 0:
        raise DriverError(f"{name}: empty capture: expected frames of {size_f} bytes ({shape}, {cfg.source})")
    extra = total % size_f
    if extra and not allow_partial:
        raise DriverError(
            f"{name}: {total} bytes is not a whole number of frames: expected a multiple of the frame size "
            f"{size_f} bytes ({shape} from {cfg.source}); {extra} bytes of a partial last frame (truncated "
            "capture, or the wrong .cfg)"
        )
    if extra:
        log.warning("%s: dropping a partial last frame of %d bytes", name, extra)
    return _frames_from_files(files, total // size_f, size_f, cfg, device)


def _frames_from_files(
    files: list[Path], count: int, size_f: int, cfg: TiCfg, device: str
) -> Iterator[np.ndarray]:
    pending = bytearray()
    produced = 0
    for file in files:
        with file.open("rb") as stream:
            while produced < count:
                chunk = stream.read(max(size_f - len(pending), 1 << 20))
                if not chunk:
                    break
                pending += chunk
                while len(pending) >= size_f and produced < count:
                    yield unpack_frame(bytes(pending[:size_f]), cfg, device)
                    del pending[:size_f]
                    produced += 1
