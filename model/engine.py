"""A policy's engine: the rulebook's templates compiled for one policy, for every driver.

``engine(policy)`` binds a policy's ``choose`` and ``learn`` (and the metrics' chain) into the
rule templates of ``model.rules`` and below, and returns them as one ``Engine``: the robot's
step for the Mesa model and the environments, a set's and a run's start and end, the metrics
now, and the parts the batch loop (``model.kernel``) is compiled from. numba caches them on
disk: the first compile of a policy takes seconds, later processes load it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cache
from typing import Any

from swarm_forage.agents.policies import Policy, get_policy
from swarm_forage.model import rules
from swarm_forage.model.fastcall import generator
from swarm_forage.model.jit import internal, prefetch, rule, specialise
from swarm_forage.model.metrics import METRICS, compose
from swarm_forage.model.rules import (
    activation_order,
    finish_run,
    reset_world,
    robot,
    run_over,
    tick,
)
from swarm_forage.model.state import BEGUN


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


# Bound per policy by ``engine``; the names exist here so that the module reads (and lints) whole.
def robot_turn(sim, i, params, handle):
    """``robot_step`` with its draws from the Generator whose addresses ``handle`` holds
    (``model.fastcall``): the Mesa model's call per robot, at the cost of the call alone."""
    return robot_step(sim, i, params, generator(handle))


@rule
def shuffle(order, handle):
    """A round begins: the activation order shuffled (``activation_order``), by handle."""
    activation_order(order, generator(handle))


@rule
def close_round(sim):
    """A round ends: the clock ticks; True when the run is over (``run_over``)."""
    tick(sim.floor.clock, sim.protocol)
    return run_over(sim.floor.tally, sim.floor.clock, sim.site.n_pucks, sim.protocol)


robot_step = policy_start_set = policy_start_run = write_metrics = rules._unbound


@dataclass(frozen=True, eq=False)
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
    robot_turn: Any  # (sim, i, params, handle) -> Move: robot_step, its Generator by handle
    loop: dict[str, Any]  # the batch loop's parts, for compiled callers only (model.kernel)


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
    # The batch loop's own parts take the whole Sim: compiled without Python wrappers.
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
        robot_turn=specialise(robot_turn, tag, robot_step=step),
        loop=loop,
    )
