"""Seeing the swarm: the Solara app (``visualization/app.py``) and static plots."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

APP = Path(__file__).resolve().parent / "app.py"
DEFAULT_PORT = 8765  # where ``forage app`` serves it (README: ``forage app [--port 8765]``)
DEFAULT_HOST = "localhost"

#: Solara settings. Offline: the JS/CSS come from the solara-assets package (installed into the
#: environment's share/solara/cdn, Solara's asset cache) and no telemetry is sent; with
#: ``--no-check-version`` the server asks nothing of the internet. Values already set win.
SERVER_ENV = {
    "SOLARA_TELEMETRY_MIXPANEL_ENABLE": "False",
    # a closed tab's session (and its model, which stops playing) ends after a minute, not 24 h
    "SOLARA_KERNEL_CULL_TIMEOUT": "60s",
    # glibc's malloc: two arenas, not one per thread up to 8 a core. The server's threads (a play
    # thread a tab, Solara's pools) each took an arena, and what tabs free stays there, in
    # pieces: 60-85 MiB more after eight tabs had closed, with nothing of them alive (README,
    # "The app's memory"). With two it is 13 MiB, and frames come as fast.
    "MALLOC_ARENA_MAX": "2",
}


def server_command(port: int = DEFAULT_PORT, host: str = DEFAULT_HOST) -> list[str]:
    """The ``solara run`` command line that serves the app."""
    return [
        sys.executable,
        "-m",
        "solara",
        "run",
        str(APP),
        "--port",
        str(port),
        "--host",
        host,
        "--production",
        "--no-open",
        "--no-check-version",
    ]


def server_env() -> dict[str, str]:
    """The environment for the server: this one, with ``SERVER_ENV`` as defaults."""
    return {**SERVER_ENV, **os.environ}


def launch(port: int = DEFAULT_PORT, host: str = DEFAULT_HOST) -> int:
    """Serve the app with ``solara run`` until interrupted; returns its exit code."""
    try:
        return subprocess.call(server_command(port, host), env=server_env())
    except KeyboardInterrupt:
        return 0
