"""The paper's garbled equations as declared readings (docs/model.md, Readings): each formula
at values that tell the readings apart, both drivers alike under each, one line for a reading
that does not exist, and a task key that leaves a reading at its default out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_forage.agents.policies.boltzmann import Boltzmann
from swarm_forage.agents.policies.probability_matching import ProbabilityMatching
from swarm_forage.cli import main
from swarm_forage.experiments.sweepspec import task_key
from swarm_forage.model import ForagingModel
from swarm_forage.model.check import compare
from swarm_forage.model.rules import schedule, temperature_recursive
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from tests.test_rules_direct import SIGHT, drawn, draws, robot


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
