"""The numpy renderer: known colours at known pixels of hand-made small worlds, and overlays."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarm_forage.agents.policies import get_policy
from swarm_forage.model import rules
from swarm_forage.visualization import lettering, picture
from swarm_forage.visualization.overlays import OVERLAYS, check_overlay, offered, overlay
from swarm_forage.visualization.render import (
    HIGHLIGHT,
    HOME,
    MODE_COLOURS,
    OUTLINE,
    PUCK,
    REDS,
    VIRIDIS,
    WALL,
    Overlay,
    Renderer,
)
from swarm_forage.visualization.scene import Scene, View, card_lines, read
from tests.conftest import read_at_run_time


def small_world():
    obstacle = np.zeros((6, 4), bool)
    home = np.zeros((6, 4), bool)
    obstacle[5, 3] = True  # north-east corner box
    home[0, 0] = home[1, 0] = True  # south-west home
    return obstacle, home


def test_a_frame_has_the_expected_colours_at_known_pixels():
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=10)
    puck = np.zeros((6, 4), bool)
    puck[3, 2] = True
    pos = np.array([[2, 1], [4, 0], [1, 3]])
    carrying = np.array([0, 1, 0])
    mode = np.array([rules.SEARCHING, rules.HOMING, rules.DEPOSIT_MODE])
    frame = r.frame(puck, pos, carrying, mode)
    assert frame.shape == (40, 60, 3) and frame.dtype == np.uint8
    assert tuple(frame[r.pixel(5, 3)]) == WALL  # north up: the box is in the top-right cell
    assert tuple(frame[0, 59]) == WALL
    assert tuple(frame[r.pixel(0, 0, 0.05, 0.05)]) == HOME
    assert tuple(frame[r.pixel(3, 2)]) == PUCK
    assert tuple(frame[r.pixel(2, 1)]) == MODE_COLOURS[rules.SEARCHING]
    assert tuple(frame[r.pixel(1, 3)]) == MODE_COLOURS[rules.DEPOSIT_MODE]
    assert tuple(frame[r.pixel(4, 0)]) == PUCK  # the carried puck's mark at the robot's centre
    assert tuple(frame[r.pixel(4, 0, 0.5, 0.2)]) == MODE_COLOURS[rules.HOMING]
    assert tuple(frame[r.pixel(2, 1, 0.5, 0.09)]) == OUTLINE  # the rim, at the disc's edge
    assert tuple(frame[r.pixel(2, 1, 0.02, 0.02)]) == tuple(r.floor[r.pixel(2, 1, 0.02, 0.02)])


def test_every_robot_is_drawn_however_many_there_are():
    """The sprites go in with one assignment for all robots: check each one of a crowd."""
    rng = np.random.default_rng(3)
    obstacle, home = np.zeros((100, 100), bool), np.zeros((100, 100), bool)
    cells = rng.choice(100 * 100, 1500, replace=False)
    pos = np.stack([cells[:1000] // 100, cells[:1000] % 100], axis=1)
    puck = np.zeros((100, 100), bool)
    puck[cells[1000:] // 100, cells[1000:] % 100] = True
    mode = rng.integers(0, 4, 1000)
    carrying = rng.integers(0, 2, 1000)
    r = Renderer(obstacle, home, cell=10)
    frame = r.frame(puck, pos, carrying, mode, highlight=7)
    for i in range(1000):
        centre = frame[r.pixel(*pos[i])]
        body = frame[r.pixel(*pos[i], 0.5, 0.2)]
        assert tuple(centre) == (PUCK if carrying[i] else MODE_COLOURS[mode[i]])
        assert tuple(body) == MODE_COLOURS[mode[i]]
    for x, z in zip(cells[1000:] // 100, cells[1000:] % 100, strict=True):
        assert tuple(frame[r.pixel(x, z)]) == PUCK
    assert tuple(frame[r.pixel(*pos[7], 0.5, 0.07)]) == HIGHLIGHT
    assert tuple(frame[r.pixel(*pos[8], 0.5, 0.07)]) == OUTLINE


def test_a_highlight_of_a_robot_that_is_not_there_highlights_none():
    """Renderer.frame: ``highlight`` names a robot by index; one beyond the swarm (a view
    kept from a larger swarm) or below 0 draws every robot as it is, and fails nothing."""
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    empty = np.zeros((6, 4), bool)
    pos, carrying, mode = np.array([[1, 1], [3, 2]]), np.zeros(2), np.zeros(2, int)
    plain = r.frame(empty, pos, carrying, mode)
    for robot in (2, 3, 7, -1):
        assert np.array_equal(r.frame(empty, pos, carrying, mode, highlight=robot), plain), robot
    assert not np.array_equal(r.frame(empty, pos, carrying, mode, highlight=1), plain)


def test_a_scales_numbers_are_whole_or_one_decimal_and_never_minus_zero():
    """picture.number, a colour bar's end labels: a whole number bare, another to one
    decimal (100 and above bare), and a value that shows as zero without a sign."""
    cases = [(3.0, "3"), (-3.0, "-3"), (11.25, "11.2"), (-0.5, "-0.5"), (150.4, "150")]
    cases += [(0.0, "0"), (-0.0, "0"), (-0.04, "0.0"), (0.04, "0.0"), (-150.4, "-150")]
    assert [(value, picture.number(value)) for value, _ in cases] == cases


def test_a_hex_colour_reads_as_its_red_green_and_blue():
    """render.rgb: "#rrggbb" (the "#" optional) as three channels, 0 to 255 each."""
    from swarm_forage.visualization.render import rgb

    assert rgb("#12ab3c") == (0x12, 0xAB, 0x3C)
    assert rgb("fe0710") == (254, 7, 16)
    assert rgb("#000000") == OUTLINE and rgb("#ffffff") == HIGHLIGHT


def test_an_overlay_colours_free_cells_by_value_and_leaves_walls():
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    values = np.zeros((6, 4))
    values[1, 3] = 10.0
    values[2, 3] = np.nan
    empty = np.zeros((6, 4), bool)
    no_robots = np.zeros((0, 2), int)
    frame = r.frame(empty, no_robots, np.zeros(0), np.zeros(0), Overlay(values, alpha=1.0))
    assert tuple(frame[r.pixel(1, 3)]) == tuple(VIRIDIS[255])  # the largest value
    assert tuple(frame[r.pixel(0, 2)]) == tuple(VIRIDIS[0])  # the smallest
    assert tuple(frame[r.pixel(5, 3)]) == WALL  # walls are never covered
    plain = r.frame(empty, no_robots, np.zeros(0), np.zeros(0))
    assert np.array_equal(frame[r.pixel(2, 3)], plain[r.pixel(2, 3)])  # NaN: clear
    half = r.frame(empty, no_robots, np.zeros(0), np.zeros(0), Overlay(values, alpha=0.5))
    mixed = (np.array(plain[r.pixel(1, 3)], float) + VIRIDIS[255]) / 2
    assert np.abs(half[r.pixel(1, 3)] - mixed).max() <= 1  # mixed over the floor


@pytest.mark.parametrize("value", [0.0, -2.5, 7.0])
def test_an_overlay_of_one_value_everywhere_is_drawn_in_its_scales_lowest_colour(value):
    """Every free cell the same value (max Q at a set's start, all 0): a scale of no width,
    drawn in its lowest colour, not a division by zero."""
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    colours, shown = r.overlay_colours(Overlay(np.full((6, 4), value)))
    assert shown.sum() == (~obstacle).sum()
    assert (colours[shown] == VIRIDIS[0]).all()


@pytest.mark.parametrize("value", [0.0, 3.0])
def test_a_discrete_overlay_of_one_count_everywhere_has_one_swatch_in_its_lowest_colour(value):
    """Every free cell the same count (each visited as often, or none yet): the colour bar
    shows that one count, in the scale's lowest colour, not a division by zero."""
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    counts = Overlay(np.full((6, 4), value), colours=REDS, discrete=True, label="n")
    bar = picture.colour_bar(r, counts, width=200)
    coloured = (bar[22] != picture.PAPER).any(axis=1)
    assert coloured[4:194].all() and not coloured[194:].any()  # one swatch, the bar's width
    assert tuple(bar[22, 100]) == tuple(REDS[0])


def test_values_beyond_a_fixed_scale_take_its_end_colours():
    """An overlay's ``low``/``high`` fix its colour scale: a value above it shows as the top
    colour, one below as the bottom colour, as on the colour bar's ends."""
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    values = np.full((6, 4), 0.5)
    values[1, 3], values[0, 2], values[3, 1] = 7.0, -4.0, 1.0
    colours, shown = r.overlay_colours(Overlay(values, low=0.0, high=1.0))
    assert shown[1, 3] and shown[0, 2]
    assert tuple(colours[1, 3]) == tuple(colours[3, 1]) == tuple(VIRIDIS[255])
    assert tuple(colours[0, 2]) == tuple(VIRIDIS[0])
    assert tuple(colours[2, 2]) == tuple(VIRIDIS[128])  # 0.5 of the way: the middle colour


def test_a_cell_is_drawn_at_4_pixels_or_more():
    """The smallest cell that holds a robot's sprite is 4 px; below it, one sentence."""
    obstacle, home = small_world()
    frame = Renderer(obstacle, home, cell=4).frame(
        np.zeros((6, 4), bool), np.array([[2, 1]]), np.zeros(1, int), np.zeros(1, int)
    )
    assert frame.shape == (4 * 4, 6 * 4, 3)
    with pytest.raises(ValueError, match=r"cell = 3 pixels is too small .* \(at least 4\)"):
        Renderer(obstacle, home, cell=3)


def test_the_colour_bar_shares_the_frames_scale():
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    values = np.linspace(-3.0, 12.0, 24).reshape(6, 4)
    values[5, 3] = 99.0  # under the box: not part of the scale
    fixed = r.scaled(Overlay(values, label="max Q"))
    assert (fixed.low, fixed.high) == (-3.0, values[5, 2])
    below = r.scaled(Overlay(values - 100.0, label="max Q"))  # Q values all below 0 (costs)
    assert (below.low, below.high) == (-103.0, values[5, 2] - 100.0)
    above = r.scaled(Overlay(values + 100.0, label="max Q"))
    assert (above.low, above.high) == (97.0, values[5, 2] + 100.0)
    nothing = np.full((6, 4), np.nan)  # no values: a finite scale, whichever end is fixed
    for low, high in [(None, None), (0.0, None), (None, 5.0)]:
        empty = r.scaled(Overlay(nothing, low, high, label="n"))
        assert np.isfinite([empty.low, empty.high]).all() and empty.low < empty.high
        assert (empty.low, empty.high) == (0.0, 1.0)  # nothing to show: the unit scale
    bar = picture.colour_bar(r, fixed, width=200)
    assert bar.shape == (42, 200, 3)
    assert tuple(bar[22, 4]) == tuple(VIRIDIS[0]) and tuple(bar[22, 195]) == tuple(VIRIDIS[255])
    assert (bar[:14] < 128).any()  # the title is written
    counts = Overlay(np.full((6, 4), np.nan), 1.0, 3.0, colours=REDS, discrete=True, label="n")
    swatches = picture.colour_bar(r, counts, width=200)
    assert tuple(swatches[22, 6]) == tuple(REDS[0]) and tuple(swatches[22, 190]) == tuple(REDS[255])


def test_overlays_read_the_sets_state(bench_sim):
    b = bench_sim
    b.q[1, 2, 3, 0, :] = (1.0, 7.0, -2.0, 0.0)
    b.q[1, 4, 4, 1, 2] = 5.0
    b.visited[1, 1, 0] = b.visited[1, 1, 1] = b.visited[3, 2, 1] = True
    policy = get_policy("fifo-list")
    q0 = overlay("max-q-0", b.sim, policy, robot=1)
    assert q0.values[2, 3] == 7.0 and q0.values[0, 0] == 0.0 and "robot 1" in q0.label
    assert overlay("max-q-1", b.sim, policy, robot=1).values[4, 4] == 5.0
    unsaid = overlay("max-q-0", b.sim, policy)  # no robot said: robot 0, as a View's default
    assert "robot 0" in unsaid.label and unsaid.values[2, 3] == 0.0
    visited = overlay("visited", b.sim, policy)
    assert visited.values[1, 1] == 2 and visited.values[3, 2] == 1
    assert np.isnan(visited.values[0, 0])  # never visited: clear
    assert overlay("none", b.sim, policy) is None
    with pytest.raises(ValueError, match=r"^unknown overlay 'heat' \(known: none, "):
        overlay("heat", b.sim, policy)  # the drawing refuses what it does not know
    with pytest.raises(ValueError, match="needs the 'tabu-list' capability"):
        overlay("tabu", b.sim, get_policy("greedy"))


def test_an_image_format_not_known_is_refused_and_empty_text_draws_nothing():
    with pytest.raises(ValueError, match=r"^unknown image format 'bmp' \(known: "):
        picture.image_format("bmp")
    image = np.full((20, 40, 3), 255, dtype=np.uint8)
    assert lettering.write(image, 7, 3, "") == 7 and (image == 255).all()
    assert lettering.write(image, 7, 3, "A") > 7 and (image < 255).any()


@pytest.mark.parametrize("size", [10, 12, 16])
def test_a_line_of_text_holds_its_letters_whole(size):
    """A line is as tall as the font's ascent and descent together: the ink of capitals and
    of descenders (Pillow's own box of it) lies inside the line's mask, none cut off."""
    text = "Run Ag jy"
    _, top, _, bottom = lettering.font(size).getbbox(text)
    cover = lettering.mask(text, size)
    assert top >= 0 and bottom <= cover.shape[0]
    ink = np.flatnonzero(cover.max(axis=1) > 0)
    assert ink[-1] - ink[0] + 1 >= bottom - top - 1  # all of the ink's rows are drawn


def test_the_tabu_overlay_follows_the_capability(bench_sim):
    fifo, greedy = get_policy("fifo-list"), get_policy("greedy")
    assert "tabu" in offered(fifo) and "tabu" not in offered(greedy)
    assert set(offered(greedy)) == set(OVERLAYS) - {"tabu"}
    with pytest.raises(ValueError, match="needs the 'tabu-list' capability"):
        check_overlay("tabu", greedy)
    with pytest.raises(ValueError, match="unknown overlay 'heat'"):
        check_overlay("heat", fifo)
    # a kind read at run time (the app's choice, a CLI argument) is compared as text
    for kind in offered(fifo):
        typed = read_at_run_time(kind)
        shown, literal = overlay(typed, bench_sim.sim, fifo), overlay(kind, bench_sim.sim, fifo)
        assert getattr(shown, "label", None) == getattr(literal, "label", None)  # None: no overlay


def test_a_scene_of_a_running_set_shows_its_tabu_list():
    from swarm_forage.model.model import ForagingModel

    model = ForagingModel(policy="fifo-list", runs=1, steps_per_run=200, rng=5)
    for _ in range(40):
        model.step()
    listed = model.robots[2].listed_states()
    assert listed
    tabu = overlay("tabu", model.sim, model.policy, robot=2)
    assert np.nansum(tabu.values) == len(listed)
    x, z, _ = listed[0]
    scene = Scene(model.sim, model.engine, cell=10)
    assert scene.overlay(model.sim, View()) is None  # "none": the floor alone
    frame, shown = scene.arena(model.sim, View("tabu", 2))
    assert shown is not None and np.nansum(shown.values) == len(listed)
    assert (shown.low, shown.high) != (None, None)  # scaled: the colour bar shares it
    if model.sim.floor.occupant[x, z] < 0 and not model.sim.floor.puck[x, z]:
        colours, _ = scene.renderer.overlay_colours(shown)
        corner = frame[scene.renderer.pixel(x, z, 0.02, 0.02)]
        floor = scene.renderer.floor[scene.renderer.pixel(x, z, 0.02, 0.02)]
        assert np.abs(corner - (floor * 0.2 + colours[x, z] * 0.8)).max() <= 1
    lines = card_lines("fifo-list · seed 5", read(model.sim, model.engine))
    assert lines[1] == f"Run 1/1 · step {model.run_step}"
    image = scene.picture(model.sim, View("tabu", 2), lines)
    assert image.shape[1] == frame.shape[1] and image.shape[0] > frame.shape[0] + 42


def test_the_colour_bar_under_an_arena_wider_than_tall_is_as_wide_as_it():
    """Scene.framed (the app's frames and the videos'): the colour bar's band runs from the
    arena's left edge to its right, 4 px in from each, on the second map (14 x 12 cells)."""
    from swarm_forage.model.model import ForagingModel

    model = ForagingModel(policy="greedy", map="second", runs=1, steps_per_run=50, rng=5)
    for _ in range(20):
        model.step()
    scene = Scene(model.sim, model.engine, cell=10)
    arena, shown = scene.arena(model.sim, View("max-q-0", 0))
    height, width = arena.shape[:2]
    assert width > height  # the map is wider than tall
    image = scene.framed(arena, shown)
    assert image.shape[1] == width and np.array_equal(image[:height], arena)
    band = image[height + 22]  # a row through the bar's colours
    assert tuple(band[4]) == tuple(shown.colours[0])
    assert tuple(band[width - 5]) == tuple(shown.colours[-1])


def test_a_view_of_a_robot_past_the_swarm_shows_its_last_robot():
    """Scene.arena: a robot overlay asked for a robot the swarm does not have (a view kept
    from a larger swarm) shows, and highlights, the swarm's last robot."""
    from swarm_forage.model.model import ForagingModel

    model = ForagingModel(policy="greedy", runs=1, steps_per_run=200, rng=5)
    for _ in range(60):
        model.step()
    scene = Scene(model.sim, model.engine, cell=10)
    last = model.sim.swarm.pos.shape[0] - 1
    for name in ("max-q-0", "max-q-1"):
        expected, _ = scene.arena(model.sim, View(name, last))
        for robot in (last + 1, last + 3, 40):
            frame, _ = scene.arena(model.sim, View(name, robot))
            assert np.array_equal(frame, expected), (name, robot)


def test_stacked_pictures_sit_one_below_the_other_gap_apart_on_paper():
    """picture.stack: the parts top to bottom, left-aligned, ``gap`` pixels between each two
    (none above the first or below the last), paper wherever no part is."""
    rng = np.random.default_rng(1)
    every = [rng.integers(0, 200, (h, w, 3), dtype=np.uint8) for h, w in ((5, 9), (3, 4), (6, 7))]
    for count, gap in itertools.product((1, 2, 3), (0, 4)):
        parts = every[:count]
        out = picture.stack(parts, gap=gap)
        width = max(p.shape[1] for p in parts)
        assert out.shape == (sum(p.shape[0] for p in parts) + (count - 1) * gap, width, 3)
        y = 0
        for part in parts:
            h, w = part.shape[:2]
            assert np.array_equal(out[y : y + h, :w], part)
            assert (out[y : y + h, w:] == picture.PAPER).all()
            assert (out[y + h : y + h + gap] == picture.PAPER).all()
            y += h + gap
        assert y - gap == out.shape[0]


def test_draw_reads_a_sims_state(bench_sim):
    b = bench_sim
    b.place(0, 2, 2, g=1)
    b.sim.swarm.mode[0] = rules.HOMING
    r = Renderer.for_sim(b.sim, cell=12)
    frame = r.draw(b.sim)
    assert frame.shape == (6 * 12, 6 * 12, 3)
    assert (
        tuple(frame[r.pixel(2, 2)]) == PUCK
        and tuple(frame[r.pixel(2, 2, 0.5, 0.15)]) == (MODE_COLOURS[rules.HOMING])
    )


def test_text_is_drawn_where_asked_and_clipped():
    image = np.full((20, 60, 3), 255, np.uint8)
    end = lettering.write(image, 2, 2, "Run 4", (0, 0, 0), 12)
    assert end == 2 + lettering.width("Run 4", 12)
    inked = np.argwhere(image.min(axis=2) < 128)
    assert inked[:, 1].min() >= 2 and inked[:, 1].max() < end
    lettering.write(image, 50, 15, "clipped at the edge", (0, 0, 0), 12)  # no error


@pytest.mark.parametrize("text", ["W", "mW", "0.95", "max Q", "pucks home 10/10"])
@pytest.mark.parametrize("size", [11, 12])
def test_a_lines_mask_holds_all_the_ink_of_each_character(text, size):
    """lettering.mask: each character at its advance, none of its ink cut off, the last
    character's too."""
    line = lettering.mask(text, size)
    start = 0.0
    for char in text:
        pixels, advance = lettering._glyph(char, size)
        x0 = round(start)
        window = line[:, x0 : x0 + pixels.shape[1]]
        inside = pixels[:, : window.shape[1]]
        assert (window * 255 + 0.5 >= inside).all(), (text, char)
        assert not pixels[:, window.shape[1] :].any(), (text, char)  # no ink past the line
        start += advance


@pytest.fixture
def bench_sim():
    from tests.conftest import Bench

    return Bench(6, 6, robots=3, policy="fifo-list")


@pytest.mark.parametrize("cell", [8, 10, 16, 32])
def test_a_puck_on_the_floor_covers_about_a_quarter_of_its_cell(cell):
    """Renderer.frame's rule: a puck is a disc centred in its cell of about a quarter of its
    area, larger than a carried puck's dot and smaller than a robot's body, at any cell size."""
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=cell)
    puck = np.zeros((6, 4), bool)
    puck[3, 2] = True
    pos = np.array([[4, 1], [2, 3]])
    frame = r.frame(puck, pos, np.array([1, 0]), np.array([rules.HOMING, rules.SEARCHING]))

    def tile(x, z):
        row, col = r.pixel(x, z, 0, 1)  # the cell's north-west pixel
        return frame[row : row + cell, col : col + cell]

    def share(x, z, colour):
        return (tile(x, z) == colour).all(axis=-1).mean()

    floor = share(3, 2, PUCK)
    assert 0.2 <= floor <= 0.3
    assert tuple(frame[r.pixel(3, 2)]) == PUCK  # centred
    assert share(4, 1, PUCK) < floor  # a carried puck's dot
    body = share(2, 3, MODE_COLOURS[rules.SEARCHING]) + share(2, 3, OUTLINE)
    assert floor < body


