"""The foraging task as the environments hold it: one scenario, its state, its compiled turns.

``Task`` is what the AEC, parallel and single-robot environments share: the ``ForagingScenario``
(every model parameter, by the model's names, validated as ``ForagingModel`` validates them),
the set's ``Sim`` record, the observation spaces, the Generator's handle and the drawing. The
environments only add their protocol (whose turn it is, what to return).

An episode is one run of the paper's protocol, and the episodes between two seeded resets are
one set: the set's clock and the states visited in earlier runs (``explored_states_cumulative``)
carry on from episode to episode, as they do from run to run in ``ForagingModel``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from swarm_forage.envs import steps
from swarm_forage.envs.options import EnvOptions
from swarm_forage.errors import UsageError
from swarm_forage.model.metrics import METRICS
from swarm_forage.model.rules import ACTIONS, COLLIDED, DEPOSITED, MOVED, PICKED
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import RUN, STARTED, Sim
from swarm_forage.visualization.render import Renderer

#: What a move did, by ``model.rules`` event code (``infos[agent]["event"]``).
EVENTS = {MOVED: "moved", COLLIDED: "collided", PICKED: "picked", DEPOSITED: "deposited"}
EVENT_CODES = {name: code for code, name in EVENTS.items()}


def agent_name(i: int) -> str:
    return f"robot_{i}"


def scenario_for(params: dict[str, Any], repulsion: bool, max_cycles: int | None) -> Any:
    """The ``ForagingScenario`` of an environment's keywords, or ``UsageError`` naming the problem.

    ``repulsion=False`` is ``repulsion_mm=0``; ``max_cycles`` (PettingZoo's name: rounds per
    episode) is ``steps_per_run = max_cycles * move_steps``.
    """
    params = dict(params)
    for name in ("rng", "seed"):
        if name in params:
            raise UsageError(f"seed an environment with reset(seed=...), not with {name}=")
    if not isinstance(repulsion, bool | np.bool_):
        raise UsageError(f"repulsion must be True or False, not {repulsion!r}")
    if not repulsion:
        if "repulsion_mm" in params:
            raise UsageError("give repulsion=False or repulsion_mm, not both")
        params["repulsion_mm"] = 0.0
    if max_cycles is not None:
        if "steps_per_run" in params:
            raise UsageError("give max_cycles (rounds) or steps_per_run (time-steps), not both")
        if isinstance(max_cycles, bool) or not isinstance(max_cycles, int | np.integer):
            raise UsageError(f"max_cycles must be a whole number of rounds, not {max_cycles!r}")
        if max_cycles < 1:
            raise UsageError(f"max_cycles = {max_cycles} must be at least 1")
        try:
            move_steps = PARAMETERS["move_steps"].coerce(params.get("move_steps", 1))
        except ValueError as err:
            raise UsageError(str(err)) from None
        params["steps_per_run"] = int(max_cycles) * int(move_steps)
    try:
        return ForagingScenario(**params)
    except ValueError as err:
        raise UsageError(str(err)) from None


class Slab:
    """New arrays of one shape, carved from larger blocks: cheaper than allocating each one.

    Each array handed out is its own memory (a row of a block no one else gets), so users may
    keep or change it; a block lives as long as one of its rows does.
    """

    def __init__(self, shape: tuple[int, ...], dtype: Any, rows: int = 1024) -> None:
        self.shape, self.dtype, self.rows = shape, dtype, rows
        self._block = np.empty((0, *shape), dtype)
        self._next = 0

    def take(self) -> np.ndarray:
        if self._next == len(self._block):
            self._block = np.empty((self.rows, *self.shape), self.dtype)
            self._next = 0
        row = self._block[self._next]
        self._next += 1
        return row


class Task:
    """A scenario's world and state, observed and drawn; the environments' shared core."""

    def __init__(self, options: EnvOptions, **params: Any) -> None:
        observation, view = options.observation, options.view  # checked by EnvOptions
        self.options = options
        self.scenario = scenario_for(params, options.repulsion, options.max_cycles)
        self.observation = observation
        self.view = int(view)
        opened = set_up(self.scenario)
        self.layout, self.engine = opened.where, opened.engine
        self.robots = int(self.scenario.robots)
        self.agents = tuple(agent_name(i) for i in range(self.robots))
        arena = self.layout.arena
        self.width, self.height = arena.width, arena.height
        self.sim: Sim = opened.sim
        self.renderer: Renderer | None = None
        self.rng: np.random.Generator | None = None
        self.handle = (0, 0, 0, 0, 0)
        self.sets = 0  # seeded resets so far: a new set each
        self.sight = np.zeros(steps.SIGHT, np.int64)  # the parallel round's scratch
        self.sights = Slab(steps.SIGHT, np.int64)  # infos' sight arrays
        if observation == "state":
            self.seen = Slab((3,), np.int64)  # observations made ahead (ForagingEnv.step)
        else:
            self.seen = Slab((len(steps.VIEW_CHANNELS), view, view), np.float32)
        # every robot's (x, z, G): read at a run's start, then kept by the AEC env's steps
        self.known: list[tuple[int, int, int]] = []
        # compiled for this state's types once; called without numba's dispatch
        sim, handle = self.sim, self.handle
        self._begin = steps.direct(steps.begin_run, sim, handle)
        self._select = steps.direct(steps.select, sim, 0, handle, self.sight)
        self.take = steps.direct(steps.take, sim, 0, 0, False, False)  # (sim, i, a, forced, last)
        self._states = steps.direct(steps.states, sim, np.zeros((self.robots, 3), np.int64))
        views = np.zeros((self.robots, len(steps.VIEW_CHANNELS), view, view), np.float32)
        self._view = steps.direct(steps.local_view, sim, 0, views[0])
        self._views = steps.direct(steps.local_views, sim, views)

    # --- spaces ---------------------------------------------------------------------------

    def observation_space(self) -> spaces.Space:
        """A fresh space: what ``state`` (or ``local``, with ``observation="local"``) returns."""
        if self.observation == "state":
            return spaces.MultiDiscrete(np.array([self.width, self.height, 2]), dtype=np.int64)
        shape = (len(steps.VIEW_CHANNELS), self.view, self.view)
        return spaces.Box(0.0, 1.0, shape=shape, dtype=np.float32)

    @staticmethod
    def action_space() -> spaces.Discrete:
        """The paper's four actions, in its order (``model.rules.NORTH`` ...)."""
        return spaces.Discrete(len(ACTIONS))

    # --- the set and its runs -------------------------------------------------------------

    def seed(self, seed: int | None) -> None:
        """A new set with a Generator seeded as Gymnasium seeds one (``np.random.default_rng``)."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
                raise UsageError(f"seed must be a whole number >= 0, not {seed!r}")
            seed = int(seed)
        self.use(seeding.np_random(seed)[0])
        self.sim = set_up(self.scenario, where=self.layout).sim
        self.sets += 1

    def use(self, rng: np.random.Generator) -> None:
        """Draw from ``rng`` from now on."""
        if not isinstance(rng, np.random.Generator):
            raise UsageError(f"np_random must be a numpy Generator, not {type(rng).__name__}")
        self.rng = rng
        self.handle = steps.rng_handle(rng)

    def begin_run(self) -> None:
        """The next run of the set: an unfinished one is closed first (its visits count)."""
        if self.sim.floor.clock[STARTED]:
            self.close_run()
        self._begin(self.sim, self.handle)
        self.refresh()

    def refresh(self) -> None:
        """Read every robot's state afresh (``known``)."""
        swarm = self.sim.swarm
        self.known = list(zip(*swarm.pos.T.tolist(), swarm.carrying.tolist(), strict=True))

    def close_run(self) -> dict[str, float | int]:
        """The run's metrics (``model.metrics``, as ``ForagingModel.runs_frame`` has them)."""
        row = np.zeros(len(METRICS))
        self.engine.close_run(self.sim, row)
        return {
            m.name: int(v) if m.integer else float(v)
            for m, v in zip(METRICS, row.tolist(), strict=True)
        }

    @property
    def run(self) -> int:
        """The current run's number in the set, from 1 (``ForagingModel.run``)."""
        clock = self.sim.floor.clock
        return int(clock[RUN]) + (1 if clock[STARTED] else 0)

    # --- turns ------------------------------------------------------------------------------

    def select(self, k: int) -> tuple[int, int, np.ndarray]:
        """The k-th robot of the round: ``(i, forced, sight)`` (``steps.select``)."""
        sight = self.sights.take()
        i, forced = self._select(self.sim, k, self.handle, sight)
        return i, forced, sight

    # --- observing --------------------------------------------------------------------------

    def state(self, i: int) -> np.ndarray:
        """Robot i's state (x, z, G): the paper's, and the default observation."""
        return np.array(self.known[i], dtype=np.int64)

    def local(self, i: int) -> np.ndarray:
        """Robot i's egocentric view (``steps.local_view``), a new array each call."""
        out = np.empty((len(steps.VIEW_CHANNELS), self.view, self.view), np.float32)
        self._view(self.sim, i, out)
        return out

    def observe_all(self) -> np.ndarray:
        """Every robot's observation, ``[i]`` for robot i, in one new array."""
        if self.observation == "state":
            out = np.empty((self.robots, 3), np.int64)
            self._states(self.sim, out)
        else:
            out = np.empty(
                (self.robots, len(steps.VIEW_CHANNELS), self.view, self.view), np.float32
            )
            self._views(self.sim, out)
        return out

    # --- drawing ----------------------------------------------------------------------------

    def rgb(self) -> np.ndarray:
        """The arena now as an (H, W, 3) uint8 frame: the project's renderer."""
        if self.renderer is None:
            self.renderer = Renderer.for_sim(self.sim)
        return self.renderer.draw(self.sim)

    def text(self) -> str:
        """The arena now as text (``text_map``)."""
        return text_map(self.sim)


