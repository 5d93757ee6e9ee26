"""The Solara app without a browser: components rendered with ``solara.render``."""

from __future__ import annotations

import gc
import itertools
import logging
import re
import threading
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import ipyvuetify as v
import numpy as np
import pytest

solara = pytest.importorskip("solara")
# Widgets get the comms they get when served (Solara's kernel patches ``comm.create_comm`` as it
# is imported, which the app also does as it plays). Without it, Solara keeps every comm made
# outside a server, with the stack that made it (``solara.comm.orphan_comm_stacks``): no closed
# page would ever be freed, and whether one is would depend on which test ran first.
pytest.importorskip("solara.server.kernel")

from swarm_forage.model.model import ForagingModel  # noqa: E402
from swarm_forage.visualization import charts  # noqa: E402
from swarm_forage.visualization.app import ForageApp, Page  # noqa: E402
from swarm_forage.visualization.live import FrameView, Painter, Timings  # noqa: E402
from swarm_forage.visualization.overlays import OVERLAYS  # noqa: E402
from swarm_forage.visualization.scene import View  # noqa: E402
from swarm_forage.visualization.session import (  # noqa: E402
    DEFAULTS,
    AppModel,
    build_scenario,
    problem,
)
from tests.conftest import own_clock  # noqa: E402

SMALL = {**DEFAULTS, "steps_per_run": 60, "runs": 3}


def wait_for(condition: Callable[[], bool], seconds: float = 60) -> None:
    """Until ``condition()`` holds (play and skip run in threads); a widget not there yet is
    a condition not met yet."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            if condition():
                return
        except ValueError:  # rc.find: the page is being redrawn
            pass
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting for the app")
        time.sleep(0.02)


@dataclass
class Rendered:
    model: Any  # solara.Reactive[AppModel]
    settings: Any
    view: Any
    rc: Any

    def button(self, label: str) -> Any:
        return self.rc.find(v.Btn, children=[label]).widget

    def field(self, kind: type, label: str) -> Any:
        return self.rc.find(kind, label=label).widget

    @property
    def frame(self) -> FrameView:
        return self.rc.find(FrameView).widget


def render_page(settings: Any) -> Rendered:
    """This app's page for ``settings`` (a reactive dict), on a model of SMALL."""
    view = solara.reactive(View())
    model = solara.reactive(AppModel(SMALL))
    page = solara.AppLayout(children=[ForageApp(model, settings, view)])
    _, rc = solara.render(page, handle_error=False)
    return Rendered(model, settings, view, rc)


@pytest.fixture
def app() -> Rendered:
    rendered = render_page(solara.reactive(dict(SMALL)))
    yield rendered
    rendered.rc.close()


def test_step_advances_the_model_and_the_frame_shows_it(app: Rendered) -> None:
    first = app.model.value
    before = app.frame.arena, app.frame.run_chart
    for _ in range(3):
        app.button("Step").click()
    assert app.model.value is first and first.run_step == 3
    assert app.frame.card_lines[1] == "Run 1/3 · step 3"
    assert app.frame.arena != before[0] and app.frame.run_chart != before[1]
    assert app.frame.arena.startswith("data:image/")
    assert len(first.series.steps) == 4  # the start and three steps


def test_the_card_says_none_yet_until_the_run_has_events(app: Rendered) -> None:
    """The card's "Last events of the run": "none yet" before the run's first event, then the
    run's own events as the model lists them, and never the placeholder beside them."""
    assert app.frame.last_events == ["none yet"]  # step 0: nothing has happened
    for _ in range(SMALL["steps_per_run"]):
        app.button("Step").click()
        listed = [str(e) for e in app.model.value.events]
        assert app.frame.last_events == (listed or ["none yet"])
        if listed:
            break
    assert listed, "no event within a run"


def test_every_name_the_pages_template_shows_is_a_trait_sent_to_the_browser() -> None:
    """FrameView: each name its Vue template reads ({{ name }}, :src, v-html, v-for ... in)
    is a trait synced to the browser, or the page would show it empty whatever Python sets."""
    from swarm_forage.visualization.live import TEMPLATE

    read = set(re.findall(r"\{\{\s*(\w+)\s*\}\}", TEMPLATE))
    read |= set(re.findall(r'(?::src|v-html)="(\w+)"', TEMPLATE))
    read |= set(re.findall(r'v-for="\([^)]*\) in (\w+)"', TEMPLATE))
    read -= {"line", "event"}  # the loops' own names
    assert read == {
        "arena",
        "legend_html",
        "overlay_note",
        "card_lines",
        "last_events",
        "speed_text",
        "run_chart",
        "learning",
    }
    synced = set(FrameView.class_trait_names(sync=True))
    assert read <= synced, read - synced


def test_steps_per_frame_sets_how_far_a_step_goes(app: Rendered) -> None:
    app.field(v.Select, "steps per frame").v_model = 20
    app.button("Step").click()
    assert app.model.value.run_step == 20
    assert app.frame.card_lines[1] == "Run 1/3 · step 20"


def test_the_speeds_offered_go_from_single_steps_up_each_faster_than_the_last(
    app: Rendered,
) -> None:
    """Steps per frame: from 1 (to follow a robot move by move) up to 1,000 (issue 17's high
    speed), each choice more than the one before; Step moves the model on by the choice."""
    offered = app.field(v.Select, "steps per frame").items
    assert offered[0] == 1 and offered[-1] >= 1000
    assert all(a < b for a, b in itertools.pairwise(offered))
    # the 1-2-5 series, as on an instrument's dial: each step at most 2.5 times the last
    assert all(int(str(n)[0]) in (1, 2, 5) and set(str(n)[1:]) <= {"0"} for n in offered)
    assert all(b / a <= 2.5 for a, b in itertools.pairwise(offered))
    for want in offered[:3]:
        app.field(v.Select, "steps per frame").v_model = want
        before = app.model.value.run_step
        app.button("Step").click()
        assert app.model.value.run_step == before + want


