"""MCAP recordings: one channel per key, one schema record (JSON Schema) per message type.

Message bytes are stored exactly as they crossed the bus (the ``AVM1`` codec: JSON metadata plus raw
array bytes), so arrays stay compact and replay publishes the identical payload. Chunks are zstd
compressed. ``log_time`` is the recorder's wall clock at reception (replay paces by it);
``publish_time`` is the message's sensor stamp ``header.stamp_ns``.

The channel's ``message_encoding`` is ``activevital.avm1``; its metadata carries the schema name and
version so that a reader of another language can find the JSON metadata without this package.

Foreign payloads on recorded keys (CDR from a ROS 2 bridge) are kept as they came, on a channel of their
own encoding (``cdr``) with a ``ros2msg`` schema where the type is known (:meth:`RecordingWriter.write_raw`);
:func:`read_recording` and replay skip them, :func:`key_statistics` (``activevital info``) lists them.
"""

from __future__ import annotations

import json
import os
import struct
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from . import codec
from .errors import DecodeError, RecordingError
from .messages import MESSAGES_BY_SCHEMA, Message

MESSAGE_ENCODING = "activevital.avm1"
SCHEMA_ENCODING = "jsonschema"
PROFILE = "activevital"
DEFAULT_CHUNK_BYTES = 512 * 1024


def json_schema_bytes(cls: type[Message]) -> bytes:
    """The JSON Schema of a message class, with its schema name and version, as stored in MCAP."""
    schema = cls.model_json_schema()
    schema["$id"] = f"{cls.schema_name}/v{cls.schema_version}"
    schema["x-activevital-schema"] = {"name": cls.schema_name, "version": cls.schema_version}
    return json.dumps(schema, sort_keys=True).encode()