def text_map(sim: Sim) -> str:
    """The arena now as text, north up: ``#`` wall, ``H`` home, ``P`` puck, ``.`` floor.

    Robots show as their numbers (0-9, then a-z, then ``R``); the robots carrying a puck are
    listed under the map.
    """
    site, floor, swarm = sim.site, sim.floor, sim.swarm
    grid = np.full(site.obstacle.shape, ".", dtype="<U1")
    grid[site.home] = "H"
    grid[floor.puck] = "P"
    grid[site.obstacle] = "#"
    marks = "0123456789abcdefghijklmnopqrstuvwxyz"
    for i in range(swarm.pos.shape[0]):
        grid[swarm.pos[i, 0], swarm.pos[i, 1]] = marks[i] if i < len(marks) else "R"
    rows = ["".join(grid[:, z]) for z in range(grid.shape[1] - 1, -1, -1)]
    carrying = [agent_name(i) for i in range(swarm.pos.shape[0]) if swarm.carrying[i]]
    rows.append(f"carrying a puck: {', '.join(carrying) if carrying else 'none'}")
    return "\n".join(rows) + "\n"


class OnTask:
    """What the AEC and parallel environments share: spaces by agent, and the Task's Generator.

    Mixed in before the PettingZoo base class; the environment sets ``task``,
    ``observation_spaces`` and ``action_spaces``.
    """

    task: Task
    observation_spaces: dict[str, spaces.Space]
    action_spaces: dict[str, spaces.Space]

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    @property
    def np_random(self) -> np.random.Generator:
        """The one Generator every draw comes from (set by ``reset(seed=...)``)."""
        if self.task.rng is None:
            self.task.seed(None)
        return self.task.rng

    @np_random.setter
    def np_random(self, rng: np.random.Generator) -> None:
        self.task.use(rng)