def test_play_runs_until_paused_and_reports_its_speed(app: Rendered) -> None:
    app.field(v.Select, "steps per frame").v_model = 2
    app.button("▶").click()
    wait_for(lambda: app.model.value.set_step >= 30)
    app.button("❚❚").click()
    clicked = app.model.value.set_step
    time.sleep(0.3)  # the frame the click found under way, if any, ends
    with app.model.value.lock:  # which a frame's steps hold
        step = app.model.value.set_step
    assert step <= clicked + 2  # no more than that frame's two steps
    time.sleep(0.3)
    assert app.model.value.set_step == step  # paused
    assert "frames/s" in app.frame.speed_text and "per frame: model" in app.frame.speed_text
    wait_for(lambda: app.frame.card_lines[1].endswith(f"step {app.model.value.run_step}"))


def test_play_waits_out_each_frames_time_before_the_next(app: Rendered, monkeypatch) -> None:
    """Play shows a frame, then waits out the rest of the frame's time (``FRAME_S``) before
    the next; pausing ends the wait. With a frame time of an hour, one frame is all it plays."""
    from swarm_forage.visualization import app as served

    monkeypatch.setattr(served, "FRAME_S", 3600.0)
    app.field(v.Select, "steps per frame").v_model = 1
    app.button("▶").click()
    wait_for(lambda: app.model.value.set_step >= 1)
    time.sleep(0.5)  # long enough for many more frames, were it not waiting
    assert app.model.value.set_step == 1
    app.button("❚❚").click()  # ends the wait: play stops, and Step is offered again
    wait_for(lambda: not app.button("Step").disabled)
    assert app.model.value.set_step == 1


def test_play_waits_out_a_frames_rest_of_under_a_second_too(app: Rendered, monkeypatch) -> None:
    """However little of the frame's time is left (here 0.9 s), play waits it out: the next
    frame's step comes no sooner."""
    from swarm_forage.visualization import app as served

    monkeypatch.setattr(served, "rest_of_frame", lambda started: 0.9)
    app.field(v.Select, "steps per frame").v_model = 1
    app.button("▶").click()
    wait_for(lambda: app.model.value.set_step >= 1)
    time.sleep(0.2)  # many frames' time, were it not waiting
    assert app.model.value.set_step == 1
    app.button("❚❚").click()
    wait_for(lambda: not app.button("Step").disabled)


def test_the_wait_after_a_frame_is_what_its_work_left_of_the_frames_time(monkeypatch) -> None:
    from swarm_forage.visualization import app as served

    clock = own_clock(monkeypatch, served)
    clock.now = 100.0 + served.FRAME_S / 4  # the frame's model, drawing and sending took a quarter
    assert served.rest_of_frame(100.0) == pytest.approx(0.75 * served.FRAME_S)
    clock.now = 100.0 + 2 * served.FRAME_S  # a frame slower than the cap: no wait
    assert served.rest_of_frame(100.0) == pytest.approx(-served.FRAME_S)


def test_play_waits_while_the_page_is_away_and_goes_on_when_it_is_back(
    app: Rendered, monkeypatch
) -> None:
    from swarm_forage.visualization import app as served

    connected = [False]
    monkeypatch.setattr(served, "_connected", lambda: connected[0])
    app.button("▶").click()
    time.sleep(0.8)  # more than one of its checks for the page
    assert app.model.value.set_step == 0  # no page to show frames to: no steps taken
    connected[0] = True
    wait_for(lambda: app.model.value.set_step > 0, seconds=20)  # back: play goes on
    app.button("❚❚").click()


def test_the_frame_rate_cap_is_the_one_the_readme_gives() -> None:
    """Play waits out a frame's time (above): FRAME_S, at most so many frames a second, as
    the README's line on ``forage app`` says."""
    from pathlib import Path

    from swarm_forage.visualization import app as served

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    said = re.search(r"steps a frame, at most (\d+) frames a second", readme)
    assert said, "the README's line on forage app gives the frame rate cap"
    assert pytest.approx(1 / int(said.group(1))) == served.FRAME_S


def test_play_stops_at_the_end_of_the_set(app: Rendered) -> None:
    app.field(v.Select, "steps per frame").v_model = 50
    app.button("▶").click()
    wait_for(lambda: not app.model.value.running)
    wait_for(lambda: app.button("▶").disabled)
    assert "set done" in app.frame.card_lines[0]
    assert "3 of 3 runs finished" in app.frame.learning


def test_step_is_offered_while_paused_in_a_set_not_done(app: Rendered) -> None:
    """PlayCard: Step is enabled while the set is paused and not done; disabled while it
    plays, and once the set is done."""
    assert not app.button("Step").disabled  # paused at the start
    app.field(v.Select, "steps per frame").v_model = 2
    app.button("▶").click()
    wait_for(lambda: app.button("Step").disabled)
    app.button("❚❚").click()
    wait_for(lambda: not app.button("Step").disabled)
    app.field(v.Select, "steps per frame").v_model = 50
    app.button("▶").click()
    wait_for(lambda: not app.model.value.running)
    wait_for(lambda: app.button("▶").disabled)
    assert app.button("Step").disabled


def test_advance_says_the_seconds_its_rounds_took(monkeypatch) -> None:
    """What the app's timings show as the model's share of a frame: on a clock of our own where
    a round costs 0.25 s, four rounds took 1 s (and the set's end stops the count early). The
    clock starts near its zero: only differences of ``perf_counter`` mean anything."""
    from swarm_forage.visualization import session

    clock = own_clock(monkeypatch, session)
    clock.now = 0.5
    model = AppModel(SMALL)
    stepped = model.step

    def step() -> None:
        clock.now += 0.25
        stepped()

    monkeypatch.setattr(model, "step", step)
    assert model.advance(4) == pytest.approx(1.0)
    model.stop()
    assert model.advance(4) == 0.0


def test_a_frames_transport_time_is_the_time_its_widget_took(monkeypatch) -> None:
    """Painter.show's (render, transport) seconds, on a clock of our own where drawing takes
    no time and each of the widget's seven values costs 0.125 s to set."""
    import contextlib

    from swarm_forage.visualization import live

    clock = own_clock(monkeypatch, live)

    class Widget:
        def hold_sync(self):
            return contextlib.nullcontext()

        def __setattr__(self, name, value):
            clock.now += 0.125
            object.__setattr__(self, name, value)

    painter = Painter()
    painter.widget = Widget()
    render_s, transport_s = painter.show(AppModel(SMALL), View(), speed="1 frame/s")
    assert render_s == 0.0 and transport_s == pytest.approx(7 * 0.125)


