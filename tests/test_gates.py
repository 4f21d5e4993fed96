"""``bench gates``: the HR gate of each algorithm from heart-free windows, on development seeds only.

The small run is SIMULATED, development seed 1302, one subject, 30 s per paradigm.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from activevital.common.errors import ConfigError
from activevital.evaluation import gates
from activevital.services.vitals.quality import (
    HR_GATE_RATE_EDGES_BPM,
    HR_QUALITY_THRESHOLDS,
    HR_QUALITY_THRESHOLDS_ON_ARM,
)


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
            p90, proposed = row[f"p90_{paradigm}_db"], row[f"proposed_{mount}_db"]
            assert len(proposed) == len(result["rate_edges_bpm"]) + 1
            for count, band_p90, gate in zip(
                row[f"windows_by_band_{paradigm}"], row[f"p90_by_band_{paradigm}_db"], proposed, strict=True
            ):
                # a band of few windows takes the percentile over every band, and no band's gate lies
                # more than the floor below that one
                own = band_p90 if count >= gates.MIN_BAND_WINDOWS else p90
                low = max(own, p90 - gates.BAND_FLOOR_BELOW_DB)
                assert low <= gate < low + 0.1 + 1e-9
        highest = max(row["p90_static_db"], row["p90_active_db"])
        assert min(row["p90_static_db"], row["p90_active_db"]) <= row["p90_pooled_db"] <= highest
        assert row["in_force_fixed_db"] == list(HR_QUALITY_THRESHOLDS[row["algorithm"]])
        assert row["in_force_arm_db"] == list(HR_QUALITY_THRESHOLDS_ON_ARM[row["algorithm"]])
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


def test_each_rate_band_gets_its_own_90th_percentile_but_none_far_below_the_one_over_every_band() -> None:
    edges = HR_GATE_RATE_EDGES_BPM
    count = gates.MIN_BAND_WINDOWS
    # band 0 (below the first edge): qualities 0..count-1 dB, far below the rest; band 1: ten times
    # higher; the other bands hold too few windows and take the percentile over every window; a window
    # without a quality or a rate counts for no band
    slow = [(float(q), edges[0] - 5.0) for q in range(count)]
    mid = [(10.0 * q, (edges[0] + edges[1]) / 2) for q in range(count)]
    few = [(1000.0, edges[-1] + 10.0)]
    windows = slow + mid + few + [(None, 70.0), (5.0, None)]
    proposed = gates._proposed(windows)

    def up(v: float) -> float:
        return float(np.ceil(v * 10 - 1e-9) / 10)

    every = float(np.percentile([q for q, _ in slow + mid + few], 90))
    own_slow = float(np.percentile(range(count), 90))
    own_mid = float(np.percentile([10.0 * q for q in range(count)], 90))
    assert own_slow < every - gates.BAND_FLOOR_BELOW_DB < own_mid  # so the floor acts on band 0 only
    assert proposed[0] == pytest.approx(up(every - gates.BAND_FLOOR_BELOW_DB))
    assert proposed[1] == pytest.approx(up(own_mid))
    assert proposed[2:] == [pytest.approx(up(every))] * (len(edges) - 1)
    # each window is judged by its own band's gate: none of band 0 reaches its floored gate, two of
    # band 1 reach theirs, and the one fast window
    assert gates._pass_rate(windows, proposed) == pytest.approx((0 + 2 + 1) / len(windows))
    assert gates._pass_rate(windows, None) == 0.0
    assert gates._proposed([(None, 70.0)]) is None


def test_the_command_pools_repeated_seeds() -> None:
    import argparse

    parser = argparse.ArgumentParser()
    gates.add_arguments(parser)
    assert parser.parse_args(["--seed", "1000", "--seed", "1100"]).seed == [1000, 1100]
    assert parser.parse_args([]).seed is None  # run_benchmark then pools GATE_SEEDS
