"""The codec: round trips of every message, clear errors for every kind of bad payload."""

from __future__ import annotations

import contextlib
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from activevital.common import codec
from activevital.common import messages as m
from activevital.common.errors import DecodeError, SchemaMismatchError

from .conftest import header, sample_messages


def _equal(a: m.Message, b: m.Message) -> bool:
    for name in type(a).model_fields:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


@pytest.mark.parametrize("message", sample_messages(), ids=lambda msg: type(msg).__name__)
def test_every_message_round_trips(message: m.Message) -> None:
    payload = codec.encode(message)
    assert codec.peek_schema(payload) == (message.schema_name, message.schema_version)
    assert _equal(codec.decode(payload, type(message)), message)
    assert _equal(codec.decode(payload), message)


def test_every_message_type_has_a_sample_and_units() -> None:
    assert {type(x) for x in sample_messages()} == set(m.ALL_MESSAGES)
    for cls in m.ALL_MESSAGES:
        assert cls.schema_name.startswith("activevital.")
        for name, info in cls.model_fields.items():
            if name != "header":
                assert info.description and info.description.startswith("["), (
                    f"{cls.__name__}.{name} lacks a unit"
                )


def test_arrays_travel_as_raw_bytes() -> None:
    frame = next(x for x in sample_messages() if isinstance(x, m.RadarFrame))
    payload = codec.encode(frame)
    assert frame.adc.tobytes() in payload
    assert len(payload) < frame.adc.nbytes + 400


def test_non_contiguous_and_big_endian_arrays_encode_as_their_values() -> None:
    base = np.arange(3 * 4 * 10, dtype=np.int16).reshape(3, 4, 10)
    strided, fortran, big = base[:, :, ::2], np.asfortranarray(base), base.astype(">i2")
    assert not strided.flags.c_contiguous and not fortran.flags.c_contiguous
    for adc in (strided, fortran, big, big[:, ::-1]):
        frame = m.RadarFrame(header=header(), config_id="x", frame_index=0, adc=adc)
        payload = codec.encode(frame)
        decoded = codec.decode(payload, m.RadarFrame)
        assert np.array_equal(decoded.adc, adc)
        assert decoded.adc.dtype.str == "<i2" and b"<i2" in payload
        assert len(payload) == len(codec.encode(frame.model_copy(update={"adc": np.array(adc)})))


def test_wrong_schema_is_refused_with_names() -> None:
    payload = codec.encode(m.EStop(header=header(), engaged=False))
    with pytest.raises(
        SchemaMismatchError, match=r"expected activevital\.RadarFrame v1, got activevital\.EStop v1"
    ):
        codec.decode(payload, m.RadarFrame)


def test_wrong_version_is_refused() -> None:
    payload = bytearray(codec.encode(m.EStop(header=header(), engaged=False)))
    n = payload[4]
    struct.pack_into("<H", payload, 5 + n, 99)
    with pytest.raises(SchemaMismatchError, match="v99"):
        codec.decode(bytes(payload), m.EStop)


def test_shape_that_disagrees_with_bytes_is_refused() -> None:
    frame = m.RadarFrame(header=header(), config_id="x", frame_index=0, adc=np.zeros((3, 2, 8), np.int16))
    payload = codec.encode(frame)
    with pytest.raises(DecodeError, match="needs 96 bytes"):
        codec.decode(payload[:-2], m.RadarFrame)
    with pytest.raises(DecodeError, match="trailing"):
        codec.decode(payload + b"\0\0", m.RadarFrame)


def test_nan_and_out_of_range_values_are_refused() -> None:
    payload = codec.encode(
        m.ArmState(header=header(), position_m=(1.0, 2.0, 3.0), yaw_rad=0.0, pitch_rad=0.0)
    )
    bad = payload.replace(b'"yaw_rad":0.0', b'"yaw_rad":NaN')
    with pytest.raises(DecodeError):
        codec.decode(bad, m.ArmState)
    with pytest.raises(ValueError):
        m.Header(stamp_ns=-1)
    wave = m.VitalsWaveform(
        header=header(),
        algorithm="a",
        window_start_ns=0,
        sample_rate_hz=20.0,
        breath_mm=np.zeros(4, np.float32),
        heart_mm=np.zeros(4, np.float32),
    )
    raw = bytearray(codec.encode(wave))
    raw[-4:] = np.array([np.nan], np.float32).tobytes()
    with pytest.raises(DecodeError, match="NaN"):
        codec.decode(bytes(raw), m.VitalsWaveform)


def test_truncated_payloads_raise_decode_error_at_every_length() -> None:
    for message in sample_messages():
        payload = codec.encode(message)
        for cut in sorted({0, 1, 4, 6, 7, 10, 20, len(payload) // 2, len(payload) - 1}):
            with pytest.raises(DecodeError):
                codec.decode(payload[:cut], type(message))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_only_ever_raise_decode_error(data: bytes) -> None:
    for prefix in (b"", codec.MAGIC, codec.encode(m.EStop(header=header(), engaged=True))[:20]):
        with contextlib.suppress(DecodeError):
            codec.decode(prefix + data)


def test_layout_cache_follows_a_change_of_shape_and_still_refuses_bad_payloads() -> None:
    # The decoder reuses the array layout of the last payload of a class when the descriptors match;
    # a new shape must be parsed afresh, and a payload cut or padded after a cached one still fails.
    small = m.RadarFrame(header=header(), config_id="x", frame_index=0, adc=np.ones((2, 3, 4), np.int16))
    large = m.RadarFrame(
        header=header(),
        config_id="x",
        frame_index=1,
        adc=np.arange(3 * 5 * 8, dtype=np.int16).reshape(3, 5, 8),
    )
    for frame in (small, large, small, small, large):
        assert _equal(codec.decode(codec.encode(frame), m.RadarFrame), frame)
    payload = codec.encode(large)
    codec.decode(payload, m.RadarFrame)  # now cached
    with pytest.raises(DecodeError, match=r"needs|trailing|truncated"):
        codec.decode(payload[:-2], m.RadarFrame)
    with pytest.raises(DecodeError, match="trailing"):
        codec.decode(payload + b"\0\0", m.RadarFrame)
    wrong_dtype = bytearray(payload)
    wrong_dtype[wrong_dtype.index(b"<i2")] = ord(">")
    with pytest.raises(DecodeError, match="not allowed"):
        codec.decode(bytes(wrong_dtype), m.RadarFrame)


def test_array_dtype_check_accepts_either_byte_order_and_refuses_others() -> None:
    adc = np.arange(24, dtype=np.int16).reshape(2, 3, 4)
    for ok in (adc, adc.astype(">i2"), adc.astype(np.uint16)):
        m.RadarFrame(header=header(), config_id="x", frame_index=0, adc=ok)
    with pytest.raises(ValueError, match="dtype float32 not allowed"):
        m.RadarFrame(header=header(), config_id="x", frame_index=0, adc=adc.astype(np.float32))
