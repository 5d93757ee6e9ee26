"""One rulebook, two drivers: the Mesa model and the compiled kernel give the same trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_forage.agents.policies import PAPER_POLICIES, get_policy
from swarm_forage.model.arena import Arena
from swarm_forage.model.check import SETTINGS, check_policy, compare
from swarm_forage.model.kernel import KernelSet, simulate_set
from swarm_forage.model.layout import register_arena
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario


@pytest.mark.parametrize("setting", SETTINGS, ids=list(SETTINGS))
@pytest.mark.parametrize("policy", PAPER_POLICIES)
def test_kernel_and_mesa_model_agree_step_for_step(policy, setting):
    scenario = ForagingScenario(policy=policy, **SETTINGS[setting])
    result = compare(scenario, seed=2013)
    assert result.identical, result.mismatches
    assert result.kernel_runs["reward"].abs().sum() > 0  # rewards were earned and summed alike


@pytest.mark.parametrize(
    "extra",
    [{"puck_placement": "random"}, {"global_t": True}, {"repulsion_mm": 0.0}],
    ids=["random-pucks", "global-t", "no-repulsion"],
)
def test_options_keep_the_drivers_in_step(extra):
    scenario = ForagingScenario(policy="boltzmann", runs=3, steps_per_run=1000, **extra)
    result = compare(scenario, seed=5)
    assert result.identical, result.mismatches


def test_check_policy_passes_for_a_paper_policy_and_reports_what_it_compared():
    results = check_policy("epsilon-greedy", settings={"small": {"runs": 2, "steps_per_run": 300}})
    assert len(results) == 1 and results[0].identical
    assert list(results[0].mesa_runs["run"]) == [1, 2]


def test_different_seeds_give_different_trajectories():
    scenario = ForagingScenario(policy="fifo-list", runs=2, steps_per_run=500)
    a = simulate_set(scenario, 1, trace_every=10)
    b = simulate_set(scenario, 2, trace_every=10)
    assert not np.array_equal(a.trace, b.trace)
    assert np.array_equal(a.trace, simulate_set(scenario, 1, trace_every=10).trace)


def test_a_large_swarm_on_a_generated_arena_agrees_too():
    """Fifty robots: repulsion scans the grid (not every robot) in both drivers."""
    register_arena("test-open-30", Arena.open_field(30, 30, home=4, pucks=40, spread_starts=50))
    scenario = ForagingScenario(
        policy="adaptive-pursuit",
        map="test-open-30",
        robots=50,
        pucks=40,
        runs=2,
        steps_per_run=300,
    )
    result = compare(scenario, seed=8)
    assert result.identical, result.mismatches


def test_per_policy_kernels_with_the_readings_compiled_in_agree_with_the_mesa_model(monkeypatch):
    """``SWARM_FORAGE_ENGINES=per-policy``: the batch kernel runs an engine of its own, the set's
    readings R4-R6 constants in it and no Mesa turn (``model.engine.kernel_engine``), while the
    Mesa model runs the policy's engine for both drivers, which reads them. With all three
    away from their defaults the two agree step for step, and the set is the shared engine's to
    the last number; and the constants are the set's (results cannot show that they are in)."""
    from swarm_forage.model import rules
    from swarm_forage.model.engine import TURN, Readings, engine, kernel_engine, output
    from swarm_forage.model.setup import readings

    flipped = {
        "reward_timing": "grabbing-deposit",
        "repulsion_learning": "skipped",
        "available_actions": "free",
    }
    scenario = ForagingScenario(policy="greedy", runs=3, steps_per_run=1000, **flipped)
    default = ForagingScenario(policy="greedy", runs=3, steps_per_run=1000)
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "shared")
    shared = simulate_set(scenario, 7, trace_every=5, events=True)
    assert not shared.runs.equals(simulate_set(default, 7).runs)  # the readings matter here
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "per-policy")
    result = compare(scenario, seed=7)
    assert result.identical, result.mismatches
    own = simulate_set(scenario, 7, trace_every=5, events=True)
    assert own.runs.equals(shared.runs) and own.events.equals(shared.events)
    assert np.array_equal(own.trace, shared.trace) and np.array_equal(own.q, shared.q)
    kernel = KernelSet(scenario, 7).engine
    assert kernel is kernel_engine("greedy", readings(scenario))  # what the kernel runs
    assert kernel.advance is not kernel_engine("greedy", readings(default)).advance
    assert kernel.advance is not engine("greedy").advance
    # each reading rule is called by its template, and bound there to the set's value
    act = kernel.robot_step.py_func.__globals__["act"]
    binds = {
        "pays_in_mode": (rules.reward, act.py_func.__globals__["reward"]),
        "learns_repelled": (rules.learn, kernel.learn),
        "chooses_free_only": (rules.decide, kernel.decide),
    }
    assert tuple(binds) == Readings._fields
    for name, (template, bound) in binds.items():
        assert name in getattr(template, "py_func", template).__code__.co_names
        reader = bound.py_func.__globals__[name]
        assert reader.py_func.__globals__["READING"] is getattr(readings(scenario), name)
    # and the kernel's loop holds no turn: asked for one, it says -1 and does nothing
    play = kernel.advance.py_func.__globals__["play_round"]
    assert kernel.advance.py_func.__globals__["TURNS"] is play.py_func.__globals__["TURNS"] is False
    out = output(scenario.robots)
    out.command[:] = (TURN, 0)
    assert KernelSet(scenario, 7).play(out) == -1


def reading_cases() -> list[tuple[str, str, str]]:
    """Every choice of every reading but its default, with the policies it is run under: a
    policy's own reading under each policy that declares it, a scenario reading under all nine
    (each policy's rule changes with ``available_actions``; the others change the step)."""
    cases = []
    for name, param in PARAMETERS.items():
        if not param.reading:
            continue
        readers = [p for p in PAPER_POLICIES if param in get_policy(p).PARAMS]
        for choice in param.choices:
            if choice != param.default:
                cases += [(name, choice, p) for p in (readers or PAPER_POLICIES)]
    return cases


READING_CASES = reading_cases()


@pytest.mark.parametrize(
    ("name", "choice", "policy"), READING_CASES, ids=["-".join(c) for c in READING_CASES]
)
def test_every_reading_keeps_the_drivers_in_step(name, choice, policy):
    # two time-steps a move: the temperature clock's time-steps and decisions differ
    scenario = ForagingScenario(
        policy=policy, runs=2, steps_per_run=1200, move_steps=2, **{name: choice}
    )
    result = compare(scenario, seed=7)
    assert result.identical, result.mismatches
    assert result.kernel_runs["reward"].abs().sum() > 0
