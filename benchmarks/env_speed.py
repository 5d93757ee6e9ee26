"""Agent-steps per second with random actions: the foraging environments beside lbforaging.

    python benchmarks/env_speed.py [--seconds 2] [--rounds 3]

In one process, interleaved (every contender once per round, best round kept, so that all see
the same machine load): ``swarm_forage.envs.foraging_v0`` as an AEC and as a parallel
environment, with the paper's state observation and with the 7 x 7 local view, and level-based
foraging (``lbforaging``, from PyPI: ``pip install lbforaging``; not a project dependency) on a
comparable world: a 20 x 20 grid, 3 agents, 10 food items, 30,000 steps an episode, with full
sight (its observation lists every agent and food item) and with sight 2. Actions are drawn
beforehand (``numpy.random.default_rng(0)``) so that sampling costs neither side anything;
episodes that end are reset inside the timing. An agent-step is one agent's action: an AEC
``step``, or a third of a parallel or lbforaging step with 3 agents. Time is this process's CPU
time (``time.process_time``), so that other work on a shared machine does not count.

Then the AEC step's cost, split: its one compiled call (the move, then selecting the next
robot: shuffle, repulsion, sensing) against the whole step (PettingZoo's loop, the
observation, the info dicts). A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable

import numpy as np

from swarm_forage.envs import foraging_v0

ROBOTS, FOOD, SIZE, EPISODE = 3, 10, 20, 30_000
ACTIONS = np.random.default_rng(0).integers(0, 4, 1 << 16).tolist()
MASK = (1 << 16) - 1


def aec(observation: str) -> Callable[[float], float]:
    env = foraging_v0.env(observation=observation, robots=ROBOTS, pucks=FOOD)
    env.reset(seed=1)

    def run(seconds: float) -> float:
        n = 0
        start = time.process_time()
        while True:
            for _agent in env.agent_iter():
                _, _, terminated, truncated, _ = env.last()
                env.step(None if terminated or truncated else ACTIONS[n & MASK])
                n += 1
                if n & 1023 == 0 and time.process_time() - start > seconds:
                    return n / (time.process_time() - start)
            env.reset()

    return run


def parallel(observation: str) -> Callable[[float], float]:
    env = foraging_v0.parallel_env(observation=observation, robots=ROBOTS, pucks=FOOD)
    env.reset(seed=1)
    agents = list(env.possible_agents)

    def run(seconds: float) -> float:
        n = 0
        start = time.process_time()
        while True:
            env.step({a: ACTIONS[(n + k) & MASK] for k, a in enumerate(agents)})
            n += ROBOTS
            if not env.agents:
                env.reset()
            if n % 999 == 0 and time.process_time() - start > seconds:
                return n / (time.process_time() - start)

    return run


def lbforaging(sight: int) -> Callable[[float], float] | None:
    try:
        from lbforaging.foraging import ForagingEnv
    except ImportError:
        return None
    warnings.filterwarnings("ignore", module="lbforaging")
    env = ForagingEnv(
        players=ROBOTS,
        min_player_level=1,
        max_player_level=2,
        min_food_level=1,
        max_food_level=None,
        field_size=(SIZE, SIZE),
        max_num_food=FOOD,
        sight=sight,
        max_episode_steps=EPISODE,
        force_coop=False,
    )
    env.reset(seed=1)
    # its actions: NONE, NORTH, SOUTH, WEST, EAST, LOAD
    joint = [tuple(a) for a in np.random.default_rng(0).integers(0, 6, (1 << 16, ROBOTS))]

    def run(seconds: float) -> float:
        n = 0
        start = time.process_time()
        while True:
            _, _, terminated, truncated, _ = env.step(joint[(n // ROBOTS) & MASK])
            n += ROBOTS
            if terminated or truncated:
                env.reset()
            if n % 999 == 0 and time.process_time() - start > seconds:
                return n / (time.process_time() - start)

    return run


def split_aec_step(seconds: float) -> tuple[float, float]:
    """Microseconds per AEC step: the whole step, and its one compiled call alone.

    The compiled call (``steps.take_then_select``) moves the robot, selects the next one and
    makes its observation; the rest of the step is Python.
    """
    whole = 1e6 / aec("state")(seconds)
    env = foraging_v0.env(robots=ROBOTS, pucks=FOOD)
    env.reset(seed=1)
    task, call = env.task, env._take_then_select  # the step's compiled part, called bare
    sight, seen = np.empty((4, 3), np.int64), np.empty(3, np.int64)
    calls, i = 0, 0
    start = time.process_time()
    while time.process_time() - start < seconds:
        for _ in range(1000):
            k = calls % ROBOTS
            last = k == ROBOTS - 1
            following = 0 if last else k + 1
            *_, over, _, _, _, _, i, _ = call(
                task.sim, i, ACTIONS[calls & MASK], False, last, following, task.handle, sight, seen
            )
            calls += 1
            if over:
                task.begin_run()
                i, _, _ = task.select(0)
    compiled = (time.process_time() - start) / calls * 1e6
    return whole, compiled


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="per contender and round")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    contenders = {
        "foraging_v0 AEC, state (x, z, G)": aec("state"),
        "foraging_v0 AEC, local 7 x 7 view": aec("local"),
        "foraging_v0 parallel, state (x, z, G)": parallel("state"),
        "foraging_v0 parallel, local 7 x 7 view": parallel("local"),
        "lbforaging 2.0, full sight": lbforaging(SIZE),
        "lbforaging 2.0, sight 2": lbforaging(2),
    }
    missing = [name for name, run in contenders.items() if run is None]
    if missing:
        print("lbforaging is not installed (pip install lbforaging): measuring this env alone")
    runs = {name: run for name, run in contenders.items() if run is not None}
    best = dict.fromkeys(runs, 0.0)
    for _ in range(args.rounds):
        for name, run in runs.items():
            best[name] = max(best[name], run(args.seconds))
    base = best.get("lbforaging 2.0, full sight")
    print(f"agent-steps/s, random actions, {SIZE} x {SIZE}, {ROBOTS} agents, {FOOD} food items")
    print("| environment | agent-steps/s | vs lbforaging, full sight |\n|---|---|---|")
    for name, rate in best.items():
        ratio = f"x{rate / base:.1f}" if base else "-"
        print(f"| {name} | {rate / 1e3:.1f} k | {ratio} |")
    whole, compiled = split_aec_step(args.seconds)
    print(
        f"\nAEC step: {whole:.2f} us, of which the compiled move-and-select {compiled:.2f} us "
        f"({compiled / whole:.0%}); the rest is Python: PettingZoo's loop, observation, infos"
    )


if __name__ == "__main__":
    main()
