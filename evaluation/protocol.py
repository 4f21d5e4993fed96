"""The paper's evaluation protocol: breath intervals and windowed heart rate against ground truth.

Pure functions over messages: estimates from the vitals chain and ``SimTruth`` from the simulator (or a
reference CSV). Every metric is a finite float or None when it has no data, never NaN.

The paper's protocol, as :func:`score_paper_protocol` applies it (the benchmarks' main tables):

- **Measurement span.** A recording's measurement starts when the sensing pose is reached (static: at
  once; proximity and active: the first controller ``hold``), as the paper aligns before measuring [P].
- **HR [P].** The first ``hr_windows`` = 16 windows of 20 s that start inside the measurement span (the
  paper: 50 s of data, windows starting every 2 s). *Every* window is scored (``scoring = "all"``): the
  algorithm's estimate before any gate (``hr_ungated_bpm``), against the mean instantaneous HR
  (60 / IBI) of the true beats inside the window [A]. A window for which the algorithm gives no number
  at all is counted in ``hr_missing`` and scored as a miss of 30 bpm [A] (so that dropping windows
  can never lower an every-window MAE). ``scoring = "gated"`` scores only the windows the live system
  trusts (``hr_valid``) and reports their share as ``coverage``.
- **BI [P].** The first ``bi_intervals`` = 12 intervals between consecutive true breath peaks inside
  the measurement span. Estimated peaks are the union of the windows' ``breath_peak_times_ns`` (every
  window for ``all``, the BR-valid ones for ``gated``), merged within 1 s. Each true peak is matched
  one-to-one to the nearest estimated peak within 0.4 x the median true interval [A]. A true interval
  whose two ends are both matched, with no unmatched estimated peak between the matches, scores
  ``|estimated interval - true interval|``. Missed and extra peaks count as errors: a true interval
  with an unmatched end (a missed breath), or with an unmatched estimated peak between its matches (an
  extra breath), scores an error equal to the true interval itself, as if off by a whole breath [A].
  ``bi_missed`` and ``bi_extra`` count those intervals. A true peak within ``bi_edge_margin_s`` = 1 s
  of the first or last sample any window covers is not a reference breath [A]: the signal cannot show
  a maximum at its own edge, to any chain or to a reference sensor read the same way (the paper's
  camera reference of chest motion has the same edges), so such a peak would be a "miss" of every
  chain alike. The 12 intervals then start at the first peak past the margin; a recording whose true
  peaks run out before the margin at its end scores fewer intervals.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from activevital.common.messages import SimTruth, VitalsEstimate

__all__ = [
    "MISSING_HR_ERROR_BPM",
    "bi_errors_with_misses",
    "error_stats",
    "estimates_only",
    "evaluate",
    "evaluate_against_events",
    "evaluate_against_reference",
    "format_window_rows",
    "hr_scored_windows",
    "interval_spread",
    "match_intervals",
    "merge_peaks",
    "reference_hr_bpm",
    "score_paper_protocol",
    "window_rows",
]

MISSING_HR_ERROR_BPM = 30.0
"""[bpm] the error a window scores when the algorithm gives no heart rate at all (module docstring) [A]."""

_NS = 1e9


def error_stats(
    errors: Sequence[float] | np.ndarray, prefix: str, unit: str
) -> dict[str, float | int | None]:
    """MAE, RMSE, P95 of absolute error and bias of signed ``errors``; keys ``{prefix}_mae_{unit}`` etc."""
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return {
            f"{prefix}_mae_{unit}": None,
            f"{prefix}_rmse_{unit}": None,
            f"{prefix}_p95_{unit}": None,
            f"{prefix}_bias_{unit}": None,
        }
    return {
        f"{prefix}_mae_{unit}": float(np.mean(np.abs(e))),
        f"{prefix}_rmse_{unit}": float(np.sqrt(np.mean(e * e))),
        f"{prefix}_p95_{unit}": float(np.percentile(np.abs(e), 95)),
        f"{prefix}_bias_{unit}": float(np.mean(e)),
    }


def merge_peaks(peak_times_s: np.ndarray, tolerance_s: float) -> np.ndarray:
    """Merge peaks closer than ``tolerance_s`` into one, at the median of the group [A].

    Overlapping windows report the same breath several times with slightly different times; after
    sorting, a peak within ``tolerance_s`` of the previous one joins its group.
    """
    times = np.sort(np.asarray(peak_times_s, dtype=np.float64))
    if times.size == 0:
        return times
    groups = np.split(times, np.flatnonzero(np.diff(times) > tolerance_s) + 1)
    return np.array([float(np.median(g)) for g in groups])


def match_intervals(
    true_peaks_s: np.ndarray, estimated_peaks_s: np.ndarray, *, match_fraction: float = 0.4
) -> tuple[np.ndarray, np.ndarray]:
    """Breath intervals of matched consecutive peaks: (true intervals, estimated intervals) [s] [A].

    Each true peak is matched to the nearest estimated peak when it lies within
    ``match_fraction * median(true BI)``; an estimated peak serves one true peak at most (the nearer).
    For consecutive true peaks k, k+1 that are both matched, the true interval ``t_{k+1} - t_k`` is
    compared with the interval of their matches.
    """
    truth = np.sort(np.asarray(true_peaks_s, dtype=np.float64))
    estimated = np.sort(np.asarray(estimated_peaks_s, dtype=np.float64))
    if truth.size < 2 or estimated.size < 2:
        return np.zeros(0), np.zeros(0)
    tolerance = match_fraction * float(np.median(np.diff(truth)))
    right = np.clip(np.searchsorted(estimated, truth), 1, estimated.size - 1)
    left = right - 1
    nearest = np.where(np.abs(estimated[left] - truth) <= np.abs(estimated[right] - truth), left, right)
    distance = np.abs(estimated[nearest] - truth)
    matched = distance <= tolerance
    # one estimated peak may not serve two true peaks: keep the nearer
    for k in range(1, truth.size):
        if matched[k] and matched[k - 1] and nearest[k] == nearest[k - 1]:
            if distance[k] < distance[k - 1]:
                matched[k - 1] = False
            else:
                matched[k] = False
    both = matched[:-1] & matched[1:]
    true_bi = np.diff(truth)[both]
    estimated_bi = (estimated[nearest[1:]] - estimated[nearest[:-1]])[both]
    return true_bi, estimated_bi


def reference_hr_bpm(beat_times_s: np.ndarray, start_s: float, end_s: float) -> float | None:
    """Mean instantaneous HR ``mean(60 / IBI)`` of the beats inside ``[start_s, end_s]`` [bpm] [A]."""
    beats = np.asarray(beat_times_s, dtype=np.float64)
    inside = beats[(beats >= start_s) & (beats <= end_s)]
    if inside.size < 2:
        return None
    ibi = np.diff(inside)
    ibi = ibi[ibi > 0]
    return float(np.mean(60.0 / ibi)) if ibi.size else None


def _truth_series(
    truths: Sequence[SimTruth],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    ordered = sorted(truths, key=lambda m: m.header.stamp_ns)
    stamps = np.array([m.header.stamp_ns / _NS for m in ordered])
    hr = np.array([m.hr_bpm for m in ordered])
    br = np.array([m.br_bpm for m in ordered])
    beats = np.unique(np.array([b for m in ordered for b in m.beat_times_ns], dtype=np.int64)) / _NS
    breaths = np.unique(np.array([b for m in ordered for b in m.breath_peak_times_ns], dtype=np.int64)) / _NS
    return stamps, hr, br, beats, breaths


def _mean_in(stamps: np.ndarray, values: np.ndarray, start: float, end: float) -> float | None:
    inside = (stamps >= start) & (stamps <= end)
    return float(np.mean(values[inside])) if inside.any() else None


def evaluate(
    estimates: Sequence[VitalsEstimate],
    truths: Sequence[SimTruth],
    *,
    merge_tolerance_s: float = 1.0,
    match_fraction: float = 0.4,
    bi_max_intervals: int | None = None,
    return_errors: bool = False,
) -> dict[str, Any]:
    """Score estimates against simulator truth with the paper's protocol [P] and our details [A].

    - **BI**: estimated breath peaks are the union of ``breath_peak_times_ns`` over the BR-valid
      windows, merged within ``merge_tolerance_s``; true peaks are those of the truth stream inside the
      span the valid windows cover. Intervals are compared by :func:`match_intervals` (±0.4 median BI).
      ``bi_max_intervals=12`` reproduces the paper's "first 12 intervals"; the default scores all.
    - **HR**: each HR-valid window against the mean instantaneous HR (60 / IBI) of the true beats
      inside it; when the truth carries fewer than 2 beats there, the mean of ``SimTruth.hr_bpm``.
    - **BR**: each BR-valid window against ``60 (K-1) / (t_K - t_1)`` of the true breath peaks inside
      it (the estimator's own formula); fewer than 2 peaks there: the mean of ``SimTruth.br_bpm``.
    - Invalid windows are counted (``hr_invalid``, ``br_invalid``), never scored.

    Returns
    -------
    dict
        bi_mae_s, bi_rmse_s, bi_p95_s, bi_bias_s, bi_intervals, hr_mae_bpm, hr_rmse_bpm, hr_p95_bpm,
        hr_bias_bpm, hr_windows, hr_invalid, br_mae_bpm, br_rmse_bpm, br_p95_bpm, br_bias_bpm,
        br_windows, br_invalid, windows, true_peaks, estimated_peaks; with ``return_errors`` also
        the signed per-window ``hr_errors_bpm`` and per-interval ``bi_errors_s`` (to pool subjects).
    """
    stamps, hr_truth, br_truth, beats, breaths = _truth_series(truths)
    hr_errors: list[float] = []
    br_errors: list[float] = []
    peaks: list[float] = []
    covered: list[tuple[float, float]] = []
    for e in estimates:
        start, end = e.window_start_ns / _NS, e.window_end_ns / _NS
        if e.hr_valid and e.hr_bpm is not None:
            ref = reference_hr_bpm(beats, start, end)
            if ref is None:
                ref = _mean_in(stamps, hr_truth, start, end)
            if ref is not None:
                hr_errors.append(e.hr_bpm - ref)
        if e.br_valid and e.br_bpm is not None:
            inside = breaths[(breaths >= start) & (breaths <= end)]
            ref = 60.0 * (inside.size - 1) / (inside[-1] - inside[0]) if inside.size >= 2 else None
            if ref is None:
                ref = _mean_in(stamps, br_truth, start, end)
            if ref is not None:
                br_errors.append(e.br_bpm - ref)
            peaks += [t / _NS for t in e.breath_peak_times_ns]
            covered.append((start, end))
    estimated = merge_peaks(np.array(peaks), merge_tolerance_s)
    if covered:
        lo, hi = min(c[0] for c in covered), max(c[1] for c in covered)
        true_peaks = breaths[(breaths >= lo) & (breaths <= hi)]
    else:
        true_peaks = np.zeros(0)
    true_bi, est_bi = match_intervals(true_peaks, estimated, match_fraction=match_fraction)
    if bi_max_intervals is not None:
        true_bi, est_bi = true_bi[:bi_max_intervals], est_bi[:bi_max_intervals]
    result: dict[str, Any] = {}
    result.update(error_stats(est_bi - true_bi, "bi", "s"))
    result["bi_intervals"] = int(true_bi.size)
    result.update(error_stats(hr_errors, "hr", "bpm"))
    result["hr_windows"] = len(hr_errors)
    result["hr_invalid"] = sum(1 for e in estimates if not e.hr_valid)
    result.update(error_stats(br_errors, "br", "bpm"))
    result["br_windows"] = len(br_errors)
    result["br_invalid"] = sum(1 for e in estimates if not e.br_valid)
    result["windows"] = len(estimates)
    result["true_peaks"] = int(true_peaks.size)
    result["estimated_peaks"] = int(estimated.size)
    if return_errors:
        result["hr_errors_bpm"] = [float(x) for x in hr_errors]
        result["bi_errors_s"] = [float(x) for x in est_bi - true_bi]
    return result


def estimates_only(estimates: Sequence[VitalsEstimate]) -> dict[str, float | int | None]:
    """Summary of estimates without truth: median and mean of the valid BR and HR, counts, range."""
    hr = np.array([e.hr_bpm for e in estimates if e.hr_valid and e.hr_bpm is not None], dtype=np.float64)
    br = np.array([e.br_bpm for e in estimates if e.br_valid and e.br_bpm is not None], dtype=np.float64)
    ranges = np.array([e.range_m for e in estimates], dtype=np.float64)
    intervals = np.array(
        [bi for e in estimates if e.br_valid for bi in e.breath_intervals_s], dtype=np.float64
    )

    def stat(values: np.ndarray, fn) -> float | None:
        return float(fn(values)) if values.size else None

    return {
        "windows": len(estimates),
        "hr_windows": int(hr.size),
        "br_windows": int(br.size),
        "hr_median_bpm": stat(hr, np.median),
        "hr_mean_bpm": stat(hr, np.mean),
        "br_median_bpm": stat(br, np.median),
        "br_mean_bpm": stat(br, np.mean),
        "bi_median_s": stat(intervals, np.median),
        "range_m": stat(ranges, np.median),
        "motion_windows": sum(1 for e in estimates if e.motion),
    }


def interval_spread(intervals_s: Sequence[float] | np.ndarray) -> float | None:
    """Std / mean of breath intervals [-]; None with fewer than three (too few to say how even)."""
    intervals = np.asarray(intervals_s, dtype=np.float64)
    if intervals.size < 3 or not intervals.mean() > 0:
        return None
    return float(intervals.std() / intervals.mean())


def window_rows(estimates: Sequence[VitalsEstimate], first_ns: int) -> list[dict[str, Any]]:
    """One row per window, what the chain decided in it (``activevital evaluate --windows``).

    ``end_s`` [s] is the window's last frame after ``first_ns`` (the recording's first radar stamp);
    ``hr_bpm`` the ungated heart rate, ``hr_trusted`` whether the gate trusted it; ``hr_over_br`` the
    heart rate in multiples of the breathing rate (a heart read on a breathing harmonic sits near a whole
    number); ``breath_interval_cv`` the spread of the window's breath intervals (std / mean, from three
    intervals on), which a metronome, a ventilator or a phantom keeps far below a person's.
    """
    rows = []
    for e in sorted(estimates, key=lambda e: e.window_end_ns):
        hr = e.hr_ungated_bpm if e.hr_ungated_bpm is not None else e.hr_bpm
        br = e.br_bpm if e.br_bpm is not None else e.br_ungated_bpm
        rows.append(
            {
                "end_s": (e.window_end_ns - first_ns) / 1e9,
                "br_per_min": br,
                "br_trusted": e.br_valid,
                "hr_bpm": hr,
                "hr_quality_db": e.hr_quality_db,
                "hr_trusted": e.hr_valid,
                "hr_over_br": hr / br if hr is not None and br else None,
                "breath_interval_cv": interval_spread(e.breath_intervals_s),
                "flags": list(e.flags),
            }
        )
    return rows


def format_window_rows(rows: Sequence[dict[str, Any]]) -> list[str]:
    """:func:`window_rows` as text lines, a header first; ``--`` where a value is missing."""

    def num(value: float | None, width: int, decimals: int) -> str:
        return "--".rjust(width) if value is None else f"{value:{width}.{decimals}f}"

    lines = ["   end [s]  BR [/min]  HR [bpm]  quality [dB]  trusted  HR/BR  breath CV  flags"]
    for r in rows:
        lines.append(
            f"{num(r['end_s'], 10, 1)} {num(r['br_per_min'], 10, 1)} {num(r['hr_bpm'], 9, 1)} "
            f"{num(r['hr_quality_db'], 13, 1)} {'yes' if r['hr_trusted'] else 'no':>8s} "
            f"{num(r['hr_over_br'], 6, 2)} {num(r['breath_interval_cv'], 10, 3)}  {','.join(r['flags'])}"
        )
    return lines


def evaluate_against_reference(
    estimates: Sequence[VitalsEstimate],
    reference_times_s: Sequence[float] | np.ndarray,
    reference_values: Sequence[float] | np.ndarray,
    kind: Literal["hr", "br"],
) -> dict[str, float | int | None]:
    """Score the valid HR or BR of each window against a reference series (e.g. an oximeter CSV).

    ``reference_times_s`` are on the stamps' clock [s] (``stamp_ns / 1e9``). A window's reference is
    the mean of the reference samples inside ``[window_start, window_end]``, or the reference
    interpolated at the window centre when none falls inside (windows outside the reference's span
    are not scored).
    """
    if kind not in ("hr", "br"):
        raise ValueError(f"kind must be 'hr' or 'br', got {kind!r}")
    times = np.asarray(reference_times_s, dtype=np.float64)
    values = np.asarray(reference_values, dtype=np.float64)
    if times.shape != values.shape or times.ndim != 1:
        raise ValueError("reference_times_s and reference_values must be 1-D of the same length")
    keep = np.isfinite(times) & np.isfinite(values)
    order = np.argsort(times[keep], kind="stable")
    times, values = times[keep][order], values[keep][order]
    errors: list[float] = []
    invalid = 0
    for e in estimates:
        valid = e.hr_valid if kind == "hr" else e.br_valid
        value = e.hr_bpm if kind == "hr" else e.br_bpm
        if not valid or value is None:
            invalid += 1
            continue
        start, end = e.window_start_ns / _NS, e.window_end_ns / _NS
        ref = _mean_in(times, values, start, end)
        if ref is None and times.size and times[0] <= 0.5 * (start + end) <= times[-1]:
            ref = float(np.interp(0.5 * (start + end), times, values))
        if ref is not None:
            errors.append(value - ref)
    unit = "bpm"
    result = error_stats(errors, kind, unit)
    result[f"{kind}_windows"] = len(errors)
    result[f"{kind}_invalid"] = invalid
    return result


def evaluate_against_events(
    estimates: Sequence[VitalsEstimate],
    *,
    beat_times_s: Sequence[float] | np.ndarray | None = None,
    breath_times_s: Sequence[float] | np.ndarray | None = None,
    merge_tolerance_s: float = 1.0,
    match_fraction: float = 0.4,
) -> dict[str, Any]:
    """Score estimates against reference event times with the same rules as :func:`evaluate` [P, A].

    ``beat_times_s`` are heartbeats (ECG R peaks, PPG pulse peaks), ``breath_times_s`` breath peaks (end
    of inhalation, from a respiration belt), both on the stamps' clock [s] (``stamp_ns / 1e9``).

    - **HR**: each HR-valid window against the mean instantaneous HR ``mean(60 / IBI)`` of the beats
      inside it (:func:`reference_hr_bpm`); a window with fewer than 2 beats inside is not scored.
    - **BR**: each BR-valid window against ``60 (K-1) / (t_K - t_1)`` of the breath peaks inside it.
    - **BI**: the merged breath peaks of the BR-valid windows against the reference peaks in the span
      those windows cover, by :func:`match_intervals`.

    Returns
    -------
    dict
        With beats: hr_mae_bpm, hr_rmse_bpm, hr_p95_bpm, hr_bias_bpm, hr_windows, hr_invalid,
        reference_beats. With breaths: the same for br, bi_* and bi_intervals, true_peaks,
        estimated_peaks, reference_breaths.
    """
    result: dict[str, Any] = {}
    if beat_times_s is not None:
        beats = np.sort(np.asarray(beat_times_s, dtype=np.float64))
        hr_errors: list[float] = []
        for e in estimates:
            if e.hr_valid and e.hr_bpm is not None:
                ref = reference_hr_bpm(beats, e.window_start_ns / _NS, e.window_end_ns / _NS)
                if ref is not None:
                    hr_errors.append(e.hr_bpm - ref)
        result.update(error_stats(hr_errors, "hr", "bpm"))
        result["hr_windows"] = len(hr_errors)
        result["hr_invalid"] = sum(1 for e in estimates if not e.hr_valid)
        result["reference_beats"] = int(beats.size)
    if breath_times_s is not None:
        breaths = np.sort(np.asarray(breath_times_s, dtype=np.float64))
        br_errors: list[float] = []
        peaks: list[float] = []
        covered: list[tuple[float, float]] = []
        for e in estimates:
            if not (e.br_valid and e.br_bpm is not None):
                continue
            start, end = e.window_start_ns / _NS, e.window_end_ns / _NS
            inside = breaths[(breaths >= start) & (breaths <= end)]
            if inside.size >= 2:
                br_errors.append(e.br_bpm - 60.0 * (inside.size - 1) / (inside[-1] - inside[0]))
            peaks += [t / _NS for t in e.breath_peak_times_ns]
            covered.append((start, end))
        estimated = merge_peaks(np.array(peaks), merge_tolerance_s)
        if covered:
            lo, hi = min(c[0] for c in covered), max(c[1] for c in covered)
            true_peaks = breaths[(breaths >= lo) & (breaths <= hi)]
        else:
            true_peaks = np.zeros(0)
        true_bi, est_bi = match_intervals(true_peaks, estimated, match_fraction=match_fraction)
        result.update(error_stats(est_bi - true_bi, "bi", "s"))
        result["bi_intervals"] = int(true_bi.size)
        result.update(error_stats(br_errors, "br", "bpm"))
        result["br_windows"] = len(br_errors)
        result["br_invalid"] = sum(1 for e in estimates if not e.br_valid)
        result["true_peaks"] = int(true_peaks.size)
        result["estimated_peaks"] = int(estimated.size)
        result["reference_breaths"] = int(breaths.size)
    return result


def bi_errors_with_misses(
    true_peaks_s: np.ndarray, estimated_peaks_s: np.ndarray, max_intervals: int, match_fraction: float = 0.4
) -> tuple[np.ndarray, int, int]:
    """Signed BI errors of the first ``max_intervals`` true intervals, misses and extras counted.

    The rule is the module docstring's BI paragraph. Returns (errors [s], missed, extra): an interval
    with a missed end or an extra peak inside scores ``+true interval``.
    """
    truth = np.sort(np.asarray(true_peaks_s, dtype=np.float64))
    estimated = np.sort(np.asarray(estimated_peaks_s, dtype=np.float64))
    if truth.size < 2:
        return np.zeros(0), 0, 0
    truth = truth[: max_intervals + 1]
    true_bi = np.diff(truth)
    if estimated.size == 0:
        return true_bi.copy(), int(true_bi.size), 0
    tolerance = match_fraction * float(np.median(true_bi))
    # One-to-one nearest matching, closest pairs first.
    pairs = sorted(
        (abs(e - t), i, j)
        for i, t in enumerate(truth)
        for j, e in enumerate(estimated)
        if abs(e - t) <= tolerance
    )
    match = np.full(truth.size, -1)
    used = np.zeros(estimated.size, bool)
    for _, i, j in pairs:
        if match[i] < 0 and not used[j]:
            match[i], used[j] = j, True
    errors, missed, extra = [], 0, 0
    for k, bi in enumerate(true_bi):
        a, b = match[k], match[k + 1]
        if a < 0 or b <= a:
            errors.append(bi)
            missed += 1
        elif b - a > 1:  # estimated peaks between the two matches: none of them can be matched
            errors.append(bi)
            extra += 1
        else:
            errors.append((estimated[b] - estimated[a]) - bi)
    return np.asarray(errors, dtype=np.float64), missed, extra


def _hr_considered(
    estimates: Sequence[VitalsEstimate], start_s: float, hr_windows: int
) -> list[VitalsEstimate]:
    """The first ``hr_windows`` windows starting at or after ``start_s``, in time order."""
    ordered = sorted(estimates, key=lambda e: e.window_start_ns)
    return [e for e in ordered if e.window_start_ns / _NS >= start_s - 1e-6][:hr_windows]


def hr_scored_windows(
    estimates: Sequence[VitalsEstimate],
    truths: Sequence[SimTruth],
    *,
    start_s: float = 0.0,
    hr_windows: int = 16,
) -> list[tuple[VitalsEstimate, float]]:
    """The windows :func:`score_paper_protocol` scores for HR, in time order, each with its reference [bpm].

    The first ``hr_windows`` windows starting at or after ``start_s``; of those, the ones with a reference
    (:func:`reference_hr_bpm` of the true beats inside, else the mean true HR over the window).
    """
    stamps, hr_truth, _, beats, _ = _truth_series(truths)
    out = []
    for e in _hr_considered(estimates, start_s, hr_windows):
        start, end = e.window_start_ns / _NS, e.window_end_ns / _NS
        ref = reference_hr_bpm(beats, start, end)
        if ref is None:
            ref = _mean_in(stamps, hr_truth, start, end)
        if ref is not None:
            out.append((e, ref))
    return out


def score_paper_protocol(
    estimates: Sequence[VitalsEstimate],
    truths: Sequence[SimTruth],
    *,
    start_s: float = 0.0,
    scoring: Literal["all", "gated"] = "all",
    hr_windows: int = 16,
    bi_intervals: int = 12,
    merge_tolerance_s: float = 1.0,
    bi_edge_margin_s: float = 1.0,
) -> dict[str, Any]:
    """One recording scored by the paper's protocol (module docstring) from ``start_s`` on.

    Returns
    -------
    dict
        ``hr_errors_bpm`` (signed, one per scored window), ``bi_errors_s`` (signed, one per interval),
        ``hr_windows`` (windows considered), ``hr_scored``, ``hr_missing``, ``coverage`` (scored /
        considered), ``bi_intervals``, ``bi_missed``, ``bi_extra``, ``scoring``.
    """
    if scoring not in ("all", "gated"):
        raise ValueError(f"scoring must be 'all' or 'gated', got {scoring!r}")
    _, _, _, _, breaths = _truth_series(truths)
    ordered = sorted(estimates, key=lambda e: e.window_start_ns)
    considered = _hr_considered(estimates, start_s, hr_windows)
    hr_errors: list[float] = []
    missing = 0
    for e, ref in hr_scored_windows(estimates, truths, start_s=start_s, hr_windows=hr_windows):
        if scoring == "gated":
            if e.hr_valid and e.hr_bpm is not None:
                hr_errors.append(e.hr_bpm - ref)
            continue
        value = e.hr_ungated_bpm if e.hr_ungated_bpm is not None else e.hr_bpm
        if value is None:
            missing += 1
            hr_errors.append(MISSING_HR_ERROR_BPM)
        else:
            hr_errors.append(value - ref)
    peaks = [
        t / _NS
        for e in ordered
        if (scoring == "all" or e.br_valid) and e.window_end_ns / _NS >= start_s
        for t in e.breath_peak_times_ns
    ]
    estimated = merge_peaks(np.array(peaks), merge_tolerance_s)
    true_peaks = breaths[breaths >= start_s]
    if ordered:
        # The span the windows cover; a true peak at its edge cannot be told from the edge itself.
        first = min(e.window_start_ns for e in ordered) / _NS + bi_edge_margin_s
        last = max(e.window_end_ns for e in ordered) / _NS - bi_edge_margin_s
        true_peaks = true_peaks[(true_peaks >= first) & (true_peaks <= last)]
    bi, missed, extra = bi_errors_with_misses(true_peaks, estimated, bi_intervals)
    scored = len(hr_errors) - missing
    return {
        "scoring": scoring,
        "hr_errors_bpm": [float(x) for x in hr_errors],
        "bi_errors_s": [float(x) for x in bi],
        "hr_windows": len(considered),
        "hr_scored": scored,
        "hr_missing": missing,
        "coverage": scored / len(considered) if considered else None,
        "bi_intervals": int(bi.size),
        "bi_missed": missed,
        "bi_extra": extra,
    }
