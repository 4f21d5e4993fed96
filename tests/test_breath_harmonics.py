"""``bench breath-harmonics``: two real recordings' breathing harmonics beside the simulator's.

The real rows come from ``../shared/data/bgt60tr13c-breathing`` and ``../shared/data/slowtime-iq/br1.csv``
(no reference sensor: they are measurements of the recordings, not errors). The simulated rows are
SIMULATED, development seed 1000, 6 static subjects of 19.8 s.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from activevital.common.errors import ConfigError
from activevital.evaluation import breath_harmonics as bh

from .conftest import shared_or_skip


def test_a_known_breath_shape_gives_its_harmonics() -> None:
    # 14 /min with a 2nd harmonic at -20 dB and a 4th at -30 dB, sampled like the real recording
    fs, f0 = 12.94, 14.0 / 60.0
    t = np.arange(256) / fs
    x = (
        3.0 * np.cos(2 * np.pi * f0 * t)
        + 0.3 * np.cos(4 * np.pi * f0 * t)
        + 0.095 * np.cos(8 * np.pi * f0 * t)
    )
    levels = bh.harmonic_levels_db(x, fs)
    assert levels["rate_per_min"] == pytest.approx(14.0, abs=0.2)
    assert levels["h2_db"] == pytest.approx(-20.0, abs=1.0)
    assert levels["h4_db"] == pytest.approx(-30.0, abs=1.5)
    assert levels["h3_db"] < -45.0  # nothing there but the window's sidelobes


def test_without_the_recording_the_error_says_where_it_should_be(tmp_path) -> None:
    with pytest.raises(ConfigError, match="is not there"):
        bh.real_levels(tmp_path / "missing")
    with pytest.raises(ConfigError, match=r"slow-time recording .* is not there"):
        bh.slowtime_levels(tmp_path / "missing.csv")


def test_a_slow_time_file_is_measured_stretch_by_stretch(tmp_path) -> None:
    # 100 s at 50 Hz in the radarmimo layout: 16 /min with a 2nd harmonic at -20 dB and a 4th at -30
    # dB, seen by a 60 GHz radar as the phase of a circle around a static echo
    fs, f0 = bh.SLOWTIME_FS_HZ, 16.0 / 60.0
    t = np.arange(5000) / fs
    d_m = 1e-3 * (
        2.0 * np.cos(2 * np.pi * f0 * t)
        + 0.2 * np.cos(4 * np.pi * f0 * t)
        + 0.063 * np.cos(8 * np.pi * f0 * t)
    )
    iq = 0.4 + 0.3j + 0.05 * np.exp(-4j * np.pi * d_m / (299_792_458.0 / 60e9))
    columns = np.zeros((t.size, 14))
    columns[:, 0::2] = t[:, None]
    columns[:, 1], columns[:, 3] = iq.real, iq.imag
    path = tmp_path / "br.csv"
    names = ("DDS Data [I]", "DDS Data [Q]", "Envelop", "Wrapped Angle", "Phase Unwrap", "Breathing", "Heart")
    header = ",".join(f"{name}_{xy}" for name in names for xy in "xy")
    np.savetxt(path, columns, delimiter=",", header=header, comments="")
    stretches = bh.slowtime_levels(path)
    assert [row["start_s"] for row in stretches] == pytest.approx([0.0, 19.8, 39.6, 59.4, 79.2])
    for row in stretches:
        assert row["rate_per_min"] == pytest.approx(16.0, abs=0.3)
        assert row["fundamental_mm"] == pytest.approx(2.0, rel=0.05)
        assert row["h2_db"] == pytest.approx(-20.0, abs=1.0)
        assert row["h4_db"] == pytest.approx(-30.0, abs=1.5)


@pytest.mark.slow
def test_the_simulated_breaths_carry_heart_band_harmonics_like_the_real_person() -> None:
    folder = shared_or_skip("data/bgt60tr13c-breathing")
    slowtime = shared_or_skip("data/slowtime-iq/br1.csv")
    result = bh.run(subjects=6, seed=1000, workers=1, folder=folder, slowtime=slowtime)
    json.dumps(result)  # the command prints it
    assert len(result["real"]) == 3  # one row per receiver
    for row in result["real"]:
        assert 13.5 <= row["rate_per_min"] <= 15.5  # the folder's README: 14.4-14.6 /min
        assert row["h2_db"] < -10.0 and row["h7_db"] < row["h2_db"]
    by_k = {c["harmonic"]: c for c in result["comparison"]}
    # The harmonics that fall into the heart band: the simulator's breaths are neither far richer nor far
    # poorer in them than this person's (a sinusoidal or a kinked breath model lands outside 10 dB).
    for k in (4, 5, 6):
        assert abs(by_k[k]["sim_minus_real_db"]) <= 10.0, by_k[k]
    # The second recording, five stretches of 19.8 s of 100 s: breathing at 14-22 /min, and the
    # simulator within 10 dB of it on the same harmonics (poorer in them, by 3-9 dB at seed 1000)
    assert len(result["slowtime"]) == 5
    assert all(12.0 <= row["rate_per_min"] <= 24.0 for row in result["slowtime"])
    for k in (4, 5, 6):
        assert abs(by_k[k]["sim_minus_slowtime_db"]) <= 10.0, by_k[k]
    assert result["seeds"]["set"] == "development"
    # how even the breaths are, measured alike on all three: the person's and br1's within a few
    # percent to tens of percent, the simulated ones a spread of their own (docs/simulator.md)
    spread = result["breath_interval_cv"]
    assert spread["real"]["n"] == 3 and 0.02 < spread["real"]["median"] < 0.3
    # (the simulated subjects' 19.8 s: at 8-13 /min and uneven breaths few hold three intervals)
    assert spread["slowtime"]["n"] >= 3 and spread["sim"]["n"] >= 1
    assert 0.02 < spread["sim"]["median"] < 0.6
    assert "| breath interval CV [%] |" in result["markdown"]


def test_the_breath_interval_spread_is_that_of_the_breaths() -> None:
    fs = 20.0

    def chest(intervals_s: np.ndarray) -> np.ndarray:
        # one raised-cosine-like breath per interval, 4 mm deep, phase continuous across breaths
        edges = np.concatenate(([0.0], np.cumsum(intervals_s)))
        t = np.arange(round(edges[-1] * fs)) / fs
        phase = np.interp(t, edges, np.arange(edges.size))
        return 2.0 * (1.0 - np.cos(2 * np.pi * phase))

    even = chest(np.full(6, 4.0))
    uneven_intervals = 4.0 * np.array([1.0, 0.8, 1.2, 0.85, 1.15, 1.0])
    uneven = chest(uneven_intervals)
    assert bh.breath_interval_cv(even, fs) < 0.02
    got = bh.breath_interval_cv(uneven, fs)
    # each breath peaks half way through its interval: peak to peak is the mean of two neighbours
    between = (uneven_intervals[:-1] + uneven_intervals[1:]) / 2.0
    assert got is not None and got == pytest.approx(between.std() / between.mean(), abs=0.04)
    assert bh.breath_interval_cv(chest(np.full(2, 4.0)), fs) is None  # fewer than three intervals
