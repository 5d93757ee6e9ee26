"""Every rule on its own, with distinct non-default values: a swapped term or a dropped flag
fails here, whatever the defaults happen to hide (pickup = deposit = 100, the penalties all -1,
beta = alpha, ...). Fast: the suite the mutation tests run (``tools/mutation.sh``)."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from swarm_forage.agents.policies.adaptive_pursuit import AdaptivePursuit
from swarm_forage.agents.policies.boltzmann import Boltzmann
from swarm_forage.agents.policies.epsilon_greedy import EpsilonGreedy
from swarm_forage.agents.policies.fifo_list import (
    FifoList,
    key_state,
    listed_actions,
    listed_count,
    recent_key,
    remember,
    state_key,
)
from swarm_forage.agents.policies.probability_matching import ProbabilityMatching
from swarm_forage.agents.policies.rmax import RMax
from swarm_forage.agents.policies.simulated_annealing import SimulatedAnnealing
from swarm_forage.model import metrics, rules
from swarm_forage.model.rules import EAST, NORTH, SOUTH, WEST
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.state import (
    BEGUN,
    CLOCK_SLOTS,
    COLLISION,
    COLLISIONS,
    DEPOSIT,
    PICKUP,
    PICKUPS,
    PUCKS_HOME,
    REPULSION,
    REPULSIONS,
    ROBOT_COLLISIONS,
    ROUND,
    RUN,
    RUN_STEP,
    SET_STEP,
    STARTED,
    WALL_COLLISIONS,
    Learned,
    Physics,
    Protocol,
    Robot,
    Sight,
)
from tests.conftest import Bench, read_at_run_time

# Rewards all different, and none of them the paper's: a term used in the wrong place shows.
REWARDS = {
    "reward_pickup": 7.0,
    "reward_deposit": 13.0,
    "penalty_collision": -2.0,
    "penalty_carry": -3.0,
    "penalty_home": -5.0,
}


def physics(**overrides) -> Physics:
    values = {
        "alpha": 0.3,
        "gamma": 0.7,
        "repulsion_r2": 9.0,
        "repulsion_searching_only": False,
        **REWARDS,
        "reward_in_mode": False,
        "learn_repelled": True,
        **overrides,
    }
    return Physics(**values)


def draws(seed: int, n: int) -> list[float]:
    """The uniform draws a rule makes from ``default_rng(seed)`` (numba draws as numpy does)."""
    return list(np.random.default_rng(seed).random(n))


def drawn(p: np.ndarray, seed: int) -> int:
    """The action ``sample_weights`` draws with weights ``p`` from ``default_rng(seed)``."""
    u = draws(seed, 1)[0] * p.sum()
    return min(int(np.searchsorted(np.cumsum(p), u, side="right")), 3)


# --- rewards ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("g", "event", "home_after", "expected"),
    [
        (0, rules.MOVED, False, 0.0),
        (0, rules.MOVED, True, -5.0),  # idle in home
        (1, rules.MOVED, False, -3.0),  # carrying
        (1, rules.MOVED, True, -3.0),  # carrying, not idle: no home penalty
        (0, rules.COLLIDED, False, -2.0),
        (0, rules.COLLIDED, True, -2.0 - 5.0),
        (1, rules.COLLIDED, False, -2.0 - 3.0),
        (0, rules.PICKED, False, 7.0),
        (1, rules.DEPOSITED, True, 13.0 - 3.0),
    ],
)
def test_each_reward_term_is_its_own_parameter(g, event, home_after, expected):
    assert rules.reward(physics(), g, rules.SEARCHING, event, home_after) == expected


def test_the_lowest_step_reward_adds_the_worst_collision_and_the_worst_step():
    assert rules.lowest_step_reward(physics()) == -2.0 + -5.0
    assert rules.lowest_step_reward(physics(penalty_carry=-9.0)) == -2.0 + -9.0
    assert rules.lowest_step_reward(physics(penalty_collision=4.0)) == -5.0
    positive = physics(penalty_collision=1.0, penalty_carry=2.0, penalty_home=3.0)
    assert rules.lowest_step_reward(positive) == 0.0


def test_a_step_pays_the_scenarios_rewards_and_sums_them_for_the_run():
    b = Bench(robots=1, **REWARDS)
    b.home[6, 5] = True
    b.place(0, 5, 5)
    b.puck[5, 6] = True
    b.prefer(0, NORTH)
    assert b.step().r == 7.0  # pick-up
    b.prefer(0, WEST)
    assert b.step().r == -3.0  # a step carrying
    b.place(0, 5, 5, g=1)
    b.prefer(0, EAST)
    assert b.step().r == 13.0 - 3.0  # deposit, carrying this step
    b.prefer(0, NORTH)
    b.obstacle[6, 6] = True
    assert b.step().r == -2.0 - 5.0  # collision, idle in home
    assert b.sim.floor.reward[0] == 7.0 - 3.0 + 10.0 - 7.0


# --- the Q update -------------------------------------------------------------------------------


def test_q_learning_uses_alpha_gamma_and_the_best_next_value():
    q = np.zeros((4, 4, 2, 4))
    q[1, 1, 0, EAST] = 2.0
    q[2, 1, 1] = [1.0, 6.0, -4.0, 5.0]  # max 6 at the state after
    me = Robot(0, 1, 1, 0, q, np.zeros(1), np.zeros(1, np.int64), np.zeros(2))
    move = rules.Move(EAST, False, rules.PICKED, 7.0, 1, 1, 0, 2, 1, 1)
    old, new = rules.q_update(me, move, physics())
    assert old == 2.0
    assert new == pytest.approx(2.0 + 0.3 * (7.0 + 0.7 * 6.0 - 2.0))
    assert q[1, 1, 0, EAST] == new
    assert rules.max_q(q, 2, 1, 1) == 6.0
    q[2, 1, 1] = [-3.0, -8.0, -1.5, -2.0]
    assert rules.max_q(q, 2, 1, 1) == -1.5


# --- moving, sensing ----------------------------------------------------------------------------


def test_blocked_cells_are_the_four_edges_obstacles_and_robots():
    b = Bench(5, 4, robots=2)
    grid = rules.cells(b.sim.site, b.sim.floor)
    for x, z in ((-1, 0), (0, -1), (5, 0), (0, 4)):
        assert rules.blocked(grid, x, z)
    assert not rules.blocked(grid, 4, 3) and not rules.blocked(grid, 0, 0)
    b.obstacle[2, 2] = True
    b.place(1, 3, 1)
    assert rules.blocked(grid, 2, 2) and rules.blocked(grid, 3, 1)
    assert not rules.blocked(grid, 1, 1)


def test_resolve_move_gives_each_event_and_leaves_a_collider_in_place():
    b = Bench(5, 5, robots=1)
    grid = rules.cells(b.sim.site, b.sim.floor)
    b.puck[2, 3] = True
    b.home[3, 2] = True
    assert rules.resolve_move(grid, 2, 2, 0, NORTH) == (2, 3, 1, rules.PICKED)
    assert rules.resolve_move(grid, 2, 2, 1, NORTH) == (2, 3, 1, rules.MOVED)  # full gripper
    assert rules.resolve_move(grid, 2, 2, 1, EAST) == (3, 2, 0, rules.DEPOSITED)
    assert rules.resolve_move(grid, 2, 2, 0, EAST) == (3, 2, 0, rules.MOVED)
    assert rules.resolve_move(grid, 2, 2, 0, SOUTH) == (2, 1, 0, rules.MOVED)
    assert rules.resolve_move(grid, 0, 2, 1, WEST) == (0, 2, 1, rules.COLLIDED)
    assert rules.DX == (0, 0, 1, -1) and rules.DZ == (1, -1, 0, 0)


def test_sense_reports_each_actions_resulting_state_in_action_order():
    b = Bench(5, 5, robots=1)
    grid = rules.cells(b.sim.site, b.sim.floor)
    b.puck[2, 3] = True
    b.obstacle[1, 2] = True
    sight = rules.sense(grid, 2, 2, 0)
    assert sight.x == (2, 2, 3, 2) and sight.z == (3, 1, 2, 2) and sight.g == (1, 0, 0, 0)
    assert sight.free == rules.ALL_ACTIONS  # choose narrows it
    assert rules.unsensed(4, 1, 1, 0b0101) == Sight((4,) * 4, (1,) * 4, (1,) * 4, 0b0101)


def test_act_updates_the_world_tallies_visits_and_log():
    b = Bench(5, 5, robots=2, events=16)
    b.place(0, 2, 2)
    b.place(1, 4, 4)
    b.puck[2, 3] = True
    sim = b.sim
    act = rules.act.py_func  # the rule as written (it is inlined into the compiled step)

    m = act(sim, 0, NORTH, True)
    assert (m.event, m.forced, m.nx, m.nz, m.ng) == (rules.PICKED, True, 2, 3, 1)
    tally = sim.floor.tally
    assert (tally[PICKUPS], tally[REPULSIONS], tally[COLLISIONS], tally[PUCKS_HOME]) == (1, 1, 0, 0)
    assert not b.puck[2, 3] and b.occupant[2, 3] == 0 and b.occupant[2, 2] == -1
    assert b.visited[2, 3, 1] and not b.visited[2, 3, 0]
    assert sim.swarm.mode[0] == rules.GRABBING and sim.swarm.carrying[0] == 1
    rows = sim.log.rows[: sim.log.count[0]]
    assert rows[:, 3].tolist() == [REPULSION, PICKUP]
    assert rows[1].tolist() == [1, 0, 0, PICKUP, 2, 3]  # run 1, step 0, robot 0, kind, x, z
    b.place(1, 2, 4)
    m = act(sim, 0, NORTH, False)
    assert m.event == rules.COLLIDED and tally[COLLISIONS] == 1 and tally[REPULSIONS] == 1
    assert sim.log.rows[sim.log.count[0] - 1, 3] == COLLISION
    b.home[3, 3] = True
    m = act(sim, 0, EAST, False)
    assert m.event == rules.DEPOSITED and tally[PUCKS_HOME] == 1
    assert sim.log.rows[sim.log.count[0] - 1, 3] == DEPOSIT
    assert sim.swarm.mode[0] == rules.DEPOSIT_MODE and sim.swarm.carrying[0] == 0


def test_a_collision_counts_as_into_a_robot_or_into_a_wall_or_box():
    b = Bench(5, 5, robots=2)
    b.place(0, 0, 2)
    b.place(1, 1, 2)
    b.obstacle[0, 3] = True
    act = rules.act.py_func
    tally = b.sim.floor.tally
    expected = []
    for a, into_robot in ((EAST, True), (NORTH, False), (WEST, False), (EAST, True)):
        assert act(b.sim, 0, a, False).event == rules.COLLIDED
        expected.append(into_robot)
        robots = sum(expected)
        assert (tally[COLLISIONS], tally[ROBOT_COLLISIONS], tally[WALL_COLLISIONS]) == (
            len(expected),
            robots,
            len(expected) - robots,
        ), a
    assert rules.hits_robot.py_func(rules.cells(b.sim.site, b.sim.floor), 1, 2)
    assert not rules.hits_robot.py_func(rules.cells(b.sim.site, b.sim.floor), -1, 2)


def test_a_move_hits_a_robot_exactly_where_one_stands_in_the_arena_edges_included():
    """rules.hits_robot: into a cell a robot holds, anywhere in the arena (its first and last
    rows and columns too); never into an empty cell or off the arena."""
    b = Bench(5, 4, robots=2)
    hits = rules.hits_robot.py_func
    for x in range(-1, 6):
        for z in range(-1, 5):
            inside = 0 <= x < 5 and 0 <= z < 4
            if inside:
                b.place(1, x, z)
            grid = rules.cells(b.sim.site, b.sim.floor)
            assert hits(grid, x, z) == inside, (x, z)
            if inside:
                b.occupant[x, z] = -1
                assert not hits(rules.cells(b.sim.site, b.sim.floor), x, z), (x, z)


def test_the_event_log_stops_at_its_capacity():
    log = Bench(robots=1, events=2).sim.log
    clock = np.zeros(CLOCK_SLOTS, np.int64)
    clock[RUN], clock[RUN_STEP] = 4, 17
    for kind in (PICKUP, DEPOSIT, COLLISION):
        rules.record_event(log, clock, 1, kind, 3, 9)
    assert log.count[0] == 2
    assert log.rows.tolist() == [[5, 17, 1, PICKUP, 3, 9], [5, 17, 1, DEPOSIT, 3, 9]]


# --- repulsion ----------------------------------------------------------------------------------


def test_repulsion_reach_is_repulsion_mm_over_cell_mm_squared():
    b = Bench(robots=2, repulsion_mm=450.0, cell_mm=150.0)
    assert b.sim.physics.repulsion_r2 == 9.0
    b = Bench(robots=2, repulsion_mm=1e12)  # beyond the arena: clamped to its diagonal
    assert b.sim.physics.repulsion_r2 == 12**2 + 12**2
    b.place(0, 5, 5)
    b.place(1, 5, 7)
    sim = b.sim
    grid = rules.cells(sim.site, sim.floor)
    rng = np.random.default_rng(0)
    assert rules.repulsion_action(grid, sim.swarm.pos, 0, sim.physics.repulsion_r2, rng) == SOUTH


def test_repulsion_only_while_searching_spares_carrying_robots_only():
    """... and repulsion's answer for a robot it spares is -1, "no action imposed", as for one
    with no robot near (what the environments' ``repulsion`` info says)."""
    # its Python body over the compiled rules it calls: typing it for the whole Sim from
    # Python would take most of a minute (the drivers compile it inlined, once)
    repulsion = getattr(rules.repulsion, "py_func", rules.repulsion)
    for scope, expected in (("all", (SOUTH, SOUTH)), ("searching", (SOUTH, NORTH))):
        b = Bench(robots=2, repulsion_scope=scope)
        b.place(1, 5, 7)
        actions = []
        for g in (0, 1):
            b.place(0, 5, 5, g=g)
            imposed = repulsion(b.sim, 0, np.random.default_rng(0))
            assert imposed == (SOUTH if expected[g] == SOUTH else -1), (scope, g)
            b.prefer(0, NORTH)
            actions.append(b.step().a)
        assert tuple(actions) == expected, scope


# --- modes, clock, runs --------------------------------------------------------------------------


def test_every_mode_and_event_pair_of_the_state_machine():
    s, g, h, d = rules.SEARCHING, rules.GRABBING, rules.HOMING, rules.DEPOSIT_MODE
    table = {
        (s, rules.MOVED): s,
        (s, rules.COLLIDED): s,
        (s, rules.PICKED): g,
        (g, rules.MOVED): h,
        (g, rules.COLLIDED): h,
        (g, rules.DEPOSITED): d,
        (h, rules.MOVED): h,
        (h, rules.DEPOSITED): d,
        (d, rules.MOVED): s,
        (d, rules.COLLIDED): s,
        (d, rules.PICKED): g,
    }
    for (mode, event), expected in table.items():
        assert rules.next_mode(mode, event) == expected, (mode, event)


def clock(**slots) -> np.ndarray:
    c = np.zeros(CLOCK_SLOTS, np.int64)
    for name, value in slots.items():
        c[{"run": RUN, "run_step": RUN_STEP, "set_step": SET_STEP, "round": ROUND}[name]] = value
    return c


def protocol(**overrides) -> Protocol:
    return Protocol(
        **{
            "runs": 3,
            "steps_per_run": 10,
            "move_steps": 3,
            "global_t": False,
            "temperature_clock": rules.TIME_STEPS,
            "free_moves_only": False,
            **overrides,
        }
    )


def test_the_policy_clock_is_the_runs_unless_global_t():
    c = clock(run_step=5, set_step=105)
    assert rules.policy_clock(c, protocol()) == 5
    assert rules.policy_clock(c, protocol(global_t=True)) == 105


def test_a_round_advances_the_clocks_by_the_moves_duration():
    c = clock(run_step=4, set_step=40, round=7)
    rules.tick(c, protocol(move_steps=3))
    assert (c[RUN_STEP], c[SET_STEP], c[ROUND]) == (7, 43, 8)


def test_a_run_ends_with_every_puck_home_or_when_the_next_move_would_not_fit():
    tally = np.zeros(4, np.int64)
    p = protocol(steps_per_run=10, move_steps=3)
    assert not rules.run_over(tally, clock(run_step=7), 2, p)  # 7 + 3 = 10 fits
    assert rules.run_over(tally, clock(run_step=8), 2, p)  # 8 + 3 > 10
    tally[PUCKS_HOME] = 1
    assert not rules.run_over(tally, clock(run_step=0), 2, p)
    tally[PUCKS_HOME] = 2
    assert rules.run_over(tally, clock(run_step=0), 2, p)
    assert not rules.set_over(clock(run=2), protocol(runs=3))
    assert rules.set_over(clock(run=3), protocol(runs=3))


def test_finishing_a_run_keeps_its_visits_and_counts_it():
    b = Bench(4, 4, robots=1)
    floor = b.sim.floor
    floor.seen[0, 0, 0] = True
    floor.visited[1, 2, 1] = floor.visited[3, 3, 0] = True
    floor.clock[RUN], floor.clock[STARTED] = 2, 1
    rules.finish_run(b.sim)
    assert {tuple(c) for c in np.argwhere(floor.seen)} == {(0, 0, 0), (1, 2, 1), (3, 3, 0)}
    assert floor.clock[RUN] == 3 and floor.clock[STARTED] == 0


def test_resetting_the_world_places_pucks_and_robots_and_zeroes_the_run():
    scenario = ForagingScenario(policy="greedy", robots=2, pucks=3, runs=2, steps_per_run=50)
    b = Bench(6, 6, robots=2, pucks=3)
    del scenario
    sim = b.sim
    floor = sim.floor
    floor.tally[:] = 5
    floor.reward[0] = 9.0
    floor.visited[:] = True
    floor.clock[RUN_STEP] = 11
    # Bench's world: random placement (no fixed cells) of n_pucks = 1 over every cell
    rules.reset_world(sim, np.random.default_rng(3))
    assert int(floor.puck.sum()) == sim.site.n_pucks
    assert (floor.tally == 0).all() and floor.reward[0] == 0.0 and floor.clock[RUN_STEP] == 0
    assert floor.clock[STARTED] == 1
    assert int(floor.visited.sum()) == 1 and floor.visited[0, 0, 0]  # both start at (0, 0)
    assert sim.swarm.pos.tolist() == [[0, 0], [0, 0]]


def test_resetting_a_world_with_fixed_puck_cells_puts_one_puck_on_each_and_no_other():
    b = Bench(6, 6)
    cells = np.array([[1, 4], [3, 0], [5, 2]], dtype=np.int64)  # none on the diagonal
    sim = b.sim._replace(site=b.sim.site._replace(puck_cells=cells))
    sim.floor.puck[:] = True
    rules.reset_world(sim, np.random.default_rng(3))
    assert sorted(map(tuple, np.argwhere(sim.floor.puck).tolist())) == sorted(
        map(tuple, cells.tolist())
    )


# --- metrics: exact values, the exploration denominator pinned ----------------------------------


def test_the_exploration_denominator_of_the_default_map_is_786_states():
    from swarm_forage.model.model import ForagingModel

    model = ForagingModel(runs=1, steps_per_run=10, rng=1, collect_steps=False)
    # 20 x 20 cells, 5 boxes: 395 free cells with G = 0, and the 391 outside home with G = 1
    assert model.sim.site.n_states == 786 and model.sim.site.n_cells == 395
    model.visited[:] = False
    model.seen[:] = False
    model.visited[3, 3, 0] = model.visited[3, 3, 1] = model.visited[4, 3, 0] = True
    model.seen[4, 3, 0] = model.seen[7, 7, 1] = True
    assert model.metric("explored_states") == 3 / 786
    assert model.metric("explored_states_cumulative") == 4 / 786
    assert model.metric("explored_area") == 2 / 395  # cells (3, 3) and (4, 3)
    assert model.metric("explored_area_cumulative") == 3 / 395


def test_each_metric_reads_its_own_counter():
    b = Bench(4, 4, robots=1)
    floor = b.sim.floor
    floor.clock[RUN_STEP] = 37
    floor.tally[COLLISIONS], floor.tally[PUCKS_HOME], floor.tally[PICKUPS] = 11, 4, 6
    floor.reward[0] = -12.5
    floor.visited[:] = False
    floor.visited[0, 1, 0] = floor.visited[2, 2, 1] = True
    floor.seen[:] = False
    floor.seen[0, 1, 0] = floor.seen[3, 3, 0] = True
    now = b.measure()  # each metric's rule, as the drivers call it
    assert now["steps"] == 37.0
    assert now["collisions"] == 11.0
    assert now["pucks_home"] == 4.0
    assert now["reward"] == -12.5
    assert metrics.count_states(floor.visited) == 2
    assert metrics.count_states_with(floor.visited, floor.seen) == 3
    n = b.sim.site.n_states
    assert now["explored_states"] == 2 / n
    assert now["explored_states_cumulative"] == 3 / n
    assert metrics.count_cells(floor.visited) == 2
    assert metrics.count_cells_with(floor.visited, floor.seen) == 3
    assert now["explored_area"] == 2 / b.sim.site.n_cells


# --- random choices: exact, from the draws ------------------------------------------------------


def test_random_index_scales_one_draw_and_never_reaches_n():
    u = draws(4, 1)[0]
    assert rules.random_index(7, np.random.default_rng(4)) == int(u * 7)

    class One:  # a draw of exactly 1.0 cannot happen in numpy, but the rule stays in range
        def random(self):
            return 1.0

    assert rules.random_index.py_func(5, One()) == 4


def test_best_action_breaks_ties_by_one_draw_among_the_allowed():
    values = np.array([3.0, 5.0, 5.0, 5.0])
    for seed in range(20):
        u = draws(seed, 1)[0]
        # ties among allowed {1, 3}: the draw picks the int(u * 2)-th of them
        assert rules.best_action(values, 0b1010, np.random.default_rng(seed)) == [1, 3][int(u * 2)]
    assert rules.best_action(values, 0b0001, np.random.default_rng(0)) == 0
    assert (
        rules.best_action(np.array([-1.0, -2.0, -0.5, -3.0]), 0b1111, np.random.default_rng(0)) == 2
    )  # no draw
    # every allowed action is a candidate whatever its value, -inf too (a mask of one's own)
    low = np.array([-np.inf, 7.0, -np.inf, 9.0])
    assert rules.best_action(low, 0b0001, np.random.default_rng(0)) == 0
    for seed in range(20):
        u = draws(seed, 1)[0]
        assert rules.best_action(low, 0b0101, np.random.default_rng(seed)) == [0, 2][int(u * 2)]
    assert rules.best_action(values, 0b0000, np.random.default_rng(0)) == -1  # none allowed


def test_best_action_among_nan_values_is_the_first_allowed_never_minus_one():
    """A Q-table a user filled with NaN has no largest value: an action, never -1, which
    simulated annealing would index Q with (outside it: compiled rules index as C does)."""
    nan = np.full(4, np.nan)
    assert rules.best_action(nan, 0b0110, np.random.default_rng(0)) == 1
    assert rules.best_action(nan, rules.ALL_ACTIONS, np.random.default_rng(0)) == 0
    assert rules.best_action(nan, 0, np.random.default_rng(0)) == -1


def test_random_member_draws_among_the_allowed_actions():
    for seed in range(20):
        u = draws(seed, 1)[0]
        assert rules.random_member(0b1101, np.random.default_rng(seed)) == [0, 2, 3][int(u * 3)]
    assert rules.random_member(0, np.random.default_rng(0)) == -1


def test_sample_weights_cuts_one_draw_at_the_cumulative_weights():
    w = (1.0, 2.0, 3.0, 4.0)
    for seed in range(40):
        u = draws(seed, 1)[0] * 10.0
        expected = int(np.searchsorted(np.cumsum(w), u, side="right"))
        assert rules.sample_weights(*w, np.random.default_rng(seed)) == min(expected, 3)


@pytest.mark.parametrize("allowed", [0b0001, 0b0011, 0b0101, 0b0110, 0b1001, 0b1110, 0b1011])
def test_sample_among_draws_by_the_weights_of_the_allowed_actions_only(allowed):
    """A blocked action weighs 0 and the others keep their weights, however small their sum
    (probabilities below 1 once some are blocked): the same draw as ``sample_weights`` of the
    masked weights. Each action's own bit: 1 for action 0 up to 8 for action 3."""
    w = np.array([0.05, 0.1, 0.15, 0.2])  # a sum below 1 among any of them
    masked = np.where([allowed >> a & 1 for a in range(4)], w, 0.0)
    for seed in range(40):
        got = rules.sample_among(*w, allowed, np.random.default_rng(seed))
        assert got == drawn(masked, seed), (seed, got)


def test_sample_among_is_uniform_among_the_allowed_when_they_all_weigh_nothing():
    for seed in range(20):
        expected = rules.random_member(0b1010, np.random.default_rng(seed))
        assert rules.sample_among(0.5, 0.0, 0.5, 0.0, 0b1010, np.random.default_rng(seed)) == (
            expected
        )
    assert {
        rules.sample_among(0.5, 0.0, 0.5, 0.0, 0b1010, np.random.default_rng(s)) for s in range(20)
    } == {1, 3}


def test_temperature_follows_eq_6_with_any_constants():
    assert rules.temperature(7.0, 0.5, 2) == pytest.approx(7.0 * math.exp(-1.0) + 1.0)
    assert rules.temperature(0.0, 0.5, 2) == 1.0


def test_the_activation_order_is_a_fisher_yates_shuffle_of_the_draws():
    order = np.arange(4, dtype=np.int64)
    rules.activation_order(order, np.random.default_rng(8))
    expected = list(range(4))
    for i, u in zip(range(3, 0, -1), draws(8, 3), strict=True):
        j = int(u * (i + 1))
        expected[i], expected[j] = expected[j], expected[i]
    assert order.tolist() == expected


# --- policies: every parameter read, none hidden by a default -----------------------------------


def robot(q_row, table_row=None, memory=None, g=0) -> Robot:
    q = np.zeros((3, 3, 2, 4))
    q[1, 1, g] = q_row
    table = np.zeros((3, 3, 2, 4))
    if table_row is not None:
        table[1, 1, g] = table_row
    memory = np.zeros(20, np.int64) if memory is None else memory
    return Robot(0, 1, 1, g, q, table, memory, np.zeros(2))


SIGHT = Sight((1, 1, 2, 0), (2, 0, 1, 1), (0, 0, 0, 0), rules.ALL_ACTIONS)


@pytest.mark.parametrize("shift", [0.0, -1e4, 1e4])
def test_boltzmann_samples_from_the_softmax_at_the_policy_temperature(shift):
    """The softmax of Q over the temperature, the same for Q-values shifted by any amount: far
    below 0 (costs) or above, where exp of a Q-value itself would underflow or overflow."""
    q = np.array([2.0, 8.0, -1.0, 4.0]) + shift
    params = Boltzmann.Params(
        t_max=3.0, decay=0.25, temperature_form=0, temperature_clock=0, move_steps=1
    )
    for seed, t in zip(range(30), [0, 4, 9] * 10, strict=True):
        temp = 3.0 * math.exp(-0.25 * t) + 1.0
        w = np.exp((q - q.max()) / temp)
        u = draws(seed, 1)[0] * w.sum()
        expected = min(int(np.searchsorted(np.cumsum(w), u, side="right")), 3)
        got = Boltzmann.choose(robot(q), SIGHT, params, t, np.random.default_rng(seed))
        assert got == expected, (seed, t)


def test_simulated_annealing_accepts_the_trial_by_the_metropolis_rule():
    q = np.array([2.0, 8.0, -1.0, 4.0])
    params = SimulatedAnnealing.Params(
        t_max=5.0, decay=0.1, temperature_form=0, temperature_clock=0, move_steps=1
    )
    for seed, t in zip(range(40), [0, 3, 20, 7] * 10, strict=True):
        u_trial, u_accept = draws(seed, 2)  # the greedy choice has no tie: no draw
        trial = int(u_trial * 4)
        temp = 5.0 * math.exp(-0.1 * t) + 1.0
        expected = trial if u_accept <= math.exp((q[trial] - 8.0) / temp) else 1
        got = SimulatedAnnealing.choose(robot(q), SIGHT, params, t, np.random.default_rng(seed))
        assert got == expected, (seed, t)


def test_epsilon_greedy_explores_iff_the_draw_is_at_most_epsilon():
    q = np.array([2.0, 8.0, -1.0, 4.0])
    params = EpsilonGreedy.Params(epsilon=0.35)
    for seed in range(40):
        u, u_action = draws(seed, 2)
        expected = int(u_action * 4) if u <= 0.35 else 1
        assert EpsilonGreedy.choose(robot(q), SIGHT, params, 0, np.random.default_rng(seed)) == (
            expected
        )


def test_probability_matching_floor_comes_from_the_penalties_and_gamma():
    scenario = ForagingScenario(policy="probability-matching", gamma=0.6, p_min=0.05, **REWARDS)
    params = ProbabilityMatching.pack(scenario)
    assert params.floor == pytest.approx((-2.0 - 5.0) / (1 - 0.6))
    assert params.p_min == 0.05
    q = np.array([-10.0, 0.0, 5.0, -17.5])  # the last at the floor: weight 0, p = p_min
    w = np.maximum(q - params.floor, 0.0)
    p = 0.05 + (1 - 4 * 0.05) * w / w.sum()
    for seed in range(30):
        got = ProbabilityMatching.choose(robot(q), SIGHT, params, 0, np.random.default_rng(seed))
        assert got == drawn(p, seed)


def test_probability_matching_gives_p_min_to_any_action_below_the_floor_whichever_it_is():
    """A Q below the floor weighs 0, as one at it (eq. 9's weights are never negative), for
    each of the four actions."""
    scenario = ForagingScenario(policy="probability-matching", gamma=0.6, p_min=0.05, **REWARDS)
    params = ProbabilityMatching.pack(scenario)
    for k in range(4):
        q = params.floor + np.array([1.0, 2.0, 3.0, 1.5])  # weights of a few units
        q[k] = params.floor - 0.5
        w = np.maximum(q - params.floor, 0.0)
        p = 0.05 + (1 - 4 * 0.05) * w / w.sum()
        for seed in range(60):
            me = robot(q)
            got = ProbabilityMatching.choose(me, SIGHT, params, 0, np.random.default_rng(seed))
            assert got == drawn(p, seed), (k, seed)


def test_probability_matching_weighs_small_weights_as_large_ones():
    """Weights a fraction above the floor, summing below 1, are eq. 9's weights all the same:
    only no weight at all (every Q at or below the floor) is uniform."""
    scenario = ForagingScenario(policy="probability-matching", gamma=0.6, p_min=0.05, **REWARDS)
    params = ProbabilityMatching.pack(scenario)
    w = np.array([0.1, 0.2, 0.3, 0.0])  # their sum 0.6
    p = 0.05 + (1 - 4 * 0.05) * w / w.sum()
    for seed in range(60):
        got = ProbabilityMatching.choose(
            robot(params.floor + w), SIGHT, params, 0, np.random.default_rng(seed)
        )
        assert got == drawn(p, seed), seed


@pytest.mark.parametrize("k", range(4))
def test_probability_matchings_state_min_reading_gives_p_min_to_the_lowest_whichever_it_is(k):
    """pm_negative = "state-min": w = Q(s, a) - min_b Q(s, b), so the state's lowest action,
    whichever of the four it is, is drawn with p_min alone."""
    scenario = ForagingScenario(policy="probability-matching", p_min=0.05, pm_negative="state-min")
    params = ProbabilityMatching.pack(scenario)
    q = np.array([-1.0, 2.0, 3.0, 0.5])
    q[k] = -6.0
    w = q - q.min()
    p = 0.05 + (1 - 4 * 0.05) * w / w.sum()
    assert p[k] == pytest.approx(0.05)
    for seed in range(60):
        got = ProbabilityMatching.choose(robot(q), SIGHT, params, 0, np.random.default_rng(seed))
        assert got == drawn(p, seed), seed


def test_adaptive_pursuit_moves_at_beta_not_alpha_toward_its_own_p_min():
    scenario = ForagingScenario(policy="adaptive-pursuit", alpha=0.1, beta=0.3, p_min=0.05)
    params = AdaptivePursuit.pack(scenario)
    assert params.beta == 0.3
    me = robot([0.0, 0.0, 1.0, 0.0], table_row=[0.25] * 4)
    AdaptivePursuit.learn(me, Learned(2, 0.0, 1.0, 2, 1, 0), params, np.random.default_rng(0))
    p_max = 1 - 3 * 0.05
    expected = [0.25 + 0.3 * (0.05 - 0.25)] * 4
    expected[2] = 0.25 + 0.3 * (p_max - 0.25)
    np.testing.assert_allclose(me.table[1, 1, 0], expected)
    fresh = robot([0.0] * 4, table_row=[0.0] * 4)
    AdaptivePursuit.start_set(fresh, params)
    assert (fresh.table == 0.25).all()
    assert AdaptivePursuit.pack(ForagingScenario(policy="adaptive-pursuit", alpha=0.2)).beta == 0.2


def test_rmax_reads_its_value_count_and_epsilon():
    params = RMax.Params(rmax_c=3, rmax_value=37.0, epsilon=0.4)
    fresh = robot([0.0] * 4, table_row=[9.0] * 4)
    RMax.start_set(fresh, params)
    assert (fresh.q == 37.0).all() and (fresh.table == 0.0).all()
    me = robot([1.0, 9.0, 2.0, 3.0], table_row=[3.0, 2.0, 3.0, 3.0])
    assert RMax.choose(me, SIGHT, params, 0, np.random.default_rng(0)) == 1  # only 1 unknown
    me.table[1, 1, 0] = 3.0  # all known: epsilon-greedy with epsilon = 0.4
    for seed in range(30):
        u, u_action = draws(seed, 2)
        expected = int(u_action * 4) if u <= 0.4 else 1
        assert RMax.choose(me, SIGHT, params, 0, np.random.default_rng(seed)) == expected
    RMax.learn(me, Learned(2, 0.0, 0.0, 2, 1, 0), params, np.random.default_rng(0))
    assert me.table[1, 1, 0].tolist() == [3.0, 3.0, 4.0, 3.0]


def test_rmax_takes_the_one_free_action_tried_fewer_than_c_times_whichever_it_is():
    """R-max prefers a free pair tried fewer than C times, whatever its Q (here the worst);
    a blocked one is not taken."""
    params = RMax.Params(rmax_c=3, rmax_value=37.0, epsilon=0.0)
    for k in range(4):
        q_row, table_row = [9.0] * 4, [3.0] * 4
        q_row[k], table_row[k] = -5.0, 2.0
        me = robot(q_row, table_row=table_row)
        for seed in range(5):
            assert RMax.choose(me, SIGHT, params, 0, np.random.default_rng(seed)) == k
        blocked = SIGHT._replace(free=rules.ALL_ACTIONS & ~(1 << k))
        for seed in range(5):
            assert RMax.choose(me, blocked, params, 0, np.random.default_rng(seed)) != k


def test_fifo_list_reads_n0_n_min_and_n_max_separately():
    params = FifoList.Params(n0=5, n_min=3, n_max=6)
    memory = np.zeros(3 + 6, np.int64)
    me = robot([0.0] * 4, memory=memory)
    FifoList.start_run(me, params)
    assert memory[0] == 5 and listed_count(memory) == 0
    rise, fall = Learned(0, 0.0, 1.0, 1, 2, 0), Learned(0, 1.0, 0.0, 1, 2, 0)
    sizes = []
    for step in (rise, rise, rise, fall, fall, fall, fall, fall):
        FifoList.learn(me, step, params, np.random.default_rng(0))
        sizes.append(int(memory[0]))
    assert sizes == [4, 3, 3, 4, 5, 6, 6, 6]
    assert listed_count(memory) == 6  # 8 pushed, the ring holds n_max = 6
    FifoList.learn(me, Learned(0, 2.0, 2.0, 1, 2, 0), params, np.random.default_rng(0))
    assert memory[0] == 6  # unchanged Q: unchanged size
    with pytest.raises(ValueError, match=r"n0 = 9 must lie in \[n_min, n_max\] = \[3, 6\]"):
        FifoList.validate({"n0": 9, "n_min": 3, "n_max": 6})
    FifoList.validate({"n0": 3, "n_min": 3, "n_max": 6})
    FifoList.validate({"n0": 6, "n_min": 3, "n_max": 6})
    with pytest.raises(ValueError, match="n0 = 2"):
        FifoList.validate({"n0": 2, "n_min": 3, "n_max": 6})


def test_fifo_list_keys_and_ring_buffer():
    for state in ((0, 0, 0), (3, 7, 1), (1023, (1 << 20) - 1, 1)):
        assert key_state(state_key(*state)) == state
    assert state_key(1, 0, 0) == 1 << 21 and state_key(0, 1, 0) == 2 and state_key(0, 0, 1) == 1
    memory = np.zeros(3 + 4, np.int64)
    memory[0] = 3
    for k in range(6):  # wraps around the 4 slots
        remember(memory, k, 1, 0)
    assert [key_state(recent_key(memory, k)) for k in range(4)] == [
        (5, 1, 0),
        (4, 1, 0),
        (3, 1, 0),
        (2, 1, 0),
    ]
    assert listed_count(memory) == 3
    sight = Sight((5, 4, 2, 9), (1, 1, 1, 1), (0, 0, 0, 0), rules.ALL_ACTIONS)
    assert listed_actions(memory, sight) == 0b0011  # (2, 1, 0) is 4th newest: not listed at 3
    memory[0] = 4
    assert listed_actions(memory, sight) == 0b0111


def test_listed_actions_masks_exactly_the_actions_whose_resulting_state_is_listed():
    """listed_actions: an action is masked if and only if its resulting state is listed,
    whichever of the four are, beside other states whose keys are smaller or larger."""
    # the four moves from (5, 5) without a puck: north, south, east, west
    sight = Sight((5, 5, 6, 4), (6, 4, 5, 5), (0, 0, 0, 0), rules.ALL_ACTIONS)
    others = [(5, 5, 0), (0, 0, 0), (9, 9, 1), (5, 4, 1), (4, 5, 1), (6, 5, 1)]
    for listed in range(16):
        memory = np.zeros(3 + 12, np.int64)
        memory[0] = 12
        for a in range(4):
            if listed & (1 << a):
                remember(memory, sight.x[a], sight.z[a], sight.g[a])
        for state in others:
            remember(memory, *state)
        assert listed_actions(memory, sight) == listed, bin(listed)


def test_greedy_and_random_never_look_at_the_clock_or_table():
    from swarm_forage.agents.policies.greedy import Greedy
    from swarm_forage.agents.policies.random_search import RandomSearch

    q = np.array([2.0, 8.0, -1.0, 4.0])
    assert Greedy.choose(robot(q), SIGHT, Greedy.Params(), 10**6, np.random.default_rng(0)) == 1
    for seed in range(10):
        expected = int(draws(seed, 1)[0] * 4)
        assert RandomSearch.choose(robot(q), SIGHT, None, 0, np.random.default_rng(seed)) == (
            expected
        )


# --- the per-set export's columns -----------------------------------------------------------------


def test_the_per_set_export_has_its_columns_in_order_with_exact_values():
    from swarm_forage.experiments.sweeps import per_set
    from swarm_forage.experiments.tables import param_columns

    rows = []
    for policy, base in (("greedy", 10.0), ("rmax", 20.0)):
        for s, seed in ((1, 101), (2, 102)):
            for run in (1, 2):
                row = {p: 0 for p in param_columns()}
                row.update(policy=policy, set=s, run=run, seed=seed, engine="kernel")
                row.update(
                    rulebook="r1", sweep="sw", task=f"{policy}{s}", reward=base + 4 * s + run
                )
                rows.append(row)
    table = per_set(pd.DataFrame(rows), ["reward"])
    by = ["sweep", "policy", "engine", "rulebook", *param_columns()]
    assert list(table.columns) == [*by, "sets", "n_runs", "reward_mean", "reward_ci95"]
    assert table["policy"].tolist() == ["greedy", "rmax"]
    assert table["sets"].tolist() == [2, 2] and table["n_runs"].tolist() == [4, 4]
    assert table["runs"].tolist() == [0, 0]  # the parameter, not the count of runs
    # set means 15.5 and 19.5 (greedy): mean 17.5, CI t(0.975, 1) * sd / sqrt(2)
    assert table["reward_mean"].tolist() == [17.5, 27.5]
    half = 12.706204736174707 * np.std([15.5, 19.5], ddof=1) / math.sqrt(2)
    assert table["reward_ci95"].tolist() == pytest.approx([half, half])


def test_start_set_zeroes_the_seen_states_and_marks_the_set_begun():
    b = Bench(4, 4, robots=1, policy="rmax", rmax_value=12.0)
    b.sim.floor.seen[:] = True
    b.sim.floor.clock[BEGUN] = 0
    b.start_set()
    assert not b.sim.floor.seen.any() and b.sim.floor.clock[BEGUN] == 1
    assert (b.sim.swarm.q == 12.0).all()


# --- what the mutation sample found untested ------------------------------------------------------


def test_repulsion_folds_each_actions_squared_distance():
    big = 1 << 40
    assert rules._nearer((big,) * 4, 5, 5, 2, 7) == (9 + 1, 9 + 9, 16 + 4, 4 + 4)
    assert rules._nearer((3, 50, 50, 1), 5, 5, 2, 7) == (3, 18, 20, 1)


def test_integer_metrics_are_the_counts():
    counts = ["steps", "pucks_home", "collisions", "collisions_robot", "collisions_wall"]
    assert [m.name for m in metrics.METRICS if m.integer] == counts


def test_range_checks_at_the_open_and_closed_ends_and_past_64_bits():
    from swarm_forage.model.scenario import PARAMETERS

    gamma, alpha, runs = PARAMETERS["gamma"], PARAMETERS["alpha"], PARAMETERS["runs"]
    with pytest.raises(ValueError, match=r"gamma = 1.0 must be in \[0, 1\)"):
        gamma.check(1.0)
    gamma.check(0.0)
    gamma.check(0.999)
    with pytest.raises(ValueError, match=r"alpha = 0.0 must be in \(0, 1\]"):
        alpha.check(0.0)
    alpha.check(1.0)
    assert runs.span() == "at least 1" and alpha.span() == "in (0, 1]"
    for huge in (2**63, -(2**63) - 1):
        with pytest.raises(ValueError, match="whole numbers of at most 9223372036854775807"):
            PARAMETERS["n_min"].check(huge)
    runs.check(2**63 - 1)


@pytest.mark.parametrize(
    ("name", "taken", "refused", "says"),
    [
        ("epsilon", (0.0, 1.0), (-0.01, 1.01), r"in \[0, 1\]"),  # a probability (eq. 3)
        ("p_min", (0.0, 0.25), (-0.01, 0.26), r"in \[0, 0.25\]"),  # 4 p_min <= 1 (eqs. 9-12)
        ("beta", (0.01, 1.0), (0.0, 1.01), r"in \(0, 1\]"),  # a rate (eqs. 11-12)
        ("rmax_c", (1, 10**6), (0, -1), "at least 1"),  # R-Max: one try may make a pair known
        ("rmax_value", (0.0, 1e9), (-0.5,), "at least 0"),  # the optimistic Q: not below 0
    ],
)
def test_a_policys_probabilities_and_rates_are_taken_to_their_ends_and_no_further(
    name, taken, refused, says
):
    from swarm_forage.model.scenario import PARAMETERS

    for value in taken:
        PARAMETERS[name].check(value)
    for value in refused:
        with pytest.raises(ValueError, match=f"^{name} = {value} must be {says}$"):
            PARAMETERS[name].check(value)


# --- what a sample of mutants left alive (tools/mutation.sh) ------------------------------------


def test_repulsion_folds_the_west_distance_by_its_difference():
    # (5, 5) from a robot at (2, 6): moving west to (4, 5) leaves 2^2 + 1^2 (5 XOR 6 = 3 would
    # give 2^2 + 3^2), the other three directions 9, 13 and 17
    big = 1 << 40
    assert rules._nearer((big,) * 4, 5, 5, 2, 6) == (9, 13, 17, 5)


def test_robot_zero_blocks_its_cell_as_any_robot_does():
    b = Bench(5, 4, robots=2)
    grid = rules.cells(b.sim.site, b.sim.floor)
    b.place(0, 1, 3)
    assert rules.blocked(grid, 1, 3) and not rules.blocked(grid, 3, 1)


def test_a_plain_move_counts_no_pickup_and_no_delivery():
    b = Bench(5, 5, robots=1, events=4)
    b.place(0, 2, 2)
    m = rules.act.py_func(b.sim, 0, EAST, False)
    assert (m.event, m.nx, m.nz) == (rules.MOVED, 3, 2)
    assert (b.tally[PICKUPS], b.tally[PUCKS_HOME], b.tally[COLLISIONS]) == (0, 0, 0)
    assert b.sim.swarm.mode[0] == rules.SEARCHING and b.sim.log.count[0] == 0


def test_repulsion_can_force_the_first_action_north():
    b = Bench(robots=2)
    b.place(1, 5, 3)  # below: repulsion sends robot 0 north, against its preference
    b.place(0, 5, 5)
    b.prefer(0, SOUTH)
    step = b.step()
    assert step.a == NORTH and NORTH == 0


def test_resetting_the_world_puts_each_robot_on_its_own_start():
    b = Bench(6, 6, robots=2)
    b.sim.site.starts[:] = [[1, 4], [3, 2]]
    b.place(0, 5, 5)
    rules.reset_world(b.sim, np.random.default_rng(3))
    assert b.pos.tolist() == [[1, 4], [3, 2]]
    assert b.occupant[1, 4] == 0 and b.occupant[3, 2] == 1 and b.occupant[5, 5] == -1


def test_resetting_the_world_empties_every_gripper_and_sets_searching():
    b = Bench(6, 6, robots=2)
    b.sim.swarm.carrying[:] = 1
    b.sim.swarm.mode[:] = rules.HOMING
    rules.reset_world(b.sim, np.random.default_rng(3))
    assert b.sim.swarm.carrying.tolist() == [0, 0]
    assert b.sim.swarm.mode.tolist() == [rules.SEARCHING] * 2


def test_policy_gauge_is_the_runs_mean_report_over_all_robots():
    """... and NaN when no robot reported, without dividing by zero: compiled, 0 / 0 raises
    ZeroDivisionError (numba's Python error model); as plain Python on numpy's floats, it warns."""
    b = Bench(4, 4, robots=3)
    b.sim.swarm.gauge[:] = [[10.0, 2.0], [6.0, 2.0], [0.0, 0.0]]
    assert b.measure()["policy_gauge"] == 4.0  # (10 + 6) / (2 + 2)
    b.sim.swarm.gauge[:] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert math.isnan(b.measure()["policy_gauge"])


def test_metrics_are_found_by_name():
    assert metrics.get_metric("collisions").name == "collisions"
    with pytest.raises(ValueError, match="unknown metric 'nope'"):
        metrics.get_metric("nope")


def test_parameter_values_print_as_a_person_writes_them():
    from swarm_forage.model.params import _num

    assert _num(2**62) == "4611686018427387904"  # a whole number stays exact, however large
    assert (_num(3), _num(2.0), _num(0.25), _num(1e20), _num(-7.5)) == (
        "3",
        "2",
        "0.25",
        "1e+20",
        "-7.5",
    )
    # a whole float of up to 16 digits in digits, from 17 (1e16) as Python writes a float
    assert (_num(9999999999999998.0), _num(-9999999999999998.0)) == (
        "9999999999999998",
        "-9999999999999998",
    )
    assert (_num(1e16), _num(-1e16)) == ("1e+16", "-1e+16")


def test_fifo_list_lists_an_action_only_for_its_own_state():
    memory = np.zeros(3 + 4, np.int64)
    memory[0] = 3
    for k in range(3, 6):
        remember(memory, k, 1, 0)  # listed: (5, 1, 0), (4, 1, 0), (3, 1, 0)
    # action 1 leads to (0, 1, 0): not listed, though a listed key is larger than its key
    sight = Sight((5, 0, 9, 8), (1, 1, 1, 1), (0, 0, 0, 0), rules.ALL_ACTIONS)
    assert listed_actions(memory, sight) == 0b0001


def test_repulsion_moves_away_only_into_a_cell_it_can_enter():
    """Against the arena's south edge, with a robot just north: south, the farthest target,
    is outside; east and west tie as the farthest free ones, and the draw picks one."""
    b = Bench(robots=2)
    b.place(0, 5, 0)
    b.place(1, 5, 2)
    grid = rules.cells(b.sim.site, b.sim.floor)
    for seed in range(20):
        u = draws(seed, 1)[0]
        rng = np.random.default_rng(seed)
        got = rules.repulsion_action(grid, b.pos, 0, b.sim.physics.repulsion_r2, rng)
        assert got == [EAST, WEST][int(u * 2)]


def test_repulsion_reaches_a_distant_robot_within_a_long_reach():
    # squared distances of 100 and more: the "no robot yet" starting value must exceed them
    b = Bench(robots=2, repulsion_mm=1e12)
    b.place(0, 1, 1)
    b.place(1, 9, 10)
    grid = rules.cells(b.sim.site, b.sim.floor)
    for seed in range(5):  # no tie to break: the same answer whatever the draw
        rng = np.random.default_rng(seed)
        assert rules.repulsion_action(grid, b.pos, 0, b.sim.physics.repulsion_r2, rng) == SOUTH


def test_repulsion_scope_is_read_by_value_not_identity():
    scope = read_at_run_time("searching")
    assert Bench(robots=2, repulsion_scope=scope).sim.physics.repulsion_searching_only
    assert not Bench(robots=2, repulsion_scope="all").sim.physics.repulsion_searching_only


def test_whole_numbers_span_the_full_64_bits_both_ways():
    from swarm_forage.model.params import Param

    unbounded = Param("k", int, 0, label="k", doc="a whole number", source="test")
    unbounded.check(-(2**63))
    unbounded.check(2**63 - 1)
    for outside in (-(2**63) - 1, 2**63):
        with pytest.raises(ValueError, match="64 bits"):
            unbounded.check(outside)


def test_the_docs_table_has_a_row_per_parameter_and_says_each_range():
    from swarm_forage.model.params import Param, table

    flag = Param("flag", bool, True, label="flag", doc="a switch", source="A1")
    rate = Param("rate", float, 0.5, label="rate", doc="a rate", source="eq. 2", low=0.0, high=1.0)
    mode = Param("mode", str, "a", label="mode", doc="a mode", source="A2", choices=("a", "b"))
    lines = table([flag, rate, mode]).splitlines()
    assert lines[2:] == [
        "| `flag` | True | True / False | a switch | A1 |",
        "| `rate` | 0.5 | in [0, 1] | a rate | eq. 2 |",
        "| `mode` | a | a / b | a mode | A2 |",
    ]


def test_a_state_table_holds_every_state_x_z_g_by_four_actions():
    scenario = ForagingScenario()
    table, _ = RMax.new_state(scenario, 7, 5, robots=3)
    assert table.shape == (3, 7, 5, 2, 4)
    assert EpsilonGreedy.new_state(scenario, 7, 5)[0].shape == (1, 1, 1, 4)  # keeps none


def test_repulsion_finds_the_same_neighbours_by_robot_list_and_by_disc_scan():
    # 4 robots: the list of positions is checked (2 x 4 <= 7 x 7 cells of the disc); with 25
    # more far away (2 x 29 > 49) the disc's cells are scanned instead: same action, same draws
    draws = np.random.default_rng(7)
    cells = [(x, z) for x in range(4, 11) for z in range(4, 11) if (x, z) != (7, 7)]
    repelled = 0
    for _ in range(40):
        near = [cells[k] for k in draws.choice(len(cells), size=3, replace=False)]
        seed = int(draws.integers(1 << 30))
        answers = []
        for far in (0, 25):
            b = Bench(30, 30, robots=4 + far)
            b.place(0, 7, 7)
            for k, (x, z) in enumerate(near, start=1):
                b.place(k, x, z)
            for k in range(far):
                b.place(4 + k, k, 29)
            grid = rules.cells(b.sim.site, b.sim.floor)
            rng = np.random.default_rng(seed)
            answers.append(rules.repulsion_action(grid, b.pos, 0, 9.0, rng))
        assert answers[0] == answers[1], near
        repelled += answers[0] >= 0
    assert repelled >= 20  # most placements have a robot within the 3-cell radius


# --- a fresh sample's survivors (tools/mutation.sh, 60 mutants) ---------------------------------


def test_resetting_the_world_zeroes_each_robots_gauge():
    b = Bench(4, 4, robots=2)
    b.sim.swarm.gauge[:] = 5.0
    rules.reset_world(b.sim, np.random.default_rng(0))
    assert (b.sim.swarm.gauge == 0.0).all()


def test_a_policy_declaring_a_derived_value_is_refused_naming_it():
    from swarm_forage.agents.policies import check_declarations
    from swarm_forage.model.params import Param

    class Clash(ProbabilityMatching):
        NAME = "clash"
        PARAMS = (*ProbabilityMatching.PARAMS, Param("floor", float, 0.0, label="f", doc="f"))

    with pytest.raises(ValueError, match="'floor' is both declared and derived"):
        check_declarations(Clash)


def test_a_sim_keeps_no_event_log_unless_asked():
    b = Bench(4, 4, robots=2)
    assert b.sim.log.rows.shape[0] == 0
    assert Bench(4, 4, robots=2, events=8).sim.log.rows.shape[0] == 8


@pytest.mark.parametrize(
    ("text", "value"), [("yes", True), ("On", True), ("1", True), ("no", False), ("off", False)]
)
def test_switches_read_from_text(text, value):
    from swarm_forage.model.params import Param

    assert Param("flag", bool, False, label="flag", doc="a switch").coerce(text) is value


def test_fifo_list_keys_each_action_by_its_own_gripper_state():
    memory = np.zeros(3 + 4, np.int64)
    memory[0] = 4
    remember(memory, 2, 3, 1)  # listed: (2, 3, G = 1) only
    # actions 1 and 2 both lead to (2, 3): only action 1's carries (G = 1)
    sight = Sight((0, 2, 2, 0), (0, 3, 3, 0), (0, 1, 0, 0), rules.ALL_ACTIONS)
    assert listed_actions(memory, sight) == 0b0010


def test_unregistering_a_metric_removes_that_one_only():
    before = [m.name for m in metrics.METRICS]
    extra = metrics.Metric("zz_extra", metrics.METRICS[0].rule, "extra", "a test metric")
    first = metrics.Metric("aa_extra", metrics.METRICS[0].rule, "extra", "a test metric")
    metrics.register_metric(extra)
    metrics.register_metric(first)
    try:
        metrics.unregister_metric("zz_extra")
        assert [m.name for m in metrics.METRICS] == [*before, "aa_extra"]
    finally:
        metrics.unregister_metric("zz_extra")
        metrics.unregister_metric("aa_extra")
    assert [m.name for m in metrics.METRICS] == before


def test_counts_cover_every_cell_of_an_oblong_arena():
    visited = np.zeros((5, 3, 2), np.bool_)
    seen = np.zeros((5, 3, 2), np.bool_)
    visited[4, 2, 1] = visited[0, 2, 0] = True
    seen[3, 2, 0] = True
    assert metrics.count_states(visited) == 2 and metrics.count_cells(visited) == 2
    assert metrics.count_states_with(visited, seen) == 3
    assert metrics.count_cells_with(visited, seen) == 3


# --- a further fresh sample's survivors (tools/mutation.sh, 80 mutants) -------------------------


def test_random_pucks_are_a_partial_fisher_yates_shuffle_of_the_floor_cells():
    b = Bench(3, 2, robots=1)  # Bench: random placement of one puck over the 6 floor cells
    cells = b.sim.site.floor_cells.tolist()
    for seed in range(12):
        u = draws(seed, 1)[0]
        rules.reset_world(b.sim, np.random.default_rng(seed))
        x, z = cells[int(u * len(cells))]  # j = 0 + random_index(6): the cell drawn
        assert np.argwhere(b.puck).tolist() == [[x, z]], seed


def test_an_event_log_of_one_row_still_logs():
    b = Bench(5, 5, robots=1, events=1)
    b.place(0, 2, 2)
    b.puck[2, 3] = True
    rules.act.py_func(b.sim, 0, NORTH, False)
    assert b.sim.log.count[0] == 1 and b.sim.log.rows[0, 3] == PICKUP


def test_a_parameter_is_required_unless_declared_optional():
    from swarm_forage.model.params import Param

    required = Param("rate", float, 0.5, label="rate", doc="a rate")
    with pytest.raises(ValueError, match="rate must be given"):
        required.check(None)
    beta = Param("beta", float, None, label="beta", doc="a rate", optional=True)
    beta.check(None)
    assert beta.coerce("None") is None and beta.coerce(" none ") is None
    assert beta.coerce("0.25") == 0.25


# --- declarations pinned: the paper's values, which metrics are Table I's ----------------------


def test_rmax_counts_a_pair_tried_more_than_c_times_as_known():
    params = RMax.Params(rmax_c=3, rmax_value=37.0, epsilon=0.0)
    me = robot([1.0, 9.0, 2.0, 3.0], table_row=[7.0, 4.0, 3.0, 12.0])  # all tried C or more
    for seed in range(10):  # epsilon 0: greedy, never the unknown-first random choice
        assert RMax.choose(me, SIGHT, params, 0, np.random.default_rng(seed)) == 1


def test_the_papers_values_are_the_declared_defaults():
    from swarm_forage.model.scenario import PARAMETERS

    paper = {
        "runs": 40,
        "steps_per_run": 30000,
        "robots": 3,
        "pucks": 10,
        "repulsion_mm": 300.0,
        "reward_pickup": 100.0,
        "reward_deposit": 100.0,
        "penalty_collision": -1.0,
        "penalty_carry": -1.0,
        "penalty_home": -1.0,
        "epsilon": 0.2,
        "t_max": 500.0,
        "decay": 0.009,
        "p_min": 0.1,
        "n0": 7,
        "n_min": 2,
        "n_max": 15,
    }
    assert {name: PARAMETERS[name].default for name in paper} == paper


def test_table_i_columns_fractions_and_live_metrics_are_declared():
    assert [m.name for m in metrics.METRICS if m.table] == [
        "pucks_home",
        "collisions",
        "explored_states",
    ]
    assert [m.name for m in metrics.METRICS if m.fraction] == [
        "explored_states",
        "explored_states_cumulative",
        "explored_area",
        "explored_area_cumulative",
    ]
    assert all(m.live for m in metrics.METRICS)


def test_what_a_value_must_be_is_said_in_words():
    from swarm_forage.model.params import INT_MAX, Param

    def declared(kind, **bounds):
        return Param("v", kind, kind(1), label="v", doc="v", **bounds)

    assert declared(float).allowed() == "a finite number"
    assert declared(int).allowed() == f"a whole number of at most {INT_MAX}"
    rate = declared(float, low=0.0, high=1.0, low_open=True)
    assert rate.allowed() == "a finite number in (0, 1]"
    assert declared(int, low=1).allowed() == "a whole number at least 1"
    assert declared(float, high=2.5, high_open=True).allowed() == "a finite number less than 2.5"


def test_an_infinite_or_nan_float_is_refused_whatever_the_bounds():
    """Param's check: a float parameter's value is a finite number, whether or not it has
    bounds (an unbounded one too: inf is no value for a rate, a temperature or a reward); a
    whole number or a bool is checked against the bounds only."""
    from swarm_forage.model.params import Param

    def declared(kind, **bounds):
        return Param("v", kind, kind(1), label="v", doc="v", **bounds)

    for param in (declared(float), declared(float, low=0.0), declared(float, high=9.0)):
        for bad, says in ((math.inf, "inf is not allowed"), (-math.inf, "-inf is not allowed")):
            with pytest.raises(ValueError, match=rf"^v = {says}: it must be a finite number"):
                param.check(bad)
        with pytest.raises(ValueError, match=r"^v = nan is not a number"):
            param.check(math.nan)
        param.check(3)  # a whole number where a float goes: as good as 3.0
    declared(int, low=1).check(5)


def _rules_of(module):
    """(name, the rule as written) of each rule a rulebook module defines, its classes' too."""
    for name, obj in vars(module).items():
        if isinstance(obj, type) and obj.__module__ == module.__name__:
            for attribute, value in vars(obj).items():
                value = getattr(value, "__func__", value)  # a staticmethod's function
                if hasattr(value, "py_func"):
                    yield f"{obj.__name__}.{attribute}", value.py_func
        elif hasattr(obj, "py_func") and getattr(obj, "__module__", None) == module.__name__:
            yield name, obj.py_func


def _global_names(code) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, type(code)):  # a nested function's or comprehension's code
            names |= _global_names(const)
    return names


