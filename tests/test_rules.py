"""Rewards, collisions, repulsion and modes on hand-built situations, through the step rule."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_forage.model import rules
from swarm_forage.model.rules import EAST, NORTH, SOUTH, WEST
from swarm_forage.model.state import COLLISIONS, PUCKS_HOME
from tests.conftest import Bench


def repel(b: Bench, rng: np.random.Generator, i: int = 0) -> int:
    sim = b.sim
    grid = rules.cells(sim.site, sim.floor)
    return rules.repulsion_action(grid, sim.swarm.pos, i, sim.physics.repulsion_r2, rng)


def test_picking_up_a_puck_pays_100_and_closes_the_gripper():
    b = Bench()
    b.place(0, 5, 5)
    b.puck[5, 6] = True
    b.prefer(0, NORTH)
    move = b.step()
    assert (move.nx, move.nz, move.ng, move.a, move.event) == (5, 6, 1, NORTH, rules.PICKED)
    assert move.r == 100.0 and not move.forced
    assert b.sim.swarm.mode[0] == rules.GRABBING
    assert not b.puck[5, 6]
    assert b.occupant[5, 6] == 0 and b.occupant[5, 5] == -1
    assert tuple(b.pos[0]) == (5, 6)
    # Eq. 15: Q(s,a) <- Q + alpha (r + gamma max Q(s') - Q) = 50 + 0.1 (100 + 0 - 50)
    assert b.q[0, 5, 5, 0, NORTH] == pytest.approx(55.0)
    assert b.visited[5, 6, 1]


def test_depositing_at_home_pays_100_and_counts_the_puck():
    b = Bench()
    b.place(0, 5, 5, g=1)
    b.home[6, 5] = True
    b.prefer(0, EAST)
    b.sim.swarm.mode[0] = rules.HOMING
    move = b.step()
    assert (move.nx, move.nz, move.ng, move.event) == (6, 5, 0, rules.DEPOSITED)
    assert move.r == 100.0 - 1.0  # the deposit, plus this step's carrying penalty
    assert b.sim.swarm.mode[0] == rules.DEPOSIT_MODE
    assert b.tally[PUCKS_HOME] == 1


def test_each_step_carrying_costs_one():
    b = Bench()
    b.place(0, 5, 5, g=1)
    b.prefer(0, WEST)
    b.sim.swarm.mode[0] = rules.GRABBING
    move = b.step()
    assert (move.nx, move.nz, move.ng, move.event, move.r) == (4, 5, 1, rules.MOVED, -1.0)
    assert b.sim.swarm.mode[0] == rules.HOMING  # grabbing lasts one step


def test_each_step_idle_in_home_costs_one_and_leaving_home_is_free():
    b = Bench()
    b.home[4:7, 4:7] = True
    b.place(0, 5, 5)
    b.prefer(0, NORTH)
    assert b.step().r == -1.0  # (5, 6) is still home
    b.prefer(0, NORTH)
    move = b.step()
    assert (move.nx, move.nz, move.r) == (5, 7, 0.0)


@pytest.mark.parametrize("obstacle", ["wall", "box", "robot"])
def test_a_collision_costs_one_and_leaves_the_robot_in_place(obstacle):
    b = Bench(robots=2, repulsion_mm=0.0)
    b.place(0, 0, 5) if obstacle == "wall" else b.place(0, 5, 5)  # WEST of x = 0: the wall
    if obstacle == "box":
        b.obstacle[4, 5] = True
    b.place(1, 4, 5) if obstacle == "robot" else b.place(1, 11, 11)
    b.prefer(0, WEST)
    before = tuple(b.pos[0])
    move = b.step()
    assert move.event == rules.COLLIDED and move.a == WEST
    assert (move.nx, move.nz) == before == tuple(b.pos[0])
    assert move.r == -1.0
    assert b.tally[COLLISIONS] == 1
    assert b.occupant[before] == 0
    # Q-learning sees the robot stay in s: Q(s, WEST) = 50 + 0.1 (-1 + 0.9 * 50 - 50)
    assert b.q[0, before[0], before[1], 0, WEST] == pytest.approx(50 + 0.1 * (-1 + 45 - 50))


def test_repulsion_overrides_the_policy_within_300_mm():
    b = Bench(robots=2)
    b.place(0, 5, 5)
    b.place(1, 5, 7)  # 200 mm north
    b.home[5, 4] = True  # so that the step south pays -1
    b.prefer(0, NORTH)  # the policy would walk towards the neighbour
    move = b.step()
    assert move.a == SOUTH and move.forced
    assert tuple(b.pos[0]) == (5, 4)
    # The Q update and the policy's bookkeeping apply to the action taken.
    assert b.q[0, 5, 5, 0, SOUTH] == pytest.approx(-0.1)
    b.place(0, 5, 3)  # now 400 mm away: the policy decides again
    b.prefer(0, NORTH)
    move = b.step()
    assert move.a == NORTH and not move.forced


def test_repulsion_can_be_limited_to_searching_robots():
    b = Bench(robots=2, repulsion_scope="searching")
    b.place(0, 5, 5, g=1)
    b.place(1, 5, 7)
    b.prefer(0, NORTH)
    assert b.step().a == NORTH  # carrying: the policy decides, into the neighbour's way
    b.place(0, 5, 5, g=0)
    b.prefer(0, NORTH)
    assert b.step().a == SOUTH  # searching: repelled


def test_repulsion_picks_the_free_cell_furthest_from_the_nearest_neighbour():
    b = Bench(robots=3)
    b.place(0, 5, 5)
    b.place(1, 7, 5)  # 2 east
    b.place(2, 5, 8)  # 3 north
    rng = np.random.default_rng(1)
    # WEST: min(3^2, 1 + 9) = 9; SOUTH: min(4 + 1, 16) = 5; NORTH: 1; EAST: 1
    assert repel(b, rng) == WEST
    b.obstacle[4, 5] = True  # WEST blocked: next best is SOUTH
    assert repel(b, rng) == SOUTH
    # Out of range (more than 3 cells): no repulsion.
    b.place(1, 9, 5)
    b.place(2, 5, 9)
    assert repel(b, rng) == -1


def test_repulsion_finds_the_same_neighbours_in_a_large_swarm():
    """The grid scan used for large swarms agrees with the position check of small ones, for
    any robot of the swarm (its neighbours' numbers below or above its own)."""
    rng = np.random.default_rng(3)
    large = Bench(30, 30, robots=200)
    small = Bench(30, 30, robots=24)  # 2 * 24 <= 7 * 7: neighbours found by position
    checked = 0
    for _ in range(30):
        cells = rng.choice(30 * 30, size=200, replace=False)
        pos = np.stack([cells // 30, cells % 30], axis=1).astype(np.int64)
        large.occupant[:] = -1
        large.pos[:] = pos
        large.occupant[pos[:, 0], pos[:, 1]] = np.arange(200)
        small.occupant[:] = large.occupant
        for me in range(200):  # robot 0 and robot 199 too
            # Small: only the robots within reach (``me`` among them), by position; the rest far
            near = np.flatnonzero(((pos - pos[me]) ** 2).sum(axis=1) <= 9)
            if len(near) > 24:
                continue
            small.pos[:] = 10_000
            small.pos[: len(near)] = pos[near]
            a_large = repel(large, np.random.default_rng(5), me)
            a_small = repel(small, np.random.default_rng(5), int(np.searchsorted(near, me)))
            assert a_large == a_small
            checked += 1
    assert checked > 5000


def test_mode_state_machine_follows_the_paper():
    assert rules.next_mode(rules.SEARCHING, rules.MOVED) == rules.SEARCHING
    assert rules.next_mode(rules.SEARCHING, rules.PICKED) == rules.GRABBING
    assert rules.next_mode(rules.GRABBING, rules.MOVED) == rules.HOMING
    assert rules.next_mode(rules.HOMING, rules.COLLIDED) == rules.HOMING
    assert rules.next_mode(rules.HOMING, rules.DEPOSITED) == rules.DEPOSIT_MODE
    assert rules.next_mode(rules.DEPOSIT_MODE, rules.MOVED) == rules.SEARCHING


def test_temperature_and_random_helpers():
    assert rules.temperature(500.0, 0.009, 0) == 501.0
    assert rules.temperature(500.0, 0.009, 10_000) == pytest.approx(1.0)
    rng = np.random.default_rng(0)
    order = np.arange(5)
    seen = set()
    for _ in range(300):
        rules.activation_order(order, rng)
        assert sorted(order) == [0, 1, 2, 3, 4]
        seen.add(tuple(order))
    assert len(seen) > 60  # of 120 permutations
    assert rules.best_action(np.array([1.0, 2.0, 3.0, 4.0]), 0b0011, rng) == 1
    assert rules.best_action(np.array([1.0, 2.0, 3.0, 4.0]), 0, rng) == -1


def test_the_event_log_names_each_event_by_its_kind_and_run_as_the_counts_have_it():
    """The event log (``events=True``): one pickup a puck picked up, one deposit a puck home,
    one collision a collision; each kind by its name, each event under the run it happened in."""
    from swarm_forage.model.model import ForagingModel

    model = ForagingModel(policy="random", runs=3, steps_per_run=2000, rng=11, events=True)
    runs = model.run_set()
    events = model.events_frame()
    kinds = events["kind"].astype(str).value_counts()
    assert set(kinds.index) <= {"pickup", "deposit", "collision", "repulsion"}
    assert kinds["deposit"] == runs["pucks_home"].sum() > 0
    # every puck brought home was picked up; at most one a robot is still carried at a run's end
    assert 0 <= kinds["pickup"] - kinds["deposit"] <= len(runs) * model.scenario.robots
    assert kinds["collision"] == runs["collisions"].sum() > 0
    assert events["run"].is_monotonic_increasing
    for run in runs.itertuples():
        mine = events[events["run"] == run.run]["kind"].astype(str).value_counts()
        assert (mine.get("deposit", 0), mine.get("collision", 0)) == (
            run.pucks_home,
            run.collisions,
        ), run.run
        assert mine.get("collision", 0) > 0