def test_a_cards_first_line_is_darker_than_the_others():
    """picture.card: the first line (what the card is about) in ink, the others faint."""
    lines = ["robot 3, searching", "Q north 1.5", "Q south 0.2"]
    image = picture.card(lines, 240, legend=False)
    height = lettering.line_height(12) + 2
    for k in range(len(lines)):
        band = {tuple(c) for c in image[3 + k * height : 3 + (k + 1) * height].reshape(-1, 3)}
        assert (picture.INK in band, picture.FAINT in band) == (
            (True, False) if k == 0 else (False, True)
        )


def test_a_card_is_as_tall_as_its_lines_with_a_margin_of_less_than_a_line():
    """picture.card: a line of text a row, and no more paper below them than a line's height
    (a card under the arena must not push what follows off the page)."""
    height = lettering.line_height(12) + 2
    for count in (1, 3, 6):
        image = picture.card([f"line {k}" for k in range(count)], 240, legend=False)
        assert count * height <= image.shape[0] < (count + 1) * height, count
        inked = np.flatnonzero((image != picture.PAPER).any(axis=-1).any(axis=1))
        assert image.shape[0] - inked[-1] <= height  # the last line's ink near the bottom


def test_images_beside_each_other_are_top_aligned_and_a_gap_apart():
    """picture.beside: each image in turn, its top at the top, ``gap`` pixels after the last."""
    parts = [np.full((h, w, 3), k, np.uint8) for k, (h, w) in enumerate([(5, 4), (9, 3), (2, 6)])]
    out = picture.beside(parts, gap=7)
    assert out.shape == (9, 4 + 3 + 6 + 2 * 7, 3)
    x = 0
    for part in parts:
        height, width = part.shape[:2]
        assert (out[:height, x : x + width] == part).all()
        assert (out[height:, x : x + width] == picture.PAPER).all()
        x += width + 7


