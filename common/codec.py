"""The one wire format: JSON metadata plus raw array bytes.

Layout of an encoded message (all integers little-endian)::

    b"AVM1"
    u8  n = len(schema name) | n bytes schema name (ASCII) | u16 schema version
    u32 m = len(metadata)    | m bytes metadata: the model's non-array fields as UTF-8 JSON,
                               each array field holding its index into the array list
    u8  k = number of arrays
    k x ( u8 len(dtype) | dtype string, e.g. "<i2" | u8 ndim | ndim x u32 dims )
    the k arrays' bytes, C order, one after another

Schema name and version sit before the JSON so a wrong schema is refused before anything is parsed.
Decoding checks the magic, the schema, that each array's stated shape matches its bytes and that no
bytes are left over, then validates the model in one pass (finite floats, ranges, dtypes); any failure
is a :class:`DecodeError` that says what was wrong. Decoded arrays are read-only views of the payload.
"""

from __future__ import annotations

import struct
from typing import Any, TypeVar

import numpy as np
from pydantic import ValidationError

from .errors import DecodeError, SchemaMismatchError
from .messages import MESSAGES_BY_SCHEMA, Message, array_fields

MAGIC = b"AVM1"
MAX_ARRAY_DIMS = 8

M = TypeVar("M", bound=Message)

_U8 = struct.Struct("<B")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
# descriptor bytes -> (dtype, its str, its item size): read once here, not from numpy per message
_DTYPES = {
    np.dtype(d).str.encode(): (np.dtype(d), np.dtype(d).str, np.dtype(d).itemsize)
    for d in ("u1", "i1", "<u2", "<i2", "<u4", "<i4", "<u8", "<i8", "<f4", "<f8", "<c8", "<c16")
}
_DIMS = [f"<{n}I" for n in range(MAX_ARRAY_DIMS + 1)]
_BY_SCHEMA_BYTES = {name.encode("ascii"): cls for name, cls in MESSAGES_BY_SCHEMA.items()}
_class_prefix: dict[type[Message], tuple[bytes, dict[str, bool], bytes, tuple[str, ...]]] = {}
_descriptor_cache: dict[tuple[str, tuple[int, ...]], bytes] = {}
# Per class: (descriptor bytes incl. the array count, parsed layout, bytes from the count to the end).
_Layout = list[tuple[np.dtype, str, tuple[int, ...], int, int]]
_layout_cache: dict[type[Message], tuple[bytes, _Layout, int]] = {}


def _prefix_for(cls: type[Message]) -> tuple[bytes, dict[str, bool], bytes, tuple[str, ...]]:
    cached = _class_prefix.get(cls)
    if cached is None:
        name = cls.schema_name.encode("ascii")
        names = array_fields(cls)
        placeholders = ",".join(f'"{n}":{i}' for i, n in enumerate(names)).encode()
        prefix = MAGIC + _U8.pack(len(name)) + name + _U16.pack(cls.schema_version)
        cached = (prefix, dict.fromkeys(names, True), placeholders, names)
        _class_prefix[cls] = cached
    return cached


def _descriptor(dtype_str: str, shape: tuple[int, ...]) -> bytes:
    key = (dtype_str, shape)
    cached = _descriptor_cache.get(key)
    if cached is None:
        dtype = dtype_str.encode()
        ndim = len(shape)
        cached = _U8.pack(len(dtype)) + dtype + _U8.pack(ndim) + struct.pack(_DIMS[ndim], *shape)
        if len(_descriptor_cache) < 4096:
            _descriptor_cache[key] = cached
    return cached


def encode(message: Message) -> bytes:
    """Encode ``message``: JSON for the fields, raw bytes for the arrays (no base64, no JSON lists)."""
    prefix, exclude, placeholders, names = _prefix_for(type(message))
    if not names:
        meta = message.__pydantic_serializer__.to_json(message)
        return b"".join((prefix, _U32.pack(len(meta)), meta, b"\x00"))
    meta = message.__pydantic_serializer__.to_json(message, exclude=exclude)
    meta = meta[:-1] + (b"," if len(meta) > 2 else b"") + placeholders + b"}"
    parts: list[bytes] = [prefix, _U32.pack(len(meta)), meta, _U8.pack(len(names))]
    arrays: list[Any] = []  # ndarrays: buffers to bytes.join, which their stubs do not declare
    # As few numpy attributes as possible: on a latency-bound bus each message meets a cold core, where
    # every one of them costs microseconds (`activevital bench bus`). The array itself is the buffer.
    for name in names:
        value: np.ndarray = getattr(message, name)
        dtype_str = value.dtype.str
        if dtype_str[0] == ">":
            value = value.astype(value.dtype.newbyteorder("<"))
            dtype_str = value.dtype.str
        parts.append(_descriptor(dtype_str, value.shape))
        arrays.append(value)
    try:
        return b"".join([*parts, *arrays])
    except TypeError:  # an array that is not C-contiguous exposes no flat buffer: copy it into C order
        contiguous: list[Any] = [np.ascontiguousarray(a) for a in arrays]
        return b"".join([*parts, *contiguous])


def peek_schema(payload: bytes | bytearray | memoryview) -> tuple[str, int]:
    """The (schema name, version) of an encoded payload, without decoding the rest."""
    data = bytes(payload)
    name, version, _ = _read_schema(data)
    try:
        return name.decode("ascii"), version
    except UnicodeDecodeError:
        raise DecodeError("schema name is not ASCII") from None


