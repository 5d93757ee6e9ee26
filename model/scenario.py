"""The scenario: every parameter of a foraging experiment, with the paper's defaults.

Names are public: the same in ``ForagingModel(...)`` keywords, ``mesa.batch_run`` parameter
dicts, ``forage run --param key=value``, sweep files and the app. Each is declared once, as a
``model.params.Param``: the scenario's own in ``SCENARIO_PARAMS`` below, each policy's in its
file (``PARAMS``). Defaults follow the paper and, where it is silent, the assumptions of
``docs/model.md`` (each marked *assumption* there, and cited by number in a ``Param``'s source).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from mesa.experimental.scenarios import Scenario

from swarm_forage.agents import policies
from swarm_forage.agents.policies import declared_params, get_policy
from swarm_forage.model.arena import Arena, flood
from swarm_forage.model.params import Param
from swarm_forage.model.params import table as param_table
from swarm_forage.model.world import World, WorldError, load_world, rasterise

# Rewards beyond a million in size would let Q-values and a run's summed reward overflow to
# infinity (found by tests/test_properties.py); the paper's are 100 and -1.
REWARD_BOUND = 1e6

SCENARIO_PARAMS: tuple[Param, ...] = (
    Param(
        "policy",
        str,
        "fifo-list",
        "policy",
        "learning policy (a name in the registry)",
        "section II-C",
    ),
    Param(
        "runs",
        int,
        40,
        "runs per set",
        "runs in the set; Q-tables are kept from run to run",
        "section IV: 40 runs",
        low=1,
    ),
    Param(
        "steps_per_run",
        int,
        30_000,
        "steps per run",
        "a run's budget in time-steps (it ends sooner when all pucks are home)",
        "section IV: t = 30000",
        low=1,
    ),
    Param(
        "move_steps",
        int,
        1,
        "time-steps per move",
        "time-steps one cell move takes; a robot decides once per move (docs/model.md, 2)",
        "not given (assumption A36)",
        low=1,
    ),
    Param("robots", int, 3, "robots", "Khepera robots", "section V: 3", low=1),
    Param("pucks", int, 10, "pucks", "pucks to collect", "section V: 10", low=1),
    Param(
        "world",
        str,
        "literal",
        "world",
        "the world: a name in data/worlds/ or a world file's path (layout in mm, parameters)",
        "not given (assumptions A1-A6)",
    ),
    Param(
        "map",
        str,
        None,
        "map",
        "a text map (a name in data/maps/ or a path) instead of the world's layout",
        "not given (assumptions A2-A6)",
        optional=True,
        none_means="the world's layout, rasterised at cell_mm",
    ),
    Param(
        "puck_placement",
        str,
        "fixed",
        "puck placement",
        "pucks at the map's fixed cells every run, or at random cells each run",
        "not given (assumption A6)",
        choices=("fixed", "random"),
    ),
    Param(
        "alpha",
        float,
        0.1,
        "alpha (learning rate)",
        "Q-learning rate of eq. (15)",
        "not given (assumption A15)",
        low=0.0,
        high=1.0,
        low_open=True,
        learner=True,
    ),
    Param(
        "gamma",
        float,
        0.9,
        "gamma (discount)",
        "discount factor of eq. (15)",
        "not given (assumption A15)",
        low=0.0,
        high=1.0,
        high_open=True,
        learner=True,
    ),
    Param(
        "global_t",
        bool,
        False,
        "global clock",
        "the clock t of eq. (6) counts the set's time-steps, not the run's",
        "not given (assumption A18)",
        learner=True,
    ),
    Param(
        "repulsion_mm",
        float,
        300.0,
        "repulsion distance (mm)",
        "distance within which a neighbour repels",
        "section IV: 300 mm",
        low=0.0,
    ),
    Param(
        "repulsion_scope",
        str,
        "all",
        "repulsion applies",
        "in every mode, or only while searching (G = 0: 'part of the wander behavior')",
        "section IV (assumption A13)",
        choices=("all", "searching"),
    ),
    Param(
        "cell_mm",
        float,
        100.0,
        "cell size (mm)",
        "size of a grid cell",
        "not given (assumption A1)",
        low=0.0,
        low_open=True,
    ),
    Param(
        "reward_pickup",
        float,
        100.0,
        "reward: pick-up",
        "reward for picking up a puck",
        "section IV: +100",
        low=-REWARD_BOUND,
        high=REWARD_BOUND,
    ),
    Param(
        "reward_deposit",
        float,
        100.0,
        "reward: deposit",
        "reward for dropping a puck home",
        "section IV: +100",
        low=-REWARD_BOUND,
        high=REWARD_BOUND,
    ),
    Param(
        "penalty_collision",
        float,
        -1.0,
        "reward: collision",
        "reward for a collision",
        "section IV: -1",
        low=-REWARD_BOUND,
        high=REWARD_BOUND,
    ),
    Param(
        "penalty_carry",
        float,
        -1.0,
        "reward: carrying",
        "reward for each step carrying a puck",
        "section IV: -1",
        low=-REWARD_BOUND,
        high=REWARD_BOUND,
    ),
    Param(
        "penalty_home",
        float,
        -1.0,
        "reward: idle at home",
        "reward for each step in home without a puck",
        "section IV: -1",
        low=-REWARD_BOUND,
        high=REWARD_BOUND,
    ),
)
_OWN = {p.name: p for p in SCENARIO_PARAMS}
policies.RESERVED.update(_OWN)


class _Parameters(Mapping[str, Param]):
    """Every parameter by name: the scenario's own, then every registered policy's.

    Live: a policy registered later (``agents.policies.register``) adds its parameters here.
    """

    def _all(self) -> dict[str, Param]:
        return {**_OWN, **declared_params()}

    def __getitem__(self, name: str) -> Param:
        return self._all()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())

    def defaults(self) -> dict[str, Any]:
        return {name: p.default for name, p in self._all().items()}


PARAMETERS = _Parameters()


def _docstring() -> str:
    own = param_table(list(SCENARIO_PARAMS))
    theirs = param_table(list(declared_params().values()))
    return (
        "Parameters of one *set*: fresh Q-tables, then ``runs`` runs back to back.\n\n"
        "Give any parameter as a keyword; the others keep these defaults. The scenario's own:\n\n"
        f"{own}\nThe policies' (each read only by the policies that declare it):\n\n{theirs}"
    )


class ForagingScenario(Scenario):
    """Parameters of one set (the class docstring is generated from the declarations)."""

    def __init__(self, *, rng: Any = None, **params: Any) -> None:
        params.pop("_scenario_id", None)
        known = dict(PARAMETERS.items())
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ValueError(
                f"unknown parameter {unknown[0]!r} (known: {', '.join(sorted(known))})"
            )
        values = {name: p.default for name, p in known.items()}
        explicit = {k: known[k].coerce(v) for k, v in params.items()}
        world = explicit.get("world", values["world"])
        values.update(world_parameters(world))  # the world's settings, then the caller's
        values.update(explicit)
        super().__init__(rng=rng, **values)
        self.validate()

    def params(self) -> dict[str, Any]:
        """The parameters as a plain dict (no ``rng``, no Mesa bookkeeping)."""
        return {name: getattr(self, name) for name in PARAMETERS}

    def validate(self) -> None:
        """Raise ``ValueError`` with one clear sentence for the first parameter out of range."""
        policy = get_policy(self.policy)
        values = self.params()
        for name, param in PARAMETERS.items():
            param.check(values[name])
        if self.move_steps > self.steps_per_run:
            raise ValueError(
                f"move_steps = {self.move_steps} does not fit a run of steps_per_run = "
                f"{self.steps_per_run}: a run must hold at least one move"
            )
        policy.validate(values)
        layout(self)  # the map parses and the robots and pucks fit


ForagingScenario.__doc__ = _docstring()


def coerce(name: str, value: Any) -> Any:
    """Convert a value (possibly a string from the command line) to the parameter's type."""
    if name not in PARAMETERS:
        raise ValueError(f"unknown parameter {name!r} (known: {', '.join(sorted(PARAMETERS))})")
    return PARAMETERS[name].coerce(value)


