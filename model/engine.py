"""A policy's engine: the rulebook's templates compiled for the policies, for every driver.

``engine(policy)`` binds the policies' ``choose`` and ``learn`` (and the metrics' chain) into
the rule templates of ``model.rules`` and below, and returns them as one ``Engine``. Its heart
is ``advance``, one compiled function that both drivers call: the batch kernel
(``model.kernel``) asks it to play whole sets on (``PLAY``); the Mesa model asks it for one
robot's turn at a time (``TURN``), a set's and a run's start and end, and the metrics now. The
envs call ``choose``, ``decide`` and ``learn``, the phases of a step.

The step is inlined in the batch loop (a call would copy the set's record on every robot-step),
and typing that inlined step is most of a first compile. So it is compiled once: for both
drivers, and for all of the paper's nine policies together, whose rules sit behind tests of
``params.policy`` (``PaperParams``; a well-predicted branch a decision). A policy registered
from your own code gets an engine of its own, the same templates bound to it alone. numba
caches them on disk: the first compile takes about half a minute, later processes load it.
The batch kernel has a faster engine too, ``kernel_engine``: one policy's, for the kernel alone,
a set's readings compiled in as constants, at a compile of its own (about 5 s) for each policy
and set of readings. By default (``SWARM_FORAGE_ENGINES=tiered``) the kernel runs it once numba's
cache holds it and the shared engine until then, the way a JIT tiers up: ``forage`` compiles
it in the background (``experiments.tiers``). The results are the same on either.
"""

from __future__ import annotations

import hashlib
import os
from collections import namedtuple
from dataclasses import dataclass
from functools import cache, partial
from typing import Any, NamedTuple

import numpy as np

from swarm_forage.agents.policies import PAPER_POLICIES, Policy, get_policy
from swarm_forage.model import rules
from swarm_forage.model.fastcall import generator
from swarm_forage.model.jit import internal, on_disk, prefetch, rule, specialise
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
from swarm_forage.model.state import (
    BEGUN,
    EVENTS_PER_ROBOT_STEP,
    MOVE_FIELDS,
    ROUND,
    RUN,
    STARTED,
    Move,
    Output,
)

TRACE_FIELDS = ("x", "z", "g", "mode")

# What a call of ``advance`` does (``Output.command[0]``). The batch kernel plays sets on; the
# Mesa model asks for the rest, one robot or one moment of the protocol at a time.
PLAY, TURN, BEGIN_SET, BEGIN_RUN, END_RUN, MEASURE = range(6)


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


def play_round(sim, params, rng, only, move):
    """Every robot once, in a shuffled order; each sees the moves of those before it.

    ``only`` >= 0: robot ``only``'s turn alone, what it did written to ``move`` (the Mesa
    model, which shuffles and ticks the clock itself). One call site of the step for both.
    """
    swarm = sim.swarm
    order = swarm.order
    alone = TURNS and only >= 0
    n = 1 if alone else order.shape[0]
    # Q-tables beyond the caches: fetch the next robot's rows while this one steps
    large = not alone and swarm.q.size > 1 << 20
    if not alone:
        activation_order(order, rng)
    for k in range(n):
        i = only if alone else order[k]
        if large and k + 1 < n:
            j = order[k + 1]
            warm_neighbourhood(swarm.q, j, swarm.pos[j, 0], swarm.pos[j, 1], swarm.carrying[j])
        done = robot_step(sim, i, params, rng)
        if alone:
            keep_move(done, move)
    if not alone:
        tick(sim.floor.clock, sim.protocol)


@rule
def keep_move(m, move):
    """A ``Move``'s fields into ``move`` (float64, ``Move``'s order)."""
    move[0] = m.a
    move[1] = m.forced
    move[2] = m.event
    move[3] = m.r
    move[4] = m.x
    move[5] = m.z
    move[6] = m.g
    move[7] = m.nx
    move[8] = m.nz
    move[9] = m.ng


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


