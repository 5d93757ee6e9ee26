"""The foraging task, PettingZoo style: ``env()``, ``raw_env``, ``parallel_env()``.

    from swarm_forage.envs import foraging_v0

    env = foraging_v0.env(robots=3, pucks=10, render_mode="ansi")
    env.reset(seed=42)
    for agent in env.agent_iter():
        observation, reward, termination, truncation, info = env.last()
        action = None if termination or truncation else env.action_space(agent).sample()
        env.step(action)

Keywords: ``observation`` (``"state"`` or ``"local"``), ``view``, ``repulsion``, ``max_cycles``,
``render_mode`` and every model parameter by name (see ``envs.foraging.ForagingEnv``).
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from swarm_forage.envs.foraging import METADATA, ForagingEnv
from swarm_forage.envs.parallel import ForagingParallelEnv

raw_env = ForagingEnv
metadata = METADATA


def env(**kwargs: Any) -> OrderEnforcingWrapper:
    """The AEC environment, in PettingZoo's order-enforcing wrapper (errors for calls before reset)."""
    return OrderEnforcingWrapper(ForagingEnv(**kwargs))


def parallel_env(**kwargs: Any) -> ForagingParallelEnv:
    """The parallel environment: every robot's action per round at once."""
    return ForagingParallelEnv(**kwargs)
