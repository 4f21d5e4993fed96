"""Slow-time I/Q into the vitals chain: the pipeline entry, ``activevital import iq``, the real recordings."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from activevital.common import codec
from activevital.common.errors import ConfigError, DriverError
from activevital.common.messages import Header, SlowTimeIQ
from activevital.common.recording import read_recording
from activevital.evaluation.offline import evaluate_recording
from activevital.services.radar_ingest.drivers.slowtime import read_slowtime, slowtime_blocks
from activevital.services.vitals import algorithms
from activevital.services.vitals.pipeline import VitalsPipeline, VitalsSettings

from .conftest import shared_or_skip

WAVELENGTH_M = 299_792_458.0 / 24e9


def chest_iq(
    fs: float, seconds: float, br_bpm: float = 15.0, hr_bpm: float = 72.0, seed: int = 0
) -> np.ndarray:
    """A CW radar's I/Q of a breathing chest: 4 mm breathing, 0.2 mm heart, a static offset, noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(fs * seconds)) / fs
    displacement_m = 4e-3 * np.sin(2 * np.pi * br_bpm / 60 * t) + 2e-4 * np.sin(2 * np.pi * hr_bpm / 60 * t)
    phase = 4 * np.pi * displacement_m / WAVELENGTH_M
    iq = 0.8 * np.exp(1j * phase) + (0.3 - 0.1j)
    return iq + 0.002 * (rng.normal(size=t.size) + 1j * rng.normal(size=t.size))


def blocks(iq: np.ndarray, fs: float, size: int, first: int = 0, carrier: float = 24e9) -> list[SlowTimeIQ]:
    return [
        SlowTimeIQ(
            header=Header(stamp_ns=round((first + k) * 1e9 / fs)),
            carrier_frequency_hz=carrier,
            sample_rate_hz=fs,
            first_index=first + k,
            iq=iq[k : k + size].astype(np.complex64),
            range_m=0.4,
        )
        for k in range(0, iq.size, size)
    ]


def run(pipeline: VitalsPipeline, messages: list[SlowTimeIQ]):
    return [e for b in messages for e, _ in pipeline.push_slowtime(b)]


def test_slowtime_runs_the_chain_from_the_phase_step_on() -> None:
    fs = 20.0
    estimates = run(VitalsPipeline(), blocks(chest_iq(fs, 60.0), fs, 2))
    assert len(estimates) == 20  # windows ending at 20, 22, ..., 58 s
    valid_br = [e.br_bpm for e in estimates if e.br_valid]
    valid_hr = [e.hr_bpm for e in estimates if e.hr_valid]
    assert len(valid_br) == 20 and len(valid_hr) >= 15
    assert abs(np.median(valid_br) - 15.0) < 0.5
    assert abs(np.median(valid_hr) - 72.0) < 2.0
    assert all(e.range_m == 0.4 and e.range_bin == 0 for e in estimates)  # the source's range
    assert all(b > 0 for e in estimates if e.br_valid for b in e.breath_intervals_s)


@pytest.mark.parametrize("algorithm", algorithms.names())
def test_every_algorithm_runs_on_slow_time(algorithm: str) -> None:
    estimates = run(
        VitalsPipeline(VitalsSettings(algorithm=algorithm)), blocks(chest_iq(20.0, 40.0), 20.0, 5)
    )
    assert len(estimates) == 10 and all(e.algorithm == algorithm for e in estimates)
    br = [e.br_bpm for e in estimates if e.br_valid]
    assert len(br) >= 8 and abs(np.median(br) - 15.0) < 1.0


def test_block_size_does_not_change_a_single_estimate() -> None:
    fs = 50.0
    iq = chest_iq(fs, 40.0, br_bpm=18.0, seed=3)
    one = run(VitalsPipeline(), blocks(iq, fs, 1))
    many = run(VitalsPipeline(), blocks(iq, fs, 37))
    assert [e.model_dump() for e in one] == [e.model_dump() for e in many]


def test_lost_blocks_are_filled_and_flagged_and_a_new_rate_resets() -> None:
    fs = 20.0
    iq = chest_iq(fs, 60.0)
    kept = [b for b in blocks(iq, fs, 1) if b.first_index not in (400, 401)]  # 2 samples lost at 20 s
    pipeline = VitalsPipeline()
    estimates = run(pipeline, kept)
    assert pipeline.counters["gap_frames"] == 2 and pipeline.counters["time_jumps"] == 0
    assert any("gap" in e.flags for e in estimates) and not all("gap" in e.flags for e in estimates)
    windows = pipeline.counters["windows"]
    # the same radar at another rate is another source: the window starts again, nothing is mixed
    later = blocks(chest_iq(25.0, 10.0), 25.0, 5, first=2000)
    assert run(pipeline, later) == [] and pipeline.counters["windows"] == windows