def advance(sim, params, out, handle):
    """What ``out.command`` asks, drawing from the Generator whose addresses ``handle`` holds
    (``model.fastcall``). Returns how many runs' metrics it wrote to ``out.metrics``.

    ``PLAY``: the set on from where it is (runs back to back; each run: reset, then rounds
    until every puck is home or the budget is spent). It stops when the set is over, when
    ``out.metrics`` is full, when ``out.rounds`` reaches 0, or (between rounds) when the event
    log has less room than a round may need. ``TURN``: robot ``out.command[1]``'s step, its
    ``Move`` into ``out.move``. ``BEGIN_SET``, ``BEGIN_RUN``, ``END_RUN`` (the run's metrics into
    ``out.metrics[0]``), ``MEASURE`` (the metrics now, likewise). A kernel engine's (``TURNS``
    False) answers ``TURN`` with -1 and does nothing.
    """
    rng = generator(handle)
    command = out.command[0]
    if command == BEGIN_SET:
        start_set(sim, params)
        return 0
    if command == BEGIN_RUN:
        start_run(sim, params, rng)
        return 0
    if command == END_RUN:
        close_run(sim, out.metrics[0])
        return 1
    if command == MEASURE:
        measure(sim, out.metrics[0])
        return 0
    if command == TURN and not TURNS:
        return -1  # a kernel engine (``kernel_engine``) takes no turns: the Mesa model's is another
    turn = TURNS and command == TURN
    clock = sim.floor.clock
    room = EVENTS_PER_ROBOT_STEP * sim.swarm.pos.shape[0]
    capacity = sim.log.rows.shape[0]
    rows = 0
    floor, site, protocol = sim.floor, sim.site, sim.protocol
    if not turn and clock[BEGUN] == 0:
        start_set(sim, params)
    while turn or not set_over(clock, protocol):
        if not turn:
            if clock[STARTED] == 0:
                start_run(sim, params, rng)
                # a round that ended the previous run is sampled as the Mesa model shows it
                # then: with the next run set up
                if sample_due(out, clock):
                    sample(sim.swarm, out)
            if run_over(floor.tally, clock, site.n_pucks, protocol):
                close_run(sim, out.metrics[rows])
                rows += 1
                if rows == out.metrics.shape[0]:
                    return rows
                continue
            if out.rounds[0] == 0:
                return rows
            if capacity > 0 and capacity - sim.log.count[0] < room:
                return rows
        # the one place the step is compiled into, for both drivers
        play_round(sim, params, rng, out.command[1] if turn else -1, out.move)
        if turn:
            return 0
        if out.rounds[0] > 0:
            out.rounds[0] -= 1
        ended = run_over(floor.tally, clock, site.n_pucks, protocol)
        if sample_due(out, clock) and (not ended or clock[RUN] + 1 >= protocol.runs):
            sample(sim.swarm, out)
    return rows


def output(
    robots: int, runs: int = 1, samples: int = 0, trace_every: int = 0, rounds: int = -1
) -> Output:
    """What ``advance`` reads and writes: room for ``runs`` runs' metrics (at least one) and
    ``samples`` trace rows; ``rounds`` is how many rounds one call may take (-1: no limit)."""
    return Output(
        metrics=np.zeros((max(runs, 1), len(METRICS))),
        trace=np.zeros((samples, robots, len(TRACE_FIELDS)), dtype=np.int64),
        trace_every=int(trace_every),
        samples=np.zeros(1, dtype=np.int64),
        rounds=np.full(1, rounds, dtype=np.int64),
        command=np.array([PLAY, -1], dtype=np.int64),
        move=np.zeros(MOVE_FIELDS, dtype=np.float64),
    )


def as_move(values: np.ndarray) -> Move:
    """``Output.move`` back as a ``Move``."""
    a, forced, event, r, *cells = values.tolist()
    return Move(int(a), bool(forced), int(event), r, *(int(c) for c in cells))


# Bound per policy by ``engine``; the names exist here so that the module reads (and lints) whole.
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
# Does advance take the Mesa model's turns? False in a kernel engine (``kernel_engine``), whose
# step loop then holds no trace of them.
TURNS = True


