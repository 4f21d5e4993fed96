"""Which seeds may be used for what: development seeds for diagnosis and tuning, report seeds for figures.

Every estimator, gate or protocol change is diagnosed and tuned on :data:`DEVELOPMENT_SEEDS` only; the
figures in the README and docs/results.md come from :data:`REPORT_SEEDS`, which no diagnosis or threshold
has ever used (docs/results.md keeps the changelog). A benchmark's ``--seed`` is the seed of its subject
draw (:func:`activevital.sim.scenario.random_scenarios`); the benchmark derives every other seed from it.
"""

from __future__ import annotations

from activevital.common.errors import ConfigError

DEVELOPMENT_SEEDS = range(1000, 2000)
"""Seeds for diagnosis, tuning and gate calibration."""

REPORT_SEEDS = range(5000, 6000)
"""Seeds for reported figures; never used to diagnose anything."""

REPORT_SEED = 5000
"""The default seed of the reporting benchmarks (``bench tables``, ``bench validate-sim``)."""

GATE_SEEDS = (1000, 1100, 1800, 1900, 1910, 1920)
"""The development seeds whose subjects ``bench gates`` pools by default (16 each, 96 subjects).

A gate from one seed's 16 subjects did not carry to another draw: gates from dev 1100 alone passed up
to 21 % of dev 1000's heart-free windows, and under gates pooled from five of these seeds the sixth
passes 2.7-21.2 % (ours 3.8-15.4 %). The pooled percentile is the population's; what one draw passes
around it is the spread the JSON's ``held_out`` shows. Seed 1930 checks the pooled gates; nothing was calibrated or chosen on it."""


def seed_set(seed: int) -> str:
    """``"development"``, ``"report"`` or ``"other"`` for a subject-draw seed."""
    if seed in DEVELOPMENT_SEEDS:
        return "development"
    if seed in REPORT_SEEDS:
        return "report"
    return "other"


def require_development(seed: int, what: str) -> None:
    """Refuse to tune or calibrate on a seed outside the development set.

    Raises
    ------
    ConfigError
        Naming ``what`` and the development range.
    """
    if seed not in DEVELOPMENT_SEEDS:
        raise ConfigError(
            f"{what} uses development seeds only ({DEVELOPMENT_SEEDS.start}-{DEVELOPMENT_SEEDS.stop - 1}),"
            f" got --seed {seed}"
        )
