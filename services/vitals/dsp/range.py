"""Range processing: one frame of raw ADC samples to one complex range profile per receiver.

The chest moves by micrometres within a frame (a few milliseconds of chirps), so the chirps of a frame
are averaged before the FFT: the FFT is linear, so this equals the mean of the per-chirp range FFTs and
costs one FFT per receiver instead of one per chirp [A].
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["hann_window", "range_bin_of", "range_profile"]


@lru_cache(maxsize=16)
def hann_window(num_samples: int) -> np.ndarray:
    """Periodic Hann window of ``num_samples`` points (read-only, cached).

    Parameters
    ----------
    num_samples : int
        Window length [samples], at least 2.

    Returns
    -------
    numpy.ndarray
        Shape (num_samples,), float64.
    """
    if num_samples < 2:
        raise ValueError(f"num_samples must be at least 2, got {num_samples}")
    n = np.arange(num_samples)
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * n / num_samples)
    window.setflags(write=False)
    return window


def range_profile(
    adc: np.ndarray,
    *,
    complex_iq: bool = False,
    chirps: str = "mean",
    axis_chirp: int = -2,
) -> np.ndarray:
    """Range profile of one frame: chirp average, per-chirp mean removal, Hann window, FFT [P, A].

    Parameters
    ----------
    adc : numpy.ndarray
        Raw samples, shape (..., chirps, samples), any integer or float dtype. Offset-binary (uint16)
        samples need no special care: removing the mean also removes the offset. For complex sources
        the last axis interleaves I and Q (I0, Q0, I1, Q1, ...).
    complex_iq : bool
        True when the last axis holds interleaved I/Q samples.
    chirps : {"mean", "first"}
        Average all chirps of the frame (coherent gain of the chirp count) or use the first one.
    axis_chirp : int
        Axis holding the chirps; the samples are on the last axis.

    Returns
    -------
    numpy.ndarray
        complex128, shape (..., bins) with the chirp axis removed: ``samples // 2 + 1`` bins for
        real samples (rFFT, bins 0..N/2), ``samples / 2`` bins (the complex sample count) for I/Q.
        Bin k lies at range ``k * RadarConfig.range_bin_m``.
    """
    if adc.ndim < 2:
        raise ValueError(f"adc must have at least 2 dimensions (chirps, samples), got shape {adc.shape}")
    if chirps == "mean":
        if adc.dtype.kind in "iu":
            # an exact integer sum (twice as fast as a float mean on int16 samples)
            summed = np.add.reduce(adc, axis=axis_chirp, dtype=np.int64)
            averaged = summed * (1.0 / adc.shape[axis_chirp])
        else:
            averaged = adc.mean(axis=axis_chirp, dtype=np.float64)
    elif chirps == "first":
        averaged = np.take(adc, 0, axis=axis_chirp).astype(np.float64)
    else:
        raise ValueError(f"chirps must be 'mean' or 'first', got {chirps!r}")
    if complex_iq:
        if averaged.shape[-1] % 2:
            raise ValueError("interleaved I/Q samples need an even last axis")
        averaged = averaged[..., 0::2] + 1j * averaged[..., 1::2]
    averaged = averaged - averaged.mean(axis=-1, keepdims=True)
    windowed = averaged * hann_window(averaged.shape[-1])
    if complex_iq:
        return np.fft.fft(windowed, axis=-1)
    return np.fft.rfft(windowed, axis=-1)


def range_bin_of(range_m: float, range_bin_m: float) -> float:
    """Fractional range bin of a target at ``range_m`` [m] for a bin spacing ``range_bin_m`` [m]."""
    if range_bin_m <= 0:
        raise ValueError(f"range_bin_m must be positive, got {range_bin_m}")
    return range_m / range_bin_m
