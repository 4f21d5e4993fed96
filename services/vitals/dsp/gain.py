"""Automatic gain control: a signal divided by its own moving RMS [A]."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

__all__ = ["moving_rms_normalised"]


def moving_rms_normalised(x: np.ndarray, fs: float, window_s: float) -> np.ndarray:
    """``x`` divided by its RMS over a centred moving window of ``window_s`` [A], shape of ``x``.

    Every stretch of the result has about unit RMS, so in a correlation each part of the window weighs
    alike, however strong it was: a strong transient (a breath's turn, a movement) no longer outweighs
    the quiet stretches between, and a periodicity that runs through the whole window (a heartbeat)
    wins over one that rings only after each transient. The window (at least 3 samples) reflects at
    the signal's edges; a stretch of zero energy stays zero (the divisor is at least the smallest
    positive float, never zero).

    Parameters
    ----------
    x : numpy.ndarray
        Real, shape (M,).
    fs : float
        Sample rate [Hz], > 0.
    window_s : float
        Length of the RMS window [s], > 0.
    """
    if not fs > 0 or not window_s > 0:
        raise ValueError("need fs > 0 and window_s > 0")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {x.shape}")
    size = max(3, round(window_s * fs))
    if x.size == 0:
        return x.copy()
    power = uniform_filter1d(x * x, size, mode="reflect")
    return x / np.sqrt(np.maximum(power, np.finfo(np.float64).tiny))