class Readings(NamedTuple):
    """A set's readings R4-R6 as its step tests them (``model.setup.readings``), which a
    kernel engine (``kernel_engine``) compiles in as constants."""

    pays_in_mode: bool  # R4, rules.pays_in_mode
    learns_repelled: bool  # R5, rules.learns_repelled
    chooses_free_only: bool  # R6, rules.chooses_free_only


def reading_fixed(record):
    """A reading bound as a constant (``READING``, by ``_compiled``): the record is not read."""
    return READING


READING = False


# --- one compiled engine for the paper's nine policies -----------------------------------------
# Each policy rule the step calls is a tree of tests of ``params.policy`` over the nine
# policies' own rules (``_either``), all inlined: the step is typed once for the nine, and
# the tree (four tests deep, not eight) keeps numba's copying of inlined code small.


def choose_either(me, sight, params, t, rng):
    """The ``choose`` of policy ``params.policy``: the lower half's below ``SPLIT``, else the
    upper half's (each a policy's own rule, or a further split)."""
    if params.policy < SPLIT:
        return lower_choose(me, sight, params, t, rng)
    return upper_choose(me, sight, params, t, rng)


def learn_either(me, step, params, rng):
    """The ``learn`` of policy ``params.policy`` (see ``choose_either``)."""
    if params.policy < SPLIT:
        lower_learn(me, step, params, rng)
    else:
        upper_learn(me, step, params, rng)


def start_set_either(me, params):
    """The ``start_set`` of policy ``params.policy`` (see ``choose_either``)."""
    if params.policy < SPLIT:
        lower_start_set(me, params)
    else:
        upper_start_set(me, params)


def start_run_either(me, params):
    """The ``start_run`` of policy ``params.policy`` (see ``choose_either``)."""
    if params.policy < SPLIT:
        lower_start_run(me, params)
    else:
        upper_start_run(me, params)


def senses_by_field(params):
    """Does the shared engine's policy sense? (``params.senses``, set by ``pack``)."""
    return params.senses


def senses_fixed(params):
    """Does a policy's own engine's policy sense? A constant, bound by ``_compiled``."""
    return SENSES


SPLIT = 0
SENSES = False
lower_choose = upper_choose = lower_learn = upper_learn = rules._unbound
lower_start_set = upper_start_set = lower_start_run = upper_start_run = rules._unbound


def _either(template: Any, policies: tuple, rule_name: str, first: int = 0) -> Any:
    """``rule_name`` of whichever of ``policies`` (``params.policy - first``) runs, compiled
    as a tree of tests of ``params.policy`` over the policies' own rules, inlined."""
    if len(policies) == 1:
        return specialise(getattr(policies[0], rule_name), policies[0].NAME, inline=True)
    half = len(policies) // 2
    return specialise(
        template,
        f"{policies[0].NAME}_to_{policies[-1].NAME}",
        inline=True,
        SPLIT=first + half,
        **{
            f"lower_{rule_name}": _either(template, policies[:half], rule_name, first),
            f"upper_{rule_name}": _either(template, policies[half:], rule_name, first + half),
        },
    )


# the built-in classes, as registered when this module loads
_PAPER: tuple[type[Policy], ...] = tuple(get_policy(name) for name in PAPER_POLICIES)


def _paper_fields() -> tuple[str, ...]:
    fields = ["policy", "senses"]
    for policy in _PAPER:
        fields += [f for f in policy.Params._fields if f not in fields]
    return tuple(fields)


#: The shared engine's parameter record: every built-in policy's fields, which one runs
#: (``policy``, its index in ``PAPER_POLICIES``) and whether it senses.
PaperParams = namedtuple("PaperParams", _paper_fields())


def pack_paper(scenario: Any, policy: type[Policy]) -> Any:
    """``scenario``'s parameters for the shared engine, running ``policy`` (a built-in one)."""
    values: dict[str, Any] = {}
    # the running policy last: where two policies share a name, its value is the one kept
    for other in (*(p for p in _PAPER if p is not policy), policy):
        values.update(other.pack(scenario)._asdict())
    return PaperParams(
        policy=_PAPER.index(policy),
        senses="senses" in policy.CAPABILITIES,
        **values,
    )


