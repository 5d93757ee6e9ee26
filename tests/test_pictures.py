"""Golden pictures: what the renderer draws for fixed, hand-made states, pixel for pixel.

The other picture tests state rules (a disc is round, a scale's ends take its end colours, a
name sits nearer its own dot); these hold the rest of a picture's look, its colours, margins,
type and spacing, which no rule fixes but a change to should be seen before it lands. The
states are set by hand, not played, so that a change to the rules changes none of them. Text is
drawn in block letters (``block_letters``): each character a block of its own shade where
Pillow's font would put it, so that the pictures hold where text goes and how large, not the
glyphs of whichever Pillow and FreeType are installed.

A picture that differs fails with its name. If the change is meant, look at the new pictures
and write them over the old: ``UPDATE_PICTURES=1 pytest tests/test_pictures.py`` (then review
``git diff --stat tests/fixtures/pictures``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from swarm_forage.agents.policies.fifo_list import remember
from swarm_forage.model import rules
from swarm_forage.model.model import ForagingModel
from swarm_forage.visualization import charts, lettering, picture
from swarm_forage.visualization.render import REDS, Overlay, Renderer
from swarm_forage.visualization.scene import Scene, View
from tests import test_render as render_tests

PICTURES = Path(__file__).parent / "fixtures" / "pictures"


@pytest.fixture(autouse=True)
def block_letters(monkeypatch):
    """Text as blocks: a character of ``size`` px is 0.6 of it wide (a space blank), a line
    1.25 of it tall, each block's shade its character's (``ord`` mod 7)."""

    def line_height(size: int) -> int:
        return round(1.25 * size)

    def mask(text: str, size: int = 12) -> np.ndarray:
        advance = round(0.6 * size)
        out = np.zeros((line_height(size), advance * len(text) + 2), np.float32)
        for k, char in enumerate(text):
            if not char.isspace():
                shade = 0.4 + (ord(char) % 7) / 10
                out[
                    round(0.25 * size) : round(0.85 * size), k * advance + 1 : (k + 1) * advance
                ] = shade
        return out

    picture._legend.cache_clear()  # drawn with the font it found
    monkeypatch.setattr(lettering, "line_height", line_height)
    monkeypatch.setattr(lettering, "mask", mask)
    yield
    picture._legend.cache_clear()


def kept(name: str, write: Callable[[Path], object]) -> Path:
    """The kept file ``name``, first written by ``write`` when UPDATE_PICTURES is set."""
    path = PICTURES / name
    if os.environ.get("UPDATE_PICTURES"):
        PICTURES.mkdir(parents=True, exist_ok=True)
        write(path)
    assert path.exists(), f"no kept {path}: write it with UPDATE_PICTURES=1"
    return path


def same_as_kept(name: str, image: np.ndarray) -> None:
    path = kept(f"{name}.png", lambda p: Image.fromarray(image).save(p, optimize=True))
    kept_image = np.asarray(Image.open(path).convert("RGB"))
    differs = kept_image.shape != image.shape or not np.array_equal(kept_image, image)
    assert not differs, f"{name} is not the picture kept in {path} (UPDATE_PICTURES=1, if meant)"


def small_world() -> tuple[np.ndarray, np.ndarray]:
    """test_render's small world, with a box inside it too."""
    obstacle, home = render_tests.small_world()
    obstacle[2, 1] = True
    return obstacle, home


@pytest.mark.parametrize(
    ("cell", "name"),
    [(16, "arena"), (40, "arena-cell-40")],  # the videos' size, and a large `forage record --cell`
)
def test_the_arena_with_robots_in_every_mode_pucks_and_a_highlight(cell, name):
    """At the videos' size and at a large one: the sprites' parts (rims, grippers, the puck
    carried) are sized from the cell, and rounding hides some of their proportions at 16 px."""
    obstacle, home = small_world()
    renderer = Renderer(obstacle, home, cell=cell)
    puck = np.zeros((6, 4), bool)
    puck[3, 2] = puck[4, 0] = True
    pos = np.array([[0, 0], [1, 2], [3, 3], [5, 1], [4, 2]])
    carrying = np.array([0, 1, 0, 1, 0])
    modes = [rules.SEARCHING, rules.GRABBING, rules.HOMING, rules.DEPOSIT_MODE, rules.SEARCHING]
    frame = renderer.frame(puck, pos, carrying, np.array(modes), highlight=2)
    same_as_kept(name, frame)


