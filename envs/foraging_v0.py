"""The foraging task, PettingZoo style: ``env()``, ``raw_env``, ``parallel_env()``.

    from swarm_forage.envs import foraging_v0

    env = foraging_v0.env(robots=3, pucks=10, render_mode="ansi")
    env.reset(seed=42)
    for agent in env.agent_iter():
        observation, reward, termination, truncation, info = env.last()
        action = None if termination or truncation else env.action_space(agent).sample()
        env.step(action)

Keywords: the environments' own (``envs.options.EnvOptions``) and every model parameter by
name (``ForagingScenario``).
"""

from __future__ import annotations

from typing import Any

from swarm_forage.envs.foraging import ForagingEnv
from swarm_forage.envs.options import METADATA
from swarm_forage.envs.parallel import ForagingParallelEnv

raw_env = ForagingEnv
metadata = METADATA


def env(**kwargs: Any) -> ForagingEnv:
    """The AEC environment: the robots one at a time, in the round's shuffled order.

    Not wrapped in PettingZoo's ``OrderEnforcingWrapper``: the environment refuses calls out of
    order itself (``step``, ``observe`` or ``render`` before ``reset``, stepping a finished
    episode) with a clear error, and the wrapper's attribute forwarding would cost more than
    the step itself. Wrap it yourself if your tools expect the wrapper.
    """
    return ForagingEnv(**kwargs)


def parallel_env(**kwargs: Any) -> ForagingParallelEnv:
    """The parallel environment: every robot's action per round at once."""
    return ForagingParallelEnv(**kwargs)
