"""ForagingModel: the Mesa model of multi-robot foraging with Q-learning.

Source: M. Yogeswaran, S. G. Ponnambalam, G. Kanagaraj, "Reinforcement learning in
swarm-robotics for multi-agent foraging-task domain", IEEE Symposium on Swarm Intelligence
(SIS) 2013, pp. 15-21; gaps filled as ``docs/model.md`` says.

==============  ==============================================================================
State           each robot's cell (x, z) and gripper G in {0, 1}; pucks on the floor; robots'
                cells (a robot sees its neighbours within 300 mm for repulsion)
Actions         NORTH, SOUTH, EAST, WEST (one cell)
Rewards         +100 pick up a puck, +100 drop it at home, -1 collision, -1 each step carrying,
                -1 each step in home without a puck (they add up)
Run end         every puck home, or ``steps_per_run`` time-steps
Set end         after ``runs`` runs (``running`` turns False); Q-tables persist across runs
==============  ==============================================================================

One model instance is one set. Every step (a round) each robot acts once in a shuffled order;
a run ends through a scheduled event, which records the run, resets the arena and starts the
next run. The set's state is the ``Sim`` record the compiled kernel uses too
(``model.state``); the grid's property layers and the agents are views of it.
"""

from __future__ import annotations

from collections.abc import Callable
from types import FunctionType
from typing import Any

import mesa
import numpy as np
import pandas as pd
from mesa.discrete_space import OrthogonalVonNeumannGrid

from swarm_forage.agents.khepera import Khepera
from swarm_forage.model.engine import (
    BEGIN_RUN,
    BEGIN_SET,
    END_RUN,
    MEASURE,
    TURN,
    close_round,
    output,
    shuffle,
)
from swarm_forage.model.fastcall import Pinned, rng_handle
from swarm_forage.model.frames import events_frame
from swarm_forage.model.metrics import METRICS, metric_names
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import COLLISIONS, PUCKS_HOME, ROUND, RUN_STEP, SET_STEP


class NumberCollector(mesa.DataCollector):
    """Mesa's DataCollector for model reporters that give numbers (attribute names or
    functions of the model) and tables; no agent reporters.

    Mesa deep-copies each value it collects, in case a reporter returns something that changes
    later; a number cannot, and those copies were a third of the Mesa driver's time. The first
    collection is Mesa's own (it checks the reporters); the tables, ``model_vars`` and data
    frames are Mesa's.
    """

    def __init__(
        self,
        model_reporters: dict[str, str | Callable[[Any], Any]],
        tables: dict[str, list[str]] | None = None,
    ) -> None:
        for name, reporter in model_reporters.items():
            if not isinstance(reporter, str | FunctionType):
                raise TypeError(f"reporter {name!r}: an attribute name or a function of the model")
        super().__init__(model_reporters=model_reporters, tables=tables)

    def collect(self, model: mesa.Model) -> None:
        if not self._validated:
            super().collect(model)
            return
        self._collection_steps.append(model.time)
        for name, reporter in self.model_reporters.items():
            value = getattr(model, reporter, None) if type(reporter) is str else reporter(model)
            self.model_vars[name].append(value)


