"""Setting a set up, once: its policy, compiled engine, packed parameters and state record.

Every driver opens a set here: the batch kernel (``model.kernel``), the Mesa model, the RL
environments, the app, ``forage record`` and the tests. So the sequence (the policy by name, its
engine, its parameters packed for the compiled rules, the ``Sim`` record allocated on the
scenario's layout) is written once, and a set looks the same to every driver.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_forage.agents.policies import Policy, get_policy
from swarm_forage.model.engine import Engine, Readings, engine, kernel_engine
from swarm_forage.model.layout import Layout, layout
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from swarm_forage.model.state import (
    CLOCK_SLOTS,
    EVENT_COLUMNS,
    TALLY_SLOTS,
    Floor,
    Log,
    Physics,
    Protocol,
    Sim,
    Site,
    Swarm,
)

LOG_ROWS = 1 << 16  # the event log's buffer, emptied whenever it may fill up


def choice_index(scenario: ForagingScenario, name: str) -> int:
    """A text parameter's value as the compiled rules compare it: its index in ``choices``."""
    return PARAMETERS[name].choices.index(getattr(scenario, name))


#: Each of ``Readings``' fields: the parameter it reads, and the value that makes it True.
READINGS = {
    "pays_in_mode": ("reward_timing", "grabbing-deposit"),
    "learns_repelled": ("repulsion_learning", "learned"),
    "chooses_free_only": ("available_actions", "free"),
}
#: The parameters ``readings`` reads: a kernel engine is compiled for their values.
READING_PARAMETERS = tuple(name for name, _ in READINGS.values())


def readings(scenario: ForagingScenario) -> Readings:
    """``scenario``'s readings R4-R6 as the step tests them (``Physics``, ``Protocol``)."""
    return Readings(**{f: getattr(scenario, name) == v for f, (name, v) in READINGS.items()})


@dataclass(frozen=True, eq=False)
class SetUp:
    """One set, ready to run: what a driver needs to call the rules on it."""

    scenario: ForagingScenario
    where: Layout
    policy: type[Policy]
    engine: Engine
    params: Any  # ``engine.pack(scenario)``: the parameters as the engine's rules read them
    sim: Sim


def set_up(
    scenario: ForagingScenario,
    *,
    events: bool = False,
    log_rows: int = LOG_ROWS,
    where: Layout | None = None,
    kernel: bool = False,
) -> SetUp:
    """``scenario``'s set at its start: ``events`` keeps an event log of ``log_rows`` rows;
    ``where`` replaces the scenario's layout (the tests' hand-built worlds). ``kernel``: for
    the batch kernel alone (``model.engine.kernel_engine``), not the Mesa model's turns."""
    policy = get_policy(scenario.policy)
    where = layout(scenario) if where is None else where
    sim = allocate(scenario, where, policy, log_rows if events else 0)
    compiled = kernel_engine(policy, readings(scenario)) if kernel else engine(policy)
    return SetUp(scenario, where, policy, compiled, compiled.pack(scenario), sim)


def allocate(
    scenario: ForagingScenario, layout: Layout, policy: type[Policy], events: int = 0
) -> Sim:
    """A set's state at its start, for ``scenario`` on ``layout`` with ``policy``.

    ``events`` is the log's capacity (0: no event log). The policy's ``start_set`` and the first
    run's reset are the engine's (``model.engine.Engine``), not this.
    """
    arena = layout.arena
    shape = (arena.width, arena.height)
    n = scenario.robots
    # Every array in C order (np.ascontiguousarray: the array itself when it is, else a copy):
    # the engine is compiled for the record's types, and an array in Fortran order (a layout
    # made in code, np.argwhere's cells) is another type, another compile of the whole engine.
    c_order = np.ascontiguousarray
    site = Site(
        obstacle=c_order(arena.obstacle),
        home=c_order(arena.home),
        reachable=c_order(layout.reachable),
        puck_cells=c_order(layout.puck_cells),
        floor_cells=c_order(layout.floor_cells),
        starts=c_order(layout.starts),
        n_pucks=int(layout.n_pucks),
        n_states=int(layout.n_states),
        n_cells=int(layout.n_cells),
    )
    reach = scenario.repulsion_mm / scenario.cell_mm
    # No two cells are further apart than the arena's diagonal: a longer reach repels the same
    # robots, and a squared reach held as a 64-bit integer by the rule must not overflow.
    reach2 = min(reach * reach, float(arena.width**2 + arena.height**2))
    read = readings(scenario)
    physics = Physics(
        alpha=float(scenario.alpha),
        gamma=float(scenario.gamma),
        repulsion_r2=reach2,
        repulsion_searching_only=scenario.repulsion_scope == "searching",
        reward_pickup=float(scenario.reward_pickup),
        reward_deposit=float(scenario.reward_deposit),
        penalty_collision=float(scenario.penalty_collision),
        penalty_carry=float(scenario.penalty_carry),
        penalty_home=float(scenario.penalty_home),
        reward_in_mode=read.pays_in_mode,
        learn_repelled=read.learns_repelled,
    )
    protocol = Protocol(
        runs=int(scenario.runs),
        steps_per_run=int(scenario.steps_per_run),
        move_steps=int(scenario.move_steps),
        global_t=bool(scenario.global_t),
        temperature_clock=choice_index(scenario, "temperature_clock"),
        free_moves_only=read.chooses_free_only,
    )
    floor = Floor(
        puck=np.zeros(shape, dtype=np.bool_),
        occupant=np.full(shape, -1, dtype=np.int64),
        visited=np.zeros((*shape, 2), dtype=np.bool_),
        seen=np.zeros((*shape, 2), dtype=np.bool_),
        tally=np.zeros(TALLY_SLOTS, dtype=np.int64),
        reward=np.zeros(1, dtype=np.float64),
        clock=np.zeros(CLOCK_SLOTS, dtype=np.int64),
        pool=np.zeros(len(layout.floor_cells), dtype=np.int64),
    )
    table, memory = map(c_order, policy.new_state(scenario, *shape, robots=n))
    swarm = Swarm(
        pos=np.zeros((n, 2), dtype=np.int64),
        carrying=np.zeros(n, dtype=np.int64),
        mode=np.zeros(n, dtype=np.int64),
        order=np.arange(n, dtype=np.int64),
        q=np.zeros((n, *shape, 2, 4), dtype=np.float64),
        table=table,
        memory=memory,
        gauge=np.zeros((n, 2), dtype=np.float64),
    )
    log = Log(np.zeros((events, len(EVENT_COLUMNS)), dtype=np.int64), np.zeros(1, np.int64))
    return Sim(site, physics, protocol, floor, swarm, log)
