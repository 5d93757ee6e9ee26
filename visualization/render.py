"""One renderer: the arena drawn into an RGB array with numpy, a fixed number of pixels a cell.

Used by the app, by video export (``forage record``) and by the RL environment's ``rgb_array``.
Nothing is laid out per frame: the floor (checkerboard, walls and boxes, home) is drawn once per
world, and the sprites (robot body and rim, carried puck, puck on the floor) are pixel offsets
worked out once. A frame is the floor (or, under an overlay, the floor's cells mixed with the
overlay's colours and upscaled in one broadcast), with every puck and robot written in one
fancy-indexed assignment per sprite, however many there are. No matplotlib is involved.

Image rows run north to south (row 0 is the largest z), columns west to east, so the picture is
the arena seen from above with north up.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from swarm_forage.model.rules import DEPOSIT_MODE, GRABBING, HOMING, SEARCHING


def rgb(hex_colour: str) -> tuple[int, int, int]:
    h = hex_colour.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


#: colours of the floor and of robots by mode (matplotlib's tab10 for the modes)
FLOOR_LIGHT, FLOOR_DARK = rgb("#ffffff"), rgb("#f1f3f5")
WALL, HOME, PUCK = rgb("#696969"), rgb("#b7e4c7"), rgb("#ffa500")
MODE_COLOURS: dict[int, tuple[int, int, int]] = {
    SEARCHING: rgb("#1f77b4"),
    GRABBING: rgb("#9467bd"),
    HOMING: rgb("#2ca02c"),
    DEPOSIT_MODE: rgb("#d62728"),
}
MODE_NAMES: dict[int, str] = {
    SEARCHING: "searching",
    GRABBING: "grabbing",
    HOMING: "homing",
    DEPOSIT_MODE: "depositing",
}
OUTLINE, HIGHLIGHT = rgb("#000000"), rgb("#ffffff")
PUCK_SPRITE = 4 * len(MODE_COLOURS)  # the sprite atlas's last kind: a puck on the floor

# viridis at 9 points (matplotlib's), interpolated to 256 once
_VIRIDIS = np.array(
    [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ],
    dtype=np.float64,
)


def ramp(points: np.ndarray) -> np.ndarray:
    """A 256-colour lookup table through ``points`` (k, 3), evenly spaced."""
    k = len(points) - 1
    return (
        np.stack(
            [np.interp(np.linspace(0, k, 256), np.arange(k + 1), points[:, c]) for c in range(3)],
            axis=1,
        )
        .round()
        .astype(np.uint8)
    )


VIRIDIS = ramp(_VIRIDIS)
#: one hue from pale to full, for counts (states visited, listed states)
CYANS = ramp(np.array([rgb("#c7eef5"), rgb("#17becf"), rgb("#0b6d78")], dtype=np.float64))
REDS = ramp(np.array([rgb("#f9c6c9"), rgb("#dc143c"), rgb("#7a0b21")], dtype=np.float64))


def _disc(size: int, radius: float) -> np.ndarray:
    """A boolean mask of a disc centred in a ``size`` x ``size`` square."""
    c = (size - 1) / 2
    y, x = np.mgrid[0:size, 0:size]
    return (x - c) ** 2 + (y - c) ** 2 <= radius**2


@dataclass(frozen=True)
class Overlay:
    """Values ``[x, z]`` shown over the floor: NaN cells stay clear, the rest take a colour map.

    ``low``/``high`` fix the colour scale (default: the values' range over free cells, see
    ``Renderer.scaled``); ``alpha`` mixes it over the floor. ``label`` names what the values are
    (the colour bar's title); ``discrete`` values are whole counts (the bar shows each one).
    """

    values: np.ndarray
    low: float | None = None
    high: float | None = None
    alpha: float = 0.75
    colours: np.ndarray = field(default_factory=lambda: VIRIDIS)
    label: str = ""
    discrete: bool = False


class Renderer:
    """Draws one world at ``cell`` pixels a cell; ``frame(...)`` is an (H, W, 3) uint8 array."""

    def __init__(self, obstacle: np.ndarray, home: np.ndarray, cell: int) -> None:
        if cell < 4:
            raise ValueError(f"cell = {cell} pixels is too small to draw a robot (at least 4)")
        self.cell = cell
        self.width, self.height = obstacle.shape
        self.shape = (self.height * cell, self.width * cell, 3)
        x, z = np.indices(obstacle.shape)
        cells = np.where(((x + z) % 2 == 0)[..., None], FLOOR_LIGHT, FLOOR_DARK).astype(np.uint8)
        cells[home] = HOME
        cells[obstacle] = WALL
        self._free = ~np.asarray(obstacle, dtype=bool)
        self._cells = cells
        self.floor = self._upscale(cells)
        self._sprites, self._drawn = self._atlas(cell)

    @staticmethod
    def _atlas(cell: int) -> tuple[np.ndarray, np.ndarray]:
        """Every sprite's pixels and where it is drawn, (kinds, cell, cell, 3) each.

        Kind ``4 * mode + 2 * carrying + highlighted`` is a robot; kind ``PUCK_SPRITE`` a puck on
        the floor. A frame picks sprites by kind and keeps its own floor where nothing is drawn.
        """
        body = _disc(cell, cell * 0.42)
        rim = body & ~_disc(cell, cell * 0.42 - max(1.0, cell / 12))
        mark = _disc(cell, cell * 0.2)  # a carried puck, at the robot's centre
        sprites = np.zeros((PUCK_SPRITE + 1, cell, cell, 3), np.uint8)
        for mode, colour in MODE_COLOURS.items():
            for carrying in (0, 1):
                for highlighted in (0, 1):
                    tile = sprites[4 * mode + 2 * carrying + highlighted]
                    tile[body] = colour
                    tile[rim] = HIGHLIGHT if highlighted else OUTLINE
                    if carrying:
                        tile[mark] = PUCK
        drawn = np.zeros(sprites.shape, bool)
        drawn[:PUCK_SPRITE] = body[None, :, :, None]
        puck = _disc(cell, cell * 0.28)
        sprites[PUCK_SPRITE][puck] = PUCK
        drawn[PUCK_SPRITE] = puck[:, :, None]
        return sprites, drawn

    @classmethod
    def for_sim(cls, sim, cell: int = 16) -> Renderer:
        """A renderer for a set's world (``model.state.Sim``)."""
        return cls(np.asarray(sim.site.obstacle), np.asarray(sim.site.home), cell)

    def _upscale(self, cells: np.ndarray) -> np.ndarray:
        """``[x, z]`` cells (..., 3) to image pixels: north up, each cell ``cell`` pixels wide.

        A row of cells is widened once (contiguous runs of ``cell`` pixels), then each widened
        row is copied ``cell`` times: numpy's repeat is slow with 3-byte items, fast with rows.
        """
        c = self.cell
        image = np.transpose(cells, (1, 0, 2))[::-1]  # rows: z from north to south
        rows = np.repeat(image[:, :, None, :], c, axis=2).reshape(self.height, 1, -1)
        out = np.empty((self.height, c, rows.shape[-1]), np.uint8)
        out[...] = rows
        return out.reshape(self.shape)

    def _stamp(self, frame: np.ndarray, x: np.ndarray, z: np.ndarray, kind: np.ndarray) -> None:
        """Draw sprites of ``kind`` into cells (x, z) of ``frame``, all in one assignment."""
        blocks = frame.reshape(self.height, self.cell, self.width, self.cell, 3)
        where = (self.height - 1 - np.asarray(z), slice(None), np.asarray(x))
        blocks[where] = np.where(self._drawn[kind], self._sprites[kind], blocks[where])

    def scaled(self, overlay: Overlay) -> Overlay:
        """``overlay`` with its colour scale fixed: the frame and its colour bar share it. An
        unfixed end is the values' least or greatest over free cells; with no values to
        scale, the unit scale 0-1."""
        if overlay.low is not None and overlay.high is not None:
            return overlay
        values = np.asarray(overlay.values, dtype=np.float64)
        found = values[np.isfinite(values) & self._free]
        low = overlay.low if overlay.low is not None else float(found.min(initial=np.inf))
        high = overlay.high if overlay.high is not None else float(found.max(initial=-np.inf))
        if not np.isfinite(low) or not np.isfinite(high):
            low, high = 0.0, 1.0
        return replace(overlay, low=low, high=high)

    def overlay_colours(self, overlay: Overlay) -> tuple[np.ndarray, np.ndarray]:
        """The overlay's cell colours ``[x, z, 3]`` and the mask of cells it covers."""
        overlay = self.scaled(overlay)
        values = np.asarray(overlay.values, dtype=np.float64)
        shown = np.isfinite(values) & self._free
        span = overlay.high - overlay.low if overlay.high > overlay.low else 1.0
        index = np.clip((np.nan_to_num(values, nan=overlay.low) - overlay.low) / span, 0, 1)
        colours = overlay.colours[(index * (len(overlay.colours) - 1)).round().astype(np.int64)]
        colours[~shown] = 0
        return colours, shown

    def frame(
        self,
        puck: np.ndarray,
        pos: np.ndarray,
        carrying: np.ndarray,
        mode: np.ndarray,
        overlay: Overlay | None = None,
        highlight: int | None = None,
    ) -> np.ndarray:
        """The arena now: floor, overlay, pucks, robots by mode (an orange dot: carrying).

        A puck on the floor is an orange disc centred in its cell, covering about a quarter of
        the cell: larger than a carried puck's dot, smaller than a robot's body.

        ``highlight`` draws that robot's rim white (the robot an overlay is about).
        """
        if overlay is None:
            frame = self.floor.copy()
        else:  # the floor is one colour a cell, so the overlay is mixed cell by cell
            colours, shown = self.overlay_colours(overlay)
            cells = self._cells.astype(np.float64)
            mixed = cells * (1 - overlay.alpha) + colours * overlay.alpha
            cells[shown] = mixed[shown]
            frame = self._upscale(cells.round().astype(np.uint8))
        px, pz = np.nonzero(puck)
        if len(px):
            self._stamp(frame, px, pz, np.full(len(px), PUCK_SPRITE))
        pos = np.asarray(pos)
        if len(pos):
            kind = 4 * np.asarray(mode) + 2 * np.asarray(carrying).astype(bool)
            if highlight is not None and 0 <= highlight < len(pos):
                kind[highlight] += 1
            self._stamp(frame, pos[:, 0], pos[:, 1], kind)
        return frame

    def draw(self, sim, overlay: Overlay | None = None, highlight: int | None = None) -> np.ndarray:
        """The frame of a set's state (``model.state.Sim``) now."""
        swarm = sim.swarm
        return self.frame(sim.floor.puck, swarm.pos, swarm.carrying, swarm.mode, overlay, highlight)

    def pixel(self, x: int, z: int, dx: float = 0.5, dz: float = 0.5) -> tuple[int, int]:
        """The (row, column) of a point of cell (x, z), ``dx``/``dz`` across from its SW corner."""
        row = (self.height - 1 - z) * self.cell + int((1 - dz) * (self.cell - 1))
        col = x * self.cell + int(dx * (self.cell - 1))
        return row, col
