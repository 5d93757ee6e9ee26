"""The environments pass PettingZoo's and Gymnasium's own suites, are deterministic under a seed,
refuse bad input with one clear sentence, and always observe inside their spaces."""

from __future__ import annotations

import functools
import inspect
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)

from swarm_forage.envs import foraging_v0
from swarm_forage.envs.policy_agent import PolicyAgent
from swarm_forage.envs.single import SingleRobotEnv
from swarm_forage.errors import UsageError
from swarm_forage.model.state import ROUND
from swarm_forage.visualization.render import Renderer
from tests.conftest import read_at_run_time

MODES = [
    {"observation": "state"},
    {"observation": "local", "view": 5},
    {"observation": "state", "defer_selection": True},
]


# PettingZoo warns of an observation of all zeros, often a bug; here it is a true one: a robot
# on open floor, not carrying, sees no wall, puck, robot or home in its local view, and the
# state (x, z, G) of a robot in cell (0, 0) without a puck is (0, 0, 0).
ALL_ZEROS_IS_TRUE = pytest.mark.filterwarnings(
    "ignore:Observation numpy array is all zeros:UserWarning"
)


@ALL_ZEROS_IS_TRUE
@pytest.mark.parametrize("options", MODES, ids=["state", "local", "deferred"])
def test_pettingzoo_api_test(options):
    env = foraging_v0.env(**options, steps_per_run=900)
    api_test(env, num_cycles=1000)


@ALL_ZEROS_IS_TRUE
@pytest.mark.parametrize("observation", ["state", "local"])
def test_pettingzoo_parallel_api_test(observation):
    parallel_api_test(foraging_v0.parallel_env(observation=observation), num_cycles=1000)


def test_pettingzoo_render_test():
    render_test(foraging_v0.env)


def test_pettingzoo_max_cycles_test():
    max_cycles_test(foraging_v0)


def test_pettingzoo_seed_tests():
    seed_test(functools.partial(foraging_v0.env, puck_placement="random"), num_cycles=300)
    parallel_seed_test(functools.partial(foraging_v0.parallel_env, puck_placement="random"))


def same(a, b) -> bool:
    """Equal, arrays and NaN too (a run's ``policy_gauge`` is NaN when no learner reports)."""
    try:
        np.testing.assert_equal(a, b)
    except AssertionError:
        return False
    return True


def aec_trace(seed: int, steps: int, **params) -> list:
    """Every agent-step's (agent, observation, reward, termination, truncation, info)."""
    env = foraging_v0.env(puck_placement="random", steps_per_run=300, **params)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 4, steps).tolist()
    trace = []
    while len(trace) < steps:
        for agent in env.agent_iter():
            observation, reward, terminated, truncated, info = env.last()
            trace.append((agent, observation, reward, terminated, truncated, info))
            env.step(None if terminated or truncated else actions[len(trace) - 1])
            if len(trace) == steps:
                break
        else:
            env.reset()
    return trace


def parallel_trace(seed: int, rounds: int, **params) -> list:
    env = foraging_v0.parallel_env(puck_placement="random", steps_per_run=300, **params)
    trace = [env.reset(seed=seed)]
    actions = np.random.default_rng(seed).integers(0, 4, (rounds, env.max_num_agents))
    for k in range(rounds):
        trace.append(env.step(dict(zip(env.agents, actions[k].tolist(), strict=True))))
        if not env.agents:
            trace.append(env.reset())
    return trace


def test_a_seed_fixes_a_thousand_steps_of_observations_rewards_and_infos():
    """PettingZoo 1.27's parallel_seed_test stops after one step; this goes on, across resets."""
    first, again, other = aec_trace(4, 1000), aec_trace(4, 1000), aec_trace(5, 1000)
    assert sum(step[3] or step[4] for step in first) >= 3  # episodes ended and restarted
    assert same(first, again)
    assert not same(first, other)
    local = aec_trace(4, 1000, observation="local")
    assert same(local, aec_trace(4, 1000, observation="local"))
    assert same(parallel_trace(4, 1000), parallel_trace(4, 1000))
    assert not same(parallel_trace(4, 1000), parallel_trace(6, 1000))


