"""DCA1000 LVDS sample layouts of the TI families, and DCA1000 .bin capture files."""

from __future__ import annotations

import numpy as np
import pytest

from activevital.common.errors import ConfigError, DriverError
from activevital.services.radar_ingest.drivers.dca1000 import read_dca1000_bin
from activevital.services.radar_ingest.drivers.ti_cfg import parse_ti_cfg
from activevital.services.radar_ingest.drivers.ti_layout import frame_bytes, pack_frame, unpack_frame


def make_cfg(
    rx_mask: int = 15,
    samples: int = 64,
    loops: int = 4,
    complex_iq: bool = True,
    swap: int = 0,
    device: str = "xwr16xx",
):
    """A small frame-mode .cfg in the mmWave SDK's command syntax."""
    adcbuf = (
        f"adcbufCfg {0 if complex_iq else 1} {swap} 1 1"
        if device == "xwr14xx"
        else f"adcbufCfg -1 {0 if complex_iq else 1} {swap} 1 1"
    )
    return parse_ti_cfg(
        "\n".join(
            [
                "dfeDataOutputMode 1",
                f"channelCfg {rx_mask} 1 0",
                f"adcCfg 2 {1 if complex_iq else 0}",
                adcbuf,
                f"profileCfg 0 60 7 6 {6 + samples / 4 + 1} 0 0 30 1 {samples} 4000 0 0 30",
                "chirpCfg 0 0 0 0 0 0 0 1",
                f"frameCfg 0 0 {loops} 0 50 1 0",
                "lvdsStreamCfg -1 0 1 0",
            ]
        ),
        "small.cfg",
    )


def words(values: list[int]) -> bytes:
    return np.asarray(values, dtype="<i2").tobytes()


@pytest.mark.parametrize("device", ["xwr14xx", "xwr16xx", "xwr18xx", "xwr68xx"])
@pytest.mark.parametrize("complex_iq", [True, False])
@pytest.mark.parametrize("swap", [0, 1])
@pytest.mark.parametrize("rx_mask", [0b1111, 0b0101, 0b0001])
def test_pack_unpack_round_trip(device: str, complex_iq: bool, swap: int, rx_mask: int) -> None:
    cfg = make_cfg(rx_mask=rx_mask, samples=18, loops=3, complex_iq=complex_iq, swap=swap, device=device)
    iq = 2 if complex_iq else 1
    cube = np.random.default_rng(rx_mask).integers(
        -32768, 32767, size=(cfg.num_rx, 3, 18 * iq), dtype=np.int16
    )
    raw = pack_frame(cube, cfg, device)
    lanes = 4 if device == "xwr14xx" else cfg.num_rx
    assert len(raw) == frame_bytes(cfg, device) == 2 * lanes * 3 * 18 * iq
    back = unpack_frame(raw, cfg, device)
    assert back.dtype == np.int16 and back.shape == cube.shape
    np.testing.assert_array_equal(back, cube)
    np.testing.assert_array_equal(unpack_frame(np.frombuffer(raw, "<i2"), cfg, device), cube)


def test_xwr16xx_complex_two_i_then_two_q() -> None:
    # one receiver, one chirp, 2 samples: words [I0 I1 Q0 Q1]
    cfg = make_cfg(rx_mask=1, samples=2, loops=1)
    raw = bytes.fromhex("0100 0200 fdff fcff")  # 1, 2, -3, -4 little-endian
    np.testing.assert_array_equal(unpack_frame(raw, cfg, "xwr16xx")[0, 0], [1, -3, 2, -4])
    # SampleSwap 1 (Q in LSB): the same words are [Q0 Q1 I0 I1]
    swapped = make_cfg(rx_mask=1, samples=2, loops=1, swap=1)
    np.testing.assert_array_equal(unpack_frame(raw, swapped, "xwr68xx")[0, 0], [-3, 1, -4, 2])


def test_xwr16xx_real_receivers_one_after_another_per_chirp() -> None:
    cfg = make_cfg(rx_mask=0b11, samples=2, loops=2, complex_iq=False)
    adc = unpack_frame(words([1, 2, 3, 4, 5, 6, 7, 8]), cfg, "xwr18xx")
    np.testing.assert_array_equal(adc[0], [[1, 2], [5, 6]])  # rx0: chirp 0, chirp 1
    np.testing.assert_array_equal(adc[1], [[3, 4], [7, 8]])


def test_xwr14xx_complex_lanes_interleave_i_then_q() -> None:
    # receivers 0 and 2 on lanes 0 and 2; lanes 1 and 3 carry zeros
    cfg = make_cfg(rx_mask=0b0101, samples=2, loops=1, device="xwr14xx")
    raw = words([10, 0, 30, 0, 11, 0, 31, 0, 12, 0, 32, 0, 13, 0, 33, 0])
    adc = unpack_frame(raw, cfg, "xwr14xx")
    np.testing.assert_array_equal(adc[:, 0], [[10, 11, 12, 13], [30, 31, 32, 33]])