def test_a_rule_calls_only_rules():
    """Compiled code can call only compiled functions: every function a rule of the rulebook
    or of a policy names is itself a rule (has ``py_func``). Run as plain Python
    (NUMBA_DISABLE_JIT), a helper left without ``@rule`` would work, and numba alone would
    refuse it."""
    import importlib
    import pkgutil
    import types

    import swarm_forage.agents.policies as policies
    from swarm_forage.model import state

    modules = [rules, metrics, state]
    modules += [
        importlib.import_module(f"{policies.__name__}.{m.name}")
        for m in pkgutil.iter_modules(policies.__path__)
    ]
    seen, plain = 0, []
    for module in modules:
        for name, fn in _rules_of(module):
            seen += 1
            for called in sorted(_global_names(fn.__code__)):
                target = fn.__globals__.get(called)
                if isinstance(target, types.FunctionType) and not hasattr(target, "py_func"):
                    plain.append(f"{module.__name__}.{name} calls {called}")
    assert seen > 50 and not plain


def test_a_number_too_large_for_its_kind_is_refused_in_one_line():
    """Param.coerce: an int too large for a float (Python's OverflowError) is refused like
    any value that is not the parameter's kind, with a ValueError naming it."""
    from swarm_forage.model.scenario import PARAMETERS

    huge = 10**400
    with pytest.raises(ValueError, match=r"^alpha = 1000+ is not a number$"):
        PARAMETERS["alpha"].coerce(huge)
    with pytest.raises(ValueError, match=r"is not a whole number"):
        PARAMETERS["n0"].coerce("inf")


