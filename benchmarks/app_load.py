"""The app under load: eight tabs playing at once, then closed.

    python benchmarks/app_load.py [--tabs 8] [--per-frame 10] [--seconds 10]

Serves ``forage app`` and opens one tab, closes it, then measures the server's resident memory
(idle), opens ``--tabs`` tabs in headless Chromium that all play at once, and reports:

- every tab's frames a second and steps a second (the arena's picture changing in the page,
  the step counter moving);
- that the server keeps answering: the time to fetch its page, and to open one more tab, while
  they all play;
- the server's memory before, during (the peak) and after the tabs are closed, and how many
  models it holds (its log: ``model built ...; N on this server``, ``model freed ...``).

A benchmark, not a test: it asserts nothing, but says plainly when something did not happen
(a tab stopped advancing, models not freed).
"""

from __future__ import annotations

import argparse
import re
import threading
import time
import urllib.request

import app_browser as ab
from playwright.sync_api import sync_playwright

MIB = 2**20


def models_alive(log) -> int | None:
    found = re.findall(r"model (?:built|freed) \([^)]*\); (\d+) on this server", log.read_text())
    return int(found[-1]) if found else None


def fetch_seconds(url: str) -> float:
    start = time.perf_counter()
    with urllib.request.urlopen(url, timeout=60) as reply:
        reply.read()
    return time.perf_counter() - start


def load_round(context, url: str, proc, log, args, round_: int) -> tuple[int, int]:
    """Open ``args.tabs`` tabs, play them all, measure, close them; (peak, after) memory."""
    print(f"round {round_}:")
    tabs = []
    opened = time.perf_counter()
    for _ in range(args.tabs):
        tab = ab.open_tab(context, url)
        ab.choose(tab, "steps per frame", str(args.per_frame))
        tabs.append(tab)
    for tab in tabs:
        ab.play(tab)
    print(f"  {args.tabs} tabs opened and playing in {time.perf_counter() - opened:.1f} s")
    peak, stop = [ab.rss(proc.pid)], threading.Event()

    def sample() -> None:
        while not stop.wait(0.2):
            peak.append(ab.rss(proc.pid))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    time.sleep(3)
    seen = [ab.frames_seen(t) for t in tabs]
    steps = [ab.step_shown(t) for t in tabs]
    start = time.perf_counter()
    fetches = []
    while time.perf_counter() - start < args.seconds:
        fetches.append(fetch_seconds(url))
        time.sleep(1)
    one_more = time.perf_counter()
    extra = ab.open_tab(context, url)
    one_more = time.perf_counter() - one_more
    elapsed = time.perf_counter() - start
    fps = [(ab.frames_seen(t) - s) / elapsed for t, s in zip(tabs, seen, strict=True)]
    moved = [ab.step_shown(t) != s for t, s in zip(tabs, steps, strict=True)]
    during = max(peak)
    alive = models_alive(log)
    print(
        f"while {args.tabs} tabs play ({args.per_frame} steps a frame): frames/s per tab "
        + ", ".join(f"{f:.1f}" for f in fps)
        + f" (total {sum(fps):.1f}, ~{sum(fps) * args.per_frame:,.0f} steps/s)"
    )
    print(f"  every tab's step counter moved: {all(moved)} ({sum(moved)} of {len(moved)})")
    print(
        f"  the server answers: its page in {min(fetches) * 1000:.0f}-"
        f"{max(fetches) * 1000:.0f} ms ({len(fetches)} fetches); one more tab opened in "
        f"{one_more:.1f} s"
    )
    print(f"  server memory: peak {during / MIB:.0f} MiB; models alive: {alive}")
    for tab in tabs:
        ab.pause(tab)
    for tab in [*tabs, extra]:
        tab.close()
    closed = time.perf_counter()
    while models_alive(log) not in (0, None) and time.perf_counter() - closed < 60:
        time.sleep(0.5)
    freed = time.perf_counter() - closed
    time.sleep(3)
    stop.set()
    after = ab.rss(proc.pid)
    print(
        f"  after closing the tabs: models alive {models_alive(log)} ({freed:.1f} s after "
        f"closing), server memory {after / MIB:.0f} MiB"
    )
    return during, after


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tabs", type=int, default=8)
    parser.add_argument("--per-frame", type=int, default=10, help="steps per frame of each tab")
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring window")
    parser.add_argument("--rounds", type=int, default=2, help="open, play and close, this often")
    args = parser.parse_args()
    # a closed tab's session ends at once (its page says goodbye); one that vanishes without a
    # word is culled after this long
    env = {"SOLARA_KERNEL_CULL_TIMEOUT": "5s"}
    with ab.server(env) as (url, proc, log), sync_playwright() as p:
        browser = p.chromium.launch(executable_path=ab.CHROMIUM, headless=True, args=ab.FLAGS)
        context = browser.new_context(viewport={"width": 1400, "height": 1000})
        first = ab.open_tab(context, url)  # imports, compiles and caches once
        ab.play(first)
        time.sleep(2)
        first.close()
        time.sleep(8)
        idle = ab.rss(proc.pid)
        print(f"server idle, no tab: {idle / MIB:.0f} MiB, models alive: {models_alive(log)}")

        table = [("idle, no tab", idle)]
        for round_ in range(1, args.rounds + 1):
            during, after = load_round(context, url, proc, log, args, round_)
            table += [(f"round {round_}: {args.tabs} tabs playing (peak)", during)]
            table += [(f"round {round_}: after closing them", after)]
        print("\n| server memory | MiB |\n|---|---|")
        for label, value in table:
            print(f"| {label} | {value / MIB:.0f} |")
        browser.close()


if __name__ == "__main__":
    main()
