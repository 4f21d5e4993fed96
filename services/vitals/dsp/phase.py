"""Slow-time phase of the chest bin: receiver combining, in-bin DC removal, unwrapping, differencing."""

from __future__ import annotations

import numpy as np

__all__ = [
    "circle_fit_center",
    "mrc_weights",
    "phase_difference",
    "phase_to_displacement_m",
    "unwrapped_phase",
]


def mrc_weights(bin_signals: np.ndarray) -> np.ndarray:
    """Maximum-ratio combining weights of the receivers, from the chest bin of one window [A].

    The weights are the principal eigenvector of the receivers' spatial covariance, i.e. the estimated
    channel of the dominant scatterer; combining ``w.conj() @ x`` adds the receivers in phase (+4.8 dB
    for 3 receivers with equal noise). The global phase is fixed by making the first weight real and
    positive, so equal inputs give equal outputs.

    Parameters
    ----------
    bin_signals : numpy.ndarray
        complex, shape (rx, M): the chest bin of each receiver over the window.

    Returns
    -------
    numpy.ndarray
        complex128, shape (rx,), unit norm.
    """
    if bin_signals.ndim != 2 or bin_signals.shape[1] < 1:
        raise ValueError(f"bin_signals must have shape (rx, M) with M >= 1, got {bin_signals.shape}")
    covariance = bin_signals @ bin_signals.conj().T / bin_signals.shape[1]
    _, vectors = np.linalg.eigh(covariance)
    weights = vectors[:, -1]
    reference = weights[0] if abs(weights[0]) > 0 else weights[np.argmax(np.abs(weights))]
    if abs(reference) == 0:
        return np.full(bin_signals.shape[0], 1.0 / np.sqrt(bin_signals.shape[0]), dtype=np.complex128)
    return weights * (abs(reference) / reference)


def circle_fit_center(iq: np.ndarray, *, min_arc_ratio: float = 0.1) -> complex:
    """Centre of the arc traced by a complex slow-time signal (Kåsa algebraic circle fit) [A].

    Static reflectors inside the chest bin add a constant to the complex signal; the chest then moves on
    a circle that does not pass round the origin, and ``arg`` of it is a distorted (harmonic-rich)
    phase. Subtracting the fitted centre restores a circle about the origin.

    Parameters
    ----------
    iq : numpy.ndarray
        complex, shape (M,), M >= 3.
    min_arc_ratio : float
        When the points' spread is less than this fraction of the fitted radius the arc is too short to
        locate its centre (the fit is ill-conditioned) and 0 is returned, i.e. no correction.

    Returns
    -------
    complex
        The fitted centre, or 0j.
    """
    if iq.ndim != 1 or iq.size < 3:
        raise ValueError(f"iq must be 1-D with at least 3 samples, got shape {iq.shape}")
    x = iq.real
    y = iq.imag
    design = np.column_stack((x, y, np.ones_like(x)))
    target = x * x + y * y
    solution, _, rank, _ = np.linalg.lstsq(design, target, rcond=None)
    if rank < 3:
        return 0j
    cx, cy = 0.5 * solution[0], 0.5 * solution[1]
    radius_sq = solution[2] + cx * cx + cy * cy
    if radius_sq <= 0:
        return 0j
    spread = float(np.std(iq))
    if spread < min_arc_ratio * np.sqrt(radius_sq):
        return 0j
    return complex(cx, cy)


def unwrapped_phase(iq: np.ndarray, *, center: complex = 0j, axis: int = -1) -> np.ndarray:
    """Unwrapped phase ``unwrap(arg(iq - center))`` [rad] [P].

    Parameters
    ----------
    iq : numpy.ndarray
        complex slow-time signal, any shape.
    center : complex
        Static in-bin component to remove first (see :func:`circle_fit_center`).
    axis : int
        Slow-time axis.
    """
    return np.unwrap(np.angle(iq - center), axis=axis)


def phase_difference(phase: np.ndarray, *, axis: int = -1) -> np.ndarray:
    """First-order difference ``phi(m) - phi(m-1)`` [rad per sample] [P]; one sample shorter."""
    if phase.shape[axis] < 2:
        raise ValueError("phase needs at least 2 samples along the slow-time axis")
    return np.diff(phase, axis=axis)


def phase_to_displacement_m(phase: np.ndarray, wavelength_m: float) -> np.ndarray:
    """Radial displacement ``lambda * phi / (4 pi)`` [m] (0.395 mm/rad at 60.4 GHz) [P].

    Positive phase means the range grew (the chest moved away from the radar).
    """
    if wavelength_m <= 0:
        raise ValueError(f"wavelength_m must be positive, got {wavelength_m}")
    return phase * (wavelength_m / (4.0 * np.pi))