def test_deferred_selection_changes_nothing_for_agents_that_do_not_draw():
    assert same(aec_trace(8, 2000), aec_trace(8, 2000, defer_selection=True))


def test_gymnasium_check_env_on_the_single_robot_env():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Gymnasium's checker warns where it is unhappy
        check_env(gymnasium.make("swarm_forage/SingleRobot-v0", others="greedy").unwrapped)
        local = {"others": "adaptive-pursuit", "observation": "local"}
        check_env(gymnasium.make("swarm_forage/SingleRobot-v0", **local).unwrapped)


def test_the_single_robot_envs_generator_is_its_swarms_to_read_and_to_set():
    """SingleRobotEnv.np_random: the AEC env's one Generator, which the other robots draw
    from too; setting it (as Gymnasium's wrappers may) sets it there."""
    env = SingleRobotEnv(others="greedy", steps_per_run=50)
    env.reset(seed=4)
    assert isinstance(env.np_random, np.random.Generator) and env.np_random is env.aec.np_random
    mine = np.random.default_rng(9)
    env.np_random = mine
    assert env.np_random is mine and env.aec.np_random is mine


def test_the_single_robot_envs_others_learn_and_are_fresh_after_a_seed():
    env = SingleRobotEnv(others="epsilon-greedy", epsilon=0.3, steps_per_run=400)

    def episode(seed: int | None) -> list[float]:
        env.reset(seed=seed)
        rewards, done = [], False
        while not done:
            _, reward, terminated, truncated, info = env.step(len(rewards) % 4)
            rewards.append(reward)
            done = terminated or truncated
        assert truncated and "metrics" in info and isinstance(reward, float)
        return rewards

    first = episode(1)
    others = env.others.values()
    assert {agent.params.epsilon for agent in others} == {0.3}
    assert all(np.abs(agent.q).sum() > 0 for agent in others)  # they learned
    with pytest.raises(UsageError, match="call reset"):
        env.step(0)
    assert episode(None) != first  # the next run: they go on from what they learned
    assert episode(1) == first  # a new set: they start afresh, and the seed fixes everything


@pytest.mark.parametrize("observation", ["state", "local"])
def test_observations_lie_in_their_spaces_over_a_long_random_rollout(observation):
    env = foraging_v0.env(observation=observation, steps_per_run=500, puck_placement="random")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    seen, steps, episodes = set(), 0, 0
    while steps < 20_000:
        for agent in env.agent_iter():
            observation_, _, terminated, truncated, _ = env.last()
            assert observation_ in env.observation_space(agent), observation_
            seen.add(observation_.tobytes())
            env.step(None if terminated or truncated else int(rng.integers(4)))
            steps += 1
        env.reset()
        episodes += 1
    assert len(seen) > 100 and episodes > 10  # it went places, over many episodes
    parallel = foraging_v0.parallel_env(observation=observation, steps_per_run=500)
    observations, _ = parallel.reset(seed=0)
    for _ in range(3000):
        if not parallel.agents:
            observations, _ = parallel.reset()
        for agent, value in observations.items():
            assert value in parallel.observation_space(agent)
        actions = {a: int(rng.integers(4)) for a in parallel.agents}
        observations, *_ = parallel.step(actions)