@dataclass(frozen=True, eq=False)
class Engine:
    """A policy's compiled rules and drivers: what both drivers (and the RL env) call."""

    policy: type[Policy]
    pack: Any  # (scenario) -> the parameter record these rules read
    choose: Any  # (me, sight, clock, protocol, params, rng) -> a: the policy's half of decide
    decide: Any  # (sim, i, params, rng) -> (a, forced)
    learn: Any  # (me, move, physics, params, rng)
    robot_step: Any  # (sim, i, params, rng) -> Move
    start_set: Any  # (sim, params)
    start_run: Any  # (sim, params, rng)
    close_run: Any  # (sim, row)
    measure: Any  # (sim, row): the metrics now
    advance: Any  # (sim, params, out, handle) -> runs written: what the drivers run


#: What ``SWARM_FORAGE_ENGINES`` may say. ``shared`` compiles the paper's nine as one engine for
#: both drivers. ``per-policy`` compiles each policy on its own, and the batch kernel's apart
#: from the Mesa model's: for the kernel alone (no Mesa turn in its loop) and with the set's
#: readings R4-R6 as constants, each policy and set of readings a compile of its own (about a
#: minute for the nine from an empty cache, against 25 s), for a kernel about 10% faster in the
#: median (README, Speed). ``tiered`` (the default) is the shared engine for both drivers, and
#: for the kernel a paper policy's own engine wherever numba's cache holds it already (compiled
#: in the background, ``experiments.tiers``). The results are the same in all three.
ENGINE_CHOICES = ("tiered", "shared", "per-policy")


def engine_choice() -> str:
    """``SWARM_FORAGE_ENGINES``'s value (``ENGINE_CHOICES``; ``tiered`` when unset)."""
    choice = os.environ.get("SWARM_FORAGE_ENGINES", "tiered")
    if choice not in ENGINE_CHOICES:
        raise ValueError(
            f"SWARM_FORAGE_ENGINES={choice!r} is not one of {', '.join(ENGINE_CHOICES)}"
        )
    return choice


def shares_engine(policy: type[Policy] | str) -> bool:
    """Does ``policy`` run on the paper's shared engine (here, with ``SWARM_FORAGE_ENGINES``)?
    In ``tiered``, the Mesa model's does; the kernel's may be its own (``kernel_engine``)."""
    return engine_choice() != "per-policy" and get_policy(policy) in _PAPER


def engine(policy: type[Policy] | str) -> Engine:
    """Compile (or load from numba's cache) the drivers for one policy (a class or its name).

    The paper's nine share one compiled engine (their ``pack`` says which one runs), unless
    ``SWARM_FORAGE_ENGINES=per-policy``; a policy of your own gets its own.
    """
    return _engine(get_policy(policy), _metric_rules(), shares_engine(policy), None)


def kernel_engine(policy: type[Policy] | str, readings: Readings) -> Engine:
    """The engine the batch kernel runs ``policy`` on, in a set with these ``readings``.

    ``engine(policy)``, which the Mesa model runs too; with ``SWARM_FORAGE_ENGINES=per-policy``
    ``own_kernel_engine``: the policy's own, for the kernel alone. ``tiered`` (the default):
    the policy's own where numba's cache holds it already (it is not compiled here: see
    ``experiments.tiers``), else ``engine(policy)``.
    """
    if engine_choice() == "per-policy":
        return own_kernel_engine(policy, readings)
    if engine_choice() == "shared" or not shares_engine(policy):
        return engine(policy)
    own = own_kernel_engine(policy, readings)
    return own if on_disk(own.advance) else engine(policy)


def own_kernel_engine(policy: type[Policy] | str, readings: Readings) -> Engine:
    """``policy``'s own engine for the batch kernel in a set with these ``readings``: its
    ``advance`` without the Mesa model's turn, its step with ``readings`` as constants (the same
    rules, bound otherwise). Built whatever ``SWARM_FORAGE_ENGINES`` says; compiled on first
    call."""
    return _engine(get_policy(policy), _metric_rules(), False, Readings(*readings))


