"""The paper's garbled equations as declared readings (docs/model.md, Readings): each formula
at values that tell the readings apart, both drivers alike under each, one line for a reading
that does not exist, and a task key that leaves a reading at its default out."""

from __future__ import annotations

import itertools
import json
import math
import sqlite3

import numpy as np
import pandas as pd
import pytest

from swarm_forage.agents.policies import PAPER_POLICIES
from swarm_forage.agents.policies.boltzmann import Boltzmann
from swarm_forage.agents.policies.probability_matching import ProbabilityMatching
from swarm_forage.cli import main
from swarm_forage.experiments.sweeps import export_frame
from swarm_forage.experiments.sweepspec import task_key
from swarm_forage.model import ForagingModel, rules
from swarm_forage.model.check import compare
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.rules import policy_clock, schedule, temperature_recursive
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import Sight
from tests.conftest import Bench
from tests.test_rules_direct import SIGHT, clock, drawn, draws, physics, protocol, robot


def test_the_recursive_temperature_is_the_recursion_applied_at_each_decision():
    for t_max, decay in ((500.0, 0.009), (20.0, 0.3), (7.0, 0.0)):
        temp = t_max
        for n in range(60):
            assert temperature_recursive.py_func(t_max, decay, n) == pytest.approx(temp)
            temp = math.exp(-decay) * temp + 1.0
    settled = temperature_recursive.py_func(500.0, 0.009, 10**6)
    assert settled == pytest.approx(1 / (1 - math.exp(-0.009))) and 111 < settled < 112


def test_the_schedule_reads_eq_6_as_declared_and_counts_decisions_in_moves():
    closed = Boltzmann.pack(ForagingScenario(policy="boltzmann", t_max=50.0, decay=0.1))
    assert schedule.py_func(closed, 12) == pytest.approx(50.0 * math.exp(-1.2) + 1.0)
    recursive = Boltzmann.pack(
        ForagingScenario(
            policy="boltzmann", t_max=50.0, decay=0.1, temperature_form="recursive", move_steps=4
        )
    )
    assert recursive.temperature_form == 1 and recursive.move_steps == 4
    # 12 time-steps at 4 a move: 3 decisions made, and this one updates T first
    assert schedule.py_func(recursive, 12) == pytest.approx(temperature_recursive(50.0, 0.1, 4))
    assert schedule.py_func(recursive, 0) == pytest.approx(math.exp(-0.1) * 50.0 + 1.0)
    assert schedule.py_func(recursive, 12) != pytest.approx(schedule.py_func(closed, 12))


def test_the_recursive_temperature_is_never_below_one():
    # found by test_invariants_hold_at_every_step_of_any_world: Tmax = 0 gave T = 0 at the
    # first decision, and Boltzmann divided by it
    params = Boltzmann.pack(
        ForagingScenario(policy="boltzmann", t_max=0.0, decay=0.0, temperature_form="recursive")
    )
    assert [schedule.py_func(params, t) for t in range(3)] == [1.0, 2.0, 3.0]
    # a decay too small for 1 - exp(-d) to differ from 0 (a second such find): the sum is n
    assert temperature_recursive(0.0, 3.6e-104, 3) == pytest.approx(3.0)
    assert temperature_recursive(0.0, 1e300, 3) == pytest.approx(1.0)
    for policy in ("boltzmann", "simulated-annealing"):
        model = ForagingModel(
            policy=policy,
            t_max=0.0,
            decay=0.0,
            temperature_form="recursive",
            runs=2,
            steps_per_run=5,
            rng=0,
        )
        assert len(model.run_set()) == 2


@pytest.mark.parametrize(
    ("reading", "weights"),
    [
        ("shift", lambda q, floor: np.maximum(q - floor, 0.0)),
        ("clip", lambda q, floor: np.maximum(q, 0.0)),
        ("state-min", lambda q, floor: q - q.min()),
    ],
)
def test_probability_matching_weighs_negative_q_as_its_reading_says(reading, weights):
    scenario = ForagingScenario(policy="probability-matching", pm_negative=reading)
    params = ProbabilityMatching.pack(scenario)
    q = np.array([-12.0, 3.0, -1.0, 6.0])
    w = weights(q, params.floor)
    p = 0.1 + (1 - 4 * 0.1) * w / w.sum()
    assert p.sum() == pytest.approx(1.0)
    for seed in range(40):
        got = ProbabilityMatching.choose(robot(q), SIGHT, params, 0, np.random.default_rng(seed))
        assert got == drawn(p, seed)


def test_clipped_probability_matching_is_uniform_when_no_q_is_positive():
    params = ProbabilityMatching.pack(
        ForagingScenario(policy="probability-matching", pm_negative="clip")
    )
    q = np.array([-3.0, -1.0, 0.0, -8.0])
    for seed in range(20):
        expected = min(int(draws(seed, 1)[0] * 4), 3)
        got = ProbabilityMatching.choose(robot(q), SIGHT, params, 0, np.random.default_rng(seed))
        assert got == expected