# The rulebook's functions that are not rules themselves: the step's templates, which
# ``specialise`` compiles once per engine with a policy's rules bound in, and the metrics'
# registry, which is Python.
NOT_RULES = {
    "swarm_forage.model.rules": {"choose", "decide", "learn", "robot_step", "_unbound"},
    "swarm_forage.model.metrics": {
        "register_metric",
        "unregister_metric",
        "metric_names",
        "get_metric",
        "table_metrics",
        "write_metric",
        "compose",
        "_unbound",
    },
}


def test_every_function_of_the_rulebook_and_the_policies_is_a_compiled_rule():
    """A rule is compiled for both drivers (``@rule``): one left plain Python would fail only
    once compiled code calls it, which NUMBA_DISABLE_JIT=1 (the rules' mutation runs) hides."""
    import inspect
    import sys

    from swarm_forage.agents.policies import REGISTRY

    modules = [rules, metrics, *(sys.modules[p.__module__] for p in REGISTRY.values())]
    checked = 0
    for module in dict.fromkeys(modules):
        for name, obj in vars(module).items():
            fn = getattr(obj, "py_func", obj)
            if not inspect.isfunction(fn) or fn.__module__ != module.__name__:
                continue  # imported, or not a function
            if fn.__name__ in NOT_RULES.get(module.__name__, ()):
                continue  # (also under the names it is bound to, e.g. policy_choose)
            assert hasattr(obj, "py_func"), f"{module.__name__}.{name} is not a rule"
            checked += 1
    for policy in REGISTRY.values():
        for name, member in vars(policy).items():
            if isinstance(member, staticmethod):  # the policy's compiled methods
                assert hasattr(member.__func__, "py_func"), f"{policy.__name__}.{name}"
                checked += 1
    assert checked > 60