def test_the_local_view_shows_walls_pucks_robots_and_home_around_the_robot(tmp_path):
    arena = tmp_path / "tiny.txt"
    arena.write_text("#####\n#P..#\n#RS.#\n#H..#\n#####\n")
    env = foraging_v0.env(map=str(arena), robots=2, pucks=1, observation="local", view=3)
    env.reset(seed=0)
    view = env.observe("robot_0")  # robot_0 at the R cell (x=1, z=2), robot_1 east of it
    walls, pucks, robots, home, carrying = view
    assert view.shape == (5, 3, 3) and view.dtype == np.float32
    assert walls[:, 0].tolist() == [1, 1, 1] and walls[:, 1:].sum() == 0  # the west wall
    assert pucks.tolist() == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]  # north of it
    assert robots.tolist() == [[0, 0, 0], [0, 0, 1], [0, 0, 0]]  # the other, east
    assert home.tolist() == [[0, 0, 0], [0, 1, 0], [0, 1, 0]]  # its own cell and south
    assert carrying.sum() == 0
    assert env.render() is None  # no render_mode given
    text = foraging_v0.env(map=str(arena), robots=2, pucks=1, render_mode="ansi")
    text.reset(seed=0)
    assert text.render().splitlines() == [
        *("#####", "#P..#", "#01.#", "#H..#", "#####"),
        "carrying a puck: none",  # under the map: who carries a puck
    ]
    text.unwrapped.task.sim.swarm.carrying[:] = 1
    assert text.render().splitlines()[5] == "carrying a puck: robot_0, robot_1"
    # every robot is marked by its number: three of them, each a row of the (robots, 2) pos
    crowd = foraging_v0.env(map=str(arena), robots=3, pucks=1, render_mode="ansi")
    crowd.reset(seed=0)
    swarm = crowd.unwrapped.task.sim.swarm
    shown = crowd.render().splitlines()[:5][::-1]  # the map's rows, z = 0 first
    assert sorted(shown[z][x] for x, z in swarm.pos) == ["0", "1", "2"]