class RecordingWriter:
    """Writes bus payloads to an MCAP file; a context manager with an idempotent :meth:`finish`.

    The file is written to ``path`` directly (so that a killed recorder leaves every complete chunk
    readable); :meth:`write` refuses a second message type on a key that already has one.
    """

    def __init__(
        self,
        path: str | Path,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        sequences: dict[str, int] | None = None,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        try:
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot create the recording ({exc.strerror})") from None
        self._writer = Writer(self._file, chunk_size=chunk_bytes, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="activevital")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        # Per-key MCAP sequence numbers; a split recording passes them on so that they run on across files.
        self._sequence: dict[str, int] = sequences if sequences is not None else {}
        self.messages = 0
        self._finished = False
        self._pending_bytes = 0
        self._last_tell = 0

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()

    def write(
        self, full_key: str, payload: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Record one encoded message received on ``full_key``.

        Raises :class:`DecodeError` for a payload that is not an ActiveVital message of a known
        schema, and :class:`RecordingError` for a second message type on one key.
        """
        if self._finished:
            raise RecordingError(f"{self.path}: already finished")
        name, version = codec.peek_schema(payload)
        cls = MESSAGES_BY_SCHEMA.get(name)
        if cls is None or cls.schema_version != version:
            raise DecodeError(f"{full_key}: unknown schema {name} v{version}")
        channel = self._channels.get(full_key)
        if channel is None:
            schema_id = self._schemas.get(name)
            if schema_id is None:
                schema_id = self._writer.register_schema(name, SCHEMA_ENCODING, json_schema_bytes(cls))
                self._schemas[name] = schema_id
            channel_id = self._writer.register_channel(
                full_key, MESSAGE_ENCODING, schema_id, {"schema": name, "version": str(version)}
            )
            channel = (channel_id, name)
            self._channels[full_key] = channel
        elif channel[1] != name:
            raise RecordingError(f"{full_key} already records {channel[1]}; refusing {name}")
        self._add(full_key, channel[0], payload, log_time_ns, publish_time_ns)

    def write_raw(
        self,
        full_key: str,
        payload: bytes,
        log_time_ns: int,
        message_encoding: str,
        schema: tuple[str, str, bytes] | None = None,
        publish_time_ns: int | None = None,
        ros2_type: str | None = None,
    ) -> None:
        """Record a payload that is not an ActiveVital message (e.g. CDR from a ROS 2 bridge) as it came.

        Parameters
        ----------
        message_encoding
            the MCAP message encoding of the payload, e.g. ``"cdr"``.
        schema
            (name, schema encoding, schema data), e.g. ``("geometry_msgs/msg/PoseStamped", "ros2msg",
            definition)``; None records the channel without a schema.
        ros2_type
            the ROS 2 type name, when known, for the channel metadata (useful where there is no schema).

        Raises :class:`RecordingError` when the key already records another encoding or type.
        """
        if self._finished:
            raise RecordingError(f"{self.path}: already finished")
        name = schema[0] if schema is not None else ""
        tag = f"{message_encoding}:{name}"
        channel = self._channels.get(full_key)
        if channel is None:
            schema_id = 0
            if schema is not None:
                schema_id = self._schemas.get(tag, 0)
                if not schema_id:
                    schema_id = self._writer.register_schema(schema[0], schema[1], schema[2])
                    self._schemas[tag] = schema_id
            metadata = {"schema": name, "foreign": "true"}
            if ros2_type:
                metadata["ros2_type"] = ros2_type
            channel_id = self._writer.register_channel(full_key, message_encoding, schema_id, metadata)
            channel = (channel_id, tag)
            self._channels[full_key] = channel
        elif channel[1] != tag:
            raise RecordingError(f"{full_key} already records {channel[1]}; refusing {tag}")
        self._add(full_key, channel[0], payload, log_time_ns, publish_time_ns)

    def _add(
        self, full_key: str, channel_id: int, payload: bytes, log_time_ns: int, publish_time_ns: int | None
    ) -> None:
        seq = self._sequence.get(full_key, 0)
        self._sequence[full_key] = seq + 1
        try:
            self._writer.add_message(
                channel_id,
                log_time=log_time_ns,
                data=payload,
                publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                sequence=seq,
            )
        except OSError as exc:
            raise self._write_error(exc) from None
        self.messages += 1
        self._pending_bytes += len(payload)

    @property
    def sequences(self) -> dict[str, int]:
        """[-] the next MCAP sequence number of every key (hand it to the next file of a split recording)."""
        return self._sequence

    @property
    def bytes_written(self) -> int:
        """[B] an upper estimate of the file's size so far: bytes on disk plus the open chunk uncompressed."""
        tell = self._file.tell()
        if tell != self._last_tell:
            # a chunk went to the file: what is pending is what came since (near enough at chunk scale)
            self._last_tell, self._pending_bytes = tell, 0
        return tell + self._pending_bytes

    def write_message(self, full_key: str, message: Message, log_time_ns: int) -> None:
        """Encode and record ``message``."""
        self.write(full_key, codec.encode(message), log_time_ns, message.header.stamp_ns)

    def flush(self) -> None:
        """Push buffered bytes to the operating system (complete chunks only)."""
        try:
            self._file.flush()
        except OSError as exc:
            raise self._write_error(exc) from None

    def finish(self) -> None:
        """Write the summary and index and close the file; safe to call twice."""
        if self._finished:
            return
        self._finished = True
        try:
            try:
                self._writer.finish()
            finally:
                self._file.close()
        except OSError as exc:
            raise self._write_error(exc) from None

    def _write_error(self, exc: OSError) -> RecordingError:
        # a full disk or a file-size limit: name the file, not the mcap internals
        return RecordingError(f"{self.path}: cannot write the recording ({exc.strerror or exc})")


@dataclass(frozen=True)
class RecordedMessage:
    """One message read back from a recording."""

    key: str
    schema_name: str
    log_time_ns: int
    publish_time_ns: int
    payload: bytes

    def decode(self) -> Message:
        """The decoded message (DecodeError when the payload is corrupt)."""
        return codec.decode(self.payload)


def _open_reader(path: Path, any_profile: bool = False):
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, not a recording (give an MCAP file)")
    if not path.is_file():
        raise RecordingError(f"{path}: recording not found")
    f = open(path, "rb")  # noqa: SIM115 - closed by the caller's generator
    try:
        reader = make_reader(f)
        header = reader.get_header()
    except (McapError, ValueError, OSError, EOFError, struct.error) as exc:
        # mcap's reader lets struct.error out of a file shorter than its magic
        f.close()
        raise RecordingError(f"{path}: not a readable MCAP file ({exc or 'too short'})") from None
    if header.profile != PROFILE and not any_profile:
        f.close()
        raise RecordingError(f"{path}: MCAP profile {header.profile!r} is not an ActiveVital recording")
    return f, reader


def read_recording(
    path: str | Path,
    keys: str | Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> Iterator[RecordedMessage]:
    """Messages of a recording in log-time order.

    Parameters
    ----------
    keys
        A key expression (``*`` one chunk, ``**`` any chunks) or several, matched by Zenoh; ``None``
        reads every key. A malformed expression is a RecordingError.
    start_ns, end_ns
        Log-time bounds [ns], ``start <= t < end``.
    """
    p = Path(path)
    wanted = None
    if keys is not None:
        from .keyexpr import key_matcher

        try:
            wanted = key_matcher(keys)
        except ValueError as exc:
            raise RecordingError(f"{p}: {exc}") from None
    f, reader = _open_reader(p)
    from mcap.exceptions import McapError

    try:
        try:
            iterator = reader.iter_messages(starting_at=start_ns, ending_before=end_ns, log_time_order=True)
            for schema, channel, record in iterator:
                if wanted is not None and not wanted(channel.topic):
                    continue
                if channel.message_encoding != MESSAGE_ENCODING:
                    continue
                yield RecordedMessage(
                    key=channel.topic,
                    schema_name=schema.name if schema is not None else "",
                    log_time_ns=record.log_time,
                    publish_time_ns=record.publish_time,
                    payload=bytes(record.data),
                )
        except (McapError, ValueError, EOFError, OSError, struct.error) as exc:
            raise RecordingError(
                f"{p}: recording is damaged ({exc}); try `activevital recover {p}`"
            ) from None
    finally:
        f.close()


def summary(path: str | Path) -> dict[str, Any]:
    """Channels, schemas, message counts and time span of a recording."""
    from mcap.exceptions import McapError

    p = Path(path)
    f, reader = _open_reader(p)
    try:
        try:
            s = reader.get_summary()
        except (McapError, ValueError, EOFError, OSError, struct.error) as exc:
            raise RecordingError(
                f"{p}: recording is damaged ({exc}); try `activevital recover {p}`"
            ) from None
        if s is None or s.statistics is None:
            raise RecordingError(
                f"{p}: recording has no summary (unfinished?); try `activevital recover {p}`"
            )
        stats = s.statistics
        channels = {
            ch.topic: {
                "schema": s.schemas[ch.schema_id].name if ch.schema_id in s.schemas else "",
                "version": ch.metadata.get("version", ""),
                "encoding": ch.message_encoding,
                "messages": stats.channel_message_counts.get(ch.id, 0),
            }
            for ch in s.channels.values()
        }
        return {
            "path": str(p),
            "bytes": os.path.getsize(p),
            "messages": stats.message_count,
            "start_ns": stats.message_start_time,
            "end_ns": stats.message_end_time,
            "channels": channels,
        }
    finally:
        f.close()


def check_schemas(path: str | Path, channels: dict[str, dict[str, Any]]) -> None:
    """Refuse a recording (``channels`` as :func:`summary` gives them) holding a message type this
    version cannot decode: an unknown schema, or a schema version other than the current one."""
    for topic, channel in channels.items():
        if channel.get("encoding", MESSAGE_ENCODING) != MESSAGE_ENCODING:
            continue
        name, version = channel["schema"], channel.get("version", "")
        cls = MESSAGES_BY_SCHEMA.get(name)
        if cls is None:
            raise RecordingError(
                f"{path}: channel {topic} holds the unknown schema {name!r}; expected one of "
                f"{', '.join(sorted(MESSAGES_BY_SCHEMA))}"
            )
        if version and version != str(cls.schema_version):
            raise RecordingError(
                f"{path}: channel {topic} holds {name} v{version}; this version of ActiveVital reads "
                f"v{cls.schema_version} (a recording from another version)"
            )


def _damage(exc: BaseException) -> str:
    """What a reader's exception says about a damaged file, in words (mcap's EndOfFile has none)."""
    from mcap.exceptions import EndOfFile

    if isinstance(exc, EndOfFile | EOFError) or not str(exc):
        return "cut short: it ends before its summary and footer, as a killed recorder's file does"
    return str(exc)


def key_statistics(path: str | Path, progress: bool = False) -> dict[str, Any]:
    """Per key: type, encoding, message count, payload bytes, rate and time span of any MCAP file.

    What ``activevital info`` prints (like ``ros2 bag info``). It reads every message once (an
    unindexed file too, in file order), so a recording cut short still gets counted.

    Returns
    -------
    dict
        ``path``, ``profile``, ``file_bytes`` [B], ``messages``, ``start_ns`` / ``end_ns`` [ns, log time],
        ``duration_s`` [s], ``file_bytes_per_s`` [B/s], and ``keys``: per topic ``schema``,
        ``schema_encoding``, ``message_encoding``, ``messages``, ``payload_bytes`` [B],
        ``payload_bytes_per_s`` [B/s], ``rate_hz`` [Hz] and ``first_ns`` / ``last_ns`` [ns]; the same
        by sensor time (each message's ``publish_time``, its ``header.stamp_ns``, which a lock-step or
        faster-than-real-time run advances at its own pace): ``sensor_start_ns`` / ``sensor_end_ns``,
        ``sensor_duration_s`` and per key ``sensor_rate_hz``; and ``damaged`` (why) when the file is
        cut short or torn, counted up to there.
    """
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    p = Path(path)
    f, indexed = _open_reader(p, any_profile=True)
    profile = indexed.get_header().profile
    f.seek(0)
    size = os.path.getsize(p)
    keys: dict[str, dict[str, Any]] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=size, unit="B", unit_scale=True, desc=p.name, file=sys.stderr, leave=False, disable=None
        )
    try:
        reader = NonSeekingReader(f, validate_crcs=False)
        last_pos = 0
        try:
            for schema, channel, record in reader.iter_messages(log_time_order=False):
                k = keys.get(channel.topic)
                if k is None:
                    k = keys[channel.topic] = {
                        "schema": schema.name if schema is not None else "",
                        "schema_encoding": schema.encoding if schema is not None else "",
                        "message_encoding": channel.message_encoding,
                        "messages": 0,
                        "payload_bytes": 0,
                        "first_ns": record.log_time,
                        "last_ns": record.log_time,
                        "sensor_first_ns": record.publish_time,
                        "sensor_last_ns": record.publish_time,
                    }
                k["messages"] += 1
                k["payload_bytes"] += len(record.data)
                k["first_ns"] = min(k["first_ns"], record.log_time)
                k["last_ns"] = max(k["last_ns"], record.log_time)
                k["sensor_first_ns"] = min(k["sensor_first_ns"], record.publish_time)
                k["sensor_last_ns"] = max(k["sensor_last_ns"], record.publish_time)
                if bar is not None and f.tell() != last_pos:
                    bar.update(f.tell() - last_pos)
                    last_pos = f.tell()
        except (McapError, ValueError, EOFError, OSError, struct.error) as exc:
            reason = _damage(exc)
            if not keys:
                raise RecordingError(
                    f"{p}: recording is damaged ({reason}); try `activevital recover {p}`"
                ) from None
            # a torn tail (recorder killed): report what was complete, and say so
            keys.setdefault("", {})["damaged"] = reason
    finally:
        if bar is not None:
            bar.close()
        f.close()
    damaged = keys.pop("", {}).get("damaged")
    start = min((k["first_ns"] for k in keys.values()), default=0)
    end = max((k["last_ns"] for k in keys.values()), default=0)
    duration = (end - start) / 1e9
    sensor_start = min((k["sensor_first_ns"] for k in keys.values()), default=0)
    sensor_end = max((k["sensor_last_ns"] for k in keys.values()), default=0)

    def rate(first_ns: int, last_ns: int, count: int) -> float | None:
        span = (last_ns - first_ns) / 1e9
        return round((count - 1) / span, 3) if span > 0 and count > 1 else None

    for k in keys.values():
        k["rate_hz"] = rate(k["first_ns"], k["last_ns"], k["messages"])
        k["sensor_rate_hz"] = rate(k.pop("sensor_first_ns"), k.pop("sensor_last_ns"), k["messages"])
        k["payload_bytes_per_s"] = round(k["payload_bytes"] / duration, 1) if duration > 0 else None
    out: dict[str, Any] = {
        "path": str(p),
        "profile": profile,
        "file_bytes": size,
        "messages": sum(k["messages"] for k in keys.values()),
        "start_ns": start,
        "end_ns": end,
        "duration_s": round(duration, 3),
        "sensor_start_ns": sensor_start,
        "sensor_end_ns": sensor_end,
        "sensor_duration_s": round((sensor_end - sensor_start) / 1e9, 3),
        "file_bytes_per_s": round(size / duration, 1) if duration > 0 else None,
        "keys": dict(sorted(keys.items())),
    }
    if damaged:
        out["damaged"] = damaged
    return out