def _metric_rules() -> tuple:
    """The metrics' (name, rule) pairs now: an engine's cache key, so a metric added later
    (``model.metrics``) gets engines that write it."""
    return tuple((m.name, m.rule) for m in METRICS)


@cache
def _engine(
    policy: type[Policy], metrics: tuple, shared: bool, readings: Readings | None
) -> Engine:
    if shared:
        return Engine(policy, partial(pack_paper, policy=policy), **_compiled(_PAPER, metrics))
    return Engine(policy, policy.pack, **_compiled((policy,), metrics, readings))


def _fixed(readings: Readings | None, tag: str) -> dict[str, Any]:
    """The reading rules of ``model.rules`` bound to ``readings`` as constants (none: read)."""
    if readings is None:
        return {}
    # bound by name: a reading rule renamed in model.rules must not leave the engine reading
    unread = [name for name in Readings._fields if not hasattr(rules, name)]
    if unread:
        raise AttributeError(f"model.rules has no reading rule {unread[0]!r} (engine.Readings)")
    return {
        name: specialise(reading_fixed, f"{tag}_{name}", inline=True, READING=bool(value))
        for name, value in readings._asdict().items()
    }


@cache
def _compiled(
    policies: tuple[type[Policy], ...], metrics: tuple, readings: Readings | None = None
) -> dict[str, Any]:
    alone = len(policies) == 1
    tag = policies[0].NAME if alone else "paper"
    how = {"inline": True}
    fixed = _fixed(readings, tag)
    bound = {
        "policy_choose": _either(choose_either, policies, "choose"),
        "policy_learn": _either(learn_either, policies, "learn"),
        "policy_senses": (
            specialise(senses_fixed, tag, SENSES="senses" in policies[0].CAPABILITIES, **how)
            if alone
            else specialise(senses_by_field, tag, **how)
        ),
        **fixed,
    }
    # inlined at numba's level: a call would copy the robot's record (its arrays' structs)
    choose = specialise(rules.choose, tag, **how, **bound)
    senses = bound["policy_senses"]
    decide = specialise(rules.decide, tag, **how, policy_senses=senses, choose=choose, **fixed)
    learn = specialise(rules.learn, tag, **how, **bound)
    steps = {"decide": decide, "learn": learn}
    if readings is not None:  # the reward's reading too, two calls down from the step
        paid = specialise(rules.reward, tag, **fixed)
        steps["act"] = specialise(rules.act, tag, **how, reward=paid)
    step = specialise(rules.robot_step, tag, **how, **steps)
    names = ",".join(name for name, _ in metrics)
    chain = f"metrics_{hashlib.sha1(names.encode()).hexdigest()[:10]}"
    write = compose(list(METRICS))
    begins = {
        "policy_start_run": _either(start_run_either, policies, "start_run"),
        "reset_world": internal(reset_world),
    }
    sets = {"policy_start_set": _either(start_set_either, policies, "start_set")}
    ends = {"write_metrics": write, "finish_run": internal(finish_run)}
    # a kernel engine (readings fixed) is the batch kernel's alone: no Mesa turn in its loop
    turns = {} if readings is None else {"TURNS": False}
    # The parts of advance take the whole Sim: compiled without Python wrappers.
    parts = {
        "play_round": specialise(play_round, tag, inline=True, robot_step=step, **turns),
        "start_run": specialise(start_run, tag, internal=True, **begins),
        "close_run": specialise(close_run, chain, internal=True, **ends),
        "measure": specialise(measure, chain, internal=True, write_metrics=write),
        "start_set": specialise(start_set, tag, internal=True, **sets),
    }
    return {
        "choose": choose,
        "decide": decide,
        "learn": learn,
        "robot_step": step,
        "start_set": specialise(start_set, tag, **sets),
        "start_run": specialise(start_run, tag, **begins),
        "close_run": specialise(close_run, chain, **ends),
        "measure": specialise(measure, chain, write_metrics=write),
        "advance": specialise(advance, tag, **parts, **turns),
    }
