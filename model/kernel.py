"""The batch driver: whole sets of runs in one compiled loop over the rulebook.

``advance`` below is the set protocol (runs back to back; each run: reset, then rounds until
every puck is home or the budget is spent; each round: every robot once, in a shuffled order).
It calls the same compiled rules as ``ForagingModel`` in the same order, drawing from the same
``Generator``, so the two give identical trajectories for one seed. All of its state is in the
``Sim`` record, so it can stop at any round and go on later: when its output is full, when the
event log needs emptying, or after a given number of rounds.

``engine(policy)`` compiles the rule templates for one policy (numba caches them on disk: the
first compile of a policy takes seconds, later processes load it). ``simulate_set`` runs one set
and returns its table of runs.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import pandas as pd

from swarm_forage.agents.policies import Policy, get_policy
from swarm_forage.model import rules
from swarm_forage.model.jit import internal, prefetch, rule, specialise
from swarm_forage.model.layout import layout
from swarm_forage.model.metrics import METRICS, compose
from swarm_forage.model.rules import (
    activation_order,
    finish_run,
    reset_world,
    robot,
    run_over,
    set_over,
    tick,
)
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.state import (
    BEGUN,
    EVENT_COLUMNS,
    EVENT_KINDS,
    EVENTS_PER_ROBOT_STEP,
    ROUND,
    RUN,
    STARTED,
    Output,
    Sim,
    allocate,
)

TRACE_FIELDS = ("x", "z", "g", "mode")
CHUNK_RUNS = 1024  # runs' metrics held at a time: memory does not grow with the set
LOG_ROWS = 1 << 16  # the event log's buffer, emptied whenever it may fill up


@rule
def warm_neighbourhood(q, j, x, z, g):
    """Ask the CPU to fetch robot j's Q rows of the four cells it may move to next.

    A hint, no effect on results: with a thousand robots the Q-tables outgrow the caches, and
    fetching the next robot's rows while this one steps hides the memory latency.
    """
    width, height = q.shape[1], q.shape[2]
    row = (((j * width + x) * height + z) * 2 + g) * 4  # flat index of Q[j, x, z, g, 0]
    if z + 1 < height:
        prefetch(q, row + 8)
    if z > 0:
        prefetch(q, row - 8)
    if x + 1 < width:
        prefetch(q, row + height * 8)
    if x > 0:
        prefetch(q, row - height * 8)


# --- templates, compiled per policy by ``engine`` -------------------------------------------


def start_set(sim, params):
    """A set begins: fresh policy state for every robot (Q is zero, or R-Max's optimism)."""
    for i in range(sim.swarm.pos.shape[0]):
        policy_start_set(robot(sim.swarm, i), params)
    sim.floor.seen[:, :, :] = False
    sim.floor.clock[BEGUN] = 1


def start_run(sim, params, rng):
    """A run begins: the world reset, every robot's policy told."""
    reset_world(sim, rng)
    for i in range(sim.swarm.pos.shape[0]):
        policy_start_run(robot(sim.swarm, i), params)


def close_run(sim, row):
    """A run ends: its metrics into ``row`` (``model.metrics`` order), its visits kept."""
    write_metrics(sim, row, 0)
    finish_run(sim)


def measure(sim, row):
    """Every metric's value now, part-way through a run, into ``row``."""
    write_metrics(sim, row, 0)


def play_round(sim, params, rng):
    """Every robot once, in a shuffled order; each sees the moves of those before it."""
    swarm = sim.swarm
    order = swarm.order
    n = order.shape[0]
    large = swarm.q.size > 1 << 20  # Q-tables beyond the caches: fetch the next robot's rows
    activation_order(order, rng)
    for k in range(n):
        i = order[k]
        if large and k + 1 < n:
            j = order[k + 1]
            warm_neighbourhood(swarm.q, j, swarm.pos[j, 0], swarm.pos[j, 1], swarm.carrying[j])
        robot_step(sim, i, params, rng)
    tick(sim.floor.clock, sim.protocol)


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
    floor, world, protocol = sim.floor, sim.world, sim.protocol
    if clock[BEGUN] == 0:
        start_set(sim, params)
    while not set_over(clock, protocol):
        if clock[STARTED] == 0:
            start_run(sim, params, rng)
            # a round that ended the previous run is sampled as the Mesa model shows it then:
            # with the next run set up
            if sample_due(out, clock):
                sample(sim.swarm, out)
        while not run_over(floor.tally, clock, world.n_pucks, protocol):
            if out.rounds[0] == 0:
                return rows
            if capacity > 0 and capacity - sim.log.count[0] < room:
                return rows
            play_round(sim, params, rng)
            if out.rounds[0] > 0:
                out.rounds[0] -= 1
            ended = run_over(floor.tally, clock, world.n_pucks, protocol)
            if sample_due(out, clock) and (not ended or clock[RUN] + 1 >= protocol.runs):
                sample(sim.swarm, out)
        close_run(sim, out.metrics[rows])
        rows += 1
        if rows == out.metrics.shape[0]:
            return rows
    return rows


# Bound per policy by ``engine``; the names exist here so that the module reads (and lints) whole.
robot_step = policy_start_set = policy_start_run = write_metrics = rules._unbound


@dataclass(frozen=True)
class Engine:
    """A policy's compiled rules and drivers: what both drivers (and the RL env) call."""

    policy: type[Policy]
    choose: Any  # (me, sight, clock, protocol, params, rng) -> a: the policy's half of decide
    decide: Any  # (sim, i, params, rng) -> (a, forced)
    learn: Any  # (me, move, physics, params, rng)
    robot_step: Any  # (sim, i, params, rng) -> Move
    start_set: Any  # (sim, params)
    start_run: Any  # (sim, params, rng)
    close_run: Any  # (sim, row)
    measure: Any  # (sim, row): the metrics now
    advance: Any  # (sim, params, out, rng) -> runs written


def engine(policy: type[Policy] | str) -> Engine:
    """Compile (or load from numba's cache) the drivers for one policy (a class or its name)."""
    metrics = tuple((m.name, m.rule) for m in METRICS)
    return _engine(get_policy(policy), metrics)


@cache
def _engine(policy: type[Policy], metrics: tuple) -> Engine:
    tag = policy.NAME
    senses = "senses" in policy.CAPABILITIES
    # inlined at numba's level: a call would copy the robot's record (its arrays' structs)
    bound = {
        "policy_choose": specialise(policy.choose, tag, inline=True),
        "policy_learn": specialise(policy.learn, tag, inline=True),
    }
    choose = specialise(rules.choose, tag, inline=True, POLICY_SENSES=senses, **bound)
    decide = specialise(rules.decide, tag, inline=True, POLICY_SENSES=senses, choose=choose)
    learn = specialise(rules.learn, tag, inline=True, **bound)
    step = specialise(rules.robot_step, tag, inline=True, decide=decide, learn=learn)
    names = ",".join(name for name, _ in metrics)
    chain = f"metrics_{hashlib.sha1(names.encode()).hexdigest()[:10]}"
    write = compose(list(METRICS))
    begins = {"policy_start_run": internal(policy.start_run), "reset_world": internal(reset_world)}
    sets = {"policy_start_set": internal(policy.start_set)}
    ends = {"write_metrics": write, "finish_run": internal(finish_run)}
    # The compiled loop's own parts take the whole Sim: compiled without Python wrappers.
    loop = {
        "play_round": specialise(play_round, tag, inline=True, robot_step=step),
        "start_run": specialise(start_run, tag, internal=True, **begins),
        "close_run": specialise(close_run, chain, internal=True, **ends),
        "start_set": specialise(start_set, tag, internal=True, **sets),
    }
    return Engine(
        policy=policy,
        choose=choose,
        decide=decide,
        learn=learn,
        robot_step=step,
        start_set=specialise(start_set, tag, **sets),
        start_run=specialise(start_run, tag, **begins),
        close_run=specialise(close_run, chain, **ends),
        measure=specialise(measure, chain, write_metrics=write),
        advance=specialise(advance, tag, **loop),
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


def runs_frame(metrics: np.ndarray, first_run: int) -> pd.DataFrame:
    """Rows of metrics (``model.metrics`` order) as a table: ``run`` (1-based), then each."""
    columns = {"run": np.arange(first_run, first_run + len(metrics), dtype=np.int64)}
    for k, metric in enumerate(METRICS):
        values = metrics[:, k]
        columns[metric.name] = values.astype(np.int64) if metric.integer else values
    return pd.DataFrame(columns)


def events_frame(rows: np.ndarray) -> pd.DataFrame:
    """Rows of the event log as a table: ``model.state.EVENT_COLUMNS``, kinds by name."""
    frame = pd.DataFrame(rows, columns=list(EVENT_COLUMNS))
    frame["kind"] = pd.Categorical.from_codes(frame["kind"], categories=list(EVENT_KINDS))
    return frame


class KernelSet:
    """One set on the compiled kernel, run on chunk by chunk.

    ``chunks()`` yields ``(runs, events)`` tables as runs finish, holding at most
    ``CHUNK_RUNS`` runs' metrics and one log buffer in memory whatever the set's length.
    """

    def __init__(
        self, scenario: ForagingScenario, seed: int, trace_every: int = 0, events: bool = False
    ) -> None:
        self.scenario = scenario
        self.policy = get_policy(scenario.policy)
        self.engine = engine(self.policy)
        self.params = self.policy.pack(scenario)
        self.sim: Sim = allocate(scenario, layout(scenario), self.policy, LOG_ROWS if events else 0)
        self.rng = np.random.default_rng(seed)
        rounds = scenario.runs * (scenario.steps_per_run // scenario.move_steps)
        samples = rounds // trace_every if trace_every > 0 else 0
        self.out = Output(
            metrics=np.zeros((min(scenario.runs, CHUNK_RUNS), len(METRICS))),
            trace=np.zeros((samples, scenario.robots, len(TRACE_FIELDS)), dtype=np.int64),
            trace_every=int(trace_every),
            samples=np.zeros(1, dtype=np.int64),
            rounds=np.full(1, -1, dtype=np.int64),
        )
        self.done = 0  # advance starts the set (start_set) on its first call

    def chunks(self) -> Iterator[tuple[pd.DataFrame, pd.DataFrame]]:
        log = self.sim.log
        while not rules.set_over(self.sim.floor.clock, self.sim.protocol):
            rows = self.engine.advance(self.sim, self.params, self.out, self.rng)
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