def test_xwr14xx_real_four_lanes_per_sample_time() -> None:
    cfg = make_cfg(rx_mask=0b0011, samples=2, loops=1, complex_iq=False, device="xwr14xx")
    adc = unpack_frame(words([1, 2, 0, 0, 3, 4, 0, 0]), cfg, "xwr14xx")
    np.testing.assert_array_equal(adc[:, 0], [[1, 3], [2, 4]])


def test_complex_convention_views_as_complex64() -> None:
    cfg = make_cfg(rx_mask=1, samples=2, loops=1)
    adc = unpack_frame(bytes.fromhex("0100 0200 fdff fcff"), cfg, "xwr16xx")
    np.testing.assert_array_equal(adc.astype(np.float32).view(np.complex64)[0, 0], [1 - 3j, 2 - 4j])


def test_lvds_stream_off_or_with_headers_is_refused() -> None:
    text_off = "\n".join(
        [
            "dfeDataOutputMode 1",
            "channelCfg 15 1 0",
            "adcCfg 2 1",
            "profileCfg 0 60 7 6 30 0 0 30 1 64 4000 0 0 30",
            "chirpCfg 0 0 0 0 0 0 0 1",
            "frameCfg 0 0 4 0 50 1 0",
            "lvdsStreamCfg -1 0 0 0",
        ]
    )
    with pytest.raises(ConfigError, match=r"off\.cfg:7: lvdsStreamCfg <dataFmt>: expected 1"):
        unpack_frame(b"", parse_ti_cfg(text_off, "off.cfg"), "xwr16xx")
    with pytest.raises(ConfigError, match=r"<enableHeader>: expected 0"):
        unpack_frame(
            b"",
            parse_ti_cfg(text_off.replace("lvdsStreamCfg -1 0 0 0", "lvdsStreamCfg -1 1 1 0"), "hdr.cfg"),
            "xwr16xx",
        )


def test_wrong_frame_size_is_refused() -> None:
    cfg = make_cfg()
    with pytest.raises(DriverError, match=r"small\.cfg: frame of 10 bytes: expected 4096 bytes"):
        unpack_frame(b"\0" * 10, cfg, "xwr16xx")


def test_read_bin_and_continuation_files(tmp_path) -> None:
    cfg = make_cfg(samples=16, loops=2)
    rng = np.random.default_rng(3)
    cubes = [rng.integers(-500, 500, size=(4, 2, 32), dtype=np.int16) for _ in range(5)]
    stream = b"".join(pack_frame(c, cfg, "xwr16xx") for c in cubes)
    (tmp_path / "adc_data.bin").write_bytes(stream)
    got = list(read_dca1000_bin(tmp_path / "adc_data.bin", cfg, "xwr16xx"))
    assert len(got) == 5
    for a, b in zip(got, cubes, strict=True):
        np.testing.assert_array_equal(a, b)
    # a capture split mid-frame over _Raw_0.bin and _Raw_1.bin
    cut = len(stream) // 2 + 7
    (tmp_path / "cap_Raw_0.bin").write_bytes(stream[:cut])
    (tmp_path / "cap_Raw_1.bin").write_bytes(stream[cut:])
    got = list(read_dca1000_bin(tmp_path / "cap_Raw_0.bin", cfg, "xwr16xx"))
    np.testing.assert_array_equal(np.stack(got), np.stack(cubes))


def test_truncated_bin_names_file_and_sizes(tmp_path) -> None:
    cfg = make_cfg(samples=16, loops=2)
    size = frame_bytes(cfg, "xwr16xx")  # 4 rx * 2 chirps * 16 samples * 2 (I/Q) * 2 B = 512
    path = tmp_path / "adc_data.bin"
    path.write_bytes(b"\0" * (3 * size + 100))
    with pytest.raises(
        DriverError,
        match=r"adc_data\.bin: 1636 bytes is not a whole number of frames: expected a multiple of the frame size 512 bytes",
    ):
        read_dca1000_bin(path, cfg, "xwr16xx")
    assert len(list(read_dca1000_bin(path, cfg, "xwr16xx", allow_partial=True))) == 3
    with pytest.raises(DriverError, match=r"missing\.bin: cannot read"):
        read_dca1000_bin(tmp_path / "missing.bin", cfg, "xwr16xx")
    (tmp_path / "empty.bin").write_bytes(b"")
    with pytest.raises(DriverError, match=r"empty\.bin: empty capture"):
        read_dca1000_bin(tmp_path / "empty.bin", cfg, "xwr16xx")
