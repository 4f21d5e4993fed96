"""``bench apnea``: a simulated breath hold through the vitals pipeline and the alarm core.

The small run is SIMULATED, development seed 1003, its first subject, static (80 s with a 30 s hold from
40 s, and the same 80 s without it).
"""

from __future__ import annotations

import argparse
import json

import pytest

from activevital.common.errors import ConfigError
from activevital.evaluation import apnea
from activevital.sim.scenario import random_scenarios


def _scenario():
    return random_scenarios(1, 1003, duration_s=max(apnea.recording_s(p) for p in apnea.PARADIGMS))[0]


def test_the_hold_starts_the_same_time_into_each_paradigms_measurement_and_the_control_has_none() -> None:
    scenario = _scenario()
    for paradigm in apnea.PARADIGMS:
        (hold,) = apnea.placed(scenario, paradigm, hold=True).subject.apneas
        assert hold.duration_s == apnea.HOLD_S
        assert hold.start_s == apnea.HOLD_AT_S + (0.0 if paradigm == "static" else apnea.ALIGN_BUDGET_S)
        assert apnea.placed(scenario, paradigm, hold=False).subject.apneas == []
        assert apnea.recording_s(paradigm) == hold.start_s + apnea.HOLD_S + apnea.AFTER_S
    assert apnea.placed(scenario, "active", hold=True).subject.yaw_deg != 0.0  # turned, as bench tables


def test_an_unknown_algorithm_or_a_bad_count_is_one_clear_error() -> None:
    with pytest.raises(ConfigError, match="unknown algorithm 'nope'"):
        apnea.run_apnea(subjects=1, seed=1003, algorithm="nope")
    parser = argparse.ArgumentParser()
    apnea.add_arguments(parser)
    with pytest.raises(ConfigError, match=r"--subjects and --workers must be >= 1$"):
        apnea.run_benchmark(parser.parse_args(["--subjects", "0"]))


@pytest.mark.slow
def test_a_held_breath_raises_the_apnea_on_time_and_the_control_raises_none(tmp_path) -> None:
    result = apnea._task((_scenario(), "static", "activevital"))
    json.dumps(result)
    start, _ = result["hold_s"]
    assert start - 8.0 < result["threshold_s"] - 20.0 < start  # the last true breath, before the hold
    assert result["detected"] and -2.0 <= result["latency_s"] <= 10.0, result
    # This subject's hold begins part way into an inhalation: the chest's rise to where it holds is
    # the last breath the alarm sees (its clock runs from the top of the last inhalation). Nothing
    # after it counts as a breath.
    assert all(start <= t <= start + 1.0 for t in result["breaths_in_hold_s"]), result
    assert result["breaths_in_hold"] == len(result["breaths_in_hold_s"]) <= 1
    assert result["early_alarms"] == 0 and result["control_alarms"] == 0, result
    # what the figure draws: the last true breath before the hold sets the threshold, the breaths
    # counted in the hold are among those drawn, and the figure is a real PNG
    assert result["threshold_s"] - 20.0 in result["true_breaths_s"]
    assert set(result["breaths_in_hold_s"]) <= set(result["counted_breaths_s"])
    assert any(t < start for t in result["counted_breaths_s"])  # the breathing before the hold counted
    path = apnea.figure([result], 1003, tmp_path / "figs")
    assert path.name == "fig_apnea_holds.png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = apnea.markdown(
        [
            {
                "paradigm": "static",
                "holds": 1,
                "detected": 1,
                "latency_median_s": result["latency_s"],
                "latency_max_s": result["latency_s"],
                "missed_holds_with_motion": 0,
                "breaths_counted_in_holds": 0,
                "false_alarms_before_hold": 0,
                "false_alarms_in_controls": 0,
                "control_hours": result["control_s"] / 3600.0,
            }
        ]
    )
    assert "| static | 1 of 1 |" in rows
