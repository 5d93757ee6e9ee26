"""The foraging task as a Gymnasium environment: one robot learns, the others are built-in.

``SingleRobotEnv(others="fifo-list")``: ``robot_0`` is yours; every other robot is a
``PolicyAgent`` of the named policy, learning as in the model (its Q-table kept from episode to
episode, fresh after a seeded reset). ``step(action)`` plays your robot's turn, then the others'
turns until yours comes round again (or the run ends), and returns what your robot then has:
its observation, the reward of its own move, termination (every puck home) or truncation (the
run's budget spent), and its info (``repulsion``, ``sight``, ``action``, ``repelled``,
``event``; ``metrics`` at the end), as in the AEC environment (``envs.foraging``). When
``info["repulsion"]`` is an action (not -1), repulsion takes it whatever action you give.

Also registered as ``gymnasium.make("swarm_forage/SingleRobot-v0", others=...)``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np

from swarm_forage.envs.foraging import ForagingEnv
from swarm_forage.envs.options import METADATA, with_options
from swarm_forage.envs.policy_agent import PolicyAgent
from swarm_forage.errors import UsageError

LEARNER = "robot_0"


class SingleRobotEnv(gymnasium.Env):
    """``robot_0`` learns; the other robots play the built-in policy ``others``.

    Takes the environments' own keywords (``envs.options.EnvOptions``) and every model
    parameter by name (the others' policy parameters too, e.g. ``epsilon=0.1`` for
    ``others="epsilon-greedy"``).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": METADATA["render_modes"],
        "render_fps": METADATA["render_fps"],
    }

    @with_options
    def __init__(self, others: str = "fifo-list", **keywords: Any) -> None:
        if "policy" in keywords:
            raise UsageError("name the other robots' policy with others=..., not policy=...")
        self.aec = ForagingEnv(defer_selection=True, policy=others, **keywords)
        self.render_mode = self.aec.render_mode
        self.scenario = self.aec.scenario
        self.others = {
            agent: PolicyAgent(others, self.aec, agent)
            for agent in self.aec.possible_agents
            if agent != LEARNER
        }
        self.observation_space = self.aec.observation_space(LEARNER)
        self.action_space = self.aec.action_space(LEARNER)
        self._over = True

    @property
    def np_random(self) -> np.random.Generator:
        """The environment's one Generator: the other robots draw from it too."""
        return self.aec.np_random

    @np_random.setter
    def np_random(self, rng: np.random.Generator) -> None:
        self.aec.np_random = rng
        self._np_random = rng

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Start an episode (a run; a seed starts a new set). The others play until your turn."""
        self.aec.reset(seed=seed)
        self._np_random = self.aec.np_random
        if seed is not None:
            self._np_random_seed = seed
        self._over = False
        self._others_play()
        return self.aec.observe(LEARNER), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Your robot's turn, then the others' until yours comes again (or the run ends)."""
        if self._over:
            raise UsageError("the episode is over (or not begun): call reset()")
        aec = self.aec
        aec.step(action)
        reward = float(aec.rewards[LEARNER])
        self._others_play()
        terminated = aec.terminations[LEARNER]
        truncated = aec.truncations[LEARNER]
        self._over = terminated or truncated
        return aec.observe(LEARNER), reward, terminated, truncated, self._info()

    def _others_play(self) -> None:
        aec = self.aec
        while True:
            agent = aec.agent_selection
            if agent == LEARNER or aec.terminations[agent] or aec.truncations[agent]:
                return
            self.others[agent].play(aec)

    def _info(self) -> dict:
        """Your robot's info, in new objects (Gymnasium users keep what they are given)."""
        info = dict(self.aec.infos[LEARNER])
        if "sight" in info:
            info["sight"] = info["sight"].copy()
        if "metrics" in info:
            info["metrics"] = dict(info["metrics"])
        return info

    def render(self) -> np.ndarray | str | None:
        return self.aec.render()

    def close(self) -> None:
        self.aec.close()