def test_the_run_card_numbers_each_run_of_the_set_from_1_as_it_plays() -> None:
    painter = Painter()
    model = AppModel(SMALL)
    for run in (1, 2, 3):
        while not (model.run == run and model.run_step > 0):  # a step into the run
            model.advance(1)
        assert painter.take(model, View()).lines[1] == f"Run {run}/3 · step {model.run_step}"


def test_the_run_card_and_the_arena_show_the_same_step(app: Rendered) -> None:
    """A frame is read once: the card's step is the step the arena was drawn at."""
    painter = Painter()
    model = AppModel(SMALL)
    model.advance(17)
    frame = painter.take(model, View())
    assert frame.lines[1] == "Run 1/3 · step 17" and frame.step == 17
    from swarm_forage.visualization.scene import Scene

    arena, _ = Scene(model.sim, model.engine, 20).arena(model.sim, View())
    from swarm_forage.visualization import picture

    assert frame.arena == picture.encode(arena, "webp")


def test_reset_builds_a_model_with_the_chosen_policy(app: Rendered) -> None:
    app.field(v.Select, "policy").v_model = "epsilon-greedy"
    app.rc.find(v.TextField, label="epsilon (exploration rate)").assert_single()
    app.rc.find(v.TextField, label="N0 (initial list size)").assert_empty()
    old = app.model.value
    app.button("Step").click()
    app.button("Reset").click()
    new = app.model.value
    assert new is not old and not old.running  # the old model steps no more
    assert new.scenario.policy == "epsilon-greedy" and new.policy.NAME == "epsilon-greedy"
    assert new.run_step == 0 and new.scenario.steps_per_run == 60
    assert app.frame.card_lines[0].startswith("epsilon-greedy on map literal")
    app.button("Step").click()
    assert new.run_step == 1


def test_policy_parameters_and_seed_reach_the_model(app: Rendered) -> None:
    app.field(v.Select, "policy").v_model = "rmax"
    seed = app.field(v.TextField, "seed")
    seed.v_model = "7"
    seed.fire_event("keyup.enter", {})
    c = app.field(v.TextField, "C (visits until known)")
    c.v_model = "9"
    c.fire_event("keyup.enter", {})
    for label, value in (("steps per run", "250"), ("runs per set", "4")):  # the set's length
        field = app.field(v.TextField, label)
        field.v_model = value
        field.fire_event("keyup.enter", {})
    app.button("Reset").click()
    s = app.model.value.scenario
    assert (s.policy, s.rng, s.rmax_c) == ("rmax", 7, 9)
    assert (s.steps_per_run, s.runs) == (250, 4)
    assert isinstance(s.rng, int)


@pytest.mark.parametrize("name", ["default", "#1 corridor", "~ last"])
def test_the_map_chosen_is_the_map_set_whatever_its_name(monkeypatch, tmp_path, name: str) -> None:
    # Map names are data files' names: any text, some sorting before the world-layout entry.
    from swarm_forage.paths import data_file
    from swarm_forage.visualization import controls

    monkeypatch.chdir(tmp_path)  # a map is also found as a file by its path
    for other in ("#1 corridor", "~ last"):
        (tmp_path / other).write_text(data_file("maps", "default.txt").read_text())
    monkeypatch.setattr(controls, "map_names", lambda: ["default", "#1 corridor", "~ last"])
    settings = solara.reactive(dict(SMALL))
    rc = render_page(settings).rc
    try:
        choose = rc.find(v.Select, label="map").widget
        choose.v_model = name
        assert settings.value["map"] == name
        choose.v_model = controls.WORLD_LAYOUT
        assert settings.value["map"] is None  # the world's own layout: no map file
    finally:
        rc.close()


def test_bad_settings_show_the_message_and_the_model_plays_on(app: Rendered) -> None:
    app.button("▶").click()
    n0 = app.field(v.TextField, "N0 (initial list size)")
    n0.v_model = "20"
    n0.fire_event("keyup.enter", {})
    message = app.rc.find(v.Alert).widget.children[0]
    assert message.startswith("n0 = 20 must lie in [n_min, n_max] = [2, 15]")
    playing = app.model.value
    step = playing.set_step
    wait_for(lambda: playing.set_step > step)  # still playing, undisturbed
    app.button("❚❚").click()
    app.button("Reset").click()
    assert app.model.value.scenario.n0 == 7  # the last valid settings


@pytest.mark.parametrize(
    ("overlay", "subject"),
    [
        ("max-q-0", "the best action's value"),
        ("max-q-1", "the best action's value"),
        ("visited", "cells visited this run"),
        ("tabu", "on its tabu list"),
    ],
)
def test_an_overlays_note_says_what_it_shows_and_whose_it_is(overlay: str, subject: str) -> None:
    from swarm_forage.visualization.live import note
    from swarm_forage.visualization.overlays import ROBOT_OVERLAYS

    text = note(View(overlay, 2), shown=np.zeros((2, 2)))
    assert subject in text
    assert text.startswith("robot 2: ") == (overlay in ROBOT_OVERLAYS)
    assert note(View(overlay, 2), shown=None) == ""  # nothing shown, nothing to read


def test_overlays_change_the_arena_and_follow_the_policy(app: Rendered) -> None:
    for _ in range(5):
        app.button("Step").click()
    plain = app.frame.arena
    app.field(v.Select, "overlay").v_model = OVERLAYS["max-q-0"]
    assert app.view.value == View("max-q-0", 0)
    assert app.frame.arena != plain and "robot 0" in app.frame.overlay_note
    app.field(v.Select, "robot").v_model = 2
    assert app.view.value == View("max-q-0", 2) and "robot 2" in app.frame.overlay_note
    assert app.field(v.Select, "robot").v_model == 2  # the last of three robots, still shown
    app.view.set(View("max-q-0", 1))  # the view chosen elsewhere: the select follows it
    assert app.field(v.Select, "robot").v_model == 1 and "robot 1" in app.frame.overlay_note
    assert OVERLAYS["tabu"] in app.field(v.Select, "overlay").items
    app.field(v.Select, "overlay").v_model = OVERLAYS["tabu"]
    app.field(v.Select, "policy").v_model = "greedy"
    app.button("Reset").click()
    assert OVERLAYS["tabu"] not in app.field(v.Select, "overlay").items
    assert app.field(v.Select, "overlay").v_model == "none"  # greedy keeps no tabu list
    assert app.frame.overlay_note == ""


