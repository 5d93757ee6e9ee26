"""The example (independent Q-learners of one's own on the AEC env) runs and draws its curve."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import matplotlib.image

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "independent_q_learning.py"


def test_the_example_learns_for_a_few_episodes_and_writes_its_learning_curve(tmp_path):
    out = tmp_path / "curve.png"
    args = ["--episodes", "3", "--steps-per-run", "400", "--out", str(out)]
    result = subprocess.run(
        [sys.executable, str(EXAMPLE), *args], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith("episode")]
    assert len(lines) == 3 and "pucks" in lines[0]
    image = matplotlib.image.imread(out)
    assert image.ndim == 3 and image.shape[0] > 400
