"""The built-in policies as agents of the AEC environment: an example, and the equivalence proof.

A ``PolicyAgent`` owns what a robot of ``ForagingModel`` owns (its Q-table, its policy's table
and memory) and plays through the environment's API only: at its turn it reads ``last()`` (its
info's ``repulsion`` and ``sight``), chooses with its policy's compiled ``choose`` unless
repulsion decides, steps, then learns with the compiled ``learn`` (Q-learning, eq. 15, then the
policy's bookkeeping) from ``rewards`` and ``infos`` right after ``step``. Those are the phases of
``model.rules.robot_step``, drawn from the environment's Generator in the model's order (a
PolicyAgent switches its environment to ``defer_selection``, so that its learning draws before
the next robot is selected), so PolicyAgents on the environment give the model's runs exactly
(``tests/test_envs_same_task.py``).

    env = foraging_v0.env()
    env.reset(seed=7)
    robots = {agent: PolicyAgent("fifo-list", env, agent) for agent in env.possible_agents}
    for agent in env.agent_iter():
        robots[agent].play(env)

A seeded ``reset`` starts a new set: the agents start afresh (as a new ``ForagingModel`` does);
an unseeded one the next run (Q-tables kept, the policy's ``start_run``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from swarm_forage.agents.policies import get_policy
from swarm_forage.envs.foraging import ForagingEnv
from swarm_forage.envs.task import EVENT_CODES
from swarm_forage.errors import UsageError
from swarm_forage.model.declarations import SCENARIO_PARAMS
from swarm_forage.model.frames import runs_frame
from swarm_forage.model.metrics import METRICS
from swarm_forage.model.rules import ALL_ACTIONS
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import Move, Robot, Sight


class PolicyAgent:
    """Robot ``agent`` of ``env`` learning with the built-in (or registered) ``policy``.

    ``params`` are the learner's: the scenario parameters declared ``learner`` (``alpha``,
    ``gamma``, ``global_t``, ``repulsion_learning``, ``available_actions``) and the policy's
    own (e.g. ``epsilon``); the others default to the environment's scenario. Its tables
    (``q``, ``table``, ``memory``) start as the policy starts a set, and again at each new set
    of the environment (a seeded reset); what is put in them before its first play is kept.
    """

    def __init__(self, policy: str, env: Any, agent: str, **params: Any) -> None:
        raw = env.unwrapped
        if agent not in raw.possible_agents:
            raise UsageError(f"{agent!r} is not an agent of this environment")
        world = {p.name for p in SCENARIO_PARAMS if not p.learner} - {"policy"}
        theirs = sorted(world & set(params))
        if theirs:
            raise UsageError(f"{theirs[0]} is the environment's parameter, not the learner's")
        try:
            cls = get_policy(policy)
            values = {**raw.scenario.params(), **params, "policy": cls.NAME}
            self.scenario = ForagingScenario(**values)
        except ValueError as err:
            raise UsageError(str(err)) from None
        self.agent = agent
        self.index = raw.possible_agents.index(agent)
        opened = set_up(self.scenario)
        self.policy, self.engine, self.params = opened.policy, opened.engine, opened.params
        own = opened.sim
        self.physics, self.protocol = own.physics, own.protocol
        self.q = own.swarm.q[self.index]
        self.table = own.swarm.table[self.index]
        self.memory = own.swarm.memory[self.index]
        self._scratch = own.swarm.gauge[self.index]  # a gauge for start_set and start_run
        # its learning draws from np_random after its step: the next robot must be selected
        # (with its draws) only after that, as in the model
        raw.defer_selection = True
        self._set = -1  # the environment's set and run this agent last played in
        self._run = -1
        self._start_set()

    def _me(self, state: np.ndarray, gauge: np.ndarray) -> Robot:
        x, z, g = (int(v) for v in state)
        return Robot(self.index, x, z, g, self.q, self.table, self.memory, gauge)

    def _start_set(self) -> None:
        """Fresh tables (Q zero, or the policy's ``start_set``), as a new model starts."""
        self.q[:] = 0.0
        self.table[:] = 0.0
        self.memory[:] = 0
        self.policy.start_set(self._me(np.zeros(3, np.int64), self._scratch), self.params)

    def _follow(self, raw: Any) -> None:
        """A new set or run of the environment: start the set, or the run, as the model does."""
        if raw.sets != self._set:
            if self._set != -1:
                self._start_set()
            self._set = raw.sets
            self._run = -1
        if raw.run != self._run:
            self._run = raw.run
            self.policy.start_run(self._me(np.zeros(3, np.int64), self._scratch), self.params)

    def play(self, env: Any) -> None:
        """Its turn: choose (unless repulsion decides), step, learn. Call when it is selected."""
        raw = env.unwrapped
        if raw.agent_selection != self.agent:
            raise UsageError(f"it is {raw.agent_selection}'s turn, not {self.agent}'s")
        _, _, terminated, truncated, info = env.last(observe=False)
        if terminated or truncated:
            env.step(None)
            return
        self._follow(raw)
        # it reports into the environment's gauge, as a model robot into the model's
        me = self._me(raw.robot_state(self.agent), raw.gauge(self.agent))
        a = info["repulsion"]
        if a < 0:
            clock = raw.clock
            # what it senses; ``choose`` narrows the actions it may take (available_actions)
            seen = (tuple(column) for column in info["sight"].T.tolist())
            sight = Sight(*seen, ALL_ACTIONS)
            a = self.engine.choose(me, sight, clock, self.protocol, self.params, raw.np_random)
        env.step(int(a))
        self.learn(raw, me)

    def learn(self, raw: Any, me: Robot) -> None:
        """Learn from the step just taken: ``me`` is the robot as it was before it."""
        done = raw.infos[self.agent]
        nx, nz, ng = (int(v) for v in raw.robot_state(self.agent))
        move = Move(
            done["action"],
            done["repelled"],
            EVENT_CODES[done["event"]],
            raw.rewards[self.agent],
            me.x,
            me.z,
            me.g,
            nx,
            nz,
            ng,
        )
        self.engine.learn(me, move, self.physics, self.params, raw.np_random)


def play_set(policy: str, seed: int, **params: Any) -> tuple[pd.DataFrame, dict[str, PolicyAgent]]:
    """One set of the model's protocol, played by ``PolicyAgent``s on the AEC environment.

    ``runs`` episodes (a scenario parameter, like the others in ``params``), the first after
    ``reset(seed=seed)``. Returns the per-run metrics, as ``ForagingModel.runs_frame`` has them,
    and the agents (their ``q``, ``table`` and ``memory``).
    """
    env = ForagingEnv(policy=policy, **params)
    agents = {agent: PolicyAgent(policy, env, agent) for agent in env.possible_agents}
    rows = []
    for run in range(env.scenario.runs):
        env.reset(seed=seed if run == 0 else None)
        for agent in env.agent_iter():
            info = env.infos[agent]
            if "metrics" in info and len(rows) == run:
                rows.append([info["metrics"][m.name] for m in METRICS])
            agents[agent].play(env)
    return runs_frame(np.array(rows, dtype=np.float64).reshape(-1, len(METRICS)), 1), agents