def test_a_parameter_whose_source_gives_the_papers_value_has_it_as_its_default():
    """A declaration's ``source`` says where its value comes from ("eq. 6; 500 (section V)",
    "section II-C; C = 5 (assumption A23)"): where it gives a number after the ';', that number
    is the default, so that the paper's words and the code cannot drift apart."""
    import re

    from swarm_forage.agents.policies import REGISTRY
    from swarm_forage.model.scenario import PARAMETERS

    declared = {**PARAMETERS, **{p.name: p for c in REGISTRY.values() for p in c.PARAMS}}
    checked = 0
    for name, param in declared.items():
        if param.kind not in (int, float) or ";" not in (param.source or ""):
            continue
        said = param.source.split(";", 1)[1]
        numbers = [float(n) for n in re.findall(r"(?<![\w.])-?\d+(?:\.\d+)?(?![\w.])", said)]
        if numbers:
            assert param.default in numbers, (name, param.default, param.source)
            checked += 1
    assert checked >= 8


# --- declarations refused, values read: what a plugin's author meets first -------------------


def test_a_parameter_declaration_is_refused_for_its_name_kind_or_a_missing_default():
    from swarm_forage.model.params import Param

    with pytest.raises(ValueError, match="parameter name 'two words' is not a Python identifier"):
        Param("two words", float, 0.5, label="v", doc="v")
    with pytest.raises(ValueError, match=r"parameter v: kind <class 'list'> is not one of"):
        Param("v", list, [], label="v", doc="v")
    with pytest.raises(ValueError, match="parameter v: default None needs optional=True"):
        Param("v", float, None, label="v", doc="v")


