"""TI mmWave .cfg parsing against real TI example configurations, with derived values computed by hand.

The four configurations are copied from TI's mmWave Industrial Toolbox 4.7.0 (public repository
topnav-dev/mmwave_industrial_toolbox_4_7_0): labs/vital_signs/68xx_vital_signs/parse/
xwr1642_profile_VitalSigns_20fps_Front.cfg, labs/vital_signs/14xx_vital_signs/gui/
profile_2d_VitalSigns_20fps.cfg, labs/traffic_monitoring/18xx_68xx_traffic_monitoring/chirp_configs/
18xx_traffic_monitoring_70m_MIMO_2D.cfg and chirps/images/Very+Fine+Motion+Detection/68xx_fine_motion.cfg.
"""

from __future__ import annotations

import pytest

from activevital.common.errors import ConfigError
from activevital.services.radar_ingest.drivers.ti_cfg import parse_ti_cfg, radar_config_from_cfg, read_ti_cfg

C = 299_792_458.0

XWR16XX_VITAL_SIGNS = """\
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 3 0
adcCfg 2 1
adcbufCfg -1 0 0 1 0
profileCfg 0 60.25 7 6 57 0 0 65 1 200 4000 0 0 40
chirpCfg 0 0 0 0 0 0 0 1
frameCfg 0 0 2 0 50 1 0
lowPower 0 1
guiMonitor 0 0 0 0 1
calibDcRangeSig -1 0 0 0 0
vitalSignsCfg 0.3 0.9 256 512 4 0.1 0.05 100000 300000
motionDetection 1 20 2.0 0
sensorStart
"""

XWR14XX_VITAL_SIGNS = """\
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 3 0
adcCfg 2 1
adcbufCfg 0 1 0 1
profileCfg 0 77 7 6 57 0 0 70 1 200 4000 0 0 48
chirpCfg 0 0 0 0 0 0 0 1
frameCfg 0 0 2 0 50 1 0
guiMonitor 0 0 0 0 1
vitalSignsCfg 0.3 1.0 256 512 4 0.1 0.05 100000 100000
motionDetection 1 20 3.0 0
sensorStart
"""

XWR18XX_TRAFFIC = """\
% ***************************************************************
% Created for Traffic Monitoring 18xx v2.0.x
% Frequency:77
% Platform:xWR18xx
% Range Resolution(m):0.366
% Maximum unambiguous Range(m):75.0
% Frame Duration(msec):50
% ***************************************************************
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 5 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
profileCfg 0 77 8 7 28 0 0 20 1 256 12500 0 0 48
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
frameCfg 0 1 64 0 50 1 0
lowPower 0 0
guiMonitor -1 1 0 0 0 0 0
cfarCfg -1 0 2 8 4 3 0 10 0
cfarCfg -1 1 0 4 2 3 1 12 0
clutterRemoval -1 1
bpmCfg -1 0 0 1
lvdsStreamCfg -1 0 0 0
compRangeBiasAndRxChanPhase 0.0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0
aoaFovCfg -1 -90 90 -90 90
sensorStart
"""

XWR68XX_FINE_MOTION = """\
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 5 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
lowPower 0 0
profileCfg 0 61 500 7 20 0 0 100 1 64 5333 0 0 48
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
frameCfg 0 1 64 0 120 1 0
guiMonitor -1 1 1 1 0 0 1
cfarCfg -1 0 2 8 4 3 0 1200 0
clutterRemoval -1 1
sensorStart
"""


