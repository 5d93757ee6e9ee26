"""The foraging task as a PettingZoo AEC environment: robots act one at a time, as in the model.

Each round every robot acts once, in an order shuffled at the round's start; each sees the moves
of those before it. That is ``ForagingModel.step`` exactly, and the AEC API expresses it:
``agent_selection`` is the next robot of the shuffled order. When a robot becomes the selected
agent the environment computes, with the rulebook's own rules, what the paper's robot has at
that moment, and puts it in ``infos[agent]``:

``repulsion``  the action repulsion imposes on this step (another robot within 300 mm), or -1
               when the agent's own action counts. Whatever action is given, a repelled robot
               takes this one;
``sight``      what the robot senses (the paper's "available states S_t"): a (4, 3) int array,
               row a the state (x, z, G) action a would lead to (where it is, if blocked).

After its step, ``infos[agent]`` holds what the step did, for off-policy learners:

``action``     the action actually taken (repulsion's when it decided);
``repelled``   whether repulsion chose it;
``event``      ``"moved"``, ``"collided"``, ``"picked"`` or ``"deposited"``.

Rewards are the paper's (``model.rules.reward``): each robot's own move's, in ``rewards`` right
after its step and as the cumulative reward ``last()`` returns at its next turn. An episode is
one run: every agent terminates when every puck is home, and is truncated when the run's budget
of ``steps_per_run`` time-steps is spent (the next round would not fit; a round takes
``move_steps`` time-steps). Both are decided at the end of a round, as in the model; the last
infos carry the run's ``metrics`` (``ForagingModel.runs_frame``'s row).

Same seed, same trajectory as ``ForagingModel``: the environment draws from one Generator
(``np_random``, seeded by ``reset(seed=...)`` as Gymnasium seeds, i.e. as
``np.random.default_rng(seed)``) in the model's order. ``step`` selects the next robot (the
round's shuffle and repulsion's tie draws) in the same compiled call as the move. A learner that
draws from ``np_random`` after its step, as the built-in policies do (``PolicyAgent``), needs
those draws to come first: with ``defer_selection=True`` the next robot is selected (and a
finished run closed, its metrics measured) only when ``agent_selection`` is next read. Both
give the same trajectory for agents that do not draw from ``np_random``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import AECEnv

from swarm_forage.envs import steps
from swarm_forage.envs.options import METADATA, EnvOptions, with_options
from swarm_forage.envs.task import EVENTS, OnTask, Task
from swarm_forage.errors import UsageError


def action_value(agent: str, action: Any) -> int:
    """An action as an int in 0..3, or ``UsageError`` saying what is wrong with it."""
    if type(action) is int and 0 <= action < 4:  # the common case, first
        return action
    if isinstance(action, np.ndarray) and action.shape in ((), (1,)) and action.dtype.kind in "iu":
        action = action.reshape(()).item()
    if isinstance(action, bool | np.bool_) or not isinstance(action, int | np.integer):
        raise UsageError(
            f"{agent}'s action must be an integer 0-3 (NORTH, SOUTH, EAST, WEST), "
            f"not {action!r} ({type(action).__name__})"
        )
    if not 0 <= action < 4:
        raise UsageError(
            f"{agent}'s action must be 0-3 (NORTH, SOUTH, EAST, WEST), not {int(action)}"
        )
    return int(action)


class ForagingEnv(OnTask, AECEnv):
    """The paper's foraging task, robot by robot (``foraging_v0.env()``).

    Keywords: ``defer_selection`` (see the module's doc), the environments' own
    (``envs.options.EnvOptions``: ``render_mode``, ``observation``, ...), and every model
    parameter by its name (``ForagingScenario``: ``robots``, ``pucks``, ``map``,
    ``puck_placement``, the rewards, ``steps_per_run``, ``move_steps``...).
    """

    metadata = METADATA

    @with_options
    def __init__(self, defer_selection: bool = False, **keywords: Any) -> None:
        super().__init__()
        options, params = EnvOptions.take(keywords)
        observation = options.observation
        self.render_mode = options.render_mode
        self.task = Task(options, **params)
        self.scenario = self.task.scenario
        self.possible_agents = list(self.task.agents)
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.observation_spaces = {a: self.task.observation_space() for a in self.possible_agents}
        self.action_spaces = {a: self.task.action_space() for a in self.possible_agents}
        self.agents: list[str] = []
        self._agent_selection: str | None = None
        self._pending = False  # the next agent is yet to be selected (see agent_selection)
        self._turn = 0  # the selected robot's place in the round's order
        self._forced = -1
        self._last_turn = self.task.robots - 1
        self._rewarded: str | None = None
        self._has_reset = False
        self._over = False
        self._observe = self.task.state if observation == "state" else self.task.local
        self.defer_selection = bool(defer_selection)
        task = self.task
        self._take_then_select = steps.direct(
            steps.take_then_select[observation],
            *(task.sim, 0, 0, False, False, 0, task.handle, task.sight, task.seen.take()),
        )
        self._ready: tuple[int, np.ndarray] | None = None  # (robot, observation) made ahead

    # --- the selected agent ---------------------------------------------------------------

    @property
    def agent_selection(self) -> str:
        """The agent to act next. Reading it selects the next robot if a step has been taken.

        Selecting is where the round's shuffle and repulsion's ties are drawn, so it waits
        until it is asked for: after ``step``, an agent's own draws (learning) come first.
        """
        if self._pending:
            self._select()
        return self._agent_selection

    @agent_selection.setter
    def agent_selection(self, agent: str) -> None:  # PettingZoo's dead steps move it
        self._agent_selection = agent
        self._pending = False

    def _select(self) -> None:
        if self._over:
            self._close()
            return
        i, forced, sight = self.task.select(self._turn)
        self._selected(i, forced, sight)

    def _selected(self, i: int, forced: int, sight: np.ndarray) -> None:
        agent = self.possible_agents[i]
        self._forced = forced
        self._agent_selection = agent
        self._pending = False
        self.infos[agent] = {**self.infos[agent], "repulsion": forced, "sight": sight}

    # --- the protocol ---------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """Start an episode: a run. A seed starts a new set (fresh Generator, fresh clock)."""
        task = self.task
        if seed is not None or task.rng is None:
            task.seed(seed)
        task.begin_run()
        self.agents = self.possible_agents[:]
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.infos = {agent: {} for agent in self.agents}
        self._skip_agent_selection = None
        self._ready = None
        self._turn = 0
        self._rewarded = None
        self._pending = True
        self._has_reset = True
        self._over = False
        if self.render_mode == "human":
            self.render()

    def step(self, action: Any) -> None:
        """The selected agent acts (or, once its episode is over, is removed with ``None``)."""
        if not self.agents:
            if not self._has_reset:
                raise UsageError("call reset() before step()")
            raise UsageError("the episode is over: call reset() to start the next one")
        agent = self.agent_selection
        if self._over:  # every agent's episode ends at once, at the end of a round
            if action is not None:
                raise UsageError(
                    f"{agent}'s episode is over: step it with None (PettingZoo's last step), "
                    "then reset()"
                )
            self._was_dead_step(None)
            return
        a = action if type(action) is int and 0 <= action < 4 else action_value(agent, action)
        forced = self._forced
        repelled = forced >= 0
        taken = forced if repelled else a
        turn = self._turn
        last = turn == self._last_turn
        following = 0 if last else turn + 1
        task = self.task
        i = self._index[agent]
        self._ready = None
        if self.defer_selection:
            r, event, over, won, x, z, g = task.take(task.sim, i, taken, repelled, last)
        else:  # the move, the next robot's selection and its observation, in one call
            sight, seen = task.sights.take(), task.seen.take()
            r, event, over, won, x, z, g, j, forced_next = self._take_then_select(
                task.sim, i, taken, repelled, last, following, task.handle, sight, seen
            )
            self._ready = (j, seen)
        task.known[i] = (x, z, g)
        rewards = self.rewards
        if self._rewarded is not None:
            rewards[self._rewarded] = 0.0
        rewards[agent] = r
        self._cumulative_rewards[agent] = r
        self._rewarded = agent
        self.infos[agent] = {"action": taken, "repelled": repelled, "event": EVENTS[event]}
        self._turn = following
        if over:
            self._end(won)
        elif self.defer_selection:
            self._pending = True
        else:
            self._selected(j, forced_next, sight)
        if last and self.render_mode == "human":
            self.render()

    def _end(self, won: bool) -> None:
        """The run is over: every agent terminates (all pucks home) or is truncated.

        The run is closed (its metrics measured, into every agent's info) where the next robot
        would have been selected: after a learner's last learning, with ``defer_selection``.
        """
        self._over = True
        for agent in self.agents:
            self.terminations[agent] = won
            self.truncations[agent] = not won
        if self.defer_selection:
            self._pending = True
        else:
            self._close()

    def _close(self) -> None:
        metrics = self.task.close_run()
        for agent in self.agents:
            self.infos[agent] = {**self.infos[agent], "metrics": dict(metrics)}
        self.agent_selection = self.agents[0]  # then PettingZoo's last steps, robot by robot

    def observe(self, agent: str) -> np.ndarray:
        if not self._has_reset:
            raise UsageError("call reset() before observe()")
        i = self._index[agent]
        ready = self._ready
        if ready is not None and ready[0] == i:  # made by the step, handed out once
            self._ready = None
            return ready[1]
        return self._observe(i)

    def robot_state(self, agent: str) -> np.ndarray:
        """The agent's state (x, z, G), whatever it observes: what a Q-table is indexed by."""
        if not self._has_reset:
            raise UsageError("call reset() before robot_state()")
        return self.task.state(self._index[agent])

    def gauge(self, agent: str) -> np.ndarray:
        """Where the agent's learner may report a number at each decision: ``[sum, count]``.

        Add the number to ``[0]`` and 1 to ``[1]``; the run's mean over all robots is the
        ``policy_gauge`` metric (FIFO-list reports its list size), zeroed at each run's start.
        """
        return self.task.sim.swarm.gauge[self._index[agent]]

    @property
    def clock(self) -> np.ndarray:
        """The set's clock (``model.state`` slots; read-only): what a policy's schedule reads."""
        view = self.task.sim.floor.clock.view()
        view.flags.writeable = False
        return view

    @property
    def run(self) -> int:
        """The episode's run number in the set, from 1."""
        return self.task.run

    @property
    def sets(self) -> int:
        """Seeded resets so far (each starts a new set)."""
        return self.task.sets

    # --- drawing --------------------------------------------------------------------------

    def render(self) -> np.ndarray | str | None:
        """``rgb_array``: an (H, W, 3) uint8 frame; ``ansi``: the text map; ``human``: prints it."""
        if self.render_mode is None:
            return None
        if not self._has_reset:
            raise UsageError("call reset() before render()")
        if self.render_mode == "rgb_array":
            return self.task.rgb()
        text = self.task.text()
        if self.render_mode == "ansi":
            return text
        print(text)
        return None

    def close(self) -> None:
        """Nothing to release: drawing needs no window."""
