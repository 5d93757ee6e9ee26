"""A set's picture at one moment: the arena with its overlay, the colour bar, the run card.

``Scene`` binds the renderer to one set (its world, policy and compiled engine); both the app
(driving the Mesa model) and ``forage record`` (driving the kernel) draw their frames through it,
from the set's state record (``model.state.Sim``), so the two show the same picture of the same
state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm_forage.model.engine import Engine
from swarm_forage.model.metrics import metric_names
from swarm_forage.model.state import RUN, STARTED
from swarm_forage.visualization import picture
from swarm_forage.visualization.overlays import ROBOT_OVERLAYS, overlay
from swarm_forage.visualization.render import Overlay, Renderer


@dataclass(frozen=True)
class View:
    """What the arena shows on top of the floor: an overlay of ``OVERLAYS`` about one robot."""

    overlay: str = "none"
    robot: int = 0


@dataclass(frozen=True)
class Reading:
    """The run being watched, as the card shows it."""

    run: int  # 1-based; the run just finished while the set waits to start the next
    runs: int
    step: int
    values: dict[str, float]  # every metric now (``model.metrics``)
    n_pucks: int


def read(sim, engine: Engine) -> Reading:
    """The card's numbers for a set's state now."""
    clock = sim.floor.clock
    row = np.zeros(len(metric_names()))
    engine.measure(sim, row)
    values = dict(zip(metric_names(), row.tolist(), strict=True))
    run = int(clock[RUN]) + 1 if clock[STARTED] else max(int(clock[RUN]), 1)
    return Reading(run, sim.protocol.runs, int(values["steps"]), values, int(sim.site.n_pucks))


def card_lines(title: str, reading: Reading) -> list[str]:
    """The run card: title, run and step, pucks and collisions, exploration."""
    v = reading.values
    return [
        title,
        f"Run {reading.run}/{reading.runs} · step {reading.step}",
        f"pucks home {int(v['pucks_home'])}/{reading.n_pucks} · collisions {int(v['collisions'])}",
        f"states explored {v['explored_states']:.1%}",
    ]


class Scene:
    """Frames of one set: ``arena`` alone, or ``picture`` with colour bar and run card."""

    def __init__(self, sim, engine: Engine, cell: int = 16) -> None:
        self.engine = engine
        self.policy = engine.policy
        self.renderer = Renderer.for_sim(sim, cell)

    def overlay(self, sim, view: View) -> Overlay | None:
        found = overlay(view.overlay, sim, self.policy, view.robot)
        return None if found is None else self.renderer.scaled(found)

    def arena(self, sim, view: View) -> tuple[np.ndarray, Overlay | None]:
        """The arena under ``view`` and the overlay it was drawn with (scale fixed)."""
        shown = self.overlay(sim, view)
        robot = view.robot if view.overlay in ROBOT_OVERLAYS else None
        if robot is not None:
            robot = min(robot, sim.swarm.pos.shape[0] - 1)
        return self.renderer.draw(sim, shown, robot), shown

    def picture(self, sim, view: View, lines: list[str] | None = None) -> np.ndarray:
        """The arena, its colour bar when an overlay shows, and the run card when ``lines``."""
        return self.framed(*self.arena(sim, view), lines)

    def framed(
        self, arena: np.ndarray, shown: Overlay | None, lines: list[str] | None = None
    ) -> np.ndarray:
        """``arena`` (drawn with ``shown``) with, under it and as wide, the colour bar of
        ``shown`` (when an overlay shows) and the run card (when ``lines``)."""
        width = arena.shape[1]
        parts = [arena]
        if shown is not None:
            parts.append(picture.colour_bar(self.renderer, shown, width))
        if lines is not None:
            parts.append(picture.card(lines, width))
        return picture.stack(parts)
