"""The app in a real browser: ``forage app`` serves it, Playwright drives Debian's chromium.

Nothing may come from outside the machine: the browser aborts (and the test reports) every
request to a host other than the server, and the server's asset CDN points at a closed loopback
port, so an asset missing from ``solara-assets`` fails the page instead of being downloaded.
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
from pathlib import Path
from urllib.parse import urlparse

import pytest

sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
TIMEOUT_MS = 60_000

if not Path(CHROMIUM).exists():
    reason = "chromium is not installed (make browser-deps, or apt-get install chromium)"
    if os.environ.get("CI"):
        pytest.fail(f"{reason}; CI must run the browser test", pytrace=False)
    pytest.skip(reason, allow_module_level=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, server: subprocess.Popen, log: Path, seconds: float = 120) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if server.poll() is not None:
            pytest.fail(f"the app server exited early:\n{log.read_text()[-3000:]}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.25)
    pytest.fail(f"the app server did not listen within {seconds} s:\n{log.read_text()[-3000:]}")


@pytest.fixture(scope="module")
def app_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """``forage app`` on a free loopback port, in its own process group."""
    port = _free_port()
    log = tmp_path_factory.mktemp("server") / "server.log"
    forage = Path(sys.executable).with_name("forage")
    env = {**os.environ, "SOLARA_ASSETS_CDN": "http://127.0.0.1:9/"}
    with log.open("w") as out:
        server = subprocess.Popen(
            [str(forage), "app", "--port", str(port), "--host", "127.0.0.1"],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
    try:
        _wait_for_port(port, server, log)
        yield f"http://127.0.0.1:{port}/"
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()


STEP = r"Run \d+\/\d+ · step (\d+)"  # a JS regex literal's body, and a Python one


def _reaches(page, step: int) -> None:
    """Wait until the run being watched has got to ``step`` or beyond."""
    page.wait_for_function(
        f"n => (document.body.innerText.match(/{STEP}/) || [0, -1])[1] >= n", arg=step
    )


def _step(page) -> int:
    """The step the run card shows now."""
    return int(re.search(STEP, page.inner_text(".run-card")).group(1))


def _choose(page, label: str, option: str) -> None:
    page.locator(".v-select", has_text=label).first.click()
    exact = re.compile(rf"^\s*{re.escape(option)}\s*$")
    page.locator(".menuable__content__active .v-list-item", has_text=exact).first.click()


def test_page_renders_offline_steps_plays_fast_and_shows_overlays(
    app_url: str, tmp_path: Path
) -> None:
    outside, failed = [], []
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "profile"),
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1600, "height": 1200},
        )
        context.set_default_timeout(TIMEOUT_MS)
        page = context.new_page()

        def only_loopback(route) -> None:
            if urlparse(route.request.url).hostname in ("127.0.0.1", "localhost"):
                route.continue_()
            else:
                outside.append(route.request.url)
                route.abort()

        def watch(tab) -> None:
            tab.route("**/*", only_loopback)
            tab.on("response", lambda r: r.status >= 400 and failed.append(f"{r.status} {r.url}"))

        watch(page)
        page.goto(app_url, wait_until="domcontentloaded", timeout=TIMEOUT_MS)

        # the controls and the arena are there (a page missing its assets stays blank)
        for name in ("Reset", "Step", "▶", "Skip to end of run"):
            page.get_by_role("button", name=name, exact=True).wait_for(state="visible")
        arena, run_plot = page.locator("img.arena"), page.locator(".run-chart svg")
        page.wait_for_function("(document.querySelector('img.arena') || {}).naturalWidth > 300")
        run_plot.wait_for()

        _choose(page, "policy", "greedy")
        page.get_by_text("greedy has no parameters of its own").wait_for()
        _choose(page, "policy", "fifo-list")
        page.get_by_text("N0 (initial list size)").wait_for()
        page.get_by_role("button", name="Reset").click()
        page.get_by_text("fifo-list on map literal").wait_for()
        page.get_by_text("Run 1/40 · step 0").wait_for()
        before = arena.get_attribute("src"), run_plot.inner_html()

        for k in range(1, 6):
            page.get_by_role("button", name="Step", exact=True).click()
            page.get_by_text(f"Run 1/40 · step {k}").wait_for()
        after = arena.get_attribute("src"), run_plot.inner_html()
        page.screenshot(path=str(tmp_path / "app.png"), full_page=True)

        # the overlay changes the arena, and a colour bar appears below it
        height = arena.evaluate("e => e.naturalHeight")
        _choose(page, "overlay", "max Q, G = 0 (empty gripper)")
        page.wait_for_function(
            "h => document.querySelector('img.arena').naturalHeight > h", arg=height
        )
        page.get_by_text("robot 0: the best action's value in each cell").wait_for()
        with_overlay = arena.get_attribute("src")

        # 100 steps a frame: the counter moves by hundreds
        _choose(page, "steps per frame", "100")
        page.get_by_role("button", name="▶").click()
        _reaches(page, 305)
        shown = _step(page)
        page.screenshot(path=str(tmp_path / "app-100-steps-max-q.png"), full_page=True)
        _reaches(page, shown + 100)

        # a bad combination shows its message; the model playing goes on
        n0 = page.get_by_label("N0 (initial list size)")
        n0.fill("20")
        n0.press("Enter")
        page.get_by_text("n0 = 20 must lie in [n_min, n_max] = [2, 15]").wait_for()
        playing = _step(page)
        page.wait_for_function(
            f"n => (document.body.innerText.match(/{STEP}/) || [0, -1])[1] != n", arg=playing
        )
        page.get_by_role("button", name="❚❚").click()
        _choose(page, "steps per frame", "1")

        # a second tab has its own model, and both play at once
        page.get_by_role("button", name="▶").click()
        other = context.new_page()
        watch(other)
        other.goto(app_url, wait_until="domcontentloaded", timeout=TIMEOUT_MS)
        other.get_by_text("Run 1/40 · step 0").wait_for()
        other.get_by_role("button", name="▶").click()
        _reaches(other, 3)
        mine = _step(page)
        _reaches(page, mine + 3)  # still playing its own model
        for tab in (page, other):
            tab.get_by_role("button", name="❚❚").click()
        context.close()

    print(f"screenshots: {tmp_path / 'app.png'}, {tmp_path / 'app-100-steps-max-q.png'}")
    assert before[0] != after[0], "the arena did not change after five steps"
    assert before[1] != after[1], "the within-run plot did not change after five steps"
    assert with_overlay != after[0], "the overlay did not change the arena"
    assert (shown - 5) % 100 == 0, f"at 100 steps a frame from step 5, the card showed {shown}"
    assert outside == [], f"the page asked for things outside the machine: {outside}"
    assert failed == [], f"some requests failed: {failed}"