def test_xwr16xx_vital_signs_derived_values() -> None:
    cfg = parse_ti_cfg(XWR16XX_VITAL_SIGNS, "vital.cfg")
    rc = radar_config_from_cfg(cfg, "xwr16xx")
    # slope 65 MHz/us = 65e12 Hz/s; 200 samples at 4 Msps -> 50 us -> B = 65e12 * 50e-6 = 3.25 GHz
    assert rc.slope_hz_per_s == pytest.approx(65e12)
    assert rc.sampled_bandwidth_hz == pytest.approx(3.25e9)
    # range resolution c / (2 B) = 299792458 / 6.5e9 = 0.0461219 m
    assert rc.range_bin_m == pytest.approx(0.0461219, rel=1e-6)
    # complex1x: R_max = fs c / (2 S) = 4e6 * 299792458 / 1.3e14 = 9.22438 m
    assert rc.complex_iq
    assert rc.max_range_m == pytest.approx(9.22438, rel=1e-5)
    # frameCfg 0 0 2 ... 50 ms: 1 chirp x 2 loops, 20 Hz; chirp repetition idle 7 + ramp 57 = 64 us
    assert rc.chirps_per_frame == 2
    assert rc.frame_rate_hz == pytest.approx(20.0)
    assert rc.chirp_repetition_s == pytest.approx(64e-6)
    assert (rc.num_rx, rc.num_tx, rc.adc_bits, rc.samples_per_chirp) == (4, 1, 16, 200)
    assert rc.adc_start_s == pytest.approx(6e-6)
    # centre of the sampled sweep: 60.25 GHz + 65e12 * (6 us + 25 us) = 62.265 GHz
    assert rc.center_frequency_hz == pytest.approx(62.265e9)
    assert rc.hpf_cutoff_hz == pytest.approx(175e3)
    assert cfg.sample_swap == 0
    assert "vitalSignsCfg 0.3 0.9 256 512 4 0.1 0.05 100000 300000" in cfg.other_commands


def test_xwr14xx_vital_signs_derived_values() -> None:
    cfg = parse_ti_cfg(XWR14XX_VITAL_SIGNS, "vital14.cfg")
    rc = radar_config_from_cfg(cfg, "xwr14xx")
    # B = 70e12 * 50e-6 = 3.5 GHz -> c / 7e9 = 0.0428275 m; R_max = 4e6 c / 1.4e14 = 8.56550 m
    assert rc.range_bin_m == pytest.approx(0.0428275, rel=1e-5)
    assert rc.max_range_m == pytest.approx(8.56550, rel=1e-5)
    assert rc.frame_rate_hz == pytest.approx(20.0)
    # the xWR14xx SDK 1.x adcbufCfg has no subFrameIdx: 0 (complex) 1 (Q in LSB) 0 1
    assert cfg.adcbuf is not None and cfg.adcbuf.sub_frame_idx == -1 and cfg.sample_swap == 1
    assert rc.model == "xWR14xx"


def test_xwr18xx_traffic_monitoring_mimo_derived_values() -> None:
    cfg = parse_ti_cfg(XWR18XX_TRAFFIC, "traffic.cfg")
    rc = radar_config_from_cfg(cfg, "xwr18xx")
    # B = 20e12 * 256 / 12.5e6 = 409.6 MHz -> c / 819.2e6 = 0.365958 m (the file's header: 0.366 m)
    assert rc.range_bin_m == pytest.approx(0.365958, rel=1e-5)
    # R_max = 12.5e6 c / (2 * 20e12) = 93.6851 m (the header's 75 m is TI's 80 % of it)
    assert rc.max_range_m == pytest.approx(93.6851, rel=1e-5)
    # chirps 0..1 x 64 loops = 128 chirps; chirp 0 on TX1 (mask 1), chirp 1 on TX3 (mask 4): 2 TX
    assert rc.chirps_per_frame == 128
    assert rc.num_tx == 2
    assert rc.chirp_repetition_s == pytest.approx(36e-6)
    assert rc.frame_rate_hz == pytest.approx(20.0)
    assert cfg.lvds is not None and cfg.lvds.data_fmt == 0


def test_xwr68xx_fine_motion_derived_values() -> None:
    cfg = parse_ti_cfg(XWR68XX_FINE_MOTION, "fine.cfg")
    rc = radar_config_from_cfg(cfg, "xwr68xx")
    # B = 100e12 * 64 / 5.333e6 = 1.2000750 GHz -> c / 2.400150e9 = 0.124905 m
    assert rc.range_bin_m == pytest.approx(0.124905, rel=1e-5)
    # R_max = 5.333e6 c / 2e14 = 7.99396 m
    assert rc.max_range_m == pytest.approx(7.99396, rel=1e-5)
    # 120 ms frames: 8.333 Hz; 128 chirps from 2 TX
    assert rc.frame_rate_hz == pytest.approx(1 / 0.120)
    assert (rc.chirps_per_frame, rc.num_tx, rc.num_rx) == (128, 2, 4)


