"""The bus benchmark: three real processes (router, echo, pinger), five kinds of round trip, two sizes."""

from __future__ import annotations

import argparse

import pytest

from activevital.benchmarks.bus_bench import KINDS, SIZES, _echo_timings, add_arguments, run, run_benchmark
from activevital.common.errors import BusError, ConfigError


def test_bus_benchmark_measures_every_kind_and_size_interleaved_in_one_run() -> None:
    sizes = {name: SIZES[name] for name in ("1KB", "24KB")}
    result = run(pings=10, rounds=3, warmup=2, sizes=sizes)
    assert result["benchmark"] == "bus" and result["round_trips_per_kind_and_size"] == 30
    assert list(result["sizes"]) == ["1KB", "24KB"]
    small, large = result["sizes"]["1KB"], result["sizes"]["24KB"]
    assert 1024 < small["payload_bytes"] < 1400 < 3 * 32 * 128 * 2 < large["payload_bytes"]
    for figures in result["sizes"].values():
        assert set(figures["rtt_us"]) == set(KINDS)
        for rtt in figures["rtt_us"].values():
            assert 0 < rtt["p10"] <= rtt["p50"] <= rtt["p90"]
        raw, typed = figures["rtt_us"]["raw_zenoh"], figures["rtt_us"]["typed_bus"]
        assert figures["ratio_p50"] == round(typed["p50"] / raw["p50"], 2)
        assert figures["ratio_p90"] == round(typed["p90"] / raw["p90"], 2)
        assert figures["target_met"] == (typed["p50"] / raw["p50"] <= result["target"]["ratio_p50_max"])
        # The breakdown adds up to the extra time of the typed bus (up to rounding).
        parts = figures["extra_p50_breakdown_us"]
        assert abs(sum(parts.values()) - parts["publisher_options"] - figures["extra_p50_us"]) < 0.3
        # One block per kind and round: the per-round figures come from the same rounds as the totals.
        per_round = figures["per_round"]
        assert per_round["raw_p50_us"]["min"] <= raw["p90"] and per_round["raw_p50_us"]["max"] >= raw["p10"]
        assert per_round["ratio_p50"]["p10"] <= per_round["ratio_p50"]["p90"]
        # The codec's four calls timed where they run, by both processes, add up to their round trip.
        calls = figures["codec_in_place_us"]
        parts = ("ping_encode", "echo_decode", "echo_encode", "ping_decode")
        assert all(calls[k] > 0 for k in parts)
        assert abs(sum(calls[k] for k in parts) - calls["round_trip"]) < 0.3
    assert result["target"]["met"] == all(f["target_met"] for f in result["sizes"].values())
    codec_cost = result["codec_us_per_round_trip"]
    assert codec_cost["warm"] > 0 and codec_cost["after_cache_eviction"] > 0


def test_bus_benchmark_options_are_checked_before_anything_starts() -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    with pytest.raises(ConfigError, match="--sizes"):
        run_benchmark(parser.parse_args(["--sizes", "24KB,3MB"]))
    with pytest.raises(ConfigError, match="at least 1"):
        run_benchmark(parser.parse_args(["--rounds", "0"]))


def test_an_echo_that_ends_without_its_timings_is_a_clear_error() -> None:
    assert _echo_timings("[[24780, 15000, 8000]]\n") == [(24780, 15000, 8000)]
    for printed in ("", "Traceback (most recent call last):\n  ...\nMemoryError\n"):
        with pytest.raises(BusError, match="without its timings"):
            _echo_timings(printed)
