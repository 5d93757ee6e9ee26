"""The batch driver: whole sets of runs in one compiled loop over the rulebook.

``advance`` below is the set protocol (runs back to back; each run: reset, then rounds until
every puck is home or the budget is spent; each round: every robot once, in a shuffled order).
It calls the same compiled rules as ``ForagingModel`` (a policy's ``model.engine.Engine``) in
the same order, drawing from the same ``Generator``, so the two give identical trajectories for
one seed. All of its state is in the ``Sim`` record, so it can stop at any round and go on
later: when its output is full, when the event log needs emptying, or after a given number of
rounds. ``KernelSet`` runs one set chunk by chunk; ``simulate_set`` runs it whole.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import pandas as pd

from swarm_forage.model import rules
from swarm_forage.model.engine import Engine
from swarm_forage.model.frames import events_frame, runs_frame
from swarm_forage.model.jit import rule, specialise
from swarm_forage.model.metrics import METRICS
from swarm_forage.model.rules import run_over, set_over
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import (
    BEGUN,
    EVENT_COLUMNS,
    EVENTS_PER_ROBOT_STEP,
    ROUND,
    RUN,
    STARTED,
    Output,
)

TRACE_FIELDS = ("x", "z", "g", "mode")
CHUNK_RUNS = 1024  # runs' metrics held at a time: memory does not grow with the set


@rule
def sample_due(out, clock):
    """A trace sample is owed: the set has reached a multiple of ``trace_every`` rounds."""
    k = out.samples[0]
    return out.trace_every > 0 and k < clock[ROUND] // out.trace_every and k < len(out.trace)


@rule
def sample(swarm, out):
    """Record every robot's (x, z, G, mode) as the next trace sample."""
    k = out.samples[0]
    for i in range(swarm.pos.shape[0]):
        out.trace[k, i, 0] = swarm.pos[i, 0]
        out.trace[k, i, 1] = swarm.pos[i, 1]
        out.trace[k, i, 2] = swarm.carrying[i]
        out.trace[k, i, 3] = swarm.mode[i]
    out.samples[0] = k + 1


def advance(sim, params, out, rng):
    """Run the set on from where it is; returns how many runs' metrics it wrote to ``out``.

    Stops when the set is over, when ``out.metrics`` is full, when ``out.rounds`` reaches 0, or
    (between rounds) when the event log has less room than a round may need.
    """
    clock = sim.floor.clock
    room = EVENTS_PER_ROBOT_STEP * sim.swarm.pos.shape[0]
    capacity = sim.log.rows.shape[0]
    rows = 0
    floor, site, protocol = sim.floor, sim.site, sim.protocol
    if clock[BEGUN] == 0:
        start_set(sim, params)
    while not set_over(clock, protocol):
        if clock[STARTED] == 0:
            start_run(sim, params, rng)
            # a round that ended the previous run is sampled as the Mesa model shows it then:
            # with the next run set up
            if sample_due(out, clock):
                sample(sim.swarm, out)
        while not run_over(floor.tally, clock, site.n_pucks, protocol):
            if out.rounds[0] == 0:
                return rows
            if capacity > 0 and capacity - sim.log.count[0] < room:
                return rows
            play_round(sim, params, rng)
            if out.rounds[0] > 0:
                out.rounds[0] -= 1
            ended = run_over(floor.tally, clock, site.n_pucks, protocol)
            if sample_due(out, clock) and (not ended or clock[RUN] + 1 >= protocol.runs):
                sample(sim.swarm, out)
        close_run(sim, out.metrics[rows])
        rows += 1
        if rows == out.metrics.shape[0]:
            return rows
    return rows


# Bound per policy by ``batch``; the names exist here so that the module reads (and lints) whole.
play_round = start_set = start_run = close_run = rules._unbound


@cache
def batch(engine: Engine) -> Any:
    """The batch loop ``advance(sim, params, out, rng)`` compiled for one policy's engine."""
    return specialise(advance, engine.policy.NAME, **engine.loop)


def output(
    robots: int, runs: int = 1, samples: int = 0, trace_every: int = 0, rounds: int = -1
) -> Output:
    """Where ``advance`` writes: room for ``runs`` runs' metrics and ``samples`` trace rows;
    ``rounds`` is how many rounds one call may take (-1: no limit)."""
    return Output(
        metrics=np.zeros((runs, len(METRICS))),
        trace=np.zeros((samples, robots, len(TRACE_FIELDS)), dtype=np.int64),
        trace_every=int(trace_every),
        samples=np.zeros(1, dtype=np.int64),
        rounds=np.full(1, rounds, dtype=np.int64),
    )


# --- running a set from Python --------------------------------------------------------------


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
        opened = set_up(scenario, events=events)
        self.policy, self.engine = opened.policy, opened.engine
        self.params, self.sim = opened.params, opened.sim
        self.advance = batch(self.engine)
        self.rng = np.random.default_rng(seed)
        rounds = scenario.runs * (scenario.steps_per_run // scenario.move_steps)
        samples = rounds // trace_every if trace_every > 0 else 0
        runs = min(scenario.runs, CHUNK_RUNS)
        self.out = output(scenario.robots, runs, samples, trace_every)
        self.done = 0  # advance starts the set (start_set) on its first call

    def chunks(self) -> Iterator[tuple[pd.DataFrame, pd.DataFrame]]:
        log = self.sim.log
        while not rules.set_over(self.sim.floor.clock, self.sim.protocol):
            rows = self.advance(self.sim, self.params, self.out, self.rng)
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