def decode(payload: bytes | bytearray | memoryview, expected: type[M] | None = None) -> M:
    """Decode bytes produced by :func:`encode`.

    Parameters
    ----------
    payload
        The encoded message.
    expected
        The message class the caller wants; a payload of another schema name or version raises
        :class:`SchemaMismatchError`. ``None`` accepts any known schema.
    """
    data = payload if type(payload) is bytes else bytes(payload)
    if expected is not None:
        # The bus's case: one comparison checks magic, schema name and version at once; only a payload
        # that fails it is parsed field by field, to say what is wrong with it.
        prefix, _, _, names = _class_prefix.get(expected) or _prefix_for(expected)
        if data.startswith(prefix):
            return _decode_body(data, expected, len(prefix), names)
    name, version, offset = _read_schema(data)
    cls = expected if expected is not None else _BY_SCHEMA_BYTES.get(name)
    if cls is None:
        raise SchemaMismatchError(f"unknown schema {name.decode('ascii', 'replace')!r}")
    prefix, _, _, names = _prefix_for(cls)
    if data[: len(prefix)] != prefix:
        raise SchemaMismatchError(
            f"expected {cls.schema_name} v{cls.schema_version}, got {name.decode('ascii', 'replace')} v{version}"
        )
    return _decode_body(data, cls, offset, names)  # type: ignore[return-value]


def _decode_body(data: bytes, cls: type[M], offset: int, names: tuple[str, ...]) -> M:
    """Decode what follows the schema prefix (which ends at ``offset``) of ``data`` as ``cls``."""
    size = len(data)
    try:
        (meta_len,) = _U32.unpack_from(data, offset)
        offset += 4
        if offset + meta_len >= size:
            raise DecodeError(
                f"{cls.schema_name}: metadata length {meta_len} exceeds the payload of {size} bytes"
            )
        meta = data[offset : offset + meta_len]
        offset += meta_len
        # Fast path: a stream's frames repeat the array descriptors of the one before (same dtypes and
        # shapes), so the parsed layout of the last payload of this class is reused when its descriptor
        # bytes match exactly. It saves a few microseconds per message, which weigh 3-4x more in a
        # latency-bound exchange where each message arrives on a cold core (`activevital bench bus`).
        cached = _layout_cache.get(cls)
        if cached is not None and data.startswith(cached[0], offset) and size - offset == cached[2]:
            layout = cached[1]
            offset += len(cached[0])
        else:
            start = offset
            layout = _read_layout(cls, data, offset, len(names))
            offset = layout[-1][4] if layout else offset + 1
            descriptors = data[start:offset]
            nbytes_total = sum(nbytes for _, _, _, nbytes, _ in layout)
            if size - offset == nbytes_total:
                _layout_cache[cls] = (descriptors, layout, len(descriptors) + nbytes_total)
    except (struct.error, IndexError):
        raise DecodeError(f"{cls.schema_name}: payload of {size} bytes is truncated in its header") from None
    # (array, dtype str, ndim): the validator checks the descriptor's strings, not numpy attributes
    arrays: list[tuple[np.ndarray, str, int]] = []
    for dtype, dtype_str, shape, nbytes, _ in layout:
        if offset + nbytes > size:
            raise DecodeError(
                f"{cls.schema_name}: array {dtype.name}{list(shape)} needs {nbytes} bytes, {size - offset} remain"
            )
        try:
            # One read-only view of the payload in the final shape (frombuffer + reshape made two).
            arrays.append((np.ndarray(shape, dtype, data, offset), dtype_str, len(shape)))
        except ValueError:  # an empty array whose other dimensions multiply past numpy's limit
            raise DecodeError(f"{cls.schema_name}: array shape {list(shape)} is too large") from None
        offset += nbytes
    if offset != size:
        raise DecodeError(f"{cls.schema_name}: {size - offset} trailing bytes after the arrays")
    try:
        return cls.__pydantic_validator__.validate_json(meta, context={"arrays": arrays} if arrays else None)
    except ValidationError as exc:
        raise DecodeError(f"{cls.schema_name}: {_summarise(exc)}") from None


def _read_layout(cls: type[Message], data: bytes, offset: int, expected_count: int) -> _Layout:
    """Parse the array count and descriptors at ``offset``: (dtype, its str, shape, byte count, end
    offset) per array."""
    count = data[offset]
    offset += 1
    if count != expected_count:
        raise DecodeError(f"{cls.schema_name}: expected {expected_count} arrays, got {count}")
    layout = []
    for _ in range(count):
        dlen = data[offset]
        known = _DTYPES.get(data[offset + 1 : offset + 1 + dlen])
        if known is None:
            raise DecodeError(
                f"{cls.schema_name}: array dtype {data[offset + 1 : offset + 1 + dlen]!r} is not allowed"
            )
        offset += 1 + dlen
        ndim = data[offset]
        if ndim > MAX_ARRAY_DIMS:
            raise DecodeError(f"{cls.schema_name}: array with {ndim} dimensions (at most {MAX_ARRAY_DIMS})")
        shape = struct.unpack_from(_DIMS[ndim], data, offset + 1)
        offset += 1 + 4 * ndim
        n = 1
        for dim in shape:
            n *= dim
        layout.append((known[0], known[1], shape, n * known[2], offset))
    return layout


def _read_schema(data: bytes) -> tuple[bytes, int, int]:
    if len(data) < 7 or data[:4] != MAGIC:
        raise DecodeError(f"not an ActiveVital message (bad magic or only {len(data)} bytes)")
    n = data[4]
    if len(data) < 7 + n:
        raise DecodeError(f"payload of {len(data)} bytes ends inside the schema name")
    (version,) = _U16.unpack_from(data, 5 + n)
    return data[5 : 5 + n], version, 7 + n


def _summarise(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "(root)"
        parts.append(f"{loc}: {err['msg']}")
    more = exc.error_count() - len(parts)
    return "; ".join(parts) + (f" (+{more} more)" if more > 0 else "")
