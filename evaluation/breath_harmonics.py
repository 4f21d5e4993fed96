"""``activevital bench breath-harmonics``: breathing harmonics of two real recordings beside the simulator's.

The simulator diagnosis (``bench sim-ablation``, docs/results.md) found that the spectral heart-rate
chains live or die by how much of the breathing's energy falls into the heart band (its 4th-9th
harmonics at rest). This benchmark measures that quantity the same way on

- the real Infineon BGT60TR13C recording in ``../shared/data/bgt60tr13c-breathing`` (a person breathing at
  about 14.5 /min, 0.3 m from the radar, 19.8 s, no reference sensor), each receiver, and
- a second real recording, the slow-time I/Q file ``../shared/data/slowtime-iq/br1.csv`` (a TI mmWave
  radar's chest-bin signal, 50 Hz, 100 s; its README names neither the target nor the sensor), cut
  into five stretches of 19.8 s, and
- seeded simulated subjects (static paradigm, the same 19.8 s), receiver 0,

from the chest bin's slow-time phase: range profile (chirp mean, Hann, FFT), the bin with the most
breathing-band motion beyond 0.15 m, circle-fit centre removal, unwrapping, displacement, linear
quadratic detrend (sway and drift), Hann-windowed spectrum; each harmonic ``k f_0`` (the largest line within 0.03 Hz of it) in dB
relative to the fundamental.

What it can show: whether the simulated breaths are richer or poorer in harmonics than two real
recordings'. What it cannot: a population's range (two subjects, one of them not identified; 0.3 m
instead of 1 m for the Infineon one, where the chest spans several range bins, which itself adds
harmonics). Near ``k f_0`` the line may be the heartbeat's rather than the breath's; the simulated
subjects have a heart too, so the comparison holds the same mixture on both sides, but neither side is
the breath alone.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from activevital.common.errors import ConfigError
from activevital.common.messages import SPEED_OF_LIGHT_M_S, RadarConfig, RadarFrame
from activevital.evaluation.seeds import seed_set
from activevital.services.vitals.dsp.phase import circle_fit_center, unwrapped_phase
from activevital.services.vitals.dsp.range import range_profile

REAL_RECORDING = Path(__file__).resolve().parents[2] / "shared" / "data" / "bgt60tr13c-breathing"
"""``../shared/data/bgt60tr13c-breathing`` beside the checkout."""

SLOWTIME_RECORDING = REAL_RECORDING.parent / "slowtime-iq" / "br1.csv"
"""``../shared/data/slowtime-iq/br1.csv`` beside the checkout."""
SLOWTIME_FS_HZ = 50.0
"""[Hz] br1.csv's sample rate: 5000 rows over 100 s (its README; the time column jitters)."""
SEGMENT_S = 19.8
"""[s] each stretch measured: the Infineon recording's length, and the simulated subjects'."""

HARMONICS = (2, 3, 4, 5, 6, 7)
DEFAULT_SUBJECTS = 12
DEFAULT_SEED = 1000
BREATH_BAND_HZ = (0.12, 0.6)
MIN_RANGE_M = 0.15


def chest_displacement_mm(config: RadarConfig, frames: list[RadarFrame], rx: int = 0) -> np.ndarray:
    """[mm] displacement toward the radar at the chest bin of receiver ``rx``, one value per frame.

    The chest bin is the bin beyond :data:`MIN_RANGE_M` whose slow-time signal has the most power in
    :data:`BREATH_BAND_HZ` after its mean (the static echo) is removed.
    """
    if len(frames) < 16:
        raise ConfigError(f"breath-harmonics: {len(frames)} frames, need at least 16")
    profiles = np.stack([range_profile(f.adc[rx], complex_iq=config.complex_iq) for f in frames])
    fs = 1.0 / config.frame_period_s
    moving = profiles - profiles.mean(axis=0)
    spectrum = np.abs(np.fft.fft(moving, axis=0)) ** 2
    freqs = np.abs(np.fft.fftfreq(len(frames), 1.0 / fs))
    in_band = (freqs >= BREATH_BAND_HZ[0]) & (freqs <= BREATH_BAND_HZ[1])
    power = spectrum[in_band].sum(axis=0)
    power[: math.ceil(MIN_RANGE_M / config.range_bin_m)] = 0.0
    signal = profiles[:, int(np.argmax(power))]
    phase = unwrapped_phase(signal, center=circle_fit_center(signal))
    displacement = -phase * config.wavelength_m / (4.0 * np.pi) * 1e3
    return _detrended(displacement)


