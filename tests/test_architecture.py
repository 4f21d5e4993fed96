"""The rules of the house that code can check: pure cores import no transport, services do not import
each other, every key is built by common.keys."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import REPO

PURE_MODULES = [
    "activevital.common.messages",
    "activevital.common.codec",
    "activevital.common.keys",
    "activevital.services.vitals.pipeline",
    "activevital.services.vitals.algorithms",
    "activevital.services.vitals.quality",
    "activevital.services.vision.chest",
    "activevital.services.controller.core",
    "activevital.services.controller.law",
    "activevital.services.controller.safety",
    "activevital.services.controller.states",
    "activevital.services.radar_ingest.drivers.ti_cfg",
    "activevital.services.radar_ingest.drivers.ti_layout",
    "activevital.sim.world",
    "activevital.sim.radar",
    "activevital.sim.camera",
    "activevital.sim.arm",
    "activevital.evaluation.protocol",
]


@pytest.mark.parametrize("module", PURE_MODULES)
def test_pure_cores_import_neither_zenoh_nor_mcap(module: str) -> None:
    code = f"import sys, {module}; print(sorted(m for m in ('zenoh', 'mcap') if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "[]", f"{module} pulls in {out.stdout.strip()}"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


def test_a_service_never_imports_another_service() -> None:
    services = [p.name for p in (REPO / "services").iterdir() if (p / "__init__.py").is_file()]
    offenders = []
    for service in services:
        for path in (REPO / "services" / service).rglob("*.py"):
            for name in _imports(path):
                for other in services:
                    if other != service and name.startswith(f"activevital.services.{other}"):
                        offenders.append(f"{path.relative_to(REPO)} imports {name}")
    assert offenders == []


def test_no_key_string_is_written_by_hand_in_a_service() -> None:
    offenders = []
    for path in (REPO / "services").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and node.value.startswith("activevital/")
            ):
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno} {node.value!r}")
    assert offenders == []
