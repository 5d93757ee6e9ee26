"""Where things are: a scenario's arena, start cells, puck cells and what robots can reach.

Read from the scenario's world (rasterised at ``cell_mm``) or its text map, computed once per
process and shared by every set of the same layout. This module reads a scenario's fields and
never builds one: ``model.scenario`` (the parameter schema) sits above it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_forage.model.arena import Arena, flood
from swarm_forage.model.world import World, load_world, rasterise


@dataclass(frozen=True, eq=False)
class Layout:
    """Where things are at the start of every run of a scenario, and what robots can reach."""

    arena: Arena
    starts: np.ndarray  # (robots, 2)
    puck_cells: np.ndarray  # (pucks, 2), or (0, 2) when pucks are placed at random
    floor_cells: np.ndarray  # candidate cells for random placement (reachable ones only)
    n_pucks: int
    reachable: np.ndarray | None = None  # [x, z] bool; None: every free cell

    def __post_init__(self) -> None:
        if self.reachable is None:
            object.__setattr__(self, "reachable", ~self.arena.obstacle)

    @property
    def n_cells(self) -> int:
        """Cells a robot can reach: the area-exploration denominator."""
        return int(np.count_nonzero(self.reachable))

    @property
    def n_states(self) -> int:
        """States a robot can reach: reachable cells with G = 0, those outside home with G = 1.

        G = 1 in home cannot occur (entering home deposits): the exploration denominator.
        """
        return self.n_cells + int(np.count_nonzero(self.reachable & ~self.arena.home))

    @property
    def unreachable(self) -> int:
        """Free cells no robot can reach (walled off): reported, and left out of exploration."""
        return int(np.count_nonzero(~self.arena.obstacle & ~self.reachable))


_ARENAS: dict[str, Arena] = {}
_WORLDS: dict[str, World] = {}


def register_arena(name: str, arena: Arena) -> None:
    """Make an arena built in code (e.g. ``Arena.open_field``) available as ``map=name``.

    It lives in this process only: worker processes and Dask workers load maps from files.
    """
    _ARENAS[name] = arena
    for key in [k for k in _LAYOUTS if k[1] == name]:
        del _LAYOUTS[key]


def arena_for(spec: str) -> Arena:
    """Load (once per process) the text map a scenario names."""
    if spec not in _ARENAS:
        _ARENAS[spec] = Arena.load(spec)
    return _ARENAS[spec]


def world_for(spec: str) -> World:
    """Load (once per process) the world a scenario names."""
    if spec not in _WORLDS:
        _WORLDS[spec] = load_world(spec)
    return _WORLDS[spec]


def geometry(scenario: Any) -> Arena:
    """The arena of a scenario: its text map, or its world rasterised at ``cell_mm``."""
    if scenario.map is not None:
        return arena_for(scenario.map)
    return rasterise(world_for(scenario.world), scenario.cell_mm)


def layout_digest(scenario: Any) -> str:
    """A digest of the files the scenario's layout comes from (its world and map)."""
    h = hashlib.sha256(world_for(scenario.world).source.encode())
    if scenario.map is not None:
        h.update(geometry(scenario).text.encode())
    return h.hexdigest()[:16]


_LAYOUTS: dict[tuple, Layout] = {}


def layout(scenario: Any) -> Layout:
    """Start cells and puck cells for ``scenario`` on its arena.

    Computed once per process for each arena and count of robots and pucks; treat the arrays
    as read-only.
    """
    cell = None if scenario.map is not None else scenario.cell_mm
    key = (
        scenario.world,
        scenario.map,
        cell,
        scenario.robots,
        scenario.pucks,
        scenario.puck_placement,
    )
    if key not in _LAYOUTS:
        _LAYOUTS[key] = _layout(scenario, geometry(scenario))
    return _LAYOUTS[key]


def _layout(scenario: Any, arena: Arena) -> Layout:
    fixed = arena.fixed_pucks(scenario.pucks)
    starts = arena.starts(scenario.robots, pucks=fixed)
    reachable = flood(arena.obstacle, starts)
    _check_reachable(arena, reachable, starts, fixed, scenario.puck_placement == "fixed")
    start_set = {tuple(c) for c in starts}
    floor = np.array(
        [c for c in arena.floor_cells() if tuple(c) not in start_set and reachable[tuple(c)]],
        dtype=np.int64,
    ).reshape(-1, 2)
    if scenario.puck_placement == "random":
        if scenario.pucks > len(floor):
            raise ValueError(
                f"pucks = {scenario.pucks} do not fit on the reachable floor of map "
                f"{arena.name!r} ({len(floor)} cells)"
            )
        fixed = np.zeros((0, 2), dtype=np.int64)
    return Layout(arena, starts, fixed, floor, scenario.pucks, reachable)


def _check_reachable(
    arena: Arena, reachable: np.ndarray, starts: np.ndarray, pucks: np.ndarray, fixed: bool
) -> None:
    """Refuse a world a run could never finish: every start, puck and home in one region."""
    region = flood(arena.obstacle, starts[:1])
    for x, z in starts[1:]:
        if not region[x, z]:
            raise ValueError(
                f"map {arena.name!r}: the start cell ({x}, {z}) is boxed in, cut off from the "
                f"first start ({starts[0][0]}, {starts[0][1]})"
            )
    if fixed:
        for x, z in pucks:
            if not reachable[x, z]:
                raise ValueError(f"map {arena.name!r}: the puck at ({x}, {z}) cannot be reached")
    if not (reachable & arena.home).any():
        raise ValueError(f"map {arena.name!r}: no robot can reach home")