def test_real_adc_halves_max_range() -> None:
    cfg = parse_ti_cfg(
        XWR16XX_VITAL_SIGNS.replace("adcCfg 2 1", "adcCfg 2 0").replace(
            "adcbufCfg -1 0 0 1 0", "adcbufCfg -1 1 0 1 0"
        )
    )
    rc = radar_config_from_cfg(cfg, "xwr16xx")
    assert not rc.complex_iq
    assert rc.max_range_m == pytest.approx(9.22438 / 2, rel=1e-5)


def test_read_ti_cfg_from_file(tmp_path) -> None:
    path = tmp_path / "vital.cfg"
    path.write_text(XWR16XX_VITAL_SIGNS)
    assert read_ti_cfg(path).source == str(path)
    with pytest.raises(ConfigError, match=r"missing\.cfg"):
        read_ti_cfg(tmp_path / "missing.cfg")


@pytest.mark.parametrize(
    ("replace", "by", "match"),
    [
        (
            "profileCfg 0 60.25 7 6 57 0 0 65 1 200 4000 0 0 40",
            "profileCfg 0 60.25 7 6 57 0 0 65 1 200 4000 0 0",
            r"bad\.cfg:7: profileCfg: expected 14 values .*<rxGain>.*got 13",
        ),
        (
            "frameCfg 0 0 2 0 50 1 0",
            "frameCfg 0 0 two 0 50 1 0",
            r"bad\.cfg:9: frameCfg <numLoops>: expected an integer, got 'two'",
        ),
        (
            "channelCfg 15 3 0",
            "channelCfg 0 3 0",
            r"bad\.cfg:4: channelCfg <rxChannelEn>: expected a bit mask",
        ),
        ("adcCfg 2 1", "adcCfg 3 1", r"bad\.cfg:5: adcCfg <numADCBits>: expected 0 \(12\)"),
        (
            "chirpCfg 0 0 0 0 0 0 0 1",
            "chirpCfg 0 0 1 0 0 0 0 1",
            r"bad\.cfg:8: chirpCfg <profileId>: profile 1 has no profileCfg",
        ),
        (
            "frameCfg 0 0 2 0 50 1 0",
            "frameCfg 0 1 2 0 50 1 0",
            r"bad\.cfg:9: frameCfg uses chirp 1 but no chirpCfg",
        ),
        (
            "chirpCfg 0 0 0 0 0 0 0 1",
            "chirpCfg 0 0 0 0 5 0 0 1",
            r"bad\.cfg:8: chirpCfg: expected <startFreqVar>",
        ),
        ("channelCfg 15 3 0\n", "", r"bad\.cfg: no channelCfg line"),
        ("dfeDataOutputMode 1", "dfeDataOutputMode 3", r"bad\.cfg: dfeDataOutputMode 3: expected 1"),
        (
            "profileCfg 0 60.25 7 6 57 0 0 65 1 200 4000 0 0 40",
            "profileCfg 0 60.25 7 6 50 0 0 65 1 200 4000 0 0 40",
            r"bad\.cfg:7: profileCfg: expected <adcStartTime> \+ <numAdcSamples>/<digOutSampleRate>",
        ),
    ],
)
def test_bad_lines_name_file_line_command_and_expectation(replace: str, by: str, match: str) -> None:
    assert replace in XWR16XX_VITAL_SIGNS
    with pytest.raises(ConfigError, match=match):
        parse_ti_cfg(XWR16XX_VITAL_SIGNS.replace(replace, by), "bad.cfg")


def test_unknown_device_is_refused() -> None:
    cfg = parse_ti_cfg(XWR16XX_VITAL_SIGNS, "vital.cfg")
    with pytest.raises(ConfigError, match="xwr22xx"):
        radar_config_from_cfg(cfg, "xwr22xx")
