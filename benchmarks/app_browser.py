"""Driving the app in Chromium for the app benchmarks: a server, tabs, frame counters.

Shared by ``app_speed.py`` and ``app_load.py`` (run them as scripts from the project folder).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-sync"]
STEP = r"Run \d+\/\d+ · step (\d+)"
SPEED = re.compile(
    r"server: ([\d.]+) frames/s · ([\d,]+) steps/s · per frame: model ([\d.]+) ms · "
    r"render ([\d.]+) ms · transport ([\d.]+) ms"
)
#: counts the arena's new pictures in the page (its ``src`` changes once a frame)
COUNTER = """() => {
  window.framesSeen = 0;
  const img = document.querySelector('img.arena');
  new MutationObserver(() => window.framesSeen++)
    .observe(img, {attributes: true, attributeFilter: ['src']});
}"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss(pid: int) -> int:
    """Resident memory of a process and its descendants, bytes (Linux): ``forage app`` runs
    the Solara server as its child."""
    total, pids = 0, [pid]
    while pids:
        p = pids.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                total += next(int(x.split()[1]) * 1024 for x in f if x.startswith("VmRSS:"))
            with open(f"/proc/{p}/task/{p}/children") as f:
                pids += [int(c) for c in f.read().split()]
        except (FileNotFoundError, ProcessLookupError, StopIteration):
            continue
    return total


@contextmanager
def server(env: dict[str, str] | None = None) -> Iterator[tuple[str, subprocess.Popen, Path]]:
    """``forage app`` on a free port: (url, process, log file)."""
    port = free_port()
    log = Path(os.environ.get("TMPDIR", "/tmp")) / f"forage-app-bench-{port}.log"
    forage = Path(sys.executable).with_name("forage")
    with log.open("w") as out:
        proc = subprocess.Popen(
            [str(forage), "app", "--port", str(port), "--host", "127.0.0.1"],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})},
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            if proc.poll() is not None:
                raise SystemExit(f"the server exited:\n{log.read_text()[-2000:]}")
            time.sleep(0.25)
        yield f"http://127.0.0.1:{port}/", proc, log
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def open_tab(context, url: str):
    """A new tab on the app, loaded, its frame counter installed."""
    page = context.new_page()
    page.set_default_timeout(180_000)
    page.goto(url, wait_until="domcontentloaded")
    page.get_by_text("Run 1/40 · step 0").wait_for()
    page.wait_for_function("(document.querySelector('img.arena') || {}).naturalWidth > 0")
    page.evaluate(COUNTER)
    return page


def choose(page, label: str, option: str) -> None:
    page.locator(".v-select", has_text=label).first.click()
    exact = re.compile(rf"^\s*{re.escape(option)}\s*$")
    page.locator(".menuable__content__active .v-list-item", has_text=exact).first.click()


def play(page) -> None:
    page.get_by_role("button", name="▶", exact=True).click()
    page.get_by_role("button", name="❚❚", exact=True).wait_for()


def pause(page) -> None:
    button = page.get_by_role("button", name="❚❚", exact=True)
    if button.count():
        button.click()
    page.get_by_role("button", name="▶", exact=True).wait_for()


def frames_seen(page) -> int:
    return int(page.evaluate("window.framesSeen"))


def speed(page) -> dict[str, float]:
    """The server's own account of this tab's recent frames (the run card's last line)."""
    text = page.inner_text(".speed")
    found = SPEED.search(text)
    if not found:
        return {}
    fps, steps, model, render, transport = (float(g.replace(",", "")) for g in found.groups())
    return {"fps": fps, "steps": steps, "model": model, "render": render, "transport": transport}


def step_shown(page) -> int:
    return int(re.search(STEP, page.inner_text(".run-card")).group(1))
