"""Smoke test of the paper's tables on one short simulated subject: structure, not accuracy."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from activevital.evaluation import tables
from activevital.services.vitals import algorithms
from activevital.services.vitals.pipeline import VitalsSettings
from activevital.sim.scenario import random_scenarios


def test_one_short_subject_gives_every_paradigm_algorithm_and_scoring_row(tmp_path) -> None:
    result = tables.run_tables(
        subjects=1, seed=1003, duration_s=24.0, stats_recordings=0, fast_subjects=0, out_dir=tmp_path
    )
    names = algorithms.names()
    rows = result["rows"]
    import numpy
    import scipy

    assert result["environment"] == tables.environment()
    assert (result["environment"]["numpy"], result["environment"]["scipy"]) == (
        numpy.__version__,
        scipy.__version__,
    )
    assert [(r["scoring"], r["paradigm"], r["algorithm"]) for r in rows] == [
        (s, p, a) for s in ("all", "gated") for p in tables.PARADIGMS for a in names
    ]
    for r in rows:
        # 24 s of measurement (plus the 8 s alignment budget of the closed loop) with 20 s windows every
        # 2 s: at most 7 windows start inside the measurement span
        assert 1 <= r["windows"] <= (3 if r["paradigm"] == "static" else 7)
        assert 0.0 <= r["coverage"] <= 1.0 and r["seeds"]["subjects"] == 1003
        assert r["seeds"]["set"] == "development"
        if r["scoring"] == "all":
            assert r["n"] == r["windows"]  # every window scored
        else:
            assert r["n"] == round(r["coverage"] * r["windows"]) <= r["windows"]
        assert r["n"] == 0 or r["hr_mae_bpm"] >= 0.0
        assert r["hr_mae_ci95_bpm"] is None  # one subject: no interval over subjects
    table = result["markdown"].splitlines()
    for p in tables.PARADIGMS:
        for a in names:
            # every-window and gated rows, and a heart-free row in static and active
            expected = 3 if p in ("static", "active") else 2
            assert sum(line.startswith(f"| {p} | {a} |") for line in table) == expected
    assert {(c["paradigm"], c["algorithm"]) for c in result["heart_free"]} == {
        (p, a) for p in ("static", "active") for a in names
    }
    for c in result["heart_free"]:
        assert c["windows"] > 0 and 0 <= c["passed"] <= c["windows"]
    assert result["statistics"]["recordings"] == 0 and result["statistics"]["per_recording"] == []
    assert result["paired"] == []  # one subject: nothing to pair over
    assert result["targets"]["ours_best_hr_shown"] is False
    assert set(result["targets"]) >= {"active_all_hr_mae_le_2_0_bpm", "heart_free_pass_le_10pct"}


def test_turned_subject_keeps_its_side_and_turns_30_to_45_degrees() -> None:
    scenarios = tables.random_scenarios(6, 11, duration_s=10.0)
    turned_yaws, static_yaws = [], []
    for scenario in scenarios:
        turned = tables.turned_scenario(scenario)
        assert 30.0 <= abs(turned.subject.yaw_deg) <= 45.0
        assert (turned.subject.yaw_deg >= 0) == (scenario.subject.yaw_deg >= 0)
        assert turned.subject.chest_position_m == scenario.subject.chest_position_m
        turned_yaws.append(abs(turned.subject.yaw_deg))
        static = tables.static_scenario(scenario)
        assert abs(static.subject.yaw_deg) <= tables.STATIC_YAW_DEG
        static_yaws.append(static.subject.yaw_deg)
    # Each subject its own geometry: the bench once gave every subject of a run the same yaw.
    assert len(set(turned_yaws)) == len(scenarios) and len(set(static_yaws)) == len(scenarios)
    assert max(turned_yaws) - min(turned_yaws) > 3.0
    # and the same subject the same yaw in every run
    again = tables.random_scenarios(6, 11, duration_s=10.0)
    assert [abs(tables.turned_scenario(s).subject.yaw_deg) for s in again] == turned_yaws


def test_the_bench_keeps_hold_once_aligned_instead_of_flapping_to_lost() -> None:
    # SIMULATED, development seed 1000, subject 0, active, 60 s. The keypoint model runs at 2.8 Hz on
    # the camera's 15 Hz frames; the bench once slowed the camera to 3 Hz after hold, which beat
    # against the model's rate, halved the anchors and read one invalid anchor as a lost person
    # (9 entries into `lost` in these 60 s). Occlusions (0.5 /min) may still cost a real one.
    from activevital.sim.scenario import random_scenarios

    scenario = random_scenarios(1, 1000)[0]
    rec = tables.simulate(tables.turned_scenario(scenario), "active", 60.0)
    states = [s.state.value for s in rec.statuses]
    assert "hold" in states
    after_hold = states[states.index("hold") :]
    entries = sum(1 for a, b in itertools.pairwise(after_hold) if b == "lost" and a != "lost")
    assert entries <= 2, entries
    held = sum(1 for s in after_hold if s == "hold") / len(after_hold)
    assert held > 0.8, held


def test_each_radar_frame_is_rendered_where_the_arm_was_at_its_stamp(monkeypatch) -> None:
    # SIMULATED, development seed 1000, subject 0, active, 12 s: the alignment moves the arm fast. The
    # bench once rendered a frame with the next 50 Hz arm step's pose, up to 10 ms after the frame's
    # stamp (millimetres at the arm's speed), while arm/state said where the arm was at the stamp.
    from activevital.sim.radar import RadarSimulator
    from activevital.sim.scenario import random_scenarios

    rendered: list[tuple[float, tuple[float, float, float]]] = []
    real_frame = RadarSimulator.frame

    def frame(self, index, t_s, pose):  # the real renderer, its pose noted on the way
        rendered.append((t_s, tuple(pose.position_m)))
        return real_frame(self, index, t_s, pose)

    monkeypatch.setattr(RadarSimulator, "frame", frame)
    rec = tables.simulate(tables.turned_scenario(random_scenarios(1, 1000)[0]), "active", 12.0)
    arm_t = np.array([s.header.stamp_ns for s in rec.arm_states], float) / 1e9
    arm_p = np.array([s.position_m for s in rec.arm_states])
    speeds = np.linalg.norm(np.diff(arm_p, axis=0), axis=1) / np.diff(arm_t)
    assert speeds.max() > 0.05  # the arm did move fast here: the check below could fail
    assert len(rendered) == len(rec.frames)
    for t, position in rendered:
        expected = [np.interp(t, arm_t, arm_p[:, k]) for k in range(3)]
        assert np.allclose(position, expected, atol=1e-7), (t, position, expected)


def test_the_interval_over_subjects_holds_the_pooled_mae_and_widens_with_a_subject_unlike_the_rest() -> None:
    alike = [[1.0, -1.0, 1.0]] * 6
    assert tables.subject_bootstrap_ci(alike) == [1.0, 1.0]
    mixed = [[0.5, -0.5], [0.6, 0.4], [-0.5, 0.5], [0.4, -0.6], [0.5, 0.5], [9.0, -11.0]]
    pooled = float(np.mean(np.abs(np.concatenate(mixed))))
    lo, hi = tables.subject_bootstrap_ci(mixed)
    assert lo < pooled < hi and hi - lo > 1.0
    assert lo >= 0.4 and hi <= 10.0
    assert tables.subject_bootstrap_ci(mixed) == [lo, hi]  # seeded: the same run, the same interval
    assert tables.subject_bootstrap_ci([[1.0, 2.0]]) is None
    assert tables.subject_bootstrap_ci([[1.0], []]) is None  # a subject without errors does not count
    row = {
        "scoring": "all",
        "paradigm": "static",
        "algorithm": "ours",
        "bi_mae_s": 0.1,
        "bi_mae_ci95_s": [0.05, 0.2],
        "bi_rmse_s": 0.2,
        "hr_mae_bpm": 2.0,
        "hr_mae_ci95_bpm": [lo, hi],
        "hr_rmse_bpm": 3.0,
        "n": 12,
        "bi_intervals": 12,
        "bi_missed": 0,
        "bi_extra": 0,
    }
    stats = {
        "recordings": 30,
        "scored": 28,
        "valid": 20,
        "br": {"mae": 0.5, "rmse": None, "p95": None},
        "hr": {"mae": None, "rmse": None, "p95": None},
    }
    text = tables.markdown([row], stats)
    line = next(x for x in text.splitlines() if x.startswith("| static | ours |"))
    assert f"| 2.00 [{lo:.2f}, {hi:.2f}] |" in line and "| 0.10 [0.05, 0.20] |" in line
    # the statistics table says how many recordings had a reference, not "every one scored"
    assert "| 30 recordings x 25 s (28 with three true breaths or more" in text
    assert "| BR [/min] | 0.50 |" in text


def test_the_paired_interval_shows_a_uniform_gain_the_two_maes_intervals_cannot() -> None:
    # Six subjects; the sixth is hard for both chains. The other chain is 1 bpm worse on every subject.
    ours = [[0.5, -0.5], [1.0, 1.0], [-0.8, 0.6], [0.4, 0.4], [1.2, -1.0], [12.0, -9.0]]
    other = [[e + (1.0 if e >= 0 else -1.0) for e in subject] for subject in ours]
    hi_ours = tables.subject_bootstrap_ci(ours)[1]
    lo_other = tables.subject_bootstrap_ci(other)[0]
    assert lo_other < hi_ours  # side by side the intervals overlap: "best" not shown that way
    d = tables.paired_bootstrap_difference(ours, other)
    assert d is not None and d["subjects"] == 6 and d["ours_lower_subjects"] == 6
    assert abs(d["difference"] - 1.0) < 1e-12  # every error 1 bpm larger: the pooled MAE too
    assert np.allclose(d["ci95"], [1.0, 1.0])  # whichever subjects a draw takes, the difference is 1 bpm
    # Better on half the subjects, worse on the other half: the interval spans zero.
    mixed = [[e * (0.5 if i % 2 else 1.5) for e in subject] for i, subject in enumerate(ours)]
    m = tables.paired_bootstrap_difference(ours, mixed)
    assert m is not None and m["ci95"][0] < 0.0 < m["ci95"][1]
    assert m["ours_lower_subjects"] == 3
    assert tables.paired_bootstrap_difference(ours, mixed) == m  # seeded
    # A subject with no errors under either chain is left out; one subject gives no interval.
    assert tables.paired_bootstrap_difference([[1.0], [2.0], []], [[2.0], [], [1.0]]) is None
    rows = [
        {"paradigm": "static", "algorithm": name, "reference_lower_shown": shown}
        for name, shown in (("second-order-de", True), ("ti", False))
    ]
    stats = {"br": {"mae": 0.1, "p95": 0.2}, "hr": {"mae": 1.0, "p95": 2.0}}
    targets = tables.check_targets([], [], stats, rows)
    assert targets["ours_best_hr_shown"] is False
    assert targets["ours_best_hr_not_shown_against"] == {"static": ["ti"], "proximity": [], "active": []}
    rows[1]["reference_lower_shown"] = True
    assert tables.check_targets([], [], stats, rows)["ours_best_hr_shown"] is True


def test_the_paired_figure_draws_one_panel_per_paradigm_compared(tmp_path) -> None:
    rows = [
        {
            "paradigm": paradigm,
            "algorithm": name,
            "hr_mae_difference_bpm": diff,
            "hr_mae_difference_ci95_bpm": [diff - 1.0, diff + 1.0],
            "reference_lower_shown": diff - 1.0 > 0,
        }
        for paradigm, name, diff in (
            ("static", "ti", 3.0),
            ("static", "bandpass", 0.5),
            ("active", "ti", 2.0),
        )
    ]
    import matplotlib.image

    path = tables._figure_paired(rows, tmp_path, {"subjects": 1000})
    assert path == tmp_path / "fig_paired_differences.png"
    height, width = matplotlib.image.imread(path).shape[:2]
    assert 2.0 < width / height < 3.2  # two panels side by side (static and active; no proximity row)


def test_paired_rows_compare_the_same_subjects_scored_as_the_tables_score_them() -> None:
    names = ["activevital", "second-order-de"]
    scenarios = tables.random_scenarios(2, 1003, duration_s=24.0)
    results = [
        r
        for i, s in enumerate(scenarios)
        for r in tables._subject_task((s, 1003 + i, 24.0, names, ("static",)))
    ]
    (row,) = tables.paired_rows(results, names)  # one paradigm simulated, one other chain
    assert (row["paradigm"], row["reference"], row["algorithm"]) == (
        "static",
        "activevital",
        "second-order-de",
    )
    assert row["subjects"] == 2 and 0 <= row["reference_lower_subjects"] <= 2
    ours, theirs = (
        next(r for r in tables.score_rows(results, names, "all", {}) if r["algorithm"] == n) for n in names
    )
    # the pooled difference is that of the every-window table's two MAEs
    assert row["hr_mae_difference_bpm"] == pytest.approx(theirs["hr_mae_bpm"] - ours["hr_mae_bpm"])
    lo, hi = row["hr_mae_difference_ci95_bpm"]
    assert lo <= row["hr_mae_difference_bpm"] <= hi
    assert row["reference_lower_shown"] == (lo > 0)
    assert tables.paired_rows(results, ["activevital"]) == []  # nothing to compare with


def test_the_statistics_reference_is_the_span_of_the_estimates_own_window() -> None:
    # Breaths every 4 s from 1 s, one at 25.5 s after a window that ends at 25 s; beats every 0.8 s.
    from types import SimpleNamespace

    ns = 1_000_000_000
    breaths = [round(b * ns) for b in (1.0, 5.0, 9.0, 13.0, 17.0, 21.0, 25.5)]
    beats = [round(0.8 * k * ns) for k in range(40)]
    truths = [
        SimpleNamespace(breath_peak_times_ns=breaths[:3], beat_times_ns=beats[:20]),
        SimpleNamespace(breath_peak_times_ns=breaths[3:], beat_times_ns=beats[20:]),
    ]
    hr, br = tables.window_reference(truths, 0, 25 * ns)
    assert br == pytest.approx(15.0) and hr == pytest.approx(75.0)
    # the breath after the window would have been counted by a span that runs on past it
    assert tables.window_reference(truths, 0, 26 * ns)[1] == pytest.approx(60.0 * 6 / 24.5)
    assert tables.window_reference(truths, 0, 6 * ns) == (pytest.approx(75.0), None)


def test_a_statistics_recording_starts_at_the_sensing_pose_not_during_the_alignment() -> None:
    # Dev seed 1300's second subject reaches hold at about 2 s: its window is the first to start after
    # that (window ends lie on the 2 s hop grid), not one a fixed settling time later.
    scenario = random_scenarios(2, 1300, duration_s=tables.STATS_DURATION_S)[1]
    row = tables._stats_task(scenario)
    pose, start = row["sensing_pose_s"], row["window_start_s"]
    assert 0.0 < pose < 4.0, row
    assert pose - 1e-6 <= start < pose + tables.STATS_HOP_S, row
    assert VitalsSettings().hop_s == tables.STATS_HOP_S  # the grid the pipeline's windows end on
    # scored against the truth over that same window
    assert row["true_br_bpm"] is not None and abs(row["br_bpm"] - row["true_br_bpm"]) < 1.0, row