def test_a_parameter_declaration_is_read_only():
    """One declaration is read by the scenario, the CLI, the app and the docs alike: a change
    is a new declaration (``dataclasses.replace``), never an edit every reader would see."""
    from dataclasses import FrozenInstanceError

    from swarm_forage.model.scenario import PARAMETERS

    alpha = PARAMETERS["alpha"]
    with pytest.raises(FrozenInstanceError):
        alpha.default = 0.9
    assert replace(alpha, default=0.9).default == 0.9 and PARAMETERS["alpha"].default != 0.9


@pytest.mark.parametrize(
    ("kind", "given", "expected"),
    [
        (bool, 1, True),
        (bool, 0, False),
        (int, "3", 3),
        (int, "3.0", 3),
        (int, 4.0, 4),
        (float, "0.25", 0.25),
        (str, "softmax", "softmax"),
    ],
)
def test_a_value_is_read_as_its_parameters_own_type(kind, given, expected):
    """A whole number written as text or as a float is an int, a text value stays text."""
    from swarm_forage.model.params import Param

    got = Param("v", kind, kind(), label="v", doc="v").coerce(given)
    assert got == expected and type(got) is kind


@pytest.mark.parametrize(
    ("kind", "given", "says"),
    [
        (bool, "maybe", "true or false"),
        (bool, 2, "true or false"),
        (bool, 0.5, "true or false"),
        (int, True, "a whole number"),
        (int, "3.5", "a whole number"),
        (int, None, "a whole number"),
        (float, False, "a number"),
        (str, 3, "a text value"),
    ],
)
def test_a_value_of_another_type_is_refused_saying_what_it_must_be(kind, given, says):
    from swarm_forage.model.params import Param

    with pytest.raises(ValueError, match=f"^v = {re.escape(repr(given))} is not {says}$"):
        Param("v", kind, kind(), label="v", doc="v").coerce(given)


