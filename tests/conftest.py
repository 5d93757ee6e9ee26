"""Shared fixtures: small hand-built worlds for calling the compiled rules directly."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_forage.model.arena import Arena
from swarm_forage.model.layout import Layout
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import Sim


class Bench:
    """A blank open arena's ``Sim`` for hand-placed robots, and one policy's compiled rules.

    ``obstacle``, ``home``, ``puck``, ``occupant``, ``pos``, ``visited`` and ``tally`` are the
    record's own arrays: change them in place to set a situation up.
    """

    def __init__(
        self,
        width: int = 12,
        height: int = 12,
        robots: int = 1,
        policy: str = "greedy",
        events: int = 0,
        **params,
    ) -> None:
        self.scenario = ForagingScenario(policy=policy, robots=robots, **params)
        shape = (width, height)
        arena = Arena(
            "bench",
            np.zeros(shape, bool),
            np.zeros(shape, bool),
            np.zeros((0, 2), np.int64),
            np.zeros((0, 2), np.int64),
        )
        floor_cells = np.argwhere(np.ones(shape, bool)).astype(np.int64)
        starts = np.zeros((robots, 2), dtype=np.int64)
        layout = Layout(arena, starts, np.zeros((0, 2), np.int64), floor_cells, 1)
        opened = set_up(self.scenario, events=events > 0, log_rows=events, where=layout)
        self.policy, self.engine, self.params = opened.policy, opened.engine, opened.params
        self.sim: Sim = opened.sim
        self.engine.start_set(self.sim, self.params)
        self.sim.floor.occupant[:] = -1
        self.obstacle, self.home = self.sim.site.obstacle, self.sim.site.home
        floor, swarm = self.sim.floor, self.sim.swarm
        self.puck, self.occupant, self.visited = floor.puck, floor.occupant, floor.visited
        self.tally, self.pos, self.q = floor.tally, swarm.pos, swarm.q
        self.rng = np.random.default_rng(0)

    def place(self, i: int, x: int, z: int, g: int = 0) -> None:
        if self.occupant[tuple(self.pos[i])] == i:
            self.occupant[tuple(self.pos[i])] = -1
        self.pos[i] = (x, z)
        self.occupant[x, z] = i
        self.sim.swarm.carrying[i] = g

    def prefer(self, i: int, action: int) -> None:
        """Make ``action`` robot i's greedy choice in its current state."""
        x, z = self.pos[i]
        g = self.sim.swarm.carrying[i]
        self.q[i, x, z, g] = 0.0
        self.q[i, x, z, g, action] = 50.0

    def step(self, i: int = 0):
        return self.engine.robot_step(self.sim, i, self.params, self.rng)


@pytest.fixture
def scenario() -> ForagingScenario:
    return ForagingScenario()


def tiny_arena(text: str) -> Arena:
    return Arena.from_text(text, name="tiny")


# Property tests: a few hundred examples in CI; `pytest --hypothesis-profile long` for more.
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "ci",
    max_examples=100,
    deadline=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,  # capsys: read and emptied by every example
    ],
    print_blob=True,
)
settings.register_profile("long", parent=settings.get_profile("ci"), max_examples=2000)
settings.load_profile("ci")
