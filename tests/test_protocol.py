"""The evaluation protocol on hand-built estimates and truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activevital.common.messages import Header, SimTruth, VitalsEstimate
from activevital.evaluation.protocol import (
    MISSING_HR_ERROR_BPM,
    bi_errors_with_misses,
    estimates_only,
    evaluate,
    evaluate_against_reference,
    match_intervals,
    merge_peaks,
    reference_hr_bpm,
    score_paper_protocol,
)

NS = 1_000_000_000


def truth_stream(duration_s: float = 50.0) -> list[SimTruth]:
    """Truth at 10 Hz: beats every 0.8 s (75 bpm), breath peaks every 4 s starting at 1 s."""
    beats = np.arange(0.3, duration_s, 0.8)
    breaths = np.arange(1.0, duration_s, 4.0)
    messages = []
    previous = -1.0
    for k in range(int(duration_s * 10)):
        now = k / 10
        messages.append(
            SimTruth(
                header=Header(stamp_ns=round(now * NS)),
                scenario="unit",
                seed=0,
                br_bpm=15.0,
                hr_bpm=75.0,
                breath_peak_times_ns=[round(b * NS) for b in breaths if previous < b <= now],
                beat_times_ns=[round(b * NS) for b in beats if previous < b <= now],
                chest_point_m=(1.0, 0.0, 0.0),
                chest_normal=(-1.0, 0.0, 0.0),
                radar_position_m=(0.0, 0.0, 0.0),
                range_m=1.0,
                incidence_deg=0.0,
            )
        )
        previous = now
    return messages


def estimate(
    start_s: float, hr: float | None, br: float | None, peaks_s: list[float], valid: bool = True
) -> VitalsEstimate:
    peaks_ns = [round(p * NS) for p in peaks_s]
    return VitalsEstimate(
        header=Header(stamp_ns=int((start_s + 20) * NS)),
        algorithm="activevital",
        window_start_ns=int(start_s * NS),
        window_end_ns=int((start_s + 19.95) * NS),
        hr_bpm=hr if valid else None,
        br_bpm=br if valid else None,
        breath_peak_times_ns=peaks_ns,
        breath_intervals_s=list(np.diff(peaks_s)),
        range_bin=39,
        range_m=1.0,
        hr_valid=valid,
        br_valid=valid,
        frames=400,
    )


def test_hr_reference_is_the_mean_instantaneous_rate() -> None:
    beats = np.array([0.0, 1.0, 1.5, 2.5])  # IBIs 1.0, 0.5, 1.0 -> 60, 120, 60
    assert reference_hr_bpm(beats, 0.0, 3.0) == pytest.approx(80.0)
    assert reference_hr_bpm(beats, 0.2, 1.2) is None


def test_merge_and_match() -> None:
    merged = merge_peaks(np.array([1.0, 1.1, 0.95, 5.0, 5.2, 9.0]), 0.5)
    np.testing.assert_allclose(merged, [1.0, 5.1, 9.0])
    truth = np.array([1.0, 5.0, 9.0, 13.0])
    true_bi, est_bi = match_intervals(truth, np.array([1.2, 5.0, 11.5, 13.1]))  # 11.5: 2.5 s off, unmatched
    np.testing.assert_allclose(true_bi, [4.0])
    np.testing.assert_allclose(est_bi, [3.8])


def test_evaluate_scores_valid_windows_only() -> None:
    truths = truth_stream()
    estimates = [
        estimate(0.0, 76.0, 15.5, [1.1, 5.0, 9.0, 13.0, 17.0]),
        estimate(2.0, 73.0, 14.5, [5.0, 9.0, 13.0, 17.1, 21.0]),
        estimate(4.0, 200.0, 3.0, [8.0], valid=False),
    ]
    result = evaluate(estimates, truths)
    # true HR 75 in both windows: errors +1 and -2
    assert result["hr_mae_bpm"] == pytest.approx(1.5)
    assert result["hr_rmse_bpm"] == pytest.approx(math.sqrt(2.5))
    assert result["hr_windows"] == 2 and result["hr_invalid"] == 1
    # true BR from the truth peaks inside each window is 15.0
    assert result["br_mae_bpm"] == pytest.approx(0.5)
    # merged peaks 1.1, 5.0, 9.0, 13.0, 17.05, 21.0 vs truth 1, 5, ..., 21 -> BI errors -0.1, 0, 0, 0.05, -0.05
    assert result["bi_intervals"] == 5
    assert result["bi_mae_s"] == pytest.approx(0.04)
    assert evaluate(estimates, truths, bi_max_intervals=2)["bi_intervals"] == 2


def test_empty_metrics_are_none_not_nan() -> None:
    result = evaluate([estimate(0.0, None, None, [], valid=False)], truth_stream(25.0))
    for key in ("bi_mae_s", "bi_rmse_s", "hr_mae_bpm", "hr_rmse_bpm", "br_mae_bpm", "hr_p95_bpm"):
        assert result[key] is None
    assert result["hr_windows"] == 0 and result["bi_intervals"] == 0


def test_estimates_only_and_reference() -> None:
    estimates = [
        estimate(0.0, 70.0, 14.0, [1.0, 5.0]),
        estimate(2.0, 72.0, 16.0, [5.0, 9.0]),
        estimate(4.0, 1.0, 1.0, [], valid=False),
    ]
    summary = estimates_only(estimates)
    assert summary["hr_median_bpm"] == pytest.approx(71.0) and summary["br_mean_bpm"] == pytest.approx(15.0)
    assert summary["hr_windows"] == 2 and summary["windows"] == 3 and summary["range_m"] == pytest.approx(1.0)
    times = np.arange(0.0, 30.0, 1.0)
    result = evaluate_against_reference(estimates, times, np.full(times.size, 71.0), "hr")
    assert (
        result["hr_mae_bpm"] == pytest.approx(1.0) and result["hr_windows"] == 2 and result["hr_invalid"] == 1
    )
    with pytest.raises(ValueError):
        evaluate_against_reference(estimates, times, times[:-1], "hr")


def test_bi_rule_counts_missed_and_extra_peaks_as_whole_interval_errors() -> None:
    truth = np.arange(1.0, 60.0, 4.0)  # intervals of 4 s
    exact = truth + 0.1
    errors, missed, extra = bi_errors_with_misses(truth, exact, 12)
    assert errors.size == 12 and np.allclose(errors, 0.0) and (missed, extra) == (0, 0)
    # Drop the estimate of the 4th true peak: the two intervals touching it are missed.
    errors, missed, extra = bi_errors_with_misses(truth, np.delete(exact, 3), 12)
    assert missed == 2 and extra == 0
    assert np.count_nonzero(errors == 4.0) == 2 and np.allclose(np.delete(errors, [2, 3]), 0.0)
    # An extra estimated peak in the middle of the 6th interval: that interval is an error.
    errors, missed, extra = bi_errors_with_misses(truth, np.sort(np.append(exact, truth[5] + 2.0)), 12)
    assert (missed, extra) == (0, 1) and errors[5] == 4.0 and np.allclose(np.delete(errors, 5), 0.0)
    # Timing errors of matched peaks count as such.
    shifted = exact.copy()
    shifted[2] += 0.5
    errors, _, _ = bi_errors_with_misses(truth, shifted, 12)
    assert errors[1] == pytest.approx(0.5) and errors[2] == pytest.approx(-0.5)


def test_paper_protocol_scores_every_window_from_the_measurement_start() -> None:
    truths = truth_stream(60.0)
    estimates = []
    for k, start in enumerate(np.arange(0.0, 40.0, 2.0)):
        e = estimate(
            float(start), 75.0 + (k % 3), 15.0, [b for b in np.arange(1.0, 60.0, 4.0)], valid=k % 2 == 0
        )
        update = {"hr_ungated_bpm": 75.0 + (k % 3), "br_ungated_bpm": 15.0}
        if k == 7:
            update["hr_ungated_bpm"] = None  # the algorithm gave no number at all
        estimates.append(e.model_copy(update=update))
    every = score_paper_protocol(estimates, truths, start_s=4.0, scoring="all")
    assert every["hr_windows"] == 16  # windows starting at 4, 6, ..., 34
    assert every["hr_missing"] == 1 and MISSING_HR_ERROR_BPM in every["hr_errors_bpm"]
    assert every["coverage"] == pytest.approx(15 / 16)
    gated = score_paper_protocol(estimates, truths, start_s=4.0, scoring="gated")
    assert gated["hr_scored"] == 8 and gated["coverage"] == pytest.approx(0.5)
    assert max(abs(e) for e in gated["hr_errors_bpm"]) <= 2.0 + 1e-9
    assert every["bi_intervals"] == 12 and every["bi_missed"] == every["bi_extra"] == 0
    with pytest.raises(ValueError):
        score_paper_protocol(estimates, truths, scoring="best")  # type: ignore[arg-type]


def test_a_true_breath_at_the_edge_of_the_data_is_no_reference_breath() -> None:
    # Breath peaks every 4 s from 0.3 s: the first sits 0.3 s after the first sample any window holds,
    # where no signal can show a maximum. The chain finds every other peak.
    truths = truth_stream(60.0)
    for t in truths:
        t.breath_peak_times_ns = [p - round(0.7 * NS) for p in t.breath_peak_times_ns]
    found = list(np.arange(4.3, 60.0, 4.0))
    estimates = [estimate(float(s), 75.0, 15.0, found) for s in np.arange(0.0, 40.0, 2.0)]
    kept = score_paper_protocol(estimates, truths, start_s=0.0)
    assert (kept["bi_missed"], kept["bi_extra"]) == (0, 0) and kept["bi_intervals"] == 12
    assert max(abs(e) for e in kept["bi_errors_s"]) < 1e-6
    # Without the margin that peak is a miss that no chain could avoid.
    strict = score_paper_protocol(estimates, truths, start_s=0.0, bi_edge_margin_s=0.0)
    assert strict["bi_missed"] == 1 and strict["bi_errors_s"][0] == pytest.approx(4.0)
    # The margin is counted from the data, not from the measurement start: a peak 0.3 s after a hold
    # at 4 s, which the windows before the hold cover, is a reference breath, and missing it counts.
    late = [estimate(float(s), 75.0, 15.0, found[1:]) for s in np.arange(0.0, 40.0, 2.0)]
    assert score_paper_protocol(late, truths, start_s=4.0)["bi_missed"] == 1