@pytest.mark.parametrize(
    "params",
    [
        {"policy": "probability-matching", "pm_negative": "clip"},
        {"policy": "probability-matching", "pm_negative": "state-min"},
        {"policy": "boltzmann", "temperature_form": "recursive", "move_steps": 2},
        {"policy": "simulated-annealing", "temperature_form": "recursive"},
    ],
    ids=lambda p: "-".join(str(v) for v in p.values()),
)
def test_both_drivers_run_each_reading_alike(params):
    scenario = ForagingScenario(rng=5, runs=2, steps_per_run=600, **params)
    result = compare(scenario, seed=5)
    assert result.identical, result.mismatches


def test_an_unknown_reading_is_one_line_naming_the_choices(tmp_path, capsys):
    args = ["run", "--param", "pm_negative=foo", "--out", str(tmp_path)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'shift', 'clip', 'state-min'" in err[0], err


def test_a_reading_at_its_default_leaves_the_task_key_as_it_was():
    params = ForagingScenario(policy="boltzmann").params()
    assert PARAMETERS["temperature_form"].reading and PARAMETERS["pm_negative"].reading
    before = {k: v for k, v in params.items() if k not in ("temperature_form", "pm_negative")}
    assert task_key(params, 1, "kernel") == task_key(before, 1, "kernel")
    other = {**params, "temperature_form": "recursive"}
    assert task_key(other, 1, "kernel") != task_key(params, 1, "kernel")


# --- R3: the temperature clock ------------------------------------------------------------


@pytest.mark.parametrize(
    ("reading", "global_t", "expected"),
    [
        ("time-steps", False, 38),
        ("time-steps", True, 98),
        ("decisions", False, 9),
        ("decisions", True, 24),
        ("runs", False, 2),
        ("runs", True, 2),
    ],
)
def test_the_temperature_clock_counts_what_its_reading_says(reading, global_t, expected):
    # run 3 of the set (2 done), 38 time-steps into it, 98 into the set, 4 time-steps a move:
    # 9 and 24 decisions made, the move under way not one yet (decisions are whole)
    now = clock(run=2, run_step=38, set_step=98, round=24)
    code = PARAMETERS["temperature_clock"].choices.index(reading)
    rules_protocol = protocol(move_steps=4, global_t=global_t, temperature_clock=code)
    assert policy_clock.py_func(now, rules_protocol) == expected


def test_the_schedule_ticks_once_a_decision_or_a_run_as_the_clock_says():
    def packed(**params):
        return Boltzmann.pack(
            ForagingScenario(policy="boltzmann", t_max=50.0, decay=0.1, move_steps=4, **params)
        )

    # closed: t is whatever the clock counts
    assert schedule.py_func(packed(temperature_clock="decisions"), 9) == pytest.approx(
        50.0 * math.exp(-0.9) + 1.0
    )
    # recursive: in time-steps, t = 12 is 3 decisions made; in decisions or runs, t = 3 is 3
    # ticks made: the fourth update either way; t = 12 decisions or runs is the 13th
    for reading, t, updates in (
        ("time-steps", 12, 4),
        ("decisions", 3, 4),
        ("runs", 3, 4),
        ("decisions", 12, 13),
        ("runs", 12, 13),
    ):
        params = packed(temperature_form="recursive", temperature_clock=reading)
        assert schedule.py_func(params, t) == pytest.approx(
            temperature_recursive(50.0, 0.1, updates)
        ), (reading, t)


def test_each_clock_reaches_the_rules_and_changes_the_runs():
    trajectories = []
    for code, reading in enumerate(PARAMETERS["temperature_clock"].choices):
        scenario = ForagingScenario(
            policy="boltzmann", temperature_clock=reading, runs=2, steps_per_run=900, move_steps=3
        )
        opened = set_up(scenario)
        assert opened.sim.protocol.temperature_clock == code == opened.params.temperature_clock
        trajectories.append(simulate_set(scenario, 4, trace_every=5).trace)
    for a, b in itertools.combinations(trajectories, 2):
        assert not np.array_equal(a, b)


# --- R4: when pick-up and deposit are rewarded ---------------------------------------------


def test_in_grabbing_deposit_timing_the_next_step_is_paid_not_the_entering_one():
    s, grab, homing, dep = rules.SEARCHING, rules.GRABBING, rules.HOMING, rules.DEPOSIT_MODE
    entering, later = physics(), physics(reward_in_mode=True)
    # (g before, mode before, event, home after): entering's reward, grabbing-deposit's
    cases = [
        ((0, s, rules.PICKED, False), 7.0, 0.0),  # enters the puck's cell
        ((1, grab, rules.MOVED, False), -3.0, 7.0 - 3.0),  # the Grabbing step
        ((1, grab, rules.COLLIDED, False), -2.0 - 3.0, 7.0 - 2.0 - 3.0),
        ((1, homing, rules.DEPOSITED, True), 13.0 - 3.0, -3.0),  # enters home
        ((0, dep, rules.MOVED, True), -5.0, 13.0 - 5.0),  # the Deposit step, still home
        ((1, grab, rules.DEPOSITED, True), 13.0 - 3.0, 7.0 - 3.0),  # a puck next to home
        ((0, dep, rules.PICKED, False), 7.0, 13.0),  # a puck next to home, the other way
    ]
    for args, paid_entering, paid_later in cases:
        assert rules.reward(entering, *args) == paid_entering, args
        assert rules.reward(later, *args) == paid_later, args


def test_a_pick_up_is_paid_on_the_grabbing_step_in_the_compiled_step():
    for timing, first, second in (("entering", 100.0, -1.0), ("grabbing-deposit", 0.0, 99.0)):
        b = Bench(robots=1, reward_timing=timing)
        b.place(0, 5, 5)
        b.puck[5, 6] = True
        b.prefer(0, rules.NORTH)
        assert (b.step().event, b.sim.swarm.mode[0]) == (rules.PICKED, rules.GRABBING)
        assert b.sim.floor.reward[0] == first, timing
        b.prefer(0, rules.EAST)
        assert b.step().r == second and b.sim.swarm.mode[0] == rules.HOMING, timing


# --- R5: learning from repulsion's moves ----------------------------------------------------


@pytest.mark.parametrize("policy", ["fifo-list", "rmax"])
def test_a_repelled_move_is_not_learned_from_when_skipped(policy):
    changed = {}
    for reading in ("learned", "skipped"):
        b = Bench(robots=2, policy=policy, repulsion_learning=reading)
        b.place(0, 5, 5)
        b.place(1, 5, 7)  # repels robot 0 south
        b.q[0, 5, 4, 0] = 10.0  # where it goes: its update would see 0.9 * 10
        before = (b.q[0].copy(), b.sim.swarm.table[0].copy(), b.sim.swarm.memory[0].copy())
        move = b.step()
        assert move.forced and move.a == rules.SOUTH
        after = (b.q[0], b.sim.swarm.table[0], b.sim.swarm.memory[0])
        changed[reading] = [not np.array_equal(x, y) for x, y in zip(before, after, strict=True)]
        # the policy's own moves are learned from under either reading
        b.place(1, 11, 11)
        b.q[0, 5, 3, 0] = 20.0
        b.prefer(0, rules.SOUTH)
        row = b.q[0, 5, 4, 0].copy()
        assert not b.step().forced and not np.array_equal(b.q[0, 5, 4, 0], row)
    q_changed, table_changed, memory_changed = changed["learned"]
    assert q_changed and (table_changed if policy == "rmax" else memory_changed)
    assert changed["skipped"] == [False, False, False]


# --- R6: the actions a policy chooses among -------------------------------------------------


def test_the_free_moves_are_those_sight_shows_leading_elsewhere():
    sight = Sight((2, 2, 2, 1), (3, 1, 2, 2), (0, 0, 0, 0), rules.ALL_ACTIONS)
    assert rules.free_moves.py_func(sight, 2, 2) == 0b1011  # EAST leaves it where it is
    assert rules.free_moves.py_func(sight, 2, 3) == 0b1110
    trapped = Sight((4,) * 4, (4,) * 4, (1, 1, 1, 1), rules.ALL_ACTIONS)
    assert rules.free_moves.py_func(trapped, 4, 4) == rules.ALL_ACTIONS  # none free: all four


def test_weighted_draws_among_the_free_actions_renormalise_their_weights():
    w = np.array([1.0, 2.0, 3.0, 4.0])
    for allowed, kept in ((0b1111, w), (0b1010, [0, 2, 0, 4]), (0b0001, [1, 0, 0, 0])):
        p = np.asarray(kept, dtype=float) / np.sum(kept)
        for seed in range(30):
            got = rules.sample_among.py_func(*w, allowed, np.random.default_rng(seed))
            assert got == drawn(p, seed), (allowed, seed)
    # every allowed weight 0: uniform among the allowed
    for seed in range(30):
        got = rules.sample_among.py_func(5.0, 0.0, 5.0, 0.0, 0b1010, np.random.default_rng(seed))
        assert got == (1, 3)[int(draws(seed, 1)[0] * 2)]
    assert rules.best_value.py_func(w, 0b0101) == 3.0
    assert rules.best_value.py_func(-w, 0b0110) == -2.0  # all below 0: still the largest
    assert rules.best_value.py_func(w, 0) == -np.inf  # no action allowed


@pytest.mark.parametrize("policy", PAPER_POLICIES)
def test_with_free_actions_no_policy_walks_into_a_wall(policy):
    # robot 0 in the corner (0, 0), a box to its north: only EAST is free; Q prefers the wall
    hits = {}
    for reading in ("all", "free"):
        b = Bench(robots=1, policy=policy, available_actions=reading, repulsion_mm=0.0)
        b.obstacle[0, 1] = True
        b.rng = np.random.default_rng(11)
        events = []
        for _ in range(40):
            b.place(0, 0, 0)
            b.prefer(0, rules.WEST)
            if policy == "rmax":
                b.sim.swarm.table[0] = 10.0  # every pair known: epsilon-greedy
            events.append(b.step().event)
        hits[reading] = events.count(rules.COLLIDED)
    assert hits["free"] == 0 and hits["all"] > 0, hits


# --- old results and bad input ----------------------------------------------------------------

READINGS = [name for name, param in PARAMETERS.items() if param.reading]
NEW_METRICS = ("collisions_robot", "collisions_wall")


@pytest.mark.parametrize("name", READINGS)
def test_an_unknown_choice_of_any_reading_is_one_line_naming_its_choices(name, tmp_path, capsys):
    assert main(["run", "--param", f"{name}=foo", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    choices = ", ".join(repr(c) for c in PARAMETERS[name].choices)
    assert len(err) == 1 and name in err[0] and choices in err[0], err


def test_every_reading_at_its_default_leaves_the_task_key_as_it_was():
    for policy in ("boltzmann", "probability-matching", "fifo-list"):
        params = ForagingScenario(policy=policy).params()
        before = {k: v for k, v in params.items() if k not in READINGS}
        assert task_key(params, 1, "kernel") == task_key(before, 1, "kernel")
        for name in READINGS:
            other = {**params, name: PARAMETERS[name].choices[1]}
            assert task_key(other, 1, "kernel") != task_key(params, 1, "kernel"), name


def test_a_store_from_before_the_readings_keeps_working_on_their_defaults(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(
        '[sweep]\nname = "old"\nseeds = [3]\n[fixed]\nruns = 2\nsteps_per_run = 200\n'
        '[vary]\npolicy = ["boltzmann", "fifo-list"]\n'
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    expected = export_frame(out).drop(columns=[*READINGS, *NEW_METRICS])
    # the store as a tree before the readings and the split collisions left it
    db = sqlite3.connect(out / "sweep.sqlite")
    with db:
        for column in (*READINGS, *NEW_METRICS):
            db.execute(f'ALTER TABLE runs DROP COLUMN "{column}"')
        for key, params in db.execute("SELECT key, params FROM tasks").fetchall():
            old = {k: v for k, v in json.loads(params).items() if k not in READINGS}
            db.execute("UPDATE tasks SET params = ? WHERE key = ?", (json.dumps(old), key))
        metrics = [
            m
            for m in json.loads(
                db.execute("SELECT value FROM meta WHERE key = 'metrics'").fetchone()[0]
            )
            if m not in NEW_METRICS
        ]
        db.execute("UPDATE meta SET value = ? WHERE key = 'metrics'", (json.dumps(metrics),))
    db.close()
    capsys.readouterr()
    # the same sweep again: every task found (none rerun), the readings at their defaults
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    assert "all 2 tasks stored" in capsys.readouterr().out
    again = export_frame(out)
    assert again[list(NEW_METRICS)].isna().all().all()  # not measured then: empty, no damage
    assert len(export_frame(out, per="set")) == 2
    for name in READINGS:
        assert (again[name] == PARAMETERS[name].default).all(), name
    pd.testing.assert_frame_equal(
        again.drop(columns=[c for c in (*READINGS, *NEW_METRICS) if c in again]), expected
    )


def test_a_parameter_of_each_kind_declared_since_a_store_was_made_reads_its_default(tmp_path):
    """The column a parameter declared later gets holds its declared default for the runs
    stored before it, whatever its kind: a number, a whole number, a switch, a text."""
    spec = tmp_path / "tiny.toml"
    spec.write_text('[sweep]\nname = "old"\nseeds = [3]\n[fixed]\nruns = 2\nsteps_per_run = 200\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    late = {"repulsion_mm": 300.0, "rmax_c": 5, "global_t": False, "puck_placement": "fixed"}
    assert {name: PARAMETERS[name].default for name in late} == late
    with sqlite3.connect(out / "sweep.sqlite") as db:
        for column in late:
            db.execute(f'ALTER TABLE runs DROP COLUMN "{column}"')
    db.close()
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    again = export_frame(out)
    for name, default in late.items():
        assert again[name].tolist() == [default, default], name
