"""Smoke test of the paper's tables on one short simulated subject: structure, not accuracy."""

from __future__ import annotations

from activevital.evaluation import tables
from activevital.services.vitals import algorithms


def test_one_short_subject_gives_every_paradigm_and_algorithm_row(tmp_path) -> None:
    result = tables.run_tables(subjects=1, seed=3, duration_s=22.0, stats_recordings=0, out_dir=tmp_path)
    names = algorithms.names()
    rows = result["rows"]
    assert [(r["paradigm"], r["algorithm"]) for r in rows] == [
        (p, a) for p in tables.PARADIGMS for a in names
    ]
    for r in rows:
        # 22 s of frames with 20 s windows every 2 s: windows end at 20 and 22 s at most
        assert 1 <= r["windows"] <= 2
        assert 0.0 <= r["valid_fraction"] <= 1.0
        assert r["n"] + r["hr_invalid_windows"] <= r["windows"]
        assert r["n"] == 0 or r["hr_mae_bpm"] >= 0.0
    table = result["markdown"].splitlines()
    for p in tables.PARADIGMS:
        for a in names:
            assert sum(line.startswith(f"| {p} | {a} |") for line in table) == 1
    assert result["statistics"]["recordings"] == 0
    assert set(result["targets"]) >= {"active_hr_mae_le_1_bpm", "ours_best_hr_every_paradigm"}


def test_turned_subject_keeps_its_side_and_turns_30_to_45_degrees() -> None:
    for scenario in tables.random_scenarios(6, 11, duration_s=10.0):
        turned = tables.turned_scenario(scenario, 11)
        assert 30.0 <= abs(turned.subject.yaw_deg) <= 45.0
        assert (turned.subject.yaw_deg >= 0) == (scenario.subject.yaw_deg >= 0)
        assert turned.subject.chest_position_m == scenario.subject.chest_position_m