def test_skip_to_end_of_run_records_the_run(app: Rendered) -> None:
    skip = lambda: app.button("Skip to end of run")  # noqa: E731
    skip().click()
    m = app.model.value
    wait_for(lambda: m.run == 2 and app.frame.card_lines[1] == "Run 2/3 · step 0")
    assert list(m.runs_frame()["run"]) == [1]
    assert "1 of 3 runs finished" in app.frame.learning
    for run in (3, None):
        wait_for(lambda: not skip().disabled)  # skipping runs in a thread: the button waits
        skip().click()
        wait_for(lambda r=run: m.run == r if r else not m.running)
    wait_for(lambda: skip().disabled)
    assert list(m.runs_frame()["run"]) == [1, 2, 3]


def test_closing_the_page_stops_the_model(app: Rendered) -> None:
    app.button("Step").click()
    app.rc.close()  # what Solara does when a tab's session ends
    assert not app.model.value.running


def _titles(widget: Any) -> list[str]:
    """Card titles in page order (``rc.find`` does not keep it)."""
    found = [widget.children[0]] if isinstance(widget, v.CardTitle) else []
    for child in getattr(widget, "children", None) or []:
        if not isinstance(child, str):
            found += _titles(child)
    return found


def test_the_sidebar_has_controls_view_and_scenario_and_nothing_empty(app: Rendered) -> None:
    assert _titles(app.rc.find(v.NavigationDrawer).widget) == ["Controls", "View", "Scenario"]


def test_each_page_builds_its_own_model() -> None:
    first = solara.render(solara.AppLayout(children=[Page()]), handle_error=False)[1]
    second = solara.render(solara.AppLayout(children=[Page()]), handle_error=False)[1]
    first.find(v.Btn, children=["Step"]).widget.click()
    assert first.find(FrameView).widget.card_lines[1] == "Run 1/40 · step 1"
    assert second.find(FrameView).widget.card_lines[1] == "Run 1/40 · step 0"
    for rc in (first, second):
        rc.close()


def _new_models(known: set[int]) -> list[weakref.ref]:
    """Weak references to the app models alive now that ``known`` (ids) did not hold. Counting
    only these keeps a test to its own pages: an earlier test's page, on the same pytest
    worker, may be freed meanwhile (the server's count in its log is of every model in the
    process)."""
    gc.collect()
    return [
        weakref.ref(o) for o in gc.get_objects() if isinstance(o, AppModel) and id(o) not in known
    ]


def _models_now() -> set[int]:
    gc.collect()
    return {id(o) for o in gc.get_objects() if isinstance(o, AppModel)}


def test_closed_pages_free_their_models() -> None:
    known = _models_now()
    pages = [solara.render(solara.AppLayout(children=[Page()]), handle_error=False)[1]]
    pages.append(solara.render(solara.AppLayout(children=[Page()]), handle_error=False)[1])
    made = _new_models(known)
    assert len(made) == 2  # a model per page
    for rc in pages:
        rc.close()
    del pages, rc
    gc.collect()
    assert not any(ref() for ref in made)


def test_pages_that_played_leave_nothing_alive_once_closed() -> None:
    """A closed tab's page keeps nothing alive once it has played: not its model, not its frame
    widget (which its painter holds), not its play thread. What a served app's memory keeps
    beyond that after tabs close is glibc's (README, "The app's memory")."""
    known = _models_now()
    pages = [solara.render(solara.AppLayout(children=[Page()]), handle_error=False)[1]]
    pages.append(solara.render(solara.AppLayout(children=[Page()]), handle_error=False)[1])
    made = _new_models(known)
    frames = [rc.find(FrameView).widget for rc in pages]
    idle = set(threading.enumerate())
    for rc in pages:
        rc.find(v.Btn, children=["▶"]).widget.click()
    for frame in frames:
        wait_for(lambda f=frame: f.card_lines[1] != "Run 1/40 · step 0")  # it played
    players = set(threading.enumerate()) - idle
    assert len(made) == 2 and len(players) >= 2
    widgets = [weakref.ref(frame) for frame in frames]
    for rc in pages:
        rc.close()
    del pages, rc, frames, frame

    def freed() -> bool:
        gc.collect()
        playing = any(t.is_alive() for t in players)
        alive = any(ref() for ref in made) or any(w() for w in widgets)
        return not alive and not playing

    wait_for(freed, seconds=30)


def test_a_closed_page_has_the_freed_memory_given_back_to_the_system(monkeypatch) -> None:
    """glibc keeps freed pages for reuse: after a tab closes the server collects, then asks
    malloc_trim to give back all it can, with no pad kept (README, "The app's memory")."""
    from swarm_forage.visualization import app as served

    trims: list[int] = []
    monkeypatch.setattr(served, "_TRIM", trims.append)
    rc = solara.render(solara.AppLayout(children=[Page()]), handle_error=False)[1]
    rc.close()
    wait_for(lambda: trims, seconds=10)  # (an earlier test's closed page may trim too)
    assert set(trims) == {0}


@pytest.mark.parametrize(
    ("pages", "connected"),
    [
        (["connected"], True),
        (["disconnected"], False),
        (["closed"], False),
        (["closed", "connected"], True),  # the tab open in a second page
        ([], True),  # no page known yet: play
    ],
)
def test_a_tab_counts_as_connected_while_one_of_its_pages_is(monkeypatch, pages, connected):
    """Play pauses while no page of the tab is connected (a closed or lost browser page)."""
    from types import SimpleNamespace

    from solara.server import kernel_context

    from swarm_forage.visualization import app as served

    status = {f"page-{i}": kernel_context.PageStatus(p) for i, p in enumerate(pages)}
    monkeypatch.setattr(kernel_context, "has_current_context", lambda: True)
    monkeypatch.setattr(
        kernel_context, "get_current_context", lambda: SimpleNamespace(page_status=status)
    )
    assert served._connected() is connected