# --- where things are -----------------------------------------------------------------------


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


def world_parameters(spec: str) -> dict[str, Any]:
    """The parameters a world file sets, checked against the declarations."""
    world = world_for(spec)
    known = dict(PARAMETERS.items())
    values = {}
    for name, value in world.parameters.items():
        if name not in known:
            raise WorldError(f"world {world.name!r}: [parameters] {name!r} is not a parameter")
        try:
            values[name] = known[name].coerce(value)
        except ValueError as err:
            raise WorldError(f"world {world.name!r}: [parameters] {err}") from None
    return values


def geometry(scenario: ForagingScenario) -> Arena:
    """The arena of a scenario: its text map, or its world rasterised at ``cell_mm``."""
    if scenario.map is not None:
        return arena_for(scenario.map)
    return rasterise(world_for(scenario.world), scenario.cell_mm)


def layout_digest(scenario: ForagingScenario) -> str:
    """A digest of the files the scenario's layout comes from (its world and map)."""
    h = hashlib.sha256(world_for(scenario.world).source.encode())
    if scenario.map is not None:
        h.update(geometry(scenario).text.encode())
    return h.hexdigest()[:16]


_LAYOUTS: dict[tuple, Layout] = {}


def layout(scenario: ForagingScenario) -> Layout:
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


def _layout(scenario: ForagingScenario, arena: Arena) -> Layout:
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