def test_the_docs_say_each_kind_of_range_in_words():
    from swarm_forage.model.params import Param, table

    assert Param("v", float, 0.0, label="v", doc="v").span() == "any finite number"
    assert Param("v", str, "", label="v", doc="v").describe() == "text"
    assert Param("v", bool, False, label="v", doc="v").describe() == "True / False"
    assert Param("v", str, "a", label="v", doc="v", choices=("a", "b")).describe() == "a / b"
    beta = Param("beta", float, None, label="b", doc="a rate", optional=True, none_means="alpha")
    assert "| `beta` | None (= alpha) |" in table([beta])
    assert "| `beta` | None |" in table([replace(beta, none_means="")])


def test_a_metric_declaration_needs_a_name_and_a_compiled_rule_and_a_name_of_its_own():
    compiled = metrics.METRICS[0].rule
    with pytest.raises(ValueError, match="metric name 'two words' is not a Python identifier"):
        metrics.Metric("two words", compiled, "x", "x")
    with pytest.raises(ValueError, match=r"metric x: rule must be compiled with model\.jit\.rule"):
        metrics.Metric("x", lambda sim: 0.0, "x", "x")
    taken = metrics.METRICS[0].name
    before = list(metrics.METRICS)
    with pytest.raises(ValueError, match=f"a metric called '{taken}' exists already"):
        metrics.register_metric(metrics.Metric(taken, compiled, "x", "x"))
    assert before == metrics.METRICS