def test_rgb_array_is_the_projects_renderer():
    env = foraging_v0.env(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(9):
        env.step(0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (20 * 16, 20 * 16, 3)
    assert np.array_equal(frame, Renderer.for_sim(env.task.sim).draw(env.task.sim))


def test_rewards_infos_and_the_end_of_an_episode():
    env = foraging_v0.env(max_cycles=5)
    env.reset(seed=0)
    assert all(env.infos[a] == {} for a in env.agents if a != env.agent_selection)
    info = env.infos[env.agent_selection]
    assert set(info) == {"repulsion", "sight"} and info["sight"].shape == (4, 3)
    agent = env.agent_selection
    env.step(1)
    assert set(env.infos[agent]) == {"action", "repelled", "event"}
    assert env.infos[agent]["action"] == (info["repulsion"] if info["repulsion"] >= 0 else 1)
    assert list(env.rewards.values()).count(0.0) >= 2  # only the robot that moved is rewarded
    for _agent in env.agent_iter():
        _, _, terminated, truncated, info = env.last()
        env.step(None if terminated or truncated else 0)
    assert info["metrics"]["steps"] == 5 and truncated and not terminated
    assert env.agents == []


def test_bad_actions_and_calls_out_of_order_get_one_clear_sentence():
    env = foraging_v0.env(max_cycles=2)
    with pytest.raises(UsageError, match=r"call reset\(\) before step\(\)"):
        env.step(0)
    with pytest.raises(UsageError, match="before observe"):
        env.observe("robot_0")
    env.reset(seed=0)
    agent = env.agent_selection
    for bad, says in [
        (4, r"must be 0-3 \(NORTH, SOUTH, EAST, WEST\), not 4$"),
        (7, "must be 0-3 .*, not 7$"),
        (-1, "must be 0-3 .*, not -1$"),
        (1.5, r"must be an integer .*, not 1.5 \(float\)$"),
        ("NORTH", r"must be an integer .*, not 'NORTH' \(str\)$"),
        (None, r"must be an integer .*, not None \(NoneType\)$"),
        (True, "must be an integer .*, not True"),
        (np.array([0, 1]), "must be an integer"),
    ]:
        with pytest.raises(UsageError, match=f"^{agent}'s action {says}"):
            env.step(bad)
    env.step(np.int32(2))  # numpy integers, 0-d arrays and arrays of one are fine
    env.step(np.array(3))
    env.step(np.array([1], dtype=np.uint8))  # as a MultiDiscrete space's sample gives it
    for _agent in env.agent_iter():
        _, _, terminated, truncated, _ = env.last()
        if terminated or truncated:
            with pytest.raises(UsageError, match="episode is over: step it with None"):
                env.step(0)
            env.step(None)
        else:
            env.step(0)
    with pytest.raises(UsageError, match="the episode is over: call reset"):
        env.step(0)
    parallel = foraging_v0.parallel_env()
    with pytest.raises(UsageError, match="call reset"):
        parallel.step({})
    parallel.reset(seed=0)
    with pytest.raises(UsageError, match=r"^no action for robot_2 \("):
        parallel.step({"robot_0": 0, "robot_1": 0})
    with pytest.raises(UsageError, match=r"^no action for robot_0, robot_2 \("):  # every one
        parallel.step({"robot_1": 0})
    with pytest.raises(UsageError, match=r"^robot_9 is not an agent"):
        parallel.step({"robot_0": 0, "robot_1": 0, "robot_2": 0, "robot_9": 0})
    with pytest.raises(UsageError, match=r"^robot_8, robot_9 are not agents of this episode$"):
        parallel.step({"robot_0": 0, "robot_1": 0, "robot_2": 0, "robot_9": 0, "robot_8": 0})
    with pytest.raises(UsageError, match="robot_1's action must be 0-3"):
        parallel.step({"robot_0": 0, "robot_1": 7, "robot_2": 0})


@pytest.mark.parametrize(
    ("params", "says"),
    [
        ({"robots": 0}, "robots"),
        ({"wander": 1}, "unknown parameter 'wander'"),
        ({"map": "nowhere"}, "map 'nowhere' not found"),
        ({"observation": "pixels"}, "observation must be one of state, local"),
        ({"observation": "local", "view": 4}, "view = 4 must be odd"),
        ({"repulsion": False, "repulsion_mm": 200}, "not both"),
        ({"max_cycles": 10, "steps_per_run": 10}, "not both"),
        ({"max_cycles": 0}, "max_cycles = 0"),
        ({"render_mode": "window"}, "render_mode must be one of"),
        ({"rng": 3}, r"reset\(seed=...\)"),
        ({"repulsion": "yes"}, "repulsion must be True or False, not 'yes'"),
        ({"max_cycles": 2.5}, "max_cycles must be a whole number of rounds, not 2.5"),
        ({"max_cycles": True}, "max_cycles must be a whole number of rounds, not True"),
        ({"max_cycles": 5, "move_steps": "many"}, "move_steps"),
        ({"observation": "local", "view": 3.0}, "view must be an odd whole number of cells"),
    ],
)
def test_parameters_go_through_the_models_names_and_checks(params, says):
    with pytest.raises(UsageError, match=says):
        foraging_v0.env(**params)


def test_what_needs_an_episode_before_reset_is_one_line_saying_to_reset():
    aec = foraging_v0.env(render_mode="rgb_array")
    with pytest.raises(UsageError, match=r"^call reset\(\) before robot_state\(\)$"):
        aec.robot_state("robot_0")
    with pytest.raises(UsageError, match=r"^call reset\(\) before render\(\)$"):
        aec.render()
    parallel = foraging_v0.parallel_env(render_mode="rgb_array")
    with pytest.raises(UsageError, match=r"^call reset\(\) before render\(\)$"):
        parallel.render()
    assert foraging_v0.parallel_env().render() is None  # no render mode: nothing to draw
    parallel.reset(seed=1)
    with pytest.raises(UsageError, match=r"^actions must be a dict of agent -> action, not \[0"):
        parallel.step([0, 0, 0])


@pytest.mark.parametrize("seed", [-1, True, 2.0, "7"])
def test_a_seed_that_is_not_a_whole_number_from_0_is_one_line(seed):
    with pytest.raises(UsageError, match=r"^seed must be a whole number >= 0, not "):
        foraging_v0.env().reset(seed=seed)
    foraging_v0.env().reset(seed=0)  # 0 is one


def test_a_generator_is_drawn_before_reset_and_only_a_numpy_one_may_replace_it():
    env = foraging_v0.env()
    assert isinstance(env.np_random, np.random.Generator)  # asked before any reset
    with pytest.raises(UsageError, match=r"^np_random must be a numpy Generator, not int$"):
        env.np_random = 5
    with pytest.raises(UsageError, match="name the other robots' policy with others="):
        SingleRobotEnv(policy="greedy")


def test_policy_agents_refuse_what_is_not_theirs():
    env = foraging_v0.env()
    with pytest.raises(UsageError, match="robots is the environment's parameter"):
        PolicyAgent("greedy", env, "robot_0", robots=4)
    with pytest.raises(UsageError, match="unknown policy"):
        PolicyAgent("cunning", env, "robot_0")
    with pytest.raises(UsageError, match="'robot_7' is not an agent"):
        PolicyAgent("greedy", env, "robot_7")
    with pytest.raises(UsageError, match="epsilon"):
        PolicyAgent("epsilon-greedy", env, "robot_0", epsilon=2.0)
    env.reset(seed=0)
    agent = PolicyAgent("greedy", env, "robot_0")
    if env.agent_selection != "robot_0":
        with pytest.raises(UsageError, match="turn, not robot_0's"):
            agent.play(env)


@pytest.mark.parametrize("sets_before", [0, 2])
def test_a_policy_agent_keeps_tables_given_before_its_first_set_and_starts_the_next_afresh(
    sets_before,
):
    """PolicyAgent: its tables (``q``, ``table``, ``memory``) start as its policy starts a set,
    and again at each new set (a seeded reset); values put in them before its first play are
    kept (a warm start), not wiped by the first set, whatever sets the environment played
    before the agent was made."""
    env = foraging_v0.env(steps_per_run=30)
    for seed in range(sets_before):
        env.reset(seed=10 + seed)
    agents = {a: PolicyAgent("greedy", env, a) for a in env.possible_agents}
    for agent in agents.values():
        agent.q[:] = 5.0

    def play_episode(seed: int) -> None:
        env.reset(seed=seed)
        for name in env.agent_iter():
            agents[name].play(env)

    play_episode(0)
    for agent in agents.values():
        assert 0.95 < (agent.q == 5.0).mean() < 1  # kept, but for what it learned
    play_episode(1)  # a seeded reset: a new set
    for agent in agents.values():
        assert not (agent.q == 5.0).any() and (agent.q == 0.0).mean() > 0.95


CONSTRUCTORS = [foraging_v0.env, foraging_v0.parallel_env, SingleRobotEnv]


@pytest.mark.parametrize("make", CONSTRUCTORS, ids=["aec", "parallel", "single"])
def test_every_environment_takes_the_same_options_and_shows_them(make):
    from dataclasses import fields

    from swarm_forage.envs.options import EnvOptions

    target = make if isinstance(make, type) else type(make())
    shown = inspect.signature(target).parameters
    for field in fields(EnvOptions):
        assert shown[field.name].default == field.default, field.name
    given = {"render_mode": "ansi", "observation": "local", "view": 5, "repulsion": False}
    env = make(**given, max_cycles=20, robots=2)
    task = (env.aec if isinstance(env, SingleRobotEnv) else env).task
    assert task.options == EnvOptions(**given, max_cycles=20)
    assert env.render_mode == "ansi" and task.view == 5 and task.robots == 2
    assert task.scenario.repulsion_mm == 0 and task.scenario.steps_per_run == 20
    with pytest.raises(UsageError, match="view = 4 must be odd"):
        make(observation="local", view=4)
    with pytest.raises(UsageError, match="render_mode must be one of"):
        make(render_mode="window")


@pytest.mark.parametrize("make", CONSTRUCTORS, ids=["aec", "parallel", "single"])
def test_every_environment_renders_each_mode_alike(make, capsys):
    """render(): rgb_array is the project's renderer's frame, ansi the text map, human prints
    that text (as reset and step do too) and returns None, in each environment. Each mode is
    given as text read at run time (equal to the name, another object): compared as text."""
    shown = {}
    for mode in ("rgb_array", "ansi", "human"):
        env = make(render_mode=read_at_run_time(mode), max_cycles=50)
        env.reset(seed=3)
        shown[mode] = env.render()
        task = (env.aec if isinstance(env, SingleRobotEnv) else env).task
    frame = Renderer.for_sim(task.sim).draw(task.sim)
    assert isinstance(shown["rgb_array"], np.ndarray)
    assert np.array_equal(shown["rgb_array"], frame)
    assert shown["ansi"] == task.text() and shown["human"] is None
    assert capsys.readouterr().out.endswith(f"{task.text()}\n")  # the last text printed


@pytest.mark.parametrize("missing", ["pettingzoo", "gymnasium"])
def test_without_the_rl_extras_the_envs_say_what_to_install(missing):
    """An install without `[rl]`: importing the environments names the missing package and
    the install command, in one line, rather than failing deep inside."""
    probe = f"import sys; sys.modules[{missing!r}] = None; import swarm_forage.envs"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    last = done.stderr.strip().splitlines()[-1]
    assert done.returncode == 1
    assert last == (
        f"ModuleNotFoundError: swarm_forage.envs needs {missing}: pip install 'swarm-forage[rl]'"
    )


@pytest.mark.parametrize("make", CONSTRUCTORS, ids=["aec", "parallel", "single"])
def test_only_human_mode_prints_and_it_prints_the_map_at_reset(make, capsys):
    """render_mode="human" shows the text map as reset starts an episode (Gymnasium's rule:
    human rendering happens in reset and step, unasked); the other modes print nothing. A mode
    read at run time (a config file's, not the interned literal) is the same mode."""
    for mode in (None, "rgb_array", "ansi", "human", read_at_run_time("human")):
        env = make(render_mode=mode, max_cycles=50)
        capsys.readouterr()
        env.reset(seed=3)
        printed = capsys.readouterr().out
        task = (env.aec if isinstance(env, SingleRobotEnv) else env).task
        if mode == "human":  # the text map (the single env's reset then plays the others)
            alone = not isinstance(env, SingleRobotEnv)
            assert printed == f"{task.text()}\n" if alone else "carrying a puck" in printed
        else:
            assert printed == "", mode


@pytest.mark.parametrize("human", ["human", read_at_run_time("human")], ids=["literal", "read"])
def test_human_mode_prints_the_map_once_a_round_after_its_last_robot(capsys, human):
    """Stepping in human mode shows the arena as each round closes: the AEC env after the
    round's last robot (not after each robot), the parallel env after each of its rounds."""
    env = foraging_v0.env(render_mode=human, robots=3, max_cycles=50)
    env.reset(seed=3)
    for _ in range(2):  # two rounds
        for k in range(3):
            capsys.readouterr()
            env.step(0)
            printed = capsys.readouterr().out
            assert printed == (f"{env.task.text()}\n" if k == 2 else ""), k
    parallel = foraging_v0.parallel_env(render_mode=human, robots=3, max_cycles=50)
    parallel.reset(seed=3)
    capsys.readouterr()
    parallel.step(dict.fromkeys(parallel.agents, 0))
    assert capsys.readouterr().out == f"{parallel.task.text()}\n"


def test_a_round_closes_after_its_last_robot_however_large_the_swarm():
    """The AEC env closes a round (the clock ticks) after the round's last robot has moved,
    for a swarm of any size: 260 robots, 3 rounds, each robot stepped 3 times and then once
    with None."""
    env = foraging_v0.env(robots=260, max_cycles=3)
    env.reset(seed=1)
    moves = dict.fromkeys(env.agents, 0)
    for agent in env.agent_iter(max_iter=2000):
        *_, terminated, truncated, _ = env.last()
        moves[agent] += 1
        env.step(None if terminated or truncated else 0)
    assert set(moves.values()) == {3 + 1}
    assert int(env.task.sim.floor.clock[ROUND]) == 3


@pytest.mark.parametrize("move_steps", [1, 3])
def test_max_cycles_is_the_rounds_of_an_episode_whatever_a_move_takes(move_steps):
    """max_cycles rounds: steps_per_run = max_cycles * move_steps time-steps, and an episode
    of the parallel env is truncated after max_cycles rounds."""
    for make in CONSTRUCTORS:
        env = make(max_cycles=7, move_steps=move_steps, robots=2)
        task = (env.aec if isinstance(env, SingleRobotEnv) else env).task
        assert task.scenario.steps_per_run == 7 * move_steps
    env = foraging_v0.parallel_env(max_cycles=7, move_steps=move_steps, robots=2)
    env.reset(seed=0)
    rounds = 0
    while env.agents:
        *_, truncations, _ = env.step({a: 0 for a in env.agents})
        rounds += 1
    assert rounds == 7 and all(truncations.values())


def test_a_policy_agent_sets_the_learners_parameters_and_no_others():
    from swarm_forage.model.declarations import SCENARIO_PARAMS

    learner = {p.name for p in SCENARIO_PARAMS if p.learner}
    # the Q-update's and its clock's; which moves it learns from and chooses among (R5, R6)
    assert learner == {"alpha", "gamma", "global_t", "repulsion_learning", "available_actions"}
    env = foraging_v0.env()
    for param in SCENARIO_PARAMS:
        if param.name == "policy":
            continue  # PolicyAgent's own first argument
        value = {"map": "default"}.get(param.name, param.default)
        if param.learner:
            agent = PolicyAgent("greedy", env, "robot_0", **{param.name: value})
            assert getattr(agent.scenario, param.name) == value
        else:
            with pytest.raises(UsageError, match=f"{param.name} is the environment's parameter"):
                PolicyAgent("greedy", env, "robot_0", **{param.name: value})
    assert PolicyAgent("greedy", env, "robot_0", alpha=0.3).scenario.alpha == 0.3


# --- how an episode ends: exactly one of termination and truncation ------------------------

CORRIDOR = "RP..\n"  # one robot at home (R), its puck one cell east: a run it soon wins


@pytest.fixture
def corridor(tmp_path) -> dict:
    path = tmp_path / "corridor.txt"
    path.write_text(CORRIDOR)
    return {"map": str(path), "robots": 1, "pucks": 1}


def aec_ending(**params) -> tuple[dict, dict]:
    env = foraging_v0.env(**params)
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    terminations, truncations = {}, {}
    for agent in env.agent_iter():
        _, _, terminated, truncated, _ = env.last()
        if terminated or truncated:
            terminations[agent], truncations[agent] = terminated, truncated
            env.step(None)
        else:
            env.step(int(rng.integers(4)))
    return terminations, truncations


def parallel_ending(**params) -> tuple[dict, dict]:
    env = foraging_v0.parallel_env(**params)
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    while env.agents:
        actions = {agent: int(rng.integers(4)) for agent in env.agents}
        _, _, terminations, truncations, _ = env.step(actions)
    return terminations, truncations


def single_ending(**params) -> tuple[dict, dict]:
    env = SingleRobotEnv(**params)
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
    return {"robot_0": terminated}, {"robot_0": truncated}


@pytest.mark.parametrize("ending", [aec_ending, parallel_ending, single_ending])
def test_a_won_run_terminates_and_is_not_truncated(ending, corridor):
    terminations, truncations = ending(**corridor)
    assert terminations == {"robot_0": True} and truncations == {"robot_0": False}


@pytest.mark.parametrize("ending", [aec_ending, parallel_ending, single_ending])
def test_a_spent_budget_truncates_and_does_not_terminate(ending, corridor):
    # one round: the puck cannot be picked up and carried home in a single move
    terminations, truncations = ending(**corridor, max_cycles=1)
    assert terminations == {"robot_0": False} and truncations == {"robot_0": True}


@pytest.mark.parametrize("ending", [aec_ending, parallel_ending])
def test_every_agent_of_a_swarm_sees_the_same_one_ending(ending):
    won = aec_ending if ending is aec_ending else parallel_ending
    terminations, truncations = won(max_cycles=3)  # the default world: three robots, 3 rounds
    assert set(terminations) == {"robot_0", "robot_1", "robot_2"}
    assert all(truncations.values()) and not any(terminations.values())


def test_outside_the_arena_the_local_view_is_wall_and_nothing_else(tmp_path):
    # an arena without border walls, smaller than the view: the view runs past every side
    arena = tmp_path / "open.txt"
    arena.write_text("P..\n.R.\n..H\n")
    env = foraging_v0.env(map=str(arena), robots=1, pucks=1, observation="local", view=7)
    env.reset(seed=0)
    walls, pucks, robots, home, carrying = env.observe("robot_0")  # the robot at (1, 1)
    # row 0 is north: view cell (row, col) is arena cell x = col - 2, z = 4 - row (z up)
    inside = np.zeros((7, 7), dtype=bool)
    inside[2:5, 2:5] = True
    assert walls[~inside].tolist() == [1.0] * 40 and walls[inside].sum() == 0
    for channel in (pucks, robots, home):
        assert channel[~inside].sum() == 0  # nothing is seen beyond the arena's edge
    assert pucks[2, 2] == 1 and pucks.sum() == 1
    assert home[3, 3] == home[4, 4] == 1 and home.sum() == 2  # a start (R) is in home, as H
    assert robots.sum() == 0 and carrying.sum() == 0


def test_the_envs_run_number_counts_the_runs_of_the_set_from_1():
    """``env.run``: the episode's run number in the set, as ``ForagingModel.run`` has it: 1
    after a seeded reset (a new set), one more after each reset without a seed."""
    from swarm_forage.model.model import ForagingModel
    from swarm_forage.model.scenario import ForagingScenario

    model = ForagingModel(ForagingScenario(runs=5, steps_per_run=5), collect_steps=False)
    model_runs = []
    for _ in range(3):
        model.step()  # a run's first round: the run under way
        model_runs.append(model.run)
        while model.run == model_runs[-1] and model.running:
            model.step()
    assert model_runs == [1, 2, 3]
    parallel = foraging_v0.parallel_env(max_cycles=5)
    aec = foraging_v0.env(max_cycles=5)
    for env in (parallel, aec):
        seen = []
        for episode in range(3):
            env.reset(seed=4 if episode == 0 else None)
            seen.append(env.run)
            if env is parallel:
                while env.agents:
                    env.step({a: 0 for a in env.agents})
            else:
                for agent in env.agent_iter():
                    done = env.terminations[agent] or env.truncations[agent]
                    env.step(None if done else 0)
        env.reset(seed=4)
        assert [*seen, env.run] == [1, 2, 3, 1], env


def test_the_repulsion_info_is_an_action_or_minus_1_also_for_a_carrier_it_spares():
    """``repulsion`` in an agent's info: the action imposed, or -1 (the docstring's table),
    also where ``repulsion_scope="searching"`` spares a robot that carries a puck."""
    env = foraging_v0.env(repulsion_scope="searching", robots=6, steps_per_run=200)
    env.reset(seed=3)
    env.unwrapped.task.sim.swarm.carrying[:] = 1  # every robot carries: repulsion spares them
    seen = []
    for _ in range(12):
        env.step(0)
        seen.append(env.infos[env.agent_selection]["repulsion"])
    assert seen == [-1] * 12