def test_a_colour_bars_end_values_are_written_under_its_ends():
    """picture.colour_bar: the scale's low value starts at the bar's left end, its high value
    ends at its right end (both under the bar)."""
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    values = np.linspace(-3.0, 12.0, 24).reshape(6, 4)
    width = 300
    bar = picture.colour_bar(r, Overlay(values, label="max Q"), width=width)
    below = (bar[28:] < 200).any(axis=(0, 2))  # columns with ink under the bar
    inked = np.flatnonzero(below)
    low, high = picture.number(-3.0), picture.number(float(values[5, 2]))
    assert inked.min() <= 4 + 4 and inked.max() >= width - 4 - 4  # the two ends (the bar's)
    assert (
        ~below[4 + lettering.width(low, 11) + 2 : width - 4 - lettering.width(high, 11) - 2]
    ).all()


def test_a_discrete_colour_bar_writes_each_count_under_its_own_swatch():
    """picture.colour_bar, discrete: one swatch per count, and under each its count, written
    from 2 px inside the swatch's left edge and within it."""
    obstacle, home = small_world()
    r = Renderer(obstacle, home, cell=8)
    width = 300
    counts = Overlay(np.full((6, 4), np.nan), 0.0, 4.0, colours=REDS, discrete=True, label="n")
    bar = picture.colour_bar(r, counts, width=width)
    coloured = (bar[22] != picture.PAPER).any(axis=1)  # the swatches' row
    edges = np.flatnonzero(np.diff(np.r_[False, coloured, False].astype(np.int8)))
    swatches = list(zip(edges[::2], edges[1::2], strict=True))  # [start, stop) of each
    assert len(swatches) == 5
    assert swatches[0][0] == 4 and swatches[-1][1] == width - 4 - 2  # the bar's width, in all
    assert max(b - a for a, b in swatches) - min(b - a for a, b in swatches) <= 1  # alike
    below = (bar[28:] < 200).any(axis=(0, 2))  # columns with ink under the bar
    for count, (start, stop) in enumerate(swatches):
        ink = np.flatnonzero(below[start:stop])
        assert len(ink) and ink.min() >= 2, (count, start, stop)  # 2 px in, at the most
        label = bar[28:, start + 2 : start + 2 + lettering.width(str(count), 11)]
        expected = picture.paper(*label.shape[:2])
        lettering.write(expected, 0, 0, str(count), picture.INK, 11)
        assert np.array_equal(label, expected), count  # its own count, in place
    assert not below[: swatches[0][0]].any()  # nothing written left of the first swatch