def test_the_run_series_is_what_the_datacollector_records() -> None:
    """The app's cheap per-step record equals the Mesa DataCollector's for the same seed."""
    app_model = AppModel(SMALL)
    reference = ForagingModel(scenario=build_scenario(SMALL))
    for _ in range(75):  # into the second run
        app_model.step()
        reference.step()
    rows = reference.datacollector.get_model_vars_dataframe()
    current = rows[rows["run"] == reference.run]
    assert app_model.run == reference.run == 2
    assert app_model.series.steps[0] == 0  # the run's start, which the DataCollector skips
    np.testing.assert_array_equal(app_model.series.steps[1:], current["run_step"])
    for name in charts.within_run():
        np.testing.assert_allclose(app_model.series.column(name)[1:], current[name])


def test_the_last_events_are_the_runs_own() -> None:
    app_model = AppModel(SMALL)
    reference = ForagingModel(scenario=build_scenario(SMALL), events=True)
    for _ in range(75):  # into the second run
        app_model.step()
        reference.step()
    log = reference.events_frame()
    log = log[log["run"] == reference.run].tail(8)
    expected = [
        f"step {r.step}: robot {r.robot} {r.kind} at ({r.x}, {r.z})" for r in log.itertuples()
    ]
    assert [str(e) for e in app_model.events] == expected


