"""The Solara app: watch the swarm forage and learn, steer it, compare policies.

Run with ``make app``, ``forage app`` or ``solara run visualization/app.py``. Each browser tab
gets its own settings, view and model (``Page`` creates them per tab). The arena and the charts
are images drawn with numpy (``render``, ``charts``) from one reading of the model per frame
(``live.take``); play advances the Mesa model a chosen number of steps, then shows one frame.

Mesa's ``SolaraViz`` is not used: its play loop steps at most 100 steps between two pictures and
sleeps a fixed interval whatever a frame costs, and its page redraws matplotlib figures. The
controls here keep its buttons (Reset, play, Step) and its way of rebuilding a model on Reset.
"""

from __future__ import annotations

import ctypes
import gc
import logging
import sys
import threading
import time
from typing import Any

import solara

from swarm_forage.visualization.controls import PlayCard, ScenarioCard, ViewCard
from swarm_forage.visualization.live import FrameView, Painter, Timings
from swarm_forage.visualization.scene import View
from swarm_forage.visualization.session import AppModel, defaults

TITLE = "swarm-forage: robots learning to forage (Yogeswaran et al. 2013)"
FRAME_S = 1 / 30  # play shows at most 30 frames a second: more would only load the machine


if "solara.server.starlette" in sys.modules:  # served: the server's log tells of its models
    _log = logging.getLogger("swarm_forage.visualization")
    if not _log.handlers:
        _handler = logging.StreamHandler()
        _handler.setFormatter(logging.Formatter("swarm-forage app: %(message)s"))
        _log.addHandler(_handler)
        _log.setLevel(logging.INFO)


def rest_of_frame(started: float) -> float:
    """What is left of a frame's time (``FRAME_S``) begun at ``started`` (``perf_counter``
    seconds), once the frame is shown: play waits it out, so that it shows at most 1 / FRAME_S
    frames a second; below 0 (no wait) for a frame that took longer."""
    return FRAME_S - (time.perf_counter() - started)


def _connected() -> bool:
    """Whether this tab's browser page is connected (True outside a server, e.g. in tests)."""
    try:
        from solara.server import kernel_context

        if not kernel_context.has_current_context():
            return True
        status = kernel_context.get_current_context().page_status.values()
        return any(s == kernel_context.PageStatus.CONNECTED for s in status) or not status
    except Exception:  # pragma: no cover - a Solara without these internals: assume connected
        return True


def _collect() -> None:
    gc.collect()
    if _TRIM is not None:  # give the freed memory back to the system (glibc keeps it otherwise)
        _TRIM(0)


def _malloc_trim():
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc: nothing to trim
        return None


_TRIM = _malloc_trim()


def collect_soon(seconds: float = 1.0) -> None:
    """Collect garbage shortly after a tab closes: its model, widgets and page state form
    reference cycles, which an idle server would otherwise keep until some later collection.

    Solara gives every thread started inside a tab's session that session (``current_context``)
    for as long as the thread lives; this one must not keep the closed session alive itself.
    """
    timer = threading.Timer(seconds, _collect)
    timer.daemon = True
    if hasattr(timer, "current_context"):
        timer.current_context = None
    timer.start()


@solara.component
def ForageApp(
    model: solara.Reactive[AppModel],
    settings: solara.Reactive[dict[str, Any]],
    view: solara.Reactive[View],
) -> None:
    """One tab's page for its model."""
    playing = solara.use_reactive(False)
    per_frame = solara.use_reactive(1)
    painter = solara.use_memo(Painter, [])
    timings = solara.use_memo(Timings, [])

    def play(cancel: threading.Event) -> None:
        """Advance, show the frame, wait out the frame's time; until paused or the set ends."""
        if not playing.value:
            return
        current = model.value
        timings.clear()
        while not cancel.is_set():
            start = time.perf_counter()
            if not current.running:
                playing.set(False)
                return
            if not _connected():  # a tab whose page went away plays on only if it comes back
                cancel.wait(0.5)
                continue
            steps = per_frame.value
            model_s = current.advance(steps)
            render_s, transport_s = painter.show(current, view.value, timings.summary())
            timings.add(model_s, render_s, transport_s, steps)
            rest = rest_of_frame(start)
            if rest > 0:
                cancel.wait(rest)

    solara.use_thread(play, dependencies=[playing.value, model.value], intrusive_cancel=False)

    def closed() -> None:  # a closed tab stops its model, which is then freed
        model.value.stop()
        collect_soon()

    solara.use_effect(lambda: closed, [])

    solara.Title("swarm-forage")
    with solara.AppBar():
        solara.AppBarTitle(TITLE)
    with solara.Sidebar():
        PlayCard(model, settings, playing, per_frame, lambda: painter.show(model.value, view.value))
        ViewCard(model, view)
        ScenarioCard(settings)
    Live(model, view, painter)


@solara.component
def Live(model: solara.Reactive[AppModel], view: solara.Reactive[View], painter: Painter) -> None:
    """The arena, the run card and the charts: one ``FrameView``, filled by ``painter.show``."""
    element = FrameView.element()

    def bind() -> None:
        painter.widget = solara.get_widget(element)

    def show() -> None:
        painter.show(model.value, view.value)

    solara.use_effect(bind, [])
    solara.use_effect(show, [model.value, view.value])  # a new model or view shows at once


@solara.component
def Page() -> None:
    """What ``solara run`` serves: a fresh model for every browser tab."""
    settings = solara.use_reactive(defaults())
    view = solara.use_reactive(View())
    first = solara.use_memo(lambda: AppModel(settings.value), [])
    model = solara.use_reactive(first)
    ForageApp(model, settings, view)
