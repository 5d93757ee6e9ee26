"""Seeing the swarm: the Solara app (``visualization/app.py``) and static plots."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

APP = Path(__file__).resolve().parent / "app.py"


def launch(port: int = 8765, host: str = "localhost") -> int:
    """Serve the app with ``solara run`` until interrupted; returns its exit code."""
    command = [sys.executable, "-m", "solara", "run", str(APP), "--port", str(port),
               "--host", host]  # fmt: skip
    try:
        return subprocess.call(command)
    except KeyboardInterrupt:
        return 0