def test_text_is_written_in_ink_as_wide_as_width_says_by_default():
    """lettering.write and lettering.width agree on the size they take when none is given,
    and text is ink unless a colour is."""
    image = picture.paper(20, 80)
    assert lettering.write(image, 3, 2, "max Q") == 3 + lettering.width("max Q")
    darkest = image.reshape(-1, 3)[image.sum(axis=2).argmin()]
    assert tuple(darkest) == picture.INK


def test_the_legends_swatches_are_round_dots_in_each_colour():
    """picture's colour key: for each mode and for the puck, a round dot of its colour in a
    dark rim (the same mirrored left-right and up-down, as tall as wide)."""
    key = picture.card(["a card"], 400, legend=True)
    for colour in [*MODE_COLOURS.values(), PUCK]:
        inside = (key == colour).all(axis=-1)
        rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
        assert len(rows) >= 3, colour
        around = (slice(rows[0] - 3, rows[-1] + 4), slice(cols[0] - 3, cols[-1] + 4))
        drawn = inside[around] | (key[around] == OUTLINE).all(axis=-1)
        rows, cols = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
        dot = drawn[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        assert dot.shape[0] == dot.shape[1] > len(np.flatnonzero(inside.any(axis=1))), colour
        assert (dot == dot[::-1]).all() and (dot == dot[:, ::-1]).all(), colour
        assert 0.6 < dot.mean() < 0.95, colour  # a disc: about pi / 4 of its square
        box = (
            slice(around[0].start + rows[0], around[0].start + rows[-1] + 1),
            slice(around[1].start + cols[0], around[1].start + cols[-1] + 1),
        )
        rim = (key[box] == OUTLINE).all(axis=-1)
        assert rim.any() and (rim == rim[::-1]).all() and (rim == rim[:, ::-1]).all(), colour
        # its name: ink in the dot's rows, starting a few pixels right of the dot
        band = (key[box[0], box[1].stop :] != picture.PAPER).any(axis=-1).any(axis=0)
        assert 2 <= np.flatnonzero(band)[0] <= 8, colour


@pytest.mark.parametrize("multiple", [2, 4, 16])
def test_padding_reaches_the_next_multiple_each_way_with_paper(multiple):
    """picture.pad: the image at the top left, on paper, to the least multiple of ``multiple``
    pixels at or above each side; an image already of such sides comes back as it is."""
    for h, w in [(5, 7), (1, 1), (16, 33), (8, 16)]:
        image = np.arange(h * w * 3, dtype=np.uint8).reshape(h, w, 3)
        out = picture.pad(image, multiple)
        assert out.shape == (-(-h // multiple) * multiple, -(-w // multiple) * multiple, 3)
        assert out.shape[0] - h < multiple and out.shape[1] - w < multiple
        assert (out[:h, :w] == image).all()
        assert (out[h:] == picture.PAPER).all() and (out[:, w:] == picture.PAPER).all()
        if h % multiple == 0 and w % multiple == 0:
            assert out is image


def test_writing_returns_the_x_just_after_the_text_even_where_it_is_clipped_away():
    """lettering.write: the x just after the text, drawn or not (to place what follows)."""
    image = np.full((20, 40, 3), 255, np.uint8)
    width = lettering.width("max Q", 11)
    for x, y in [(3, 2), (35, 2), (60, 2), (3, 30), (-100, 2)]:
        assert lettering.write(image, x, y, "max Q", size=11) == x + width


def test_text_clipped_at_the_top_left_edge_shows_the_part_of_it_inside_the_image():
    """lettering.write: text written partly off the image shows the rest of it, in place."""
    whole = np.full((40, 80, 3), 255, np.uint8)
    lettering.write(whole, 20, 10, "max Q", size=14)  # all of it inside
    for dx, dy in [(-3, -2), (-5, 0), (0, -4)]:
        clipped = np.full((40, 80, 3), 255, np.uint8)
        lettering.write(clipped, dx, dy, "max Q", size=14)
        # the image's (0, 0) is the text's (-dx, -dy): compare the two from there on
        shown = clipped[: 40 - 10 + dy, : 80 - 20 + dx]
        assert np.array_equal(shown, whole[10 - dy :, 20 - dx :]), (dx, dy)
        assert (shown < 255).any()  # something of it is drawn


def test_images_are_encoded_in_the_format_asked_for():
    """picture.encode: PNG when asked for PNG; WebP when asked for WebP, where Pillow has it."""
    image = np.random.default_rng(3).integers(0, 255, (12, 20, 3), dtype=np.uint8)
    png = picture.encode(image, "png")
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    webp = picture.encode(image, "webp")
    if picture.image_format("webp") == "webp":
        assert webp[:4] == b"RIFF" and webp[8:12] == b"WEBP"
    else:
        assert webp.startswith(b"\x89PNG")
    import io

    from PIL import Image

    for data in (png, webp):  # lossless, either way
        assert np.array_equal(np.asarray(Image.open(io.BytesIO(data)).convert("RGB")), image)


def test_the_legends_entries_share_a_row_while_they_fit_its_width():
    """picture's colour key: its entries in turn, along a row, a new row only for one that does
    not fit: all five in one row of a wide card, more rows in a narrow one."""
    tops = {}
    for width in (900, 200):
        key = picture.card(["a card"], width, legend=True)
        tops[width] = [
            int(np.flatnonzero((key == colour).all(axis=-1).any(axis=1))[0])
            for colour in [*MODE_COLOURS.values(), PUCK]
        ]
    assert len(set(tops[900])) == 1
    assert 1 < len(set(tops[200])) < 5 and tops[200] == sorted(tops[200])


def test_each_name_in_the_legend_is_nearer_its_own_dot_than_the_next_one():
    """picture's colour key, read as a row: after each dot, its name, then a wider gap before
    the next entry's dot, so that no name can be taken for the next colour's."""
    key = picture.card(["a card"], 900, legend=True)
    spans = []  # each dot's columns, left to right
    for colour in [*MODE_COLOURS.values(), PUCK]:
        inside = (key == colour).all(axis=-1)
        rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
        spans.append((cols[0], cols[-1], rows[0], rows[-1]))
    spans.sort()
    for (_, right, top, bottom), (left_next, *_) in itertools.pairwise(spans):
        band = key[top : bottom + 1, right + 1 : left_next]
        ink = np.flatnonzero((band != picture.PAPER).any(axis=-1).any(axis=0))
        # the dots' rims: a pixel or two beyond their colour, at either end of the band
        ink = ink[(ink > 1) & (ink < band.shape[1] - 2)]
        before, after = ink[0], band.shape[1] - 1 - ink[-1]
        assert before < after, (before, after)