def test_an_overlay_over_the_floor_and_its_colour_bars():
    obstacle, home = small_world()
    renderer = Renderer(obstacle, home, cell=12)
    values = np.linspace(-3.0, 12.0, 24).reshape(6, 4)
    values[0, 3] = np.nan
    shown = renderer.scaled(Overlay(values, label="max Q"))
    empty = np.zeros((6, 4), bool)
    frame = renderer.frame(empty, np.zeros((0, 2), int), np.zeros(0), np.zeros(0), shown)
    counts = np.where(values > 4, np.ceil(values / 3), np.nan)
    discrete = renderer.scaled(Overlay(counts, 1.0, 4.0, 0.8, REDS, "listed", discrete=True))
    bars = [picture.colour_bar(renderer, o, frame.shape[1] + 60) for o in (shown, discrete)]
    same_as_kept("overlay", picture.stack([frame, *bars], gap=4))


def test_a_run_card_with_its_legend_beside_another():
    lines = ["fifo-list on map paper, seed 7: running", "Run 3/40 · step 1250", "pucks 4/10"]
    cards = [picture.card(lines, 300), picture.card(lines[:1], 180, legend=False)]
    same_as_kept("card", picture.pad(picture.beside(cards), 4))


def hand_set_model() -> ForagingModel:
    """A FIFO-list set at its start, then given a state by hand: robots, pucks, Q, visits and
    tabu lists that no play made."""
    model = ForagingModel(policy="fifo-list", robots=3, runs=2, steps_per_run=50, rng=3)
    sim = model.sim
    width, height = sim.floor.puck.shape
    sim.floor.puck[:, :] = False
    sim.floor.puck[width // 2, height // 3] = sim.floor.puck[2, height - 2] = True
    for i, (x, z, g, mode) in enumerate(
        [(1, 1, 0, 0), (width - 3, 2, 1, 2), (4, height - 3, 1, 3)]
    ):
        sim.swarm.pos[i] = x, z
        sim.swarm.carrying[i], sim.swarm.mode[i] = g, mode
    grid = np.add.outer(np.arange(width), 2 * np.arange(height)).astype(float)
    sim.swarm.q[:] = (grid[None, :, :, None, None] % 7) * np.array([1.0, -0.5, 0.25, 2.0])
    sim.swarm.q[1] *= -1
    sim.floor.visited[:, :, :] = False
    sim.floor.visited[: width // 2, : height // 2, 0] = True
    sim.floor.visited[1 : width // 3, 1:, 1] = True
    for x, z, g in [(1, 1, 0), (2, 1, 0), (2, 2, 0), (2, 2, 1), (3, 2, 1), (2, 2, 0)]:
        remember(sim.swarm.memory[1], x, z, g)
    remember(sim.swarm.memory[0], 2, 1, 0)  # a list of one state
    return model


@pytest.mark.parametrize(
    ("view", "robot"),
    [("none", 1), ("max-q-0", 1), ("max-q-1", 1), ("visited", 1), ("tabu", 1), ("tabu", 0)],
)
def test_a_scene_with_each_overlay_and_the_run_card(view, robot):
    model = hand_set_model()
    scene = Scene(model.sim, model.engine, cell=8)
    lines = ["fifo-list on map paper, seed 3: running", "Run 1/2 · step 0"]
    name = f"scene-{view}" + (f"-robot-{robot}" if robot != 1 else "")
    same_as_kept(name, scene.picture(model.sim, View(view, robot), lines))


def test_the_apps_charts_of_a_run_and_of_a_set():
    steps = np.arange(0, 301, 10, dtype=float)
    series = {
        "pucks_home": np.minimum(steps // 40, 10),
        "collisions": steps // 25,
        "explored_states": np.sqrt(steps) / 40,
    }
    svg = charts.run_chart(steps, series, run=2)
    table = {"run": [1, 2, 3, 4], "steps": [900, 640, 700, 410], "pucks_home": [6, 8, 9, 10]}
    table |= {"collisions": [44, 30, 25, 12], "explored_states": [0.62, 0.7, 0.74, 0.8]}
    svg += charts.learning_chart(table, runs=40)
    path = kept("charts.svg", lambda p: p.write_text(svg, encoding="utf-8"))
    assert svg == path.read_text(encoding="utf-8"), f"the charts differ from {path}"
