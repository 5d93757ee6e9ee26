"""The live view of a tab: everything it shows of its model, read at one moment, sent at once.

``Painter.take`` reads the model once, under its lock, and draws the arena, the colour bar and
the charts from that reading into a ``Frame``. ``Painter.show`` puts a frame into the tab's
``FrameView``, one widget holding the arena, the run card, the last events and the charts, in one
message: the browser updates them together, so the run card and the arena always show the same
step. Play goes through ``show`` directly, not through a render of the page, whose cost grows
with everything else on it (the sidebar's controls).

``Timings`` keeps the server's recent time per frame, split into model, render and transport.
"""

from __future__ import annotations

import base64
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import ipyvuetify as v
import numpy as np
import traitlets

from swarm_forage.visualization import charts, picture
from swarm_forage.visualization.overlays import ROBOT_OVERLAYS, offered
from swarm_forage.visualization.render import MODE_COLOURS, MODE_NAMES, PUCK
from swarm_forage.visualization.scene import Scene, View, card_lines, read
from swarm_forage.visualization.session import AppModel

CELL = 20  # pixels a cell in the app
FORMAT = picture.image_format("webp")


def data_url(image: bytes) -> str:
    return f"data:image/{FORMAT};base64," + base64.b64encode(image).decode("ascii")


def _legend() -> str:
    dots = [(MODE_COLOURS[m], MODE_NAMES[m]) for m in MODE_COLOURS] + [(PUCK, "puck")]
    return " ".join(
        f'<span style="white-space:nowrap;margin-right:6px"><span style="display:inline-block;'
        f"width:11px;height:11px;border-radius:50%;border:1px solid #000;"
        f'background:rgb{colour};vertical-align:middle"></span> {name}</span>'
        for colour, name in dots
    )


TEMPLATE = """
<template>
  <div class="forage-live" style="display: flex; flex-wrap: wrap; gap: 16px;
       align-items: flex-start">
    <div style="max-width: 420px">
      <img class="arena" :src="arena" alt="the arena" style="display: block" />
      <div style="font-size: 0.85em; margin-top: 4px" v-html="legend_html"></div>
      <div style="font-size: 0.85em; margin-top: 4px">{{ overlay_note }}</div>
    </div>
    <v-card class="run-card" style="min-width: 300px; max-width: 420px">
      <v-card-title>Run</v-card-title>
      <v-card-text>
        <div v-for="(line, i) in card_lines" :key="'line' + i"
             :style="i == 0 ? 'font-weight: 500' : ''">{{ line }}</div>
        <div style="font-weight: bold; margin-top: 10px">Last events of the run</div>
        <div style="font-size: 0.85em; min-height: 9em">
          <div v-for="(event, i) in last_events" :key="'event' + i">{{ event }}</div>
        </div>
        <div class="speed" style="font-size: 0.8em; color: #6c757d; margin-top: 8px">
          {{ speed_text }}</div>
      </v-card-text>
    </v-card>
    <div class="run-chart" v-html="run_chart"></div>
    <div class="learning-chart" v-html="learning"></div>
  </div>
</template>
"""


class FrameView(v.VuetifyTemplate):
    """The arena, run card, events and charts of one tab, as one widget (one message a frame)."""

    template = traitlets.Unicode(TEMPLATE).tag(sync=True)
    arena = traitlets.Unicode("").tag(sync=True)
    run_chart = traitlets.Unicode("").tag(sync=True)
    learning = traitlets.Unicode("").tag(sync=True)
    card_lines = traitlets.List(traitlets.Unicode()).tag(sync=True)
    last_events = traitlets.List(traitlets.Unicode()).tag(sync=True)
    overlay_note = traitlets.Unicode("").tag(sync=True)
    speed_text = traitlets.Unicode("").tag(sync=True)
    legend_html = traitlets.Unicode(_legend()).tag(sync=True)


@dataclass(frozen=True)
class Frame:
    """One tab's picture of its model at one step."""

    arena: bytes  # the arena (and the overlay's colour bar) as an image
    run_chart: str  # SVG
    learning: str  # SVG
    lines: list[str]  # the run card
    events: list[str]  # the run's last events, newest last
    note: str  # how to read the overlay shown
    running: bool
    step: int  # time-steps into the set
    render_s: float  # how long reading and drawing this frame took


