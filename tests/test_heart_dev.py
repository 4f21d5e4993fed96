"""The development tool for our heart branch's variants (``benchmarks/heart_dev.py``)."""

from __future__ import annotations

import json

import pytest

from activevital.benchmarks import heart_dev


def test_a_variant_names_fields_of_our_chain_as_json() -> None:
    assert heart_dev.parse_variant("gain_window_s=0,peak_fraction=0.6") == {
        "gain_window_s": 0,
        "peak_fraction": 0.6,
    }
    assert heart_dev.parse_variant("periodicity_band_hz=[0.8, 4.0],burst_ratio=0") == {
        "periodicity_band_hz": [0.8, 4.0],
        "burst_ratio": 0,
    }
    with pytest.raises(ValueError, match="not NAME=JSON"):
        heart_dev.parse_variant("gain_window=0")
    with pytest.raises(ValueError, match="not JSON"):
        heart_dev.parse_variant("heart_method=periodicity")


def test_report_seeds_and_bad_variants_are_refused_before_anything_runs(capsys) -> None:
    assert heart_dev.main(["--seed", "5000", "--subjects", "1"]) == 2
    assert "not a development seed" in capsys.readouterr().err
    assert heart_dev.main(["--seed", "1000", "--variant", "nope=1"]) == 2
    assert "nope" in capsys.readouterr().err


@pytest.mark.slow
def test_one_subject_scores_every_window_of_each_variant(capsys) -> None:
    # dev subject 1800-5, static, the gain's test subject (tests/test_vitals_gain.py): 16 windows each,
    # and the variant without the gain is the worse one there
    assert (
        heart_dev.main(
            [
                "--seed",
                "1800",
                "--subjects",
                "6",
                "--paradigms",
                "static",
                "--variant",
                "gain_window_s=0",
                "--only",
                "5",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    rows = {r["variant"]: r for r in out["rows"]}
    assert set(rows) == {"as is", "gain_window_s=0"}
    assert all(r["windows"] == 16 and r["paradigm"] == "static" for r in rows.values())
    assert rows["as is"]["hr_mae_all_bpm"] < rows["gain_window_s=0"]["hr_mae_all_bpm"]
    assert out["seeds"] == {"subjects": 1800, "set": "development"}


@pytest.mark.slow
def test_a_cache_replays_the_same_scores_without_simulating_until_the_sources_change(
    tmp_path, monkeypatch
) -> None:
    from activevital.evaluation import tables

    variants = {"gain_window_s=0": {"gain_window_s": 0}}
    first = heart_dev.run(1800, 6, ["static"], variants, only=[5], cache=tmp_path)
    assert first["replayed"] == 0 and first["recordings"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["heart-dev-1800-6-static-5.npz"]

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated although the cache holds this recording")

    monkeypatch.setattr(tables, "simulate", no_simulation)
    again = heart_dev.run(1800, 6, ["static"], variants, only=[5], cache=tmp_path)
    assert again["replayed"] == 1
    assert again["rows"] == first["rows"]  # every per-subject and pooled figure, to the digit
    # the variant still changes what the replay scores: the gain's subject is worse without it
    rows = {r["variant"]: r for r in again["rows"]}
    assert rows["as is"]["hr_mae_all_bpm"] < rows["gain_window_s=0"]["hr_mae_all_bpm"]

    monkeypatch.setattr(heart_dev, "sources_digest", lambda: "another simulator")
    with pytest.raises(AssertionError, match="simulated although"):
        heart_dev.run(1800, 6, ["static"], variants, only=[5], cache=tmp_path)
