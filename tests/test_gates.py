"""``bench gates``: the HR gate of each algorithm from heart-free windows, on development seeds only.

The small run is SIMULATED, development seed 1302, one subject, 30 s per paradigm.
"""

from __future__ import annotations

import json

import pytest

from activevital.common.errors import ConfigError
from activevital.evaluation import gates
from activevital.services.vitals.quality import HR_QUALITY_THRESHOLDS, HR_QUALITY_THRESHOLDS_ON_ARM


def test_a_gate_is_never_calibrated_on_report_seeds_or_unknown_algorithms() -> None:
    with pytest.raises(ConfigError, match="development seeds only"):
        gates.run_gates(subjects=1, seed=5000)
    with pytest.raises(ConfigError, match="unknown vitals algorithm"):
        gates.run_gates(subjects=1, seed=1302, names=["no-such-chain"])
    with pytest.raises(ConfigError, match="development seeds only"):
        gates.run_gates(subjects=1, seed=[1302, 5000])
    with pytest.raises(ConfigError, match="each --seed once"):
        gates.run_gates(subjects=1, seed=[1302, 1302])


@pytest.mark.slow
def test_the_proposed_gate_passes_at_most_a_tenth_of_heart_free_windows() -> None:
    result = gates.run_gates(subjects=1, seed=1302, duration_s=30.0, names=["activevital", "bandpass"])
    json.dumps(result)  # the command prints it
    assert [r["algorithm"] for r in result["rows"]] == ["activevital", "bandpass"]
    for row in result["rows"]:
        assert row["windows"] > 10
        for paradigm, mount in (("static", "fixed"), ("active", "arm")):
            p90 = row[f"p90_{paradigm}_db"]
            assert p90 <= row[f"proposed_{mount}_db"] < p90 + 0.1 + 1e-9
        highest = max(row["p90_static_db"], row["p90_active_db"])
        assert min(row["p90_static_db"], row["p90_active_db"]) <= row["p90_pooled_db"] <= highest
        assert row["in_force_fixed_db"] == HR_QUALITY_THRESHOLDS[row["algorithm"]]
        assert row["in_force_arm_db"] == HR_QUALITY_THRESHOLDS_ON_ARM[row["algorithm"]]
        rates = [row[f"pass_rate_in_force{k}"] for k in ("", "_static", "_active")]
        assert all(0.0 <= r <= 1.0 for r in rates)
        assert min(rates[1:]) <= rates[0] <= max(rates[1:])
    assert result["seeds"]["set"] == "development"
    assert set(result["environment"]) == {"python", "numpy", "scipy"}
    assert "held_out" not in result["rows"][0]


@pytest.mark.slow
def test_pooled_seeds_say_how_each_seeds_gate_carries_to_the_others() -> None:
    pooled = gates.run_gates(subjects=1, seed=[1302, 1303], duration_s=30.0, names=["activevital"])
    alone = {
        s: gates.run_gates(subjects=1, seed=s, duration_s=30.0, names=["activevital"])["rows"][0]
        for s in (1302, 1303)
    }
    row = pooled["rows"][0]
    assert pooled["subjects_pooled"] == 2
    assert row["windows"] == alone[1302]["windows"] + alone[1303]["windows"]
    for seed, other in ((1302, 1303), (1303, 1302)):
        held = row["held_out"][str(seed)]
        # The held-out seed is judged by the gates of the other seed alone.
        assert held["fixed_db"] == alone[other]["proposed_fixed_db"]
        assert held["arm_db"] == alone[other]["proposed_arm_db"]
        assert 0.0 <= held["pass_rate_static"] <= 1.0 and 0.0 <= held["pass_rate_active"] <= 1.0
    worst = max(max(h["pass_rate_static"], h["pass_rate_active"]) for h in row["held_out"].values())
    assert row["held_out_worst_pass_rate"] == worst


def test_the_command_pools_repeated_seeds() -> None:
    import argparse

    parser = argparse.ArgumentParser()
    gates.add_arguments(parser)
    assert parser.parse_args(["--seed", "1000", "--seed", "1100"]).seed == [1000, 1100]
    assert parser.parse_args([]).seed is None  # run_benchmark then pools GATE_SEEDS
