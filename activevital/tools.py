"""Small user tools: live queries, the status of a deployment, importing captures, recovering recordings."""

from __future__ import annotations

import json
import time
from pathlib import Path

from activevital.common.bus import BusSettings, connect_timeout, get, session
from activevital.common.errors import BusError, RecordingError
from activevital.common.keys import Stream, liveliness_key, status_key
from activevital.common.messages import Status, VitalsEstimate


def _estimate_row(e: VitalsEstimate) -> dict:
    return {
        "stamp_s": e.header.stamp_ns / 1e9,
        "algorithm": e.algorithm,
        "hr_bpm": e.hr_bpm,
        "br_bpm": e.br_bpm,
        "hr_valid": e.hr_valid,
        "br_valid": e.br_valid,
        "breath_intervals_s": e.breath_intervals_s,
        "range_m": e.range_m,
        "motion": e.motion,
        "flags": e.flags,
    }


def _fmt(value: float | None, unit: str) -> str:
    return f"{value:6.1f} {unit}" if value is not None else "   --  " + unit


def query_vitals(bus: BusSettings, history_s: float | None, as_json: bool, timeout_s: float) -> int:
    """Print the latest estimate (or the last ``history_s`` seconds) from the live vitals service."""
    selector = (
        bus.key(Stream.VITALS_LATEST)
        if history_s is None
        else f"{bus.key(Stream.VITALS_HISTORY)}?seconds={history_s}"
    )
    with session(bus, connect_timeout_s=connect_timeout(timeout_s)) as s:
        estimates = get(s, selector, VitalsEstimate, timeout_s=timeout_s)
        alive = bool(estimates) or any(
            r.ok is not None
            for r in s.liveliness().get(liveliness_key(bus.robot_id, "vitals"), timeout=min(timeout_s, 2.0))
        )
    if not estimates and alive:
        span = "yet (its first window ends one window length after the first radar frame)"
        raise BusError(
            f"the vitals service of robot {bus.robot_id!r} answers {selector} but holds no estimate "
            + (span if history_s is None else f"of the last {history_s:g} s")
        )
    if not estimates:
        raise BusError(
            f"no vitals service answered {selector} within {timeout_s} s: is it running "
            f"(robot id {bus.robot_id!r}, endpoint {bus.connect})?"
        )
    if as_json:
        rows = [_estimate_row(e) for e in estimates]
        print(json.dumps(rows[-1] if history_s is None else rows))
        return 0
    for e in estimates:
        print(
            f"t={e.header.stamp_ns / 1e9:8.1f} s  HR {_fmt(e.hr_bpm, 'bpm')}  BR {_fmt(e.br_bpm, '/min')}  "
            f"range {e.range_m:.2f} m  {e.algorithm}{'  [' + ','.join(e.flags) + ']' if e.flags else ''}"
        )
    return 0


def show_status(bus: BusSettings, as_json: bool, timeout_s: float) -> int:
    """List the services alive on the bus (liveliness) with what their status queryables answer."""
    with session(bus, connect_timeout_s=connect_timeout(timeout_s)) as s:
        alive = sorted(
            str(r.ok.key_expr).rsplit("/", 1)[-1]
            for r in s.liveliness().get(liveliness_key(bus.robot_id, "*"), timeout=timeout_s)
            if r.ok is not None
        )
        statuses: dict[str, Status | None] = {}
        for name in alive:
            try:
                replies = get(s, status_key(bus.robot_id, name), Status, timeout_s=timeout_s)
            except BusError:
                replies = []
            statuses[name] = replies[0] if replies else None
    if as_json:
        print(
            json.dumps(
                {
                    n: (st.model_dump(mode="json", exclude={"header"}) if st else None)
                    for n, st in statuses.items()
                }
            )
        )
        return 0 if alive else 1
    if not alive:
        print(f"no ActiveVital service alive for robot {bus.robot_id!r} via {bus.connect}")
        return 1
    for name, st in statuses.items():
        if st is None:
            print(f"{name:14s} alive, status did not answer")
            continue
        counters = " ".join(f"{k}={v}" for k, v in sorted(st.counters.items()))
        print(f"{name:14s} {st.state:8s} up {st.uptime_s:7.1f} s  {counters}")
        if st.last_error:
            print(f"{'':14s} last error: {st.last_error}")
    return 0


