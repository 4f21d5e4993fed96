"""The numerical stack the published figures were computed with (``scripts/constraints.txt``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy
import pytest
import scipy

ROOT = Path(__file__).resolve().parents[1]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "scripts" / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            pins[name.strip()] = version.strip()
    return pins


def test_the_set_up_installs_the_pinned_numerical_stack() -> None:
    pins = _pins()
    assert set(pins) == {"numpy", "scipy"}
    assert (
        'export PIP_CONSTRAINT="$PWD/scripts/constraints.txt"' in (ROOT / "scripts" / "setup.sh").read_text()
    )
    venv = Path(sys.prefix)
    if not list(venv.glob(".activevital-*")):
        pytest.skip(f"{venv} was not made by scripts/setup.sh: its numpy and scipy are the user's choice")
    assert (numpy.__version__, scipy.__version__) == (pins["numpy"], pins["scipy"]), (
        "this environment's numpy / scipy differ from scripts/constraints.txt: report figures will not "
        "reproduce to the digit"
    )
