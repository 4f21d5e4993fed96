"""The Hampel identifier: replace samples that sit far from their local median [P]."""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["MAD_TO_SIGMA", "hampel"]

MAD_TO_SIGMA = 1.4826
"""kappa: the MAD of a Gaussian times this is its standard deviation [P]."""


def hampel(
    x: np.ndarray, half_window: int = 6, threshold: float = 3.0, *, kappa: float = MAD_TO_SIGMA
) -> tuple[np.ndarray, np.ndarray]:
    """Hampel filter over a window of ``2 * half_window + 1`` samples [P]; defaults r=6, tau=3 [A].

    Sample m is replaced by the median of ``x[m-r .. m+r]`` when
    ``|x[m] - med(m)| > threshold * kappa * MAD(m)``. Within ``r`` samples of an end the window is the
    first (last) full one [A]; a signal shorter than 3 samples is returned unchanged.

    Parameters
    ----------
    x : numpy.ndarray
        Real, shape (M,).
    half_window : int
        r [samples], >= 1.
    threshold : float
        tau [-], > 0.
    kappa : float
        MAD-to-sigma factor.

    Returns
    -------
    filtered : numpy.ndarray
        float64, shape (M,).
    replaced : numpy.ndarray
        bool, shape (M,): which samples were replaced.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {x.shape}")
    if half_window < 1:
        raise ValueError(f"half_window must be >= 1, got {half_window}")
    if threshold <= 0:
        raise ValueError(f"threshold must be positive, got {threshold}")
    # near the ends the full-length window is shifted inward rather than truncated: a truncated
    # window of a few samples has a tiny MAD and replaces the clean samples of a sinusoid [A]
    r = min(half_window, (x.size - 1) // 2)
    if r < 1:
        return x.copy(), np.zeros(x.size, dtype=bool)
    windows = sliding_window_view(x, 2 * r + 1)
    centre_median = np.median(windows, axis=-1)
    centre_mad = np.median(np.abs(windows - centre_median[:, None]), axis=-1)
    owner = np.clip(np.arange(x.size) - r, 0, windows.shape[0] - 1)
    median = centre_median[owner]
    mad = centre_mad[owner]
    replaced = np.abs(x - median) > threshold * kappa * mad
    filtered = np.where(replaced, median, x)
    return filtered, replaced