def import_recording(
    kind: str, path: Path, output: Path, cfg: Path | None = None, device: str | None = None
) -> int:
    """Convert a real capture (DCA1000 .bin + .cfg, or an Infineon folder) to an MCAP recording."""
    from tqdm import tqdm

    from activevital.common.keys import key
    from activevital.common.recording import RecordingWriter
    from activevital.services.radar_ingest.drivers.importers import import_source

    config, frames = import_source(kind, path, cfg_path=cfg, device=device)  # type: ignore[arg-type]
    robot = "imported"
    partial = output.with_name(output.name + ".partial")
    count = 0
    try:
        with RecordingWriter(partial) as writer:
            writer.write_message(key(robot, Stream.RADAR_CONFIG), config, config.header.stamp_ns)
            for frame in tqdm(frames, desc=f"import {path.name}", unit="frame", disable=None):
                writer.write_message(key(robot, Stream.RADAR_FRAMES), frame, frame.header.stamp_ns)
                count += 1
        partial.replace(output)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    print(
        f"wrote {output}: {count} frames of {config.model} ({config.num_rx} rx, {config.frame_rate_hz:.2f} Hz)"
    )
    return 0


def recover_recording(path: Path, output: Path | None) -> int:
    """Rewrite a recording whose writer died (no summary, maybe a torn last record) with a full index.

    Schemas, channels and every message of every complete chunk are copied verbatim, in file order,
    into a new MCAP with summary, index and statistics; the scan stops at the first record that is
    torn or unreadable (what the dead recorder had not yet written out as a whole chunk is lost). The
    output is written under a ``.partial`` name and renamed when complete, so a failure leaves nothing.
    Prints one JSON object: messages kept, the torn tail and the last log time kept.

    Raises
    ------
    RecordingError
        ``path`` is missing or is not an MCAP file, or the output cannot be written.
    """
    import struct

    from mcap.exceptions import McapError
    from mcap.records import Channel, Header, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    from activevital.common.errors import ConfigError
    from activevital.common.recording import DEFAULT_CHUNK_BYTES

    magic = b"\x89MCAP0\r\n"
    target = output or path.with_name(path.stem + ".recovered.mcap")
    if not path.is_file():
        raise RecordingError(f"{path}: recording not found")
    if target.resolve() == path.resolve():
        raise ConfigError(f"{target}: the output must not be the recording being recovered")
    with open(path, "rb") as f:
        if f.read(len(magic)) != magic:
            raise RecordingError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    partial = target.with_name(target.name + ".partial")
    started = time.monotonic()
    kept = 0
    first_ns: int | None = None
    last_ns: int | None = None
    reason = ""
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    channels_seen: dict[int, Channel] = {}
    try:
        with open(path, "rb") as f, open(partial, "wb") as out:
            writer = Writer(out, chunk_size=DEFAULT_CHUNK_BYTES, compression=CompressionType.ZSTD)
            reader = StreamReader(f, skip_magic=False, emit_chunks=False)
            records = iter(reader.records)
            started_writer = False
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except (McapError, EOFError, ValueError, struct.error) as exc:
                    # a torn chunk or record at the end: everything before it is kept
                    reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                    break
                if isinstance(record, Header):
                    writer.start(profile=record.profile, library=record.library or "activevital")
                    started_writer = True
                    continue
                if not started_writer:
                    writer.start(profile="", library="activevital recover")
                    started_writer = True
                if isinstance(record, Schema) and record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in channel_ids:
                    if record.schema_id and record.schema_id not in schema_ids:
                        continue  # its schema record was lost: its messages cannot be typed
                    channel_ids[record.id] = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schema_ids.get(record.schema_id, 0),
                        dict(record.metadata),
                    )
                    channels_seen[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channel_ids:
                    writer.add_message(
                        channel_ids[record.channel_id],
                        log_time=record.log_time,
                        data=bytes(record.data),
                        publish_time=record.publish_time,
                        sequence=record.sequence,
                    )
                    kept += 1
                    first_ns = record.log_time if first_ns is None else min(first_ns, record.log_time)
                    last_ns = record.log_time if last_ns is None else max(last_ns, record.log_time)
            if not started_writer:
                writer.start(profile="", library="activevital recover")
            writer.finish()
        partial.replace(target)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise RecordingError(
            f"{target}: cannot write the recovered recording ({exc.strerror or exc})"
        ) from None
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    print(
        json.dumps(
            {
                "input": str(path),
                "output": str(target),
                "messages_kept": kept,
                "channels": len(channel_ids),
                "torn_tail": bool(reason),
                "reason": reason,
                "first_log_time_ns": first_ns,
                "last_log_time_ns": last_ns,
                "seconds": round(time.monotonic() - started, 3),
            }
        )
    )
    return 0
