"""The layering check (``tools/lint_imports.py``, run by ``make test``) passes here, and fails
on a copy of the package with an upward import or an import cycle."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TOOL = [sys.executable, str(ROOT / "tools" / "lint_imports.py")]


def lint(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*TOOL, str(root)], capture_output=True, text=True, timeout=300)


@pytest.fixture
def copy(tmp_path: Path) -> Path:
    """A tree whose package is a copy of this one's read through its links: each module once,
    at ``swarm_forage/model/...`` and so on."""
    shutil.copytree(
        ROOT / "swarm_forage",
        tmp_path / "swarm_forage",
        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"),
    )
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def test_the_package_keeps_its_layers_and_has_no_cycles():
    result = lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout and "no import cycles" in result.stdout


def test_the_simulation_importing_the_tooling_is_caught(copy: Path):
    scenario = copy / "swarm_forage" / "model" / "scenario.py"
    scenario.write_text(scenario.read_text() + "\nfrom swarm_forage.experiments import tables\n")
    result = lint(copy)
    assert result.returncode != 0 and "BROKEN" in result.stdout


def test_an_import_cycle_is_caught(copy: Path):
    experiments = copy / "swarm_forage" / "experiments"
    (experiments / "a.py").write_text("from swarm_forage.experiments import b\n")
    (experiments / "b.py").write_text("from swarm_forage.experiments import a\n")
    result = lint(copy)
    assert result.returncode != 0
    assert "import cycle: swarm_forage.experiments.a <-> swarm_forage.experiments.b" in (
        result.stderr
    )