class Painter:
    """Draws and shows the frames of one tab.

    Keeps the scene of the model shown, and the learning chart of the runs finished so far (it
    changes only when a run ends). ``show`` may be called from any thread: play's, or the page's
    when a button or the view changes.
    """

    def __init__(self) -> None:
        self.widget: FrameView | None = None
        self.last: Frame | None = None
        self._lock = threading.Lock()
        self._scene: tuple[AppModel, Scene] | None = None
        self._learning: tuple[AppModel, int, str] | None = None

    def scene(self, model: AppModel) -> Scene:
        if self._scene is None or self._scene[0] is not model:
            self._scene = (model, Scene(model.sim, model.engine, CELL))
        return self._scene[1]

    def _learning_chart(self, model: AppModel) -> str:
        table = model.datacollector.tables["runs"]
        done = len(table["run"])
        if self._learning is None or self._learning[:2] != (model, done):
            self._learning = (model, done, charts.learning_chart(table, model.scenario.runs))
        return self._learning[2]

    def take(self, model: AppModel, view: View) -> Frame:
        """The frame of ``model`` now, under ``view`` (an overlay the policy lacks: none)."""
        start = time.perf_counter()
        if view.overlay not in offered(model.policy):
            view = View()
        scene = self.scene(model)
        with model.lock:
            reading = read(model.sim, model.engine)
            arena, shown = scene.arena(model.sim, view)
            steps = model.series.steps.copy()
            within = {name: model.series.column(name).copy() for name in charts.within_run()}
            learning = self._learning_chart(model)
            events = [str(e) for e in model.events]
            running, set_step = model.running, model.set_step
        run = charts.run_chart(steps, within, reading.run)
        s = model.scenario
        state = "running" if running else "set done"
        title = f"{s.policy} on map {s.map or s.world}, seed {s.rng}: {state}"
        return Frame(
            arena=picture.encode(scene.framed(arena, shown), FORMAT),
            run_chart=run,
            learning=learning,
            lines=card_lines(title, reading),
            events=events,
            note=note(view, shown),
            running=running,
            step=set_step,
            render_s=time.perf_counter() - start,
        )

    def show(self, model: AppModel, view: View, speed: str | None = None) -> tuple[float, float]:
        """Draw ``model`` now and put it on the page; returns (render, transport) seconds."""
        with self._lock:
            frame = self.take(model, view)
            self.last = frame
            start = time.perf_counter()
            widget = self.widget
            if widget is not None:
                with widget.hold_sync():  # every change in one message
                    widget.arena = data_url(frame.arena)
                    widget.run_chart = frame.run_chart
                    widget.learning = frame.learning
                    widget.card_lines = frame.lines
                    widget.last_events = frame.events or ["none yet"]
                    widget.overlay_note = frame.note
                    if speed is not None:
                        widget.speed_text = speed
            return frame.render_s, time.perf_counter() - start


def note(view: View, shown) -> str:
    """How to read the overlay (the colour bar below the arena gives its scale)."""
    if shown is None:
        return ""
    who = f"robot {view.robot}" if view.overlay in ROBOT_OVERLAYS else "all robots"
    if view.overlay.startswith("max-q"):
        return f"{who}: the best action's value in each cell (dark: low, yellow: high)"
    if view.overlay == "visited":
        return "cells visited this run, by how many gripper states (pale: one, deep: both)"
    return f"{who}: the cells of the states on its tabu list (deeper: more listed states)"


@dataclass
class Timings:
    """The server's recent frames: how long each part took, and when each was sent."""

    size: int = 30
    model: deque = field(default_factory=deque)
    render: deque = field(default_factory=deque)
    transport: deque = field(default_factory=deque)
    steps: deque = field(default_factory=deque)
    sent: deque = field(default_factory=deque)

    def add(self, model_s: float, render_s: float, transport_s: float, steps: int) -> None:
        for queue, value in (
            (self.model, model_s),
            (self.render, render_s),
            (self.transport, transport_s),
            (self.steps, steps),
            (self.sent, time.perf_counter()),
        ):
            queue.append(value)
            if len(queue) > self.size:
                queue.popleft()

    def clear(self) -> None:
        for queue in (self.model, self.render, self.transport, self.steps, self.sent):
            queue.clear()

    def summary(self) -> str:
        """Frames and steps a second, and milliseconds a frame by part; empty before 2 frames."""
        if len(self.sent) < 2:
            return ""
        span = self.sent[-1] - self.sent[0]
        fps = (len(self.sent) - 1) / span if span > 0 else 0.0
        steps = fps * float(np.mean(list(self.steps)[1:]))
        ms = {name: 1000 * float(np.mean(q)) for name, q in self._parts().items()}
        return (
            f"server: {fps:.1f} frames/s · {steps:,.0f} steps/s · per frame: model "
            f"{ms['model']:.1f} ms · render {ms['render']:.1f} ms · transport "
            f"{ms['transport']:.1f} ms"
        )

    def _parts(self) -> dict[str, deque]:
        return {"model": self.model, "render": self.render, "transport": self.transport}