def test_slowtime_block_round_trips_and_refuses_nan() -> None:
    block = blocks(chest_iq(20.0, 1.0), 20.0, 20)[0]
    again = codec.decode(codec.encode(block), SlowTimeIQ)
    assert np.array_equal(again.iq, block.iq) and again.sample_rate_hz == 20.0
    bad = block.iq.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        SlowTimeIQ(**{**block.model_dump(exclude={"iq", "header"}), "header": block.header, "iq": bad})


def test_csv_npy_and_mat_readers_give_the_same_samples(tmp_path: Path) -> None:
    import scipy.io

    iq = chest_iq(20.0, 5.0)
    csv_path = tmp_path / "iq.csv"
    csv_path.write_text(
        "t,I,Q\n" + "".join(f"{k / 20},{float(z.real)!r},{float(z.imag)!r}\n" for k, z in enumerate(iq))
    )
    np.save(tmp_path / "iq.npy", iq)
    scipy.io.savemat(tmp_path / "iq.mat", {"sig_i": iq.real[:, None], "sig_q": iq.imag[:, None]})
    (tmp_path / "iq.json").write_text(json.dumps({"sample_rate_hz": 20, "carrier_frequency_hz": 24e9}))
    from_csv = read_slowtime(csv_path, time_column="t")  # columns I, Q found by name; fs from the sidecar
    from_npy = read_slowtime(tmp_path / "iq.npy")
    from_mat = read_slowtime(tmp_path / "iq.mat", columns=["sig_i", "sig_q"])
    for recording in (from_csv, from_npy, from_mat):
        assert np.allclose(recording.iq, iq) and recording.sample_rate_hz == 20.0
        assert recording.carrier_frequency_hz == 24e9
    resampled = read_slowtime(tmp_path / "iq.npy", resample_hz=10.0)
    assert resampled.iq.size == 50 and resampled.sample_rate_hz == 10.0
    stamps = [b.header.stamp_ns for b in slowtime_blocks(from_npy, block_s=0.5)]
    assert stamps == [k * 500_000_000 for k in range(10)]


def test_reader_errors_name_the_file_and_the_problem(tmp_path: Path) -> None:
    path = tmp_path / "iq.csv"
    path.write_text("I,Q\n1,2\n3,x\n")
    with pytest.raises(ConfigError, match="sample rate is missing"):
        read_slowtime(path)
    with pytest.raises(DriverError, match=r"iq.csv:3: column 'Q': 'x' is not a number"):
        read_slowtime(path, sample_rate_hz=20)
    with pytest.raises(ConfigError, match="unknown column 'Z'"):
        read_slowtime(path, sample_rate_hz=20, columns=["I", "Z"])


# -------------------------------------------------------------------------------------- the command


