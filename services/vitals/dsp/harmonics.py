"""Breath-synchronous harmonic subtraction: remove the respiration harmonics from a cardiac-band signal.

Breathing is quasi-periodic, not periodic: its rate drifts by 5-12 % from breath to breath
(dsp-and-sim.md 3.2), so inside a 20 s window its k-th harmonic is smeared over ``k`` times that spread
and a fixed-frequency comb (or a notch at ``k f_r``) misses most of it. Written in the breathing's own
instantaneous phase ``psi(t)``, the waveform is periodic again: ``sum_k a_k cos(k psi) + b_k sin(k psi)``.
The harmonics are therefore fitted by least squares on regressors built from ``psi`` (taken from the
analytic signal of the band-limited breathing), differenced like the signal they are fitted to, and
subtracted [A]. A heartbeat, whose phase is independent of ``psi``, is nearly orthogonal to them and
survives.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import hilbert

from .spectrum import band_limited_waveform

__all__ = ["breath_phase", "subtract_breath_harmonics"]


def breath_phase(
    displacement: np.ndarray, fs: float, breath_hz: float, *, low_ratio: float = 0.5, high_ratio: float = 1.6
) -> np.ndarray:
    """Instantaneous breathing phase ``psi(t)`` [rad], unwrapped, shape (M,) [A].

    The displacement is band-limited to ``[low_ratio, high_ratio] * breath_hz`` (the fundamental only,
    so the analytic signal's angle advances by one cycle per breath) and ``psi`` is the unwrapped angle
    of its analytic signal.

    Parameters
    ----------
    displacement : numpy.ndarray
        Real chest displacement, shape (M,), M >= 4 [any unit].
    fs : float
        Sample rate [Hz].
    breath_hz : float
        Breathing frequency estimate [Hz], > 0.
    low_ratio, high_ratio : float
        Pass band around ``breath_hz`` [-], ``0 < low_ratio < 1 < high_ratio``.
    """
    if not breath_hz > 0:
        raise ValueError(f"breath_hz must be positive, got {breath_hz}")
    if not 0 < low_ratio < 1 < high_ratio:
        raise ValueError(f"need 0 < low_ratio < 1 < high_ratio, got {low_ratio}, {high_ratio}")
    high = min(high_ratio * breath_hz, 0.49 * fs)
    fundamental = band_limited_waveform(
        displacement, fs, low_ratio * breath_hz, high, transition_hz=0.25 * breath_hz
    )
    return np.unwrap(np.angle(hilbert(fundamental)))


def subtract_breath_harmonics(
    difference: np.ndarray, psi: np.ndarray, orders: int, *, differenced: bool = True
) -> np.ndarray:
    """``difference`` minus its least-squares fit by the first ``orders`` harmonics of ``psi`` [A].

    Parameters
    ----------
    difference : numpy.ndarray
        Real signal to clean, shape (N,): the first difference of a phase (``differenced``) or a phase.
    psi : numpy.ndarray
        Breathing phase [rad] of the *undifferenced* samples: shape (N + 1,) when ``differenced``, else
        (N,).
    orders : int
        Harmonics fitted, k = 1 .. orders (>= 1), plus a constant.
    differenced : bool
        Build the regressors as first differences of ``cos(k psi)``, ``sin(k psi)``, matching a signal
        that is itself a first difference (an exact model of a differenced periodic waveform).

    Returns
    -------
    numpy.ndarray
        float64, shape (N,).
    """
    difference = np.asarray(difference, dtype=np.float64)
    psi = np.asarray(psi, dtype=np.float64)
    if difference.ndim != 1 or psi.ndim != 1:
        raise ValueError("difference and psi must be 1-D")
    expected = difference.size + 1 if differenced else difference.size
    if psi.size != expected:
        raise ValueError(f"psi must have {expected} samples for {difference.size}, got {psi.size}")
    if orders < 1:
        raise ValueError(f"orders must be >= 1, got {orders}")
    k = np.arange(1, orders + 1)
    angles = psi[:, None] * k[None, :]
    basis = np.concatenate((np.cos(angles), np.sin(angles)), axis=1)
    if differenced:
        basis = np.diff(basis, axis=0)
    design = np.column_stack((np.ones(difference.size), basis))
    if design.shape[1] >= difference.size:
        raise ValueError(f"{orders} harmonics need more than {difference.size} samples")
    coefficients, *_ = np.linalg.lstsq(design, difference, rcond=None)
    return difference - design @ coefficients
