"""Chest range-bin selection: a range gate from the camera's chest depth, amplitude scoring and the
temporal-continuity rule of the paper [P] with the note's parameters [A]."""

from __future__ import annotations

import numpy as np

__all__ = ["ChestBinTracker", "bin_scores", "range_gate"]


def range_gate(
    range_bin_m: float,
    num_bins: int,
    *,
    depth_m: float | None,
    near_m: float = 0.15,
    far_m: float = 0.25,
    min_range_m: float = 0.15,
    max_range_m: float | None = None,
) -> tuple[int, int]:
    """Inclusive bin interval ``[lo, hi]`` that may hold the chest.

    With a camera depth D the gate is ``[D - near_m, D + far_m]`` [A: note 1.4 step 2]; without one it
    is ``[min_range_m, max_range_m]`` (default the last bin), which skips the Tx-Rx leakage near 0 m.
    A gate that falls outside the bins is clipped; an empty one falls back to the nearest valid bin.

    Parameters
    ----------
    range_bin_m : float
        Bin spacing [m].
    num_bins : int
        Bins of the range profile.
    depth_m : float, optional
        Chest depth from the camera [m].
    near_m, far_m : float
        Gate extent in front of and behind the depth [m].
    min_range_m, max_range_m : float
        Gate without a depth [m].

    Returns
    -------
    tuple of int
        ``(lo, hi)`` bin indices, ``0 <= lo <= hi < num_bins``.
    """
    if range_bin_m <= 0:
        raise ValueError(f"range_bin_m must be positive, got {range_bin_m}")
    if num_bins < 1:
        raise ValueError(f"num_bins must be positive, got {num_bins}")
    if depth_m is not None:
        low_m, high_m = depth_m - near_m, depth_m + far_m
    else:
        low_m = min_range_m
        high_m = (num_bins - 1) * range_bin_m if max_range_m is None else max_range_m
    lo = max(int(np.ceil(low_m / range_bin_m - 1e-9)), 0)
    hi = min(int(np.floor(high_m / range_bin_m + 1e-9)), num_bins - 1)
    if lo > hi:
        nearest = min(max(round(0.5 * (low_m + high_m) / range_bin_m), 0), num_bins - 1)
        return nearest, nearest
    return lo, hi


def bin_scores(profiles: np.ndarray, *, axis: int = 0) -> np.ndarray:
    """Chest-bin score: mean amplitude ``mean |X(j, m)|`` over slow time [P, A: 2 s of frames].

    Parameters
    ----------
    profiles : numpy.ndarray
        complex, slow time on ``axis`` (e.g. shape (frames, rx, bins) with axis=0).

    Returns
    -------
    numpy.ndarray
        The profiles' shape without ``axis``; receivers, if present, are summed by the caller.
    """
    if profiles.shape[axis] < 1:
        raise ValueError("profiles hold no frame")
    return np.abs(profiles).mean(axis=axis)


class ChestBinTracker:
    """The temporal-continuity rule: hold the chest bin unless the evidence to move is clear [P, A].

    At each check (every ``check_s`` of stamp time, scored on the last ``score_s``), the argmax bin of
    the gate is taken when no bin is held, or when it lies within ``±near_bins`` of the held bin. A
    farther bin replaces the held one only after it beats the held bin's score by more than
    ``switch_ratio`` on ``switch_checks`` consecutive checks [A: 1 bin, 2x, 3 checks]. A held bin that
    falls outside the current gate is dropped.
    """

    def __init__(self, *, near_bins: int = 1, switch_ratio: float = 2.0, switch_checks: int = 3) -> None:
        if near_bins < 0 or switch_ratio < 1 or switch_checks < 1:
            raise ValueError("need near_bins >= 0, switch_ratio >= 1, switch_checks >= 1")
        self.near_bins = near_bins
        self.switch_ratio = switch_ratio
        self.switch_checks = switch_checks
        self.bin: int | None = None
        self.switches = 0
        self._challenger: int | None = None
        self._challenger_count = 0

    def reset(self) -> None:
        """Forget the held bin (after a time jump or a configuration change)."""
        self.bin = None
        self._challenger = None
        self._challenger_count = 0

    def update(self, scores: np.ndarray, gate: tuple[int, int]) -> int:
        """One check: scores per bin (shape (bins,)) and the gate ``(lo, hi)``; returns the held bin."""
        lo, hi = gate
        if not 0 <= lo <= hi < scores.size:
            raise ValueError(f"gate {gate} outside {scores.size} bins")
        best = lo + int(np.argmax(scores[lo : hi + 1]))
        if self.bin is None or not lo <= self.bin <= hi:
            self._take(best)
            return best
        if abs(best - self.bin) <= self.near_bins:
            if best != self.bin:
                self.switches += 1
            self.bin = best
            self._challenger, self._challenger_count = None, 0
            return best
        if scores[best] > self.switch_ratio * scores[self.bin]:
            if best == self._challenger:
                self._challenger_count += 1
            else:
                self._challenger, self._challenger_count = best, 1
            if self._challenger_count >= self.switch_checks:
                self.switches += 1
                self._take(best)
        else:
            self._challenger, self._challenger_count = None, 0
        return self.bin

    def _take(self, bin_index: int) -> None:
        self.bin = bin_index
        self._challenger, self._challenger_count = None, 0