def activevital(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "activevital.cli", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize(
    ("content", "extra", "expected"),
    [
        ("I,Q\n1,2\n3,4\n", [], "sample rate is missing"),
        ("I,Q\n1,2\n3,4\n", ["--fs", "20", "--columns", "I,Z"], "unknown column 'Z'"),
        ("I,Q\n1,2\n3,four\n", ["--fs", "20"], r"bad.csv:3: column 'Q': 'four' is not a number"),
        ("t,I,Q\n0,1,2\n0.1,3,4\n0.2,5,6\n", ["--fs", "50", "--time-column", "t"], "implies 10 Hz"),
    ],
)
def test_import_iq_bad_input_is_one_error_line_and_no_file(
    tmp_path: Path, content: str, extra: list[str], expected: str
) -> None:
    source = tmp_path / "bad.csv"
    source.write_text(content)
    out = tmp_path / "out.mcap"
    result = activevital("import", "iq", str(source), "-o", str(out), *extra)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("activevital: error: "), result.stderr
    assert str(source) in lines[0] and __import__("re").search(expected, lines[0]), lines[0]
    assert "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == [source]  # nothing half-written


# ---------------------------------------------------------------------------------- the real recordings


def test_real_25_per_min_recording_imports_and_gives_25_per_min(tmp_path: Path) -> None:
    source = shared_or_skip("data/slowtime-iq/data_25bpm_Amp_107_frameRate_20Hz.csv")
    out = tmp_path / "r25.mcap"
    result = activevital("import", "iq", str(source), "--fs", "20", "-o", str(out))
    assert result.returncode == 0, result.stderr
    keys = {r.key for r in read_recording(out)}
    assert keys == {"activevital/imported/radar/slowtime"}
    report = evaluate_recording(out)
    assert report["windows"] == 40  # 100 s: windows ending at 20, 22, ..., 98 s
    # the file's name says 25 breaths/min; the median of the valid 20-s windows over the recording
    assert abs(report["br_median_bpm"] - 25.0) <= 1.0, report
    assert report["br_windows"] >= 30
    # every window listed, as the README's real-data section reads them
    listed = json.loads(activevital("evaluate", str(out), "--windows", "--json").stdout)
    rows = listed["per_window"]
    assert len(rows) == 40 and sum(r["hr_trusted"] for r in rows) == listed["hr_windows"]
    assert [round(r["end_s"]) for r in rows] == list(range(20, 100, 2))
    # breaths as even as a metronome's: people's vary 9-32 % (Tobin 1988, docs/simulator.md), these far less
    spreads = [r["breath_interval_cv"] for r in rows[-20:] if r["breath_interval_cv"] is not None]
    assert len(spreads) >= 15 and float(np.median(spreads)) < 0.03
    text = activevital("evaluate", str(out), "--windows").stdout
    assert "per window:" in text and text.count(" low_quality") >= 20
    # and drawn: a PNG where the report says
    png = tmp_path / "windows.png"
    drawn = json.loads(activevital("evaluate", str(out), "--plot", str(png), "--json").stdout)
    assert drawn["plot"] == str(png) and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    refused = activevital("evaluate", str(out), "--plot", str(tmp_path))
    assert refused.returncode == 2 and "name a PNG file" in refused.stderr


def test_real_unlabelled_recording_imports_and_yields_a_breathing_rate(tmp_path: Path) -> None:
    source = shared_or_skip("data/slowtime-iq/br1.csv")
    out = tmp_path / "br1.mcap"
    result = activevital("import", "iq", str(source), "--fs", "50", "-o", str(out))
    assert result.returncode == 0, result.stderr
    report = json.loads(activevital("evaluate", str(out), "--json").stdout)
    assert report["br_windows"] > 0
    assert 4.0 < report["br_median_bpm"] < 40.0  # a breathing rate, not a number off the band


def test_window_rows_list_every_window_in_order_with_what_the_chain_decided() -> None:
    from activevital.common.messages import VitalsEstimate
    from activevital.evaluation.protocol import format_window_rows, window_rows

    def estimate(end_s: float, **fields) -> VitalsEstimate:
        return VitalsEstimate(
            header=Header(stamp_ns=round(end_s * 1e9)),
            algorithm="activevital",
            window_start_ns=round((end_s - 20) * 1e9),
            window_end_ns=round(end_s * 1e9),
            range_bin=3,
            range_m=0.5,
            frames=400,
            **fields,
        )

    first_ns = 5_000_000_000
    rows = window_rows(
        [
            estimate(
                27.0,
                hr_ungated_bpm=100.0,
                br_bpm=25.0,
                br_valid=True,
                hr_quality_db=-3.0,
                breath_intervals_s=[2.4, 2.4, 2.4, 2.4],
            ),
            estimate(
                25.0,
                hr_bpm=70.0,
                hr_valid=True,
                br_ungated_bpm=14.0,
                breath_intervals_s=[4.0, 5.0],
                flags=["motion"],
            ),
            estimate(29.0, flags=["low_quality"]),
        ],
        first_ns,
    )
    assert [r["end_s"] for r in rows] == [20.0, 22.0, 24.0]  # sorted, from the first radar stamp
    assert rows[0]["hr_bpm"] == 70.0 and rows[0]["hr_trusted"] and rows[0]["br_per_min"] == 14.0
    assert rows[0]["hr_over_br"] == pytest.approx(5.0) and rows[0]["breath_interval_cv"] is None
    assert rows[1]["hr_bpm"] == 100.0 and not rows[1]["hr_trusted"] and rows[1]["hr_over_br"] == 4.0
    assert rows[1]["breath_interval_cv"] == pytest.approx(0.0)
    assert rows[2]["hr_bpm"] is None and rows[2]["hr_over_br"] is None
    lines = format_window_rows(rows)
    assert len(lines) == 4 and "trusted" in lines[0]
    assert lines[1].split()[:6] == ["20.0", "14.0", "70.0", "--", "yes", "5.00"] and lines[1].endswith(
        "motion"
    )
    assert lines[3].split()[1:3] == ["--", "--"]
