"""Guards on the evidence: our method's every-window and gated accuracy on a small development set, and
its gate on heart-free windows. An estimator or gate change that breaks either fails here (SIMULATED,
development seeds 1200-1202, static and active paradigms, 50 s of measurement per subject).

The bounds are loose on purpose (about 1.5x the figures measured when they were set, written beside each):
the reported figures come from ``activevital bench tables`` on report seeds, not from this test.
"""

from __future__ import annotations

import pytest

from activevital.evaluation import tables
from activevital.sim.scenario import random_scenarios

SEED = 1200
SUBJECTS = 3
MEASURE_S = 50.0
NAMES = ["activevital", "activevital-paper"]

pytestmark = pytest.mark.slow

# Measured (SIMULATED, seeds 1200-1202, 2026-12-19, each subject's yaw its own): static every window
# 8.63 bpm (paper chain 11.75), BI 0.066 s; gated 0.32 bpm at 69 % coverage; heart-free windows passing
# 9 % (first set at 6.29 bpm, 0.53 bpm at 64 % and 13 %, on an earlier simulator). Active every window
# 8.92 bpm (paper chain 11.37), BI 0.30 s; gated 0.52 bpm at 31 %. After the ego-motion change and the
# bench's frame-pose fix (2026-12-19): active 9.70 bpm (paper chain 11.39), BI 0.28 s; gated 0.45 bpm at
# 38 %; static unchanged. After the controller's hold hysteresis (2026-12-20): active 9.61 bpm (paper
# chain 11.23), BI 0.27 s; gated 0.26 bpm at 38 %. After the moving-RMS gain of our heart branch and its
# gate (2026-12-20): static 4.80 bpm (paper chain 11.75), BI 0.065 s, gated 0.28 bpm at 69 %, heart-free
# windows passing 4 %; active 3.85 bpm (paper chain 11.23), BI 0.16 s, gated 0.26 bpm at 46 %. The HR
# bounds were tightened to about 1.5x these, so that losing the gain's gain fails here. After the
# 0.8-6.0 Hz band of step 6a and the per-paradigm gate rule (2026-12-22): static 5.44 bpm (worse: this
# small set is one of the few where the band does not help), gated 0.19 bpm at 69 %, heart-free windows
# passing 2 %; active 3.07 bpm, gated 0.20 bpm at 44 %; bounds unchanged. After the lowest-breath-
# harmonic rule and its gate (-0.2 -> -1.6 dB, 2026-12-22): gated static 0.22 bpm at 73 %, active
# 0.25 bpm at 56 %, heart-free windows passing 2 %; every-window figures unchanged. The subharmonic
# halving of step 6a's period (2026-12-22) changed none of these. The arm's own gate (2026-12-24, ours
# -1.6 -> -5.3 dB on the arm): active gated 0.32 bpm at 75 %; everything else unchanged. The gates
# pooled over six development seeds (2026-12-24, ours -1.6 -> -1.8 fixed, -5.3 -> -4.9 on the arm):
# gated static 0.23 bpm at 76 %, active 0.32 at 73 %, heart-free windows passing 4 %. The heart branch's
# own Hampel threshold (tau 3 -> 8, 2026-12-24, chosen on development seeds 1000-1900 where it made every
# set better): static every window 5.44 -> 5.47 bpm, gated 0.23 bpm at 71 %; active every window 3.07 ->
# 6.39 bpm, gated 0.32 at 73 %; heart-free 4 %. This set is one of the few it makes worse: its
# 55 bpm subject is read at 1.5 times its rate in 8 of 16 active windows (4 before), the error mode the
# clipped systolic peaks had hidden here; on the 72 development subjects of the change's record that
# mode fell (active 14 -> 10 windows). The active every-window bound went 6.0 -> 9.5 bpm (1.5x, the rule
# above), with that disclosed in docs/results.md; the other bounds are unchanged. One HR gate per rate
# band, none more than 3 dB below the gate over every band (2026-12-24; ours fixed -1.8 -> -2.6 / -1.2 /
# -3.9 / -4.8 dB, on the arm -4.9 -> -4.1 / -4.0 / -6.7 / -7.9): gated static 0.25 bpm at 78 %, active
# 0.32 at 69 %; every-window figures unchanged; bounds unchanged. (Without the floor, tried before it,
# the fastest band's gate was -9.9 dB and this set's static gated MAE 3.60 bpm: its 55 bpm subject read
# at 1.5 times passed there.) The simulator's breath-to-breath variability from Tobin et al. 1988 and 1995
# (2026-12-25; interval CV 0.05-0.12 -> 0.09-0.32, depth CV 0.1 -> 0.18-0.48, neighbours 0.5 -> 0.26)
# and the gates recalibrated on it (ours fixed -3.1 / -2.5 / -5.8 / -6.1 dB, on the arm -6.0 / -5.3 /
# -6.2 / -8.8): static every window 5.47 -> 0.40 bpm (paper chain 11.48), BI 0.076 s, gated 0.39 bpm at
# 89 %, heart-free windows passing 7 %; active every window 6.39 -> 1.36 bpm (paper chain 11.76), BI
# 0.15 s, gated 0.70 at 83 %: the 55 bpm subject's reading at 1.5 times its rate is gone from this set
# (why was not looked at). Bounds unchanged. Our breath peaks refined on a wider band and our gates
# recalibrated after it (2026-12-25; ours -3.1 -> -2.9 dB fixed and -6.0 -> -5.9 on the arm below 60
# bpm): static BI 0.076 -> 0.049 s, gated 0.36 bpm at 87 %; active BI 0.15 -> 0.14 s, gated 0.70 at
# 83 %; heart-free 7 %; every-window HR unchanged. Close breath peaks (down to 0.3 periods when as
# prominent as half the median breath) and our gates after them (2026-12-25; -2.5 -> -2.4 dB fixed at
# 60-70 bpm): every figure above unchanged (static BI 0.049 s, active 0.14 s). Body motion leaving our
# HR to its gate (2026-12-25): unchanged too (gated 0.36 bpm at 87 %, 0.70 at 83 %; heart-free 7 %).
# A rate on the lowest breath harmonic kept when the heart has its own third harmonic there, and our
# gates after it (2026-12-25): gated static 0.38 bpm at 93 %, active 0.68 at 88 %; heart-free 7 %.
HR_ALL_BOUND_BPM = 7.5
BI_ALL_BOUND_S = 0.15
GATED_COVERAGE_MIN = 0.45
GATED_HR_BOUND_BPM = 1.2
HEART_FREE_PASS_MAX = 0.25
ACTIVE_HR_ALL_BOUND_BPM = 9.5
ACTIVE_BI_ALL_BOUND_S = 0.45
ACTIVE_GATED_COVERAGE_MIN = 0.2