def _detrended(displacement: np.ndarray) -> np.ndarray:
    t = np.arange(displacement.size)
    # postural sway and drift (below 0.05 Hz) removed with a quadratic trend
    return displacement - np.polyval(np.polyfit(t, displacement, 2), t)


def harmonic_levels_db(displacement_mm: np.ndarray, fs_hz: float) -> dict[str, float]:
    """The breathing fundamental [/min], its amplitude [mm] and each harmonic of :data:`HARMONICS` [dB]."""
    window = np.hanning(displacement_mm.size)
    nfft = 8192
    amplitude = np.abs(np.fft.rfft(displacement_mm * window, nfft)) * 2.0 / window.sum()
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs_hz)
    band = (freqs >= BREATH_BAND_HZ[0]) & (freqs <= BREATH_BAND_HZ[1])
    f0 = float(freqs[band][np.argmax(amplitude[band])])
    fundamental = float(amplitude[band].max())
    out = {"rate_per_min": 60.0 * f0, "fundamental_mm": fundamental}
    for k in HARMONICS:
        near = np.abs(freqs - k * f0) < 0.03
        out[f"h{k}_db"] = float(20.0 * np.log10(amplitude[near].max() / fundamental))
    return out


def breath_interval_cv(displacement_mm: np.ndarray, fs_hz: float) -> float | None:
    """Spread of the breath intervals (std / mean) that our chain's breathing branch finds in a stretch,
    as ``activevital evaluate --windows`` reports it per window; None with fewer than three intervals."""
    from activevital.evaluation.protocol import interval_spread
    from activevital.services.vitals.algorithms import ActiveVital
    from activevital.services.vitals.algorithms.base import ChainParams, breath_branch

    ours = ActiveVital()  # our chain's peaks, found and refined as it finds and refines them
    _, _, peaks_s, _, _ = breath_branch(
        np.asarray(displacement_mm) * 1e-3,
        fs_hz,
        ChainParams(),
        refine_band_hz=ours.breath_peak_refine_band_hz,
        close_distance_factor=ours.breath_close_distance_factor,
        close_prominence_ratio=ours.breath_close_prominence_ratio,
    )
    return interval_spread(np.diff(np.asarray(peaks_s, dtype=np.float64)))


def _levels(displacement_mm: np.ndarray, fs_hz: float) -> dict[str, Any]:
    return {
        **harmonic_levels_db(displacement_mm, fs_hz),
        "breath_interval_cv": breath_interval_cv(displacement_mm, fs_hz),
    }


def real_levels(folder: Path = REAL_RECORDING) -> list[dict[str, Any]]:
    """Harmonic levels of the real recording, one row per receiver.

    Raises
    ------
    ConfigError
        When the recording is not there (a clone without ``../shared``).
    """
    from activevital.services.radar_ingest.drivers.importers import import_source

    if not folder.is_dir():
        raise ConfigError(f"breath-harmonics: the real recording {folder} is not there (../shared/data)")
    config, frames_iter = import_source("infineon", folder)
    frames = list(frames_iter)
    fs = 1.0 / config.frame_period_s
    return [
        {"rx": rx, **_levels(chest_displacement_mm(config, frames, rx), fs)} for rx in range(config.num_rx)
    ]


