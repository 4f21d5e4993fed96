"""A minimal OMG CDR (XCDR1, "plain CDR") writer and reader: what ROS 2 puts on the wire.

A serialised ROS 2 message, as DDS, ``zenoh-bridge-ros2dds`` and ``rmw_zenoh`` carry it, is a 4-byte
encapsulation header followed by the CDR body [S: OMG DDS-XTypes 1.3, 7.4.3.4 and 7.6.2; OMG CORBA
3.3 part 2, 9.3 "CDR"]:

- header ``00 01 00 00`` for CDR little-endian (``00 00 00 00`` big-endian), the last two bytes
  being options (zero);
- every primitive aligned to its own size (``float64`` to 8) counted from the first body byte, i.e.
  just after the header, padding bytes zero;
- a string as a ``uint32`` length that counts the terminating NUL, the bytes, then the NUL;
- nested structures flattened field by field in declaration order, with no padding of their own.
"""

from __future__ import annotations

import struct

from activevital.common.errors import DecodeError

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
ENCAPSULATION_CDR_BE = b"\x00\x00\x00\x00"
HEADER_BYTES = 4


class CdrWriter:
    """Builds one little-endian CDR payload, header included."""

    def __init__(self) -> None:
        self._body = bytearray()

    def _align(self, size: int) -> None:
        self._body.extend(b"\x00" * (-len(self._body) % size))

    def int32(self, value: int) -> None:
        """Append a signed 32-bit integer."""
        self._align(4)
        self._body.extend(struct.pack("<i", value))

    def uint32(self, value: int) -> None:
        """Append an unsigned 32-bit integer."""
        self._align(4)
        self._body.extend(struct.pack("<I", value))

    def float64(self, value: float) -> None:
        """Append an IEEE-754 double (aligned to 8)."""
        self._align(8)
        self._body.extend(struct.pack("<d", value))

    def string(self, value: str) -> None:
        """Append a string: length with the NUL, UTF-8 bytes, NUL."""
        data = value.encode("utf-8")
        if b"\x00" in data:
            raise ValueError("a CDR string cannot hold a NUL character")
        self.uint32(len(data) + 1)
        self._body.extend(data + b"\x00")

    def payload(self) -> bytes:
        """The encapsulation header and the body written so far."""
        return ENCAPSULATION_CDR_LE + bytes(self._body)


class CdrReader:
    """Reads one CDR payload (either byte order), checking every bound; errors are DecodeError."""

    def __init__(self, payload: bytes) -> None:
        data = bytes(payload)
        if len(data) < HEADER_BYTES:
            raise DecodeError(f"CDR payload of {len(data)} B is shorter than its 4-byte header")
        if data[:2] == ENCAPSULATION_CDR_LE[:2]:
            self._order = "<"
        elif data[:2] == ENCAPSULATION_CDR_BE[:2]:
            self._order = ">"
        else:
            raise DecodeError(f"CDR encapsulation {data[:2].hex()} is not plain CDR (0000 or 0001)")
        self._body = data[HEADER_BYTES:]
        self._at = 0

    def _take(self, size: int, what: str) -> bytes:
        self._at += -self._at % size if size in (2, 4, 8) else 0
        end = self._at + size
        if end > len(self._body):
            raise DecodeError(f"CDR payload ends inside {what} at body byte {self._at}")
        chunk = self._body[self._at : end]
        self._at = end
        return chunk

    def int32(self) -> int:
        """Read a signed 32-bit integer."""
        return struct.unpack(self._order + "i", self._take(4, "an int32"))[0]

    def uint32(self) -> int:
        """Read an unsigned 32-bit integer."""
        return struct.unpack(self._order + "I", self._take(4, "a uint32"))[0]

    def float64(self) -> float:
        """Read a double."""
        return struct.unpack(self._order + "d", self._take(8, "a float64"))[0]

    def string(self) -> str:
        """Read a string (length counts the NUL; a zero length is read as empty)."""
        length = self.uint32()
        if length == 0:
            return ""
        end = self._at + length
        if end > len(self._body):
            raise DecodeError(f"CDR string of {length} B runs past the payload end")
        raw = self._body[self._at : end]
        self._at = end
        if raw[-1:] != b"\x00":
            raise DecodeError("CDR string is not NUL-terminated")
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError as error:
            raise DecodeError(f"CDR string is not UTF-8: {error}") from error

    def finish(self) -> None:
        """Check that only alignment padding (fewer than 8 zero bytes) is left."""
        rest = self._body[self._at :]
        if len(rest) >= 8 or rest.strip(b"\x00"):
            raise DecodeError(f"{len(rest)} unexpected bytes after the CDR message")
