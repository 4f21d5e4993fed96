"""The moving-RMS gain of our heart branch (step 6a of ``ActiveVital``): the function itself, and what it
changes for one simulated subject whose breathing's turns outweigh the heartbeat in the second
derivative."""

from __future__ import annotations

import numpy as np
import pytest

from activevital.evaluation import tables
from activevital.evaluation.protocol import score_paper_protocol
from activevital.services.vitals.algorithms import ActiveVital
from activevital.services.vitals.dsp.gain import moving_rms_normalised
from activevital.sim.scenario import random_scenarios

FS = 20.0
SEED = 1800
"""The development seed the gain was chosen on (docs/results.md): a regression check of the mechanism on
its own development subject, not a figure of merit."""


def test_the_gain_gives_every_stretch_unit_rms_however_strong_it_was() -> None:
    t = np.arange(0, 20, 1 / FS)
    x = np.sin(2 * np.pi * 1.2 * t)
    x[100:140] *= 12.0  # a 2 s burst twelve times stronger
    y = moving_rms_normalised(x, FS, 0.75)
    blocks = np.sqrt(np.mean(y[:400].reshape(20, 20) ** 2, axis=1))
    assert np.all((blocks > 0.6) & (blocks < 1.5)), blocks.round(2)
    assert np.sqrt(np.mean(x[100:140] ** 2)) / np.sqrt(np.mean(x[:80] ** 2)) > 10  # it was a burst
    # the sign and the zero crossings stay where they were: only the amplitude changes
    assert np.array_equal(np.sign(y), np.sign(x))


def test_the_gain_of_silence_is_silence_and_bad_arguments_are_refused() -> None:
    assert np.array_equal(moving_rms_normalised(np.zeros(50), FS, 0.75), np.zeros(50))
    assert moving_rms_normalised(np.zeros(0), FS, 0.75).size == 0
    with pytest.raises(ValueError, match="window_s"):
        moving_rms_normalised(np.ones(10), FS, 0.0)
    with pytest.raises(ValueError, match="1-D"):
        moving_rms_normalised(np.ones((2, 10)), FS, 0.75)


@pytest.mark.slow
def test_the_gain_lets_the_heartbeat_outweigh_the_breaths_turns() -> None:
    # dev subject 1800-11, static: without the gain the strong stretches around each breath's turn set
    # the autocorrelation and several windows take their ringing for the heart (2.1 bpm every window,
    # 0.2 with it). Until the simulator's breath variability came from Tobin et al. 1988 this was
    # subject 5 (3.8 bpm without the gain); on today's simulator subject 5 reads 13.7 bpm without and
    # 8.3 with it, and of the twelve subjects of the seed 11 shows the gain's effect the clearest.
    scenario = tables.static_scenario(random_scenarios(12, SEED, duration_s=75 + tables.ALIGN_BUDGET_S)[11])
    rec = tables.simulate(scenario, "static", 75.0)
    mae = {}
    for window_s in (0.0, 0.75):
        estimates = tables.run_chain(rec, "activevital", variant=ActiveVital(gain_window_s=window_s))
        mae[window_s] = float(np.mean(np.abs(score_paper_protocol(estimates, rec.truths)["hr_errors_bpm"])))
    assert mae[0.75] < 1.0, mae
    assert mae[0.0] > 2.5 * mae[0.75], mae
