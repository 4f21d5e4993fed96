"""One closed-loop start of the alignment benchmark: simulator, vision chest anchor, controller, arm."""

from __future__ import annotations

from activevital.evaluation.alignment import TARGETS, random_starts, run_start


def test_one_turned_start_reaches_hold_with_normal_incidence():
    scenario = random_starts(1, 0)[0]  # subject turned 25 degrees, 0.11 m to the side
    assert abs(scenario.subject.yaw_deg) > 20.0
    result = run_start(scenario, "normal", hold_s=0.3)
    assert result["states"][-1] == "hold"
    assert result["time_to_hold_s"] is not None and result["time_to_hold_s"] < 4.5
    final = result["final"]
    assert abs(final["lateral_m"]) <= TARGETS["lateral_m"]
    assert abs(final["vertical_m"]) <= TARGETS["vertical_m"]
    assert abs(final["depth_m"]) <= TARGETS["depth_m"]
    assert final["incidence_deg"] <= TARGETS["incidence_deg"]
    assert max(result["overshoots"].values()) <= TARGETS["overshoots_per_axis"]
