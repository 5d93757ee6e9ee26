"""The foraging task as a PettingZoo parallel environment, for learners that act simultaneously.

Every robot's action for the round is given at once; they are applied as the AEC environment
(and the model) applies them: one robot at a time, in an order shuffled at the round's start,
each robot's move resolved against the moves of those before it, and repulsion overriding a
robot's action when another robot is within 300 mm *at its turn*. So two robots heading for one
free cell do not both get it: the first in the round's order moves there, the second collides.
``infos[agent]`` says what each did: ``action`` (taken), ``repelled``, ``event`` and ``turn``
(its place in the round's order, 0 first).

Fed the same actions round by round, the parallel and the AEC environment give the same
trajectory for one seed (the parallel round is the AEC round's ``select`` and ``take``, in one
compiled call). Rewards, termination, truncation and the last infos' ``metrics`` are as in the
AEC environment (``envs.foraging``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from swarm_forage.envs import steps
from swarm_forage.envs.foraging import action_value
from swarm_forage.envs.options import METADATA, EnvOptions, with_options
from swarm_forage.envs.task import EVENTS, OnTask, Task
from swarm_forage.errors import UsageError


class ForagingParallelEnv(OnTask, ParallelEnv):
    """The paper's foraging task, every robot's action per round at once.

    Takes the environments' own keywords (``envs.options.EnvOptions``) and every model
    parameter by name.
    """

    metadata = METADATA

    @with_options
    def __init__(self, **keywords: Any) -> None:
        options, params = EnvOptions.take(keywords)
        self.render_mode = options.render_mode
        self.task = Task(options, **params)
        self.scenario = self.task.scenario
        self.possible_agents = list(self.task.agents)
        self.observation_spaces = {a: self.task.observation_space() for a in self.possible_agents}
        self.action_spaces = {a: self.task.action_space() for a in self.possible_agents}
        self.agents: list[str] = []
        n = self.task.robots
        self._live: set[str] = set()
        # the round's buffers: read into new Python objects before step returns
        self._actions = np.zeros(n, np.int64)
        self._rewards = np.zeros(n)
        self._moves = np.zeros((n, 4), np.int64)
        self._play = steps.direct(
            steps.play_round,
            self.task.sim,
            self._actions,
            np.zeros(n),
            np.zeros((n, 4), np.int64),
            self.task.sight,
            self.task.handle,
        )

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start an episode (a run); a seed starts a new set. Returns observations and infos."""
        task = self.task
        if seed is not None or task.rng is None:
            task.seed(seed)
        task.begin_run()
        self.agents = self.possible_agents[:]
        self._live = set(self.agents)
        seen = task.observe_all()
        if self.render_mode == "human":
            self.render()
        return {a: seen[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One round: every robot's action applied in the round's shuffled order."""
        agents = self.agents
        if not agents:
            raise UsageError("the episode is over (or not begun): call reset()")
        if not isinstance(actions, dict):
            raise UsageError(f"actions must be a dict of agent -> action, not {actions!r}")
        if actions.keys() != self._live:
            missing = ", ".join(sorted(self._live - set(actions)))
            if missing:
                raise UsageError(f"no action for {missing} (every live agent acts each round)")
            unknown = sorted(str(a) for a in set(actions) - self._live)
            verb = "is not an agent" if len(unknown) == 1 else "are not agents"
            raise UsageError(f"{', '.join(unknown)} {verb} of this episode")
        chosen = self._actions
        for i, agent in enumerate(agents):
            chosen[i] = action_value(agent, actions[agent])
        task = self.task
        rewards, moves = self._rewards, self._moves
        over, won = self._play(task.sim, chosen, rewards, moves, task.sight, task.handle)
        seen = task.observe_all()
        infos = {
            a: {"action": m[0], "repelled": m[1] == 1, "event": EVENTS[m[2]], "turn": m[3]}
            for a, m in zip(agents, moves.tolist(), strict=True)
        }
        if over:
            metrics = task.close_run()
            for info in infos.values():
                info["metrics"] = dict(metrics)
            self.agents = []
            self._live = set()
        observations = dict(zip(agents, seen, strict=True))
        rewarded = dict(zip(agents, rewards.tolist(), strict=True))
        terminations = dict.fromkeys(agents, over and won)
        truncations = dict.fromkeys(agents, over and not won)
        if self.render_mode == "human":
            self.render()
        return observations, rewarded, terminations, truncations, infos

    def render(self) -> np.ndarray | str | None:
        """As ``ForagingEnv.render``."""
        if self.render_mode is None:
            return None
        if self.task.rng is None:
            raise UsageError("call reset() before render()")
        if self.render_mode == "rgb_array":
            return self.task.rgb()
        text = self.task.text()
        if self.render_mode == "ansi":
            return text
        print(text)
        return None

    def close(self) -> None:
        """Nothing to release."""

    @property
    def run(self) -> int:
        """The episode's run number in the set, from 1."""
        return self.task.run