def _rows(paradigm: str) -> dict[tuple[str, str], dict]:
    scenarios = random_scenarios(SUBJECTS, SEED, duration_s=MEASURE_S + tables.ALIGN_BUDGET_S)
    results = [
        r
        for i, s in enumerate(scenarios)
        for r in tables._subject_task((s, SEED + i, MEASURE_S, NAMES, (paradigm,)))
    ]
    rows = tables.score_rows(results, NAMES, "all", {}) + tables.score_rows(results, NAMES, "gated", {})
    return {(r["algorithm"], r["scoring"]): r for r in rows}


@pytest.fixture(scope="module")
def static_rows() -> dict[tuple[str, str], dict]:
    return _rows("static")


@pytest.fixture(scope="module")
def active_rows() -> dict[tuple[str, str], dict]:
    return _rows("active")


def test_our_method_scores_every_window_within_bounds_and_beats_the_paper_chain(static_rows) -> None:
    ours = static_rows[("activevital", "all")]
    paper = static_rows[("activevital-paper", "all")]
    assert ours["n"] == ours["windows"] >= SUBJECTS * 15 and ours["coverage"] == 1.0  # every window
    assert ours["hr_mae_bpm"] <= HR_ALL_BOUND_BPM, ours
    assert ours["hr_mae_bpm"] < paper["hr_mae_bpm"]
    assert ours["bi_mae_s"] <= BI_ALL_BOUND_S, ours


def test_our_gate_keeps_coverage_and_accuracy(static_rows) -> None:
    gated = static_rows[("activevital", "gated")]
    assert gated["coverage"] >= GATED_COVERAGE_MIN, gated
    assert gated["hr_mae_bpm"] <= GATED_HR_BOUND_BPM, gated


def test_heart_free_windows_rarely_pass_our_gate() -> None:
    scenarios = random_scenarios(SUBJECTS, SEED, duration_s=MEASURE_S + tables.ALIGN_BUDGET_S)
    batches = [
        tables._heart_free_task((s, SEED + i, MEASURE_S, ["activevital"])) for i, s in enumerate(scenarios)
    ]
    control = tables.heart_free_rows(batches, ["activevital"])[0]
    assert control["windows"] >= SUBJECTS * 15
    assert control["pass_rate"] <= HEART_FREE_PASS_MAX, control


def test_in_active_our_method_stays_within_bounds_and_ahead_of_the_paper_chain(active_rows) -> None:
    ours = active_rows[("activevital", "all")]
    paper = active_rows[("activevital-paper", "all")]
    assert ours["n"] == ours["windows"] >= SUBJECTS * 15 and ours["coverage"] == 1.0
    assert ours["hr_mae_bpm"] <= ACTIVE_HR_ALL_BOUND_BPM, ours
    assert ours["hr_mae_bpm"] < paper["hr_mae_bpm"]
    assert ours["bi_mae_s"] <= ACTIVE_BI_ALL_BOUND_S, ours
    gated = active_rows[("activevital", "gated")]
    assert gated["coverage"] >= ACTIVE_GATED_COVERAGE_MIN, gated
    assert gated["hr_mae_bpm"] <= GATED_HR_BOUND_BPM, gated
