"""The RL environments are the model's task: the same seed gives ForagingModel's runs exactly.

PolicyAgents (the built-in policies playing through the AEC API) reproduce the model's per-run
metrics and final Q-tables, policy tables and memories, for all nine policies; the parallel
environment is the AEC round in one call; and seeds build the same Generator everywhere.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.seeding import np_random

from swarm_forage.agents.policies import PAPER_POLICIES, get_policy
from swarm_forage.envs import foraging_v0
from swarm_forage.envs.policy_agent import play_set
from swarm_forage.model import ForagingModel
from swarm_forage.model.check import SETTINGS
from swarm_forage.model.scenario import PARAMETERS


def model_set(policy: str, seed: int, **params):
    model = ForagingModel(policy=policy, rng=seed, collect_steps=False, **params)
    return model.run_set(), model


def assert_same_set(policy: str, seed: int, env_params: dict, model_params: dict) -> None:
    runs, agents = play_set(policy, seed, **env_params)
    expected, model = model_set(policy, seed, **model_params)
    assert runs.equals(expected), f"per-run metrics differ:\nenv:\n{runs}\nmodel:\n{expected}"
    names = sorted(agents, key=lambda a: agents[a].index)
    for name, mine, theirs in (
        ("Q-tables", np.stack([agents[a].q for a in names]), model.q),
        ("policy tables", np.stack([agents[a].table for a in names]), model.tables),
        ("policy memories", np.stack([agents[a].memory for a in names]), model.memories),
    ):
        assert np.array_equal(mine, theirs), f"{name} differ"
    assert expected["reward"].abs().sum() > 0 and len(expected) == model.scenario.runs


@pytest.mark.parametrize("policy", PAPER_POLICIES)
def test_policy_agents_on_the_aec_env_give_the_models_runs(policy):
    assert_same_set(policy, 2013, SETTINGS["default"], SETTINGS["default"])


@pytest.mark.parametrize("policy", ["fifo-list", "adaptive-pursuit"])
def test_a_crowded_second_map_agrees_too(policy):
    assert_same_set(policy, 11, SETTINGS["second"], SETTINGS["second"])


@pytest.mark.parametrize(
    ("env_extra", "model_extra"),
    [
        ({"puck_placement": "random"}, {"puck_placement": "random"}),
        ({"global_t": True}, {"global_t": True}),
        ({"repulsion": False}, {"repulsion_mm": 0.0}),
        ({"move_steps": 3}, {"move_steps": 3}),
        ({"max_cycles": 400}, {"steps_per_run": 400}),
    ],
    ids=["random-pucks", "global-t", "no-repulsion", "move-steps", "max-cycles"],
)
def test_options_keep_env_and_model_in_step(env_extra, model_extra):
    base = {"runs": 3, "steps_per_run": 1200}
    env_params = {**base, **env_extra}
    if "max_cycles" in env_extra:
        del env_params["steps_per_run"]
    assert_same_set("boltzmann", 5, env_params, {**base, **model_extra})


def test_another_seed_gives_other_runs():
    a, _ = play_set("epsilon-greedy", 1, runs=2, steps_per_run=800)
    b, _ = play_set("epsilon-greedy", 2, runs=2, steps_per_run=800)
    assert not a.equals(b)


def test_a_seed_builds_one_generator_in_gymnasium_numpy_mesa_and_the_envs():
    seed = 2013
    state = np.random.default_rng(seed).bit_generator.state
    assert np_random(seed)[0].bit_generator.state == state
    # the default map's pucks are fixed: nothing is drawn before the first round
    assert ForagingModel(rng=seed).rng.bit_generator.state == state
    env = foraging_v0.env()
    env.reset(seed=seed)
    assert env.np_random.bit_generator.state == state
    parallel = foraging_v0.parallel_env()
    parallel.reset(seed=seed)
    assert parallel.np_random.bit_generator.state == state


def test_draws_through_the_compiled_handle_advance_numpys_generator():
    """The environments' compiled calls draw from the Generator's own state (steps.generator)."""
    env = foraging_v0.env(robots=3, repulsion=False)  # no repulsion: no tie draws
    env.reset(seed=3)
    twin = np.random.default_rng(3)
    _ = env.agent_selection  # the first selection: the round's shuffle, two draws for 3 robots
    twin.random(2)
    assert env.np_random.bit_generator.state == twin.bit_generator.state
    assert env.np_random.random() == twin.random()  # and numpy goes on from there


def test_the_parallel_env_is_the_aec_round_given_the_same_actions():
    aec = foraging_v0.env(steps_per_run=3000, puck_placement="random")
    parallel = foraging_v0.parallel_env(steps_per_run=3000, puck_placement="random")
    aec.reset(seed=9)
    parallel.reset(seed=9)
    plan = np.random.default_rng(0).integers(0, 4, (3000, 3))
    rounds = 0
    while parallel.agents:
        actions = dict(zip(parallel.agents, plan[rounds].tolist(), strict=True))
        observations, rewards, _, truncations, infos = parallel.step(actions)
        for _ in range(3):
            agent = aec.agent_selection
            aec.step(actions[agent])
            assert aec.rewards[agent] == rewards[agent]
            for said in ("action", "repelled", "event"):  # what each did, said alike
                assert aec.infos[agent][said] == infos[agent][said], said
        for agent in observations:
            assert np.array_equal(aec.observe(agent), observations[agent])
        rounds += 1
    assert rounds == 3000 or not all(truncations.values())
    assert all(aec.terminations.values()) or all(aec.truncations.values())
    np.testing.assert_equal(infos["robot_0"]["metrics"], aec.infos["robot_0"]["metrics"])
    # and the set's own counts alike, repulsions too: a repelled move is counted as one, no other
    tallies = [env.unwrapped.task.sim.floor.tally for env in (aec, parallel)]
    np.testing.assert_array_equal(tallies[0], tallies[1])


def env_reading_cases() -> list[tuple[str, str, str]]:
    """Every reading's every other choice, under one policy that reads it: a policy's own
    reading under its first reader, a scenario reading under a policy with bookkeeping (the
    learner's readings reach ``PolicyAgent``'s own choose and learn)."""
    cases = []
    bookkeepers = ["fifo-list", "rmax", "adaptive-pursuit"]
    for name, param in PARAMETERS.items():
        if not param.reading:
            continue
        readers = [p for p in PAPER_POLICIES if param in get_policy(p).PARAMS]
        for k, choice in enumerate(c for c in param.choices if c != param.default):
            if readers:
                policy = readers[k % len(readers)]
            else:
                policy = bookkeepers[len(cases) % len(bookkeepers)]
            cases.append((name, choice, policy))
    return cases


ENV_READINGS = env_reading_cases()


@pytest.mark.parametrize(
    ("name", "choice", "policy"), ENV_READINGS, ids=["-".join(c) for c in ENV_READINGS]
)
def test_every_reading_keeps_env_and_model_in_step(name, choice, policy):
    params = {"runs": 2, "steps_per_run": 1200, "move_steps": 2, name: choice}
    assert_same_set(policy, 9, params, params)
