"""The batch driver: whole sets of runs in one compiled loop over the rulebook.

A policy's ``Engine.advance`` (``model.engine``) plays the set protocol (runs back to back;
each run: reset, then rounds until every puck is home or the budget is spent; each round: every
robot once, in a shuffled order). ``ForagingModel`` calls the same compiled function, one robot
at a time, drawing from the same ``Generator``, so the two give identical trajectories for one
seed (with ``SWARM_FORAGE_ENGINES=per-policy`` the kernel runs a twin compiled for it alone,
``model.engine.kernel_engine``: the same rules, the same trajectories). All of its state is in
the ``Sim`` record, so it can stop at any round and go on later: when its output is full, when
the event log needs emptying, or after a given number of rounds.
``KernelSet`` runs one set chunk by chunk; ``simulate_set`` runs it whole.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pandas as pd

from swarm_forage.model import rules
from swarm_forage.model.engine import TRACE_FIELDS, output
from swarm_forage.model.fastcall import rng_handle
from swarm_forage.model.frames import events_frame, runs_frame
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import EVENT_COLUMNS, Output

__all__ = ["TRACE_FIELDS", "KernelSet", "SetResult", "output", "simulate_set"]

CHUNK_RUNS = 1024  # runs' metrics held at a time: memory does not grow with the set


@dataclass
class SetResult:
    """What one set produced: a row per run, the final tables, the trace and the event log."""

    runs: pd.DataFrame
    q: np.ndarray
    table: np.ndarray
    memory: np.ndarray
    trace: np.ndarray
    events: pd.DataFrame


class KernelSet:
    """One set on the compiled kernel, run on chunk by chunk.

    ``chunks()`` yields ``(runs, events)`` tables as runs finish, holding at most
    ``CHUNK_RUNS`` runs' metrics and one log buffer in memory whatever the set's length.
    """

    def __init__(
        self, scenario: ForagingScenario, seed: int, trace_every: int = 0, events: bool = False
    ) -> None:
        self.scenario = scenario
        opened = set_up(scenario, events=events, kernel=True)
        self.policy, self.engine = opened.policy, opened.engine
        self.params, self.sim = opened.params, opened.sim
        self.rng = np.random.default_rng(seed)
        self.handle = rng_handle(self.rng)  # valid while self.rng lives
        rounds = scenario.runs * (scenario.steps_per_run // scenario.move_steps)
        samples = rounds // trace_every if trace_every > 0 else 0
        runs = min(scenario.runs, CHUNK_RUNS)
        self.out = output(scenario.robots, runs, samples, trace_every)
        self.done = 0  # advance starts the set (start_set) on its first call

    def play(self, out: Output) -> int:
        """``advance`` this set as ``out`` asks (``model.engine``); runs finished into ``out``."""
        return int(self.engine.advance(self.sim, self.params, out, self.handle))

    def chunks(self) -> Iterator[tuple[pd.DataFrame, pd.DataFrame]]:
        log = self.sim.log
        while not rules.set_over(self.sim.floor.clock, self.sim.protocol):
            rows = self.play(self.out)
            events = events_frame(log.rows[: log.count[0]].copy())
            log.count[0] = 0
            frame = runs_frame(self.out.metrics[:rows].copy(), self.done + 1)
            self.done += rows
            yield frame, events

    @property
    def trace(self) -> np.ndarray:
        return self.out.trace[: self.out.samples[0]]


def simulate_set(
    scenario: ForagingScenario, seed: int, trace_every: int = 0, events: bool = False
) -> SetResult:
    """Run one set of ``scenario`` on the compiled kernel with ``np.random.default_rng(seed)``.

    ``trace_every`` > 0 records every robot's (x, z, G, mode) every so many rounds of the set;
    ``events`` keeps the event log.
    """
    run = KernelSet(scenario, seed, trace_every, events)
    parts = list(run.chunks())
    runs = pd.concat([p[0] for p in parts], ignore_index=True)
    log = (
        pd.concat([p[1] for p in parts], ignore_index=True)
        if parts
        else events_frame(np.zeros((0, len(EVENT_COLUMNS)), dtype=np.int64))
    )
    swarm = run.sim.swarm
    return SetResult(runs, swarm.q, swarm.table, swarm.memory, run.trace, log)
