"""Arenas: the grid, its obstacles, home region, puck cells and start cells.

An arena is read from a small text map (``data/maps/*.txt``), one character a cell, the first
line the northern edge::

    #  wall or obstacle box        H  home region
    P  a puck's cell               R  a robot's start cell, inside home
    .  free floor                  S  a robot's start cell outside home

Lines starting with ``;`` are comments. The arena's outer edge is a wall whether or not the map
draws one. ``Arena.open_field`` builds large arenas in code (used to scale to 1,000 robots).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarm_forage.paths import read_text

LEGEND = {
    "#": "obstacle",
    "H": "home",
    "P": "puck",
    "R": "start in home",
    "S": "start on the floor",
    ".": "floor",
}


@dataclass(frozen=True, eq=False)
class Arena:
    """A parsed arena. Arrays are indexed ``[x, z]``; cells lists are ``(k, 2)`` int arrays."""

    name: str
    obstacle: np.ndarray
    home: np.ndarray
    puck_cells: np.ndarray
    start_cells: np.ndarray
    text: str = field(repr=False, default="")

    @property
    def width(self) -> int:
        return self.obstacle.shape[0]

    @property
    def height(self) -> int:
        return self.obstacle.shape[1]

    @property
    def free_cells(self) -> int:
        return int(np.count_nonzero(~self.obstacle))

    @property
    def n_states(self) -> int:
        """States on free cells: G = 0 anywhere, G = 1 outside home (reachable or not)."""
        return self.free_cells + int(np.count_nonzero(~self.obstacle & ~self.home))

    def floor_cells(self) -> np.ndarray:
        """Free cells outside home, in reading order: where pucks may lie."""
        return _cells(~self.obstacle & ~self.home)

    # --- building ---------------------------------------------------------------------------

    @classmethod
    def from_text(cls, text: str, name: str = "map") -> Arena:
        """Parse a map; a malformed one raises ``ValueError`` naming the problem."""
        rows = [
            line.rstrip("\r\n")
            for line in text.splitlines()
            if line.strip() and not line.lstrip().startswith(";")
        ]
        if not rows:
            raise ValueError(f"map {name!r} is empty")
        width = len(rows[0])
        for k, row in enumerate(rows):
            if len(row) != width:
                raise ValueError(
                    f"map {name!r}: row {k + 1} has {len(row)} cells, the first row has {width}"
                )
            for col, ch in enumerate(row):
                if ch not in LEGEND:
                    raise ValueError(
                        f"map {name!r}: unknown character {ch!r} at row {k + 1}, column "
                        f"{col + 1} (allowed: {' '.join(LEGEND)})"
                    )
        # Row 0 is the northern edge, i.e. the largest z. Transposed, the grid is in Fortran
        # order: kept in C order, as the compiled rules are compiled for (``setup.allocate``)
        grid = np.ascontiguousarray(np.array([list(row) for row in reversed(rows)]).T)
        home = (grid == "H") | (grid == "R")
        if not home.any():
            raise ValueError(f"map {name!r} has no home region (mark it with H)")
        obstacle = grid == "#"
        if not (~obstacle & ~home).any():
            raise ValueError(f"map {name!r} has no free floor outside home")
        return cls(
            name=name,
            obstacle=obstacle,
            home=home,
            puck_cells=_cells(grid == "P"),
            start_cells=_cells((grid == "R") | (grid == "S")),
            text=text,
        )

    @classmethod
    def load(cls, spec: str) -> Arena:
        """A map by name (``default``, or any ``data/maps/NAME.txt``) or by file path."""
        text, name = read_text("map", spec)
        return cls.from_text(text, name=name)

    @classmethod
    def open_field(
        cls,
        width: int,
        height: int,
        home: int = 2,
        pucks: int = 10,
        obstacles: int = 0,
        spread_starts: int = 0,
    ) -> Arena:
        """An open arena with a central ``home`` x ``home`` nest and evenly spread pucks and boxes.

        Deterministic, so that it needs no seed. Robots start in home, then on the nearest floor;
        ``spread_starts`` start cells spread over the floor instead (uniform density).
        """
        if width < 3 or height < 3 or home < 1 or home > min(width, height) - 2:
            raise ValueError(f"open_field {width}x{height} cannot hold a {home}x{home} home")
        grid = np.full((width, height), ".")
        x0, z0 = (width - home) // 2, (height - home) // 2
        grid[x0 : x0 + home, z0 : z0 + home] = "H"
        floor = _cells(grid == ".")
        if pucks + obstacles + spread_starts > len(floor):
            raise ValueError(f"open_field {width}x{height}: too many pucks, obstacles and starts")
        # Spread over the floor with a fixed stride, a golden-ratio walk through reading order.
        picks = _spread(len(floor), pucks + obstacles + spread_starts)
        for k, idx in enumerate(picks):
            x, z = floor[idx]
            grid[x, z] = "#" if k < obstacles else "P" if k < obstacles + pucks else "S"
        rows = ["".join(grid[:, z]) for z in range(height - 1, -1, -1)]
        return cls.from_text("\n".join(rows) + "\n", name=f"open-{width}x{height}")

    # --- layout for a scenario --------------------------------------------------------------

    def starts(self, robots: int, pucks: np.ndarray | None = None) -> np.ndarray:
        """Start cells for ``robots``: the map's R cells, then home, then floor nearest home.

        Cells in ``pucks`` (and the map's own P cells) are left free.
        """
        if robots > self.free_cells:
            raise ValueError(
                f"robots = {robots} do not fit: map {self.name!r} has {self.free_cells} free cells"
            )
        chosen = [tuple(c) for c in self.start_cells[:robots]]
        if len(chosen) < robots:
            taken = set(chosen) | {tuple(c) for c in self.puck_cells}
            taken |= {tuple(c) for c in (pucks if pucks is not None else [])}
            centre = _cells(self.home).mean(axis=0)
            free = _cells(self.region())  # never a walled-off cell, however near home
            dist = ((free - centre) ** 2).sum(axis=1) - 1e6 * self.home[free[:, 0], free[:, 1]]
            for idx in np.argsort(dist, kind="stable"):
                cell = tuple(free[idx])
                if cell not in taken:
                    chosen.append(cell)
                    taken.add(cell)
                    if len(chosen) == robots:
                        break
            else:
                raise ValueError(f"robots = {robots} do not fit beside the pucks on {self.name!r}")
        return np.array(chosen, dtype=np.int64).reshape(robots, 2)

    def fixed_pucks(self, pucks: int) -> np.ndarray:
        """Puck cells for ``pucks``: the map's P cells, then floor spread evenly."""
        floor = self.floor_cells()
        if pucks > len(floor):
            raise ValueError(
                f"pucks = {pucks} do not fit: map {self.name!r} has {len(floor)} free cells "
                "outside home"
            )
        cells = [tuple(c) for c in self.puck_cells[:pucks]]
        if len(cells) < pucks:
            taken = set(cells) | {tuple(c) for c in self.start_cells}
            region = self.region()
            spare = [tuple(c) for c in floor if tuple(c) not in taken and region[tuple(c)]]
            if len(spare) < pucks - len(cells):
                raise ValueError(
                    f"pucks = {pucks} do not fit: map {self.name!r} has {len(cells) + len(spare)} "
                    "reachable free cells outside home for them"
                )
            cells += [spare[k] for k in _spread(len(spare), pucks - len(cells))]
        return np.array(cells, dtype=np.int64).reshape(pucks, 2)

    def region(self) -> np.ndarray:
        """The free cells connected to the map's first start cell (or, with none, to home).

        Where robots and pucks the map does not place itself may go: never a walled-off cell.
        """
        seeds = self.start_cells[:1] if len(self.start_cells) else _cells(self.home)
        return flood(self.obstacle, seeds)

    def render(self) -> str:
        """The arena as map text (walls, home, puck cells and start cells)."""
        grid = np.full(self.obstacle.shape, ".")
        grid[self.home] = "H"
        grid[self.obstacle] = "#"
        for x, z in self.puck_cells:
            grid[x, z] = "P"
        for x, z in self.start_cells:
            grid[x, z] = "R" if self.home[x, z] else "S"
        return "\n".join("".join(grid[:, z]) for z in range(self.height - 1, -1, -1)) + "\n"


def flood(obstacle: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """The free cells reachable from ``starts`` by moves N, S, E, W (``[x, z]`` bool)."""
    width, height = obstacle.shape
    seen = np.zeros_like(obstacle, dtype=bool)
    stack = [(int(x), int(z)) for x, z in starts if not obstacle[x, z]]
    for x, z in stack:
        seen[x, z] = True
    while stack:
        x, z = stack.pop()
        for nx, nz in ((x, z + 1), (x, z - 1), (x + 1, z), (x - 1, z)):
            if 0 <= nx < width and 0 <= nz < height and not obstacle[nx, nz] and not seen[nx, nz]:
                seen[nx, nz] = True
                stack.append((nx, nz))
    return seen


def _cells(mask: np.ndarray) -> np.ndarray:
    """Coordinates of the True cells of an ``[x, z]`` mask, in map reading order."""
    xs, zs = np.nonzero(mask)
    order = np.lexsort((xs, -zs))
    return np.stack([xs[order], zs[order]], axis=1).astype(np.int64)


def _spread(n: int, k: int) -> list[int]:
    """``k`` distinct indices in ``range(n)``, spread evenly and without a random draw."""
    if k > n:
        raise ValueError(f"cannot pick {k} of {n}")
    picked: list[int] = []
    seen: set[int] = set()
    phi = (5**0.5 - 1) / 2
    j = 0
    while len(picked) < k:
        idx = int(((j * phi) % 1.0) * n)
        j += 1
        while idx in seen:
            idx = (idx + 1) % n
        seen.add(idx)
        picked.append(idx)
    return picked