class ForagingModel(mesa.Model):
    """Three Khepera robots (by default) learning to forage for ten pucks.

    Give parameters as keywords (see ``ForagingScenario`` for names and defaults), or a whole
    ``scenario``; ``rng`` seeds every random draw. ``collect_steps=False`` skips the per-step
    DataCollector rows (the per-run table is always kept); ``events=True`` keeps the event log
    (``events_frame()``).
    """

    def __init__(
        self,
        scenario: ForagingScenario | None = None,
        *,
        rng: Any = None,
        collect_steps: bool = True,
        events: bool = False,
        **params: Any,
    ) -> None:
        if scenario is None:
            scenario = ForagingScenario(rng=rng, **params)
        elif params:
            raise ValueError("give either a scenario or parameters, not both")
        super().__init__(scenario=scenario)
        opened = set_up(scenario, events=events)
        self.where, self.arena = opened.where, opened.where.arena
        self.policy, self.engine, self.params = opened.policy, opened.engine, opened.params
        self.collect_steps = collect_steps
        sim = opened.sim
        self._events: list[pd.DataFrame] = []

        # The grid's property layers hold the arrays the rules read and write.
        self.grid = OrthogonalVonNeumannGrid(
            (self.arena.width, self.arena.height), torus=False, random=self.random
        )
        site, floor = sim.site, sim.floor
        self.obstacle = self._layer("obstacle", False, site.obstacle)
        self.home = self._layer("home", False, site.home)
        self.puck = self._layer("puck", False, floor.puck)
        self.occupant = self._layer("occupant", -1, floor.occupant)
        self.sim = sim._replace(
            site=site._replace(obstacle=self.obstacle, home=self.home),
            floor=floor._replace(puck=self.puck, occupant=self.occupant),
        )
        floor = self.sim.floor
        self.visited, self.seen, self.tally = floor.visited, floor.seen, floor.tally
        swarm = self.sim.swarm
        self.q, self.tables, self.memories = swarm.q, swarm.table, swarm.memory
        self.positions = swarm.pos

        # The policy's compiled code is the batch kernel's own (``Engine.advance``; with
        # SWARM_FORAGE_ENGINES=per-policy the kernel's twin, ``model.engine.kernel_engine``), asked
        # for one robot's turn or one moment of the protocol at a time, on arguments unboxed once
        # (``model.fastcall.Pinned``); ``_out`` says what, and holds what it did.
        self._out = output(scenario.robots)
        self._rng_held = self.rng
        handle = rng_handle(self.rng)
        self._advance = Pinned(self.engine.advance, self.sim, self.params, self._out, handle)
        self._shuffle = Pinned(shuffle, self.sim.swarm.order, handle)
        self._close_round = Pinned(close_round, self.sim)
        self._call(BEGIN_SET)
        self.robots = [Khepera(self, i) for i in range(scenario.robots)]
        self.run = 1
        self.datacollector = NumberCollector(
            model_reporters={
                "run": "run",
                "run_step": "run_step",
                **{m.name: _live(k, m) for k, m in enumerate(METRICS) if m.live and k > 0},
            },
            tables={"runs": ["run", *metric_names()]},
        )
        self._now = [0.0] * len(METRICS)  # every metric's value at the last collection
        self._start_run()
        if collect_steps:
            self._collect()

    def _hold_rng(self) -> None:
        """Give the compiled calls the handle (``rng_handle``) of the model's Generator now,
        ``self.rng``, if it is not the one they hold: Mesa's ``reset_rng`` replaces it, and an
        old handle points into a freed one."""
        if self.rng is not self._rng_held:
            self._rng_held = self.rng
            handle = rng_handle(self.rng)
            self._advance.hold(self.sim, self.params, self._out, handle)
            self._shuffle.hold(self.sim.swarm.order, handle)

    def _call(self, command: int, robot: int = -1) -> int:
        """``Engine.advance`` asked for ``command`` (``model.engine``: TURN, BEGIN_RUN...)."""
        self._hold_rng()
        self._out.command[0] = command
        self._out.command[1] = robot
        return self._advance.call()

    def turn(self, i: int) -> np.ndarray:
        """Robot ``i``'s step (sense, decide, move, learn); what it did, ``Move``'s fields."""
        self._call(TURN, i)
        return self._out.move

    def _collect(self) -> None:
        self._call(MEASURE)
        self._now = self._out.metrics[0].tolist()
        self.datacollector.collect(self)

    def _layer(self, name: str, default: Any, data: np.ndarray) -> np.ndarray:
        layer = self.grid.create_property_layer(name, default_value=default, dtype=data.dtype.type)
        layer.data = data  # copied into the layer's own array, which the rules then use
        return layer.data

    # --- the protocol -----------------------------------------------------------------------

    def _start_run(self) -> None:
        self._call(BEGIN_RUN)
        for robot in self.robots:
            robot.start_run()

    #: called as a run ends, before its row is recorded and the next run resets the arena
    on_run_end: Callable[[], None] | None = None

    def _end_run(self) -> None:
        if self.on_run_end is not None:
            self.on_run_end()
        self._call(END_RUN)
        row = self._out.metrics[0].copy()
        values = {}
        for metric, value in zip(METRICS, row.tolist(), strict=True):
            values[metric.name] = int(value) if metric.integer else value
        self.datacollector.add_table_row("runs", {"run": self.run, **values})
        if self.run >= self.scenario.runs:
            self.running = False
            return
        self.run += 1
        self._start_run()

    def step(self) -> None:
        """A round: every robot acts once, in an order shuffled with the model's Generator."""
        if not self.running:
            return
        self._hold_rng()
        robots = self.robots
        self._shuffle.call()
        for i in self.sim.swarm.order.tolist():
            robots[i].step()
        over = self._close_round.call()  # the clock ticks
        self._drain_log()
        if self.collect_steps:
            self._collect()
        if over:
            self.schedule_event(self._end_run, at=self.time)

    def _drain_log(self) -> None:
        log = self.sim.log
        if log.rows.shape[0] and log.count[0] > log.rows.shape[0] // 2:
            self._events.append(events_frame(log.rows[: log.count[0]].copy()))
            log.count[0] = 0

    # --- what to look at --------------------------------------------------------------------

    @property
    def run_step(self) -> int:
        """Time-steps into the current run."""
        return int(self.sim.floor.clock[RUN_STEP])

    @property
    def set_step(self) -> int:
        """Time-steps into the set."""
        return int(self.sim.floor.clock[SET_STEP])

    @property
    def rounds(self) -> int:
        """Rounds (every robot moving once) into the set."""
        return int(self.sim.floor.clock[ROUND])

    @property
    def exploration(self) -> float:
        """Fraction of reachable states (x, z, G) visited this run."""
        return self.metric("explored_states")

    @property
    def pucks_home(self) -> int:
        return int(self.tally[PUCKS_HOME])

    @property
    def collisions(self) -> int:
        return int(self.tally[COLLISIONS])

    def metric(self, name: str) -> float:
        """A metric's value now, part-way through the run (``model.metrics``)."""
        names = metric_names()
        if name not in names:
            raise ValueError(f"unknown metric {name!r} (known: {', '.join(names)})")
        self._call(MEASURE)
        return float(self._out.metrics[0, names.index(name)])

    def runs_frame(self) -> pd.DataFrame:
        """One row per finished run: ``run`` and every metric."""
        frame = self.datacollector.get_table_dataframe("runs")
        kinds = {"run": int, **{m.name: int for m in METRICS if m.integer}}
        return frame.astype(kinds)

    def events_frame(self) -> pd.DataFrame:
        """The event log so far (``events=True``): run, step, robot, kind, x, z."""
        log = self.sim.log
        parts = [*self._events, events_frame(log.rows[: log.count[0]].copy())]
        return pd.concat(parts, ignore_index=True)

    def take_events(self) -> pd.DataFrame:
        """The event log since the last take (``events=True``), emptied: for streaming it."""
        frame = self.events_frame()
        self._events.clear()
        self.sim.log.count[0] = 0
        return frame

    def finish_run(self) -> None:
        """Step to the end of the current run (the app's "skip to end of run")."""
        run = self.run
        while self.running and self.run == run:
            self.step()

    def run_set(self) -> pd.DataFrame:
        """Step to the end of the set and return the per-run table."""
        while self.running:
            self.step()
        return self.runs_frame()


def _live(k: int, metric: Any) -> Any:
    """A DataCollector reporter: the metric's value measured at this collection."""

    def report(model: ForagingModel) -> float:
        value = model._now[k]
        return int(value) if metric.integer else float(value)

    report.__name__ = metric.name
    return report