def test_charts_show_the_latest_values() -> None:
    steps = np.arange(0, 501, dtype=float)
    series = {
        "pucks_home": np.minimum(steps // 50, 10),
        "collisions": steps // 100,
        "explored_states": steps / 1000,
    }
    svg = charts.run_chart(steps, series, run=4)
    assert "run 4, step by step" in svg and svg.count("<polyline") == 3
    assert "pucks home: 10" in svg and "collisions: 5" in svg and "states explored: 50.0%" in svg
    table = {"run": [1, 2], "steps": [900, 400], "pucks_home": [10, 10]}
    table |= {"collisions": [30, 12], "explored_states": [0.9, 0.5]}
    learning = charts.learning_chart(table, runs=40)
    assert "2 of 40 runs finished" in learning and "run length (steps): 400" in learning
    xs, ys = charts.sample(steps, steps, 100)
    assert len(xs) <= 100 and xs[0] == 0 and xs[-1] == 500
    for few in (steps[:7], steps[:1], steps[:0]):  # no more than asked: kept whole, even none
        xs, ys = charts.sample(few, few, 100)
        np.testing.assert_array_equal(xs, few)
        np.testing.assert_array_equal(ys, few)


def polyline_points(svg: str) -> list[tuple[int, int]]:
    """The (x, y) points of the one line an SVG panel draws."""
    (points,) = re.findall(r'<polyline points="([^"]*)"', svg)
    return [tuple(map(int, p.split(","))) for p in points.split()]


@pytest.mark.parametrize("rising", [True, False])
def test_a_panels_line_turns_where_the_series_does(rising: bool) -> None:
    """charts.panel drops the points inside a level stretch, and only those: a staircase's line
    is level along each stair and climbs (or falls) within a pixel or two where it steps."""
    steps = np.arange(0, 501, dtype=float)
    stairs = steps // 50 if rising else 10 - steps // 50
    svg = charts.panel(300, 120, steps, stairs, (0, 500), "pucks", "red", integer=True)
    points = polyline_points(svg)
    assert len(points) == 2 * len(np.unique(stairs)) - 1  # each stair's ends; the last is 1 step
    for (xa, ya), (xb, yb) in itertools.pairwise(points):
        assert xb >= xa and (ya == yb or xb - xa <= 2), ((xa, ya), (xb, yb))


def test_a_panels_line_keeps_a_peak_of_one_sample() -> None:
    """charts.panel keeps every point whose value differs from either neighbour's: a spike one
    sample wide (both neighbours differ) is drawn, up to its top."""
    x = np.arange(20, dtype=float)
    y = np.zeros(20)
    y[9] = 4.0
    svg = charts.panel(300, 120, x, y, (0.0, 19.0), "t", "red")
    points = polyline_points(svg)
    assert len(points) == 5  # the start, the foot before, the peak, the foot after, the end
    peak = min(points, key=lambda p: p[1])
    assert peak == points[2] and peak[1] < points[0][1]


def test_a_panel_over_a_range_of_one_value_draws_at_its_left_edge() -> None:
    """charts.panel with an empty x range (lo == hi, as computed values: equal, not the same
    object): the points sit at the plot's left edge, inside the panel, not at NaN."""
    lo, hi = float(np.float64(3.0)), float(np.sqrt(9.0))
    assert lo == hi and lo is not hi
    svg = charts.panel(300, 120, np.array([3.0, 3.0]), np.array([1.0, 2.0]), (lo, hi), "t", "red")
    xs = {x for x, _ in polyline_points(svg)}
    assert xs == {charts.LEFT}


@pytest.mark.parametrize(
    ("end", "label"), [(2.5, "2.5"), (7.0, "7"), (10.4, "10"), (99.5, "100"), (1234.0, "1,234")]
)
def test_an_axis_end_is_labelled_whole_from_10_up(end, label) -> None:
    """An axis's end: whole numbers and every value from 10 up without decimals (thousands
    grouped), a fraction of a small one to one decimal."""
    svg = charts.panel(300, 120, np.array([0.0, end]), np.array([1.0, 2.0]), (0.0, end), "t", "red")
    assert f'text-anchor="end">{label}</text>' in svg


def test_a_chart_dots_each_panels_latest_value_and_every_run_while_few() -> None:
    """The step-by-step chart dots only each panel's latest value (its line has hundreds of
    points); the learning chart dots every finished run while there are at most 60."""
    steps = np.arange(0, 501, dtype=float)
    series = {"pucks_home": steps // 50, "collisions": steps // 100, "explored_states": steps}
    assert charts.run_chart(steps, series, run=1).count("<circle") == len(charts.within_run())
    panels = len(charts.across_runs())
    for done, dots in ((2, 2 * panels), (60, 60 * panels), (61, panels)):
        table = {name: list(range(1, done + 1)) for name in ("run", *charts.across_runs())}
        assert charts.learning_chart(table, runs=100).count("<circle") == dots


def test_a_fraction_axis_tops_at_the_lowest_tenth_with_5_percent_headroom() -> None:
    """charts.top_of for fractions: the lowest tenth at least 1.05 times the highest value,
    between 10% and 100%; so a line never runs along the top grid line."""
    for high in np.linspace(0.0, 1.0, 201):
        top = charts.top_of(np.array([0.0, high]), fraction=True)
        tenths = [k / 10 for k in range(1, 11) if k / 10 >= 1.05 * high - 1e-12]
        assert top == pytest.approx(tenths[0] if tenths else 1.0), high


def test_the_learning_charts_panels_tile_it_two_a_row() -> None:
    """charts.learning_chart: one panel per metric, two a row, each inside the chart and none
    on top of another."""
    import re

    width, height = 420, 340
    names = charts.across_runs()
    table = {name: [1, 2, 3] for name in ("run", *names)}
    svg = charts.learning_chart(table, runs=10, width=width, height=height)
    places = [
        tuple(map(int, p)) for p in re.findall(r'<g transform="translate\((\d+),(\d+)\)">', svg)
    ]
    rows = -(-len(names) // 2)
    each_w, each_h = width // 2, (height - 22) // rows
    assert len(places) == len(set(places)) == len(names)
    assert sorted(places) == sorted(
        (k % 2 * each_w, 22 + k // 2 * each_h) for k in range(len(names))
    )
    assert all(x + each_w <= width and y + each_h <= height for x, y in places)


@pytest.mark.parametrize("panels", range(1, 9))
def test_the_learning_charts_rows_share_the_height_whatever_the_number_of_panels(
    panels: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """charts.learning_chart with as many Table I metrics as declared (a new metric gets a
    panel): two panels a row, left then right, as many rows as that takes, sharing the height
    under the heading, each panel as tall as a row and all inside the chart."""
    import re

    from swarm_forage.model.metrics import METRICS

    others = [m.name for m in METRICS if m.name != "steps"][: panels - 1]
    monkeypatch.setattr(charts, "table_metrics", lambda: tuple(others))
    width, height, head = 420, 340, 22
    table = {name: [1, 2, 3] for name in ("run", "steps", *others)}
    svg = charts.learning_chart(table, runs=10, width=width, height=height)
    groups = re.findall(r'<g transform="translate\((\d+),(\d+)\)">(.*?)</g>', svg)
    assert len(groups) == panels
    tall = {
        float(re.findall(r'<line [^>]*y1="([\d.]+)"', g)[0]) + charts.BOTTOM for *_, g in groups
    }
    (each,) = tall  # the zero line's place: every panel is as tall as the others
    tops = sorted({int(y) for _, y, _ in groups})
    rows = len(tops)
    assert rows == (panels + 1) // 2  # two a row
    assert tops == [head + r * each for r in range(rows)]  # row under row, from the heading
    assert height - head - rows < rows * each <= height - head  # sharing the height, inside
    for k, (x, y, _) in enumerate(groups):
        assert (int(x), int(y)) == (k % 2 * (width // 2), tops[k // 2])


@pytest.mark.parametrize("integer", [False, True])
def test_an_axis_tops_at_the_lowest_round_number_above_every_value(integer) -> None:
    """charts.top_of: the lowest of 1, 2, 4, 5, 10, 20 times a power of ten at or above the
    highest value; for counts an even one."""
    for high in [0.3, 0.45, 0.8, 1.0, 1.5, 3.0, 4.5, 5.0, 7.0, 12.0, 38.0, 45.0, 450.0, 2600.0]:
        rounds = sorted(k * 10.0**e for k in (1, 2, 4, 5) for e in range(-2, 5))
        rounds = [t for t in rounds if t >= high and (not integer or t % 2 == 0)]
        top = charts.top_of(np.array([0.0, high]), fraction=False, integer=integer)
        assert top == pytest.approx(rounds[0]), high
    for nothing in (np.zeros(0), np.zeros(3), np.array([-2.0, 0.0])):  # nothing above 0
        assert charts.top_of(nothing, fraction=False, integer=integer) == (2.0 if integer else 1.0)


def test_a_panels_grid_lines_are_at_its_plots_bottom_middle_and_top() -> None:
    """charts.panel: three grid lines across the plot, at 0 (its bottom), half the axis's top
    and the top, each labelled with its value."""
    import re

    width, height = 300, 120
    x0, x1 = charts.LEFT, width - charts.RIGHT
    y0, y1 = charts.TOP, height - charts.BOTTOM
    svg = charts.panel(
        width, height, np.arange(5.0), np.array([0, 1, 3, 2, 4.0]), (0, 4), "t", "#000"
    )
    rows = re.findall(rf'<line x1="{x0}" x2="{x1}" y1="([\d.]+)" y2="([\d.]+)"', svg)
    assert [(float(a), float(b)) for a, b in rows] == [(y, y) for y in (y1, (y0 + y1) / 2, y0)]
    labels = re.findall(rf'<text x="{x0 - 4}" y="([\d.]+)" text-anchor="end">([^<]*)<', svg)
    assert [(float(y), text) for y, text in labels] == [(y1, "0"), ((y0 + y1) / 2, "2"), (y0, "4")]
    small = charts.panel(width, height, np.arange(2.0), np.array([0, 1.0]), (0, 1), "t", "#000")
    labels = re.findall(rf'<text x="{x0 - 4}" y="[\d.]+" text-anchor="end">([^<]*)<', small)
    assert labels == ["0", "0.5", "1"]  # whole numbers as such, a fraction below 10 to a tenth


def test_the_run_charts_panels_stack_under_its_heading_inside_it() -> None:
    """charts.run_chart: one panel per metric, stacked under the heading, each as tall as the
    others and all inside the chart."""
    import re

    width, height = 420, 300
    names = charts.within_run()
    steps = np.arange(0, 101, dtype=float)
    svg = charts.run_chart(steps, {n: steps for n in names}, run=1, width=width, height=height)
    places = re.findall(r'<g transform="translate\((\d+),(\d+)\)">', svg)
    each = (height - 22) // len(names)
    assert [(int(x), int(y)) for x, y in places] == [(0, 22 + k * each) for k in range(len(names))]
    assert 22 + len(names) * each <= height
    assert re.search(f'viewBox="0 0 {width} {height}"', svg)


def test_timings_summarise_recent_frames() -> None:
    t = Timings()
    assert t.summary() == ""
    for _ in range(3):
        t.add(0.002, 0.004, 0.001, 10)
        time.sleep(0.01)
    text = t.summary()
    assert "frames/s" in text and "model 2.0 ms" in text and "render 4.0 ms" in text


def test_timings_count_frames_a_second_between_the_first_and_the_last() -> None:
    """Timings.summary: n frames sent over s seconds, first to last, are (n - 1) / s frames a
    second, and as many times the steps a frame advanced after the first."""
    from collections import deque

    for start in (1.0, 10.0, 1234.25):  # whatever the clock's origin
        t = Timings()
        for steps in (7, 10, 10, 30, 30):
            t.add(0.002, 0.004, 0.001, steps)
        t.sent = deque(start + k * 0.5 for k in range(5))  # when each was sent
        assert t.summary().startswith("server: 2.0 frames/s · 40 steps/s · per frame"), start


def test_timings_keep_the_last_size_frames_of_each_part() -> None:
    """The summary is of the recent frames: the oldest goes as one more than ``size`` comes."""
    t = Timings(size=3)
    for k in range(1, 6):
        t.add(k / 1000, 2 * k / 1000, 3 * k / 1000, 10 * k)
    assert list(t.model) == [0.003, 0.004, 0.005] and list(t.steps) == [30, 40, 50]
    assert len(t.render) == len(t.transport) == len(t.sent) == 3
    assert "model 4.0 ms · render 8.0 ms · transport 12.0 ms" in t.summary()


def test_a_runs_series_keeps_every_step_of_a_run_however_long() -> None:
    from swarm_forage.visualization.session import RunSeries

    series = RunSeries(("pucks_home", "collisions"))
    for step in range(3000):  # beyond the first allocation of rows
        series.add(step, np.array([step // 100, 2 * step]))
    assert series.steps.tolist() == list(range(3000))
    assert series.column("collisions").tolist() == [2 * k for k in range(3000)]
    assert series.column("pucks_home")[-1] == 29
    series.restart()
    series.add(0, np.array([0, 0]))
    assert series.steps.tolist() == [0]


def test_a_stopped_model_steps_no_more() -> None:
    model = AppModel(SMALL)
    model.step()
    model.stop()
    model.step()
    assert model.run_step == 1 and not model.running
    assert model.series.steps.tolist() == [0, 1]  # nor records a step it did not take


def test_settings_validation() -> None:
    assert problem(SMALL) is None
    assert problem({**SMALL, "n0": 20}) == "n0 = 20 must lie in [n_min, n_max] = [2, 15]"
    assert build_scenario({**SMALL, "seed": " 5 "}).rng == 5
    assert problem({**SMALL, "seed": "x"}) == "seed = 'x' is not an integer"


def test_the_sliders_span_what_the_declarations_allow(app: Rendered) -> None:
    from swarm_forage.model.scenario import PARAMETERS
    from swarm_forage.visualization.controls import SLIDER_MAX, SLIDER_STEP, SLIDERS, slider_range

    sliders = {w.label.split(":")[0]: w for w in app.rc.find(v.Slider).widgets}
    for name in SLIDERS:
        param = PARAMETERS[name]
        low, high = slider_range(name)
        widget = sliders[param.label]
        assert (widget.min, widget.max) == (low, high), name
        assert widget.v_model == SMALL[name]
        # a whole-number parameter moves in whole steps and reads as one; a float in fine ones
        if param.kind is int:
            assert widget.step == 1 and widget.label == f"{param.label}: {SMALL[name]}", name
        else:
            assert widget.step == SLIDER_STEP and widget.label.endswith(f"{SMALL[name]:.2f}"), name
        for end in (low, high):
            param.check(end)  # both ends are values the model takes
        if param.high is None:
            assert high == SLIDER_MAX[name]
        else:  # a declared bound is the slider's, an open one a step inside
            assert high == param.high or (param.high_open and high < param.high)
    assert slider_range("alpha") == (0.01, 1.0) and slider_range("gamma") == (0.0, 0.99)


def run_chart_panels(svg: str) -> list[str]:
    import re

    return re.findall(r'<g transform="translate\(0,\d+\)">(.*?)</g>', svg)


def test_the_run_chart_spans_step_0_to_the_latest_step_and_10_steps_at_least() -> None:
    """charts.run_chart: each panel's x axis runs from step 0 to the run's latest step (so the
    line ends at the right edge), and over 10 steps while the run is younger (its first steps
    do not fill the width); the axis is labelled with both ends."""
    import re

    width = 420
    x0, x1 = charts.LEFT, width - charts.RIGHT
    names = charts.within_run()
    for last, end in ((250, 250), (40, 40), (4, 10), (0, 10)):
        steps = np.arange(0, last + 1, dtype=float)
        svg = charts.run_chart(steps, {n: np.ones_like(steps) for n in names}, 1, width=width)
        panels = run_chart_panels(svg)
        assert len(panels) == len(names)
        for group in panels:
            (low,) = re.findall(rf'<text x="{x0}" y="([\d.]+)">0</text>', group)
            (high,) = re.findall(rf'<text x="{x1}" y="([\d.]+)" text-anchor="end">{end}<', group)
            rows = [float(y) for y in re.findall(r'<line x1="\d+" x2="\d+" y1="([\d.]+)"', group)]
            assert float(low) == float(high) > max(rows), group  # on one line, under the plot
            xs = [x for x, _ in polyline_points(group)]
            assert xs[0] == x0  # step 0 at the left edge
            assert xs[-1] == round(x0 + last / end * (x1 - x0)), (last, xs)
    empty = charts.run_chart(np.array([]), {n: np.array([]) for n in names}, 1, width=width)
    assert all(">10</text>" in g and "<polyline" not in g for g in run_chart_panels(empty))


def test_the_run_charts_fractions_read_as_percentages_and_counts_as_numbers() -> None:
    """charts.run_chart: a metric that is a fraction (exploration) has its axis in percent,
    a count (pucks, collisions) in plain numbers, each panel its own metric's."""
    import re

    from swarm_forage.model.metrics import get_metric

    names = charts.within_run()
    steps = np.arange(0, 101, dtype=float)
    series = {n: np.full_like(steps, 0.5 if get_metric(n).fraction else 7.0) for n in names}
    panels = run_chart_panels(charts.run_chart(steps, series, 1))
    kinds = {get_metric(n).fraction for n in names}
    assert kinds == {True, False}  # both kinds are shown
    for name, group in zip(names, panels, strict=True):
        labels = re.findall(r'text-anchor="end">([^<]*)</text>', group)[:3]  # 0, half, top
        assert all(label.endswith("%") for label in labels) == get_metric(name).fraction, labels
        assert not any(label.endswith("%") for label in labels) or get_metric(name).fraction


def test_the_learning_chart_is_drawn_again_only_when_a_run_ends_or_the_model_changes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Painter: the learning chart changes only when a run ends, so a frame reuses the last
    one drawn until then (for that model); another model gets its own."""
    drawn = []
    learning_chart = charts.learning_chart

    def counted(table, runs, *args, **kwargs):
        drawn.append(len(table["run"]))
        return learning_chart(table, runs, *args, **kwargs)

    monkeypatch.setattr(charts, "learning_chart", counted)
    painter, model = Painter(), AppModel(SMALL)
    first = painter._learning_chart(model)
    model.advance(10)
    assert painter._learning_chart(model) == first and drawn == [0]  # no run ended
    model.advance(SMALL["steps_per_run"])  # the first run ends
    assert painter._learning_chart(model) != first and drawn == [0, 1]
    assert painter._learning_chart(model) and drawn == [0, 1]
    other = AppModel(SMALL)  # as many runs done as the first: drawn for it all the same
    other.advance(SMALL["steps_per_run"])
    painter._learning_chart(other)
    assert drawn == [0, 1, 1]


@pytest.mark.parametrize(
    ("settings", "ahead"),
    [(SMALL, 0), ({**SMALL, "runs": 300, "steps_per_run": 5}, 5 * 257)],
    ids=["a-set", "past-run-256"],  # Python keeps one object for each int up to 256 only
)
def test_the_card_lists_the_runs_last_events_each_once_oldest_first(
    settings: dict, ahead: int
) -> None:
    """AppModel.events: after any round, the last ``LAST_EVENTS`` events of the run under way,
    as the model's own event log has them: each once, oldest first, none of an earlier run."""
    from swarm_forage.visualization.session import LAST_EVENTS, build_scenario, defaults

    app = AppModel(settings)
    scenario = build_scenario({**defaults(), **settings})
    logged = ForagingModel(scenario, collect_steps=False, events=True)
    for _ in range(ahead):
        app.step()
        logged.step()
    seen = 0
    for _ in range(2 * settings["steps_per_run"]):
        app.step()
        logged.step()
        log = logged.events_frame()
        mine = log[log["run"] == app.run].tail(LAST_EVENTS)
        shown = [(e.run, e.step, e.robot, e.kind, e.x, e.z) for e in app.events]
        assert shown == list(mine.itertuples(index=False, name=None))
        seen = max(seen, len(mine))
    assert seen > 0  # events were listed
    assert ahead or seen == LAST_EVENTS  # in the set's first runs, the list fills up


def test_a_policys_reading_is_a_choice_of_its_declared_readings_and_reaches_the_model(
    app: Rendered,
) -> None:
    """A policy parameter with choices (Boltzmann's temperature form) is a select of exactly
    the declared choices, at the scenario's value; the one picked is the next model's."""
    from swarm_forage.model.scenario import PARAMETERS

    app.field(v.Select, "policy").v_model = "boltzmann"
    for name in ("temperature_form", "temperature_clock"):
        param = PARAMETERS[name]
        field = app.field(v.Select, param.label)
        assert list(field.items) == list(param.choices) and field.v_model == param.default
    form = PARAMETERS["temperature_form"]
    other = next(c for c in form.choices if c != form.default)
    app.field(v.Select, form.label).v_model = other
    app.button("Reset").click()
    assert app.model.value.scenario.temperature_form == other


def test_a_switch_of_a_policy_of_ones_own_is_a_checkbox_that_reaches_the_settings() -> None:
    """A policy's own ``bool`` parameter is a checkbox labelled as declared, at its default;
    ticking it is the setting the next Reset builds from. The policy is registered after the
    app's settings were made (as from a notebook with the app open): it is offered all the same."""
    from swarm_forage.agents.policies import register, unregister
    from swarm_forage.model.params import Param
    from tests.test_policies import policy_of

    settings = solara.reactive(dict(SMALL))
    wander = Param("wander", bool, False, label="wander off", doc="a switch")
    register(policy_of(NAME="wanderer", PARAMS=(wander,)))
    rc = render_page(settings).rc
    try:
        rc.find(v.Select, label="policy").widget.v_model = "wanderer"
        switch = rc.find(v.Checkbox, label="wander off").widget
        assert switch.v_model is False
        switch.v_model = True
        assert settings.value["policy"] == "wanderer" and settings.value["wander"] is True
    finally:
        rc.close()
        unregister("wanderer")


def test_a_slider_needs_both_ends_declared_or_given() -> None:
    from swarm_forage.visualization.controls import SLIDER_MAX, slider_range

    with pytest.raises(ValueError, match="policy is declared without a lower bound"):
        slider_range("policy")
    assert "steps_per_run" not in SLIDER_MAX
    with pytest.raises(ValueError, match="steps_per_run is declared without an upper bound"):
        slider_range("steps_per_run")


def test_the_servers_log_counts_the_models_alive_as_they_are_built_and_freed(caplog) -> None:
    """What the app's memory study reads (benchmarks/app_load.py): each model built and freed
    is a line with the number of models this server then holds, one more or one fewer."""

    def counts() -> list[int]:
        found = [re.search(r"; (\d+) on this server", r.getMessage()) for r in caplog.records]
        return [int(m.group(1)) for m in found if m]

    gc.collect()  # no other test's model left to be freed in between
    gc.disable()
    try:
        with caplog.at_level(logging.INFO, logger="swarm_forage.visualization.session"):
            first = AppModel(SMALL)
            second = AppModel(SMALL)
            built = counts()
            del first, second
            gc.collect()
            freed = counts()[len(built) :]
    finally:
        gc.enable()
    assert built[1] == built[0] + 1
    assert freed == [built[1] - 1, built[1] - 2]