def slowtime_levels(path: Path = SLOWTIME_RECORDING) -> list[dict[str, Any]]:
    """Harmonic levels of the slow-time recording, one row per stretch of :data:`SEGMENT_S`.

    The chest bin's I/Q as the file holds it: circle-fit centre removal, unwrapping, displacement (at
    the reader's default 60 GHz carrier, which scales ``fundamental_mm`` only; a 77 GHz sensor would
    make it 0.78 times as large), each stretch detrended on its own as the Infineon one is.

    Raises
    ------
    ConfigError
        When the file is not there (a clone without ``../shared``).
    """
    from activevital.services.radar_ingest.drivers.slowtime import read_slowtime

    if not path.is_file():
        raise ConfigError(f"breath-harmonics: the slow-time recording {path} is not there (../shared/data)")
    recording = read_slowtime(path, sample_rate_hz=SLOWTIME_FS_HZ)
    iq, fs = recording.iq, recording.sample_rate_hz
    phase = unwrapped_phase(iq, center=circle_fit_center(iq))
    displacement = -phase * (SPEED_OF_LIGHT_M_S / recording.carrier_frequency_hz) / (4.0 * np.pi) * 1e3
    length = round(SEGMENT_S * fs)
    return [
        {
            "start_s": k * length / fs,
            **_levels(_detrended(displacement[k * length : (k + 1) * length]), fs),
        }
        for k in range(displacement.size // length)
    ]


def _sim_task(args: tuple[Any, int, float]) -> dict[str, Any]:
    from activevital.evaluation.tables import simulate, static_scenario

    scenario, _, duration_s = args
    rec = simulate(static_scenario(scenario), "static", duration_s)
    fs = 1.0 / rec.config.frame_period_s
    levels = _levels(chest_displacement_mm(rec.config, rec.frames), fs)
    breathing = scenario.subject.breathing
    return {
        "subject": scenario.name,
        "true_rate_per_min": breathing.rate_bpm,
        "drawn_breath_interval_cv": breathing.rate_variability,
        **levels,
    }


def run(
    subjects: int = DEFAULT_SUBJECTS,
    seed: int = DEFAULT_SEED,
    workers: int = 1,
    folder: Path = REAL_RECORDING,
    slowtime: Path = SLOWTIME_RECORDING,
) -> dict[str, Any]:
    """Real and simulated harmonic levels and their comparison; the JSON object the command prints."""
    from activevital.evaluation.tables import _pool_map
    from activevital.sim.scenario import random_scenarios

    started = time.monotonic()
    real = real_levels(folder)
    stretches = slowtime_levels(slowtime)
    duration_s = SEGMENT_S
    scenarios = random_scenarios(subjects, seed, duration_s=duration_s)
    sim = _pool_map(_sim_task, [(s, seed + i, duration_s) for i, s in enumerate(scenarios)], workers, "sim")
    comparison = []
    for k in HARMONICS:
        key = f"h{k}_db"
        r = np.array([row[key] for row in real])
        t = np.array([row[key] for row in stretches])
        s = np.array([row[key] for row in sim])
        comparison.append(
            {
                "harmonic": k,
                "real_median_db": float(np.median(r)),
                "real_min_db": float(r.min()),
                "real_max_db": float(r.max()),
                "slowtime_median_db": float(np.median(t)),
                "slowtime_min_db": float(t.min()),
                "slowtime_max_db": float(t.max()),
                "sim_p10_db": float(np.percentile(s, 10)),
                "sim_median_db": float(np.median(s)),
                "sim_p90_db": float(np.percentile(s, 90)),
                "sim_minus_real_db": float(np.median(s) - np.median(r)),
                "sim_minus_slowtime_db": float(np.median(s) - np.median(t)),
            }
        )
    in_band = [c for c in comparison if c["harmonic"] >= 4]
    spread = {
        name: _cv_summary([row["breath_interval_cv"] for row in rows])
        for name, rows in (("real", real), ("slowtime", stretches), ("sim", sim))
    }
    return {
        "benchmark": "breath-harmonics",
        "simulated": "the sim rows only",
        "real_file": str(folder),
        "slowtime_file": str(slowtime),
        "real_reference": "none (no reference sensor); the real rows are measurements, not errors",
        "seed": seed,
        "seeds": {"subjects": seed, "set": seed_set(seed)},
        "subjects": subjects,
        "duration_s": duration_s,
        "real": real,
        "slowtime": stretches,
        "sim": sim,
        "comparison": comparison,
        # harmonics 4 and up fall into 0.8-2.0 Hz at 12-30 /min: the ones that matter for heart rate.
        # Positive: the simulated breaths are richer in them than the real person's.
        "sim_minus_real_db_k4_up": float(np.mean([c["sim_minus_real_db"] for c in in_band])),
        "sim_minus_slowtime_db_k4_up": float(np.mean([c["sim_minus_slowtime_db"] for c in in_band])),
        # how even the breaths are, the same way in all three (our breathing branch's peaks per stretch)
        "breath_interval_cv": spread,
        "markdown": markdown(comparison, spread),
        "seconds": round(time.monotonic() - started, 1),
    }


def _cv_summary(values: list[float | None]) -> dict[str, float | int | None]:
    """Min, median and max of the breath-interval spreads that could be measured, and how many."""
    got = np.array([v for v in values if v is not None], dtype=np.float64)
    if not got.size:
        return {"n": 0, "min": None, "median": None, "max": None}
    return {
        "n": int(got.size),
        "min": float(got.min()),
        "median": float(np.median(got)),
        "max": float(got.max()),
    }


def markdown(comparison: list[dict[str, Any]], spread: dict[str, dict[str, Any]] | None = None) -> str:
    """One row per harmonic: each real recording's median (and range) beside the simulated 10/50/90 %;
    with ``spread``, a last row of the breath intervals' spread (median, min..max) [%]."""
    lines = [
        "| harmonic | Infineon, median (min..max over rx) [dB] | slow-time br1, median (min..max over "
        "stretches) [dB] | simulated p10 / median / p90 [dB] | sim - Infineon / sim - br1 [dB] |",
        "|---|---|---|---|---|",
    ]
    for c in comparison:
        lines.append(
            f"| {c['harmonic']} | {c['real_median_db']:.0f} ({c['real_min_db']:.0f}..{c['real_max_db']:.0f}) | "
            f"{c['slowtime_median_db']:.0f} ({c['slowtime_min_db']:.0f}..{c['slowtime_max_db']:.0f}) | "
            f"{c['sim_p10_db']:.0f} / {c['sim_median_db']:.0f} / {c['sim_p90_db']:.0f} | "
            f"{c['sim_minus_real_db']:+.0f} / {c['sim_minus_slowtime_db']:+.0f} |"
        )
    if spread is not None:

        def pct(c: dict[str, Any]) -> str:
            if not c["n"]:
                return "-"
            return f"{100 * c['median']:.0f} ({100 * c['min']:.0f}..{100 * c['max']:.0f})"

        lines.append(
            f"| breath interval CV [%] | {pct(spread['real'])} | {pct(spread['slowtime'])} | "
            f"{pct(spread['sim'])} (median (min..max)) | |"
        )
    return "\n".join(lines)


def add_arguments(parser) -> None:
    """The options of ``activevital bench breath-harmonics``."""
    from activevital.evaluation.tables import add_run_arguments

    add_run_arguments(
        parser, subjects=DEFAULT_SUBJECTS, seed=DEFAULT_SEED, seed_help="seed of the subject draw"
    )
    parser.add_argument(
        "--recording", type=Path, default=REAL_RECORDING, help="the BGT60TR13C recording folder"
    )
    parser.add_argument(
        "--slowtime",
        type=Path,
        default=SLOWTIME_RECORDING,
        help=f"the slow-time I/Q CSV (radarmimo layout, {SLOWTIME_FS_HZ:g} Hz)",
    )


def run_benchmark(args) -> dict[str, Any]:
    """``activevital bench breath-harmonics`` with the parsed options."""
    from activevital.evaluation.tables import check_run_arguments

    check_run_arguments(args, "bench breath-harmonics")
    return run(args.subjects, args.seed, args.workers, args.recording, args.slowtime)
