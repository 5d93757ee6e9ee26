"""The environments' compiled steps: the rulebook's phases, one robot's turn at a time.

The RL environments run the rules both drivers run (``model.rules``), in the same order and
drawing from the same ``Generator``, so that a seed gives the model's trajectory:

``begin_run``   a run begins: ``reset_world`` (random pucks are drawn here);
``select``      the k-th robot of the round becomes the selected agent: at the round's start the
                order is shuffled (``activation_order``); then repulsion's verdict
                (``repulsion``, with its tie draws) and what the robot senses (``sense``);
``take``        its action is applied (``act``); after the round's last robot the clock
                advances (``tick``) and the run may be over (``run_over``, ``all_home``);
``take_then_select``  both in one call, when nothing may draw between them, with the next
                robot's observation;
``play_round``  the parallel environment's round: ``select`` then ``take`` for every robot in
                the shuffled order, each robot's action given beforehand.

A policy's own draws (``choose``, ``learn``) fall between ``select`` and ``take`` and after
``take``. By default the AEC step calls ``take_then_select``; with ``defer_selection`` it calls
``take`` alone and ``select`` when its next agent is asked for (``ForagingEnv.agent_selection``),
so that a ``PolicyAgent`` learns before the next robot's draws, as in the model.

Calling compiled code from Python costs what numba's dispatch costs, so the environments call
it as the Mesa model does (``model.fastcall``): directly, for their own fixed argument types,
with the Generator passed as the addresses of its bit generator.
"""

from __future__ import annotations

# ``direct`` and ``rng_handle`` are the environments' too: named here, where they call the turns
from swarm_forage.model.fastcall import direct as direct
from swarm_forage.model.fastcall import generator
from swarm_forage.model.fastcall import rng_handle as rng_handle
from swarm_forage.model.jit import internal, rule, specialise
from swarm_forage.model.rules import (
    N_ACTIONS,
    act,
    activation_order,
    all_home,
    cells,
    repulsion,
    reset_world,
    run_over,
    sense,
    tick,
)

#: Channels of the local view, in order (``local_view``).
VIEW_CHANNELS = ("walls", "pucks", "robots", "home", "carrying")
#: The shape of what ``select`` fills: per action, the state (x, z, G) it leads to
SIGHT = (N_ACTIONS, 3)


# --- the turns -------------------------------------------------------------------------------


def _begin_run(sim, handle):
    """A run begins: pucks back on the floor (or drawn anew), robots at their starts."""
    reset_world(sim, generator(handle))


begin_run = specialise(_begin_run, "env", reset_world=internal(reset_world))


@rule(inline=True)
def select(sim, k, handle, sight):
    """The k-th robot of the round is up: returns ``(i, forced)`` and fills ``sight``.

    At the round's start (k = 0) the order is shuffled. ``forced`` is repulsion's action for
    robot ``i`` (-1: the robot's own choice counts). ``sight[a]`` is the state (x, z, G)
    action a would lead to: what the robot senses (``sense``).
    """
    rng = generator(handle)
    order = sim.swarm.order
    if k == 0:
        activation_order(order, rng)
    i = order[k]
    forced = repulsion(sim, i, rng)
    seen = sense(
        cells(sim.site, sim.floor), sim.swarm.pos[i, 0], sim.swarm.pos[i, 1], sim.swarm.carrying[i]
    )
    for a in range(4):
        sight[a, 0] = seen.x[a]
        sight[a, 1] = seen.z[a]
        sight[a, 2] = seen.g[a]
    return i, forced


@rule(inline=True)
def take(sim, i, a, forced, last):
    """Robot ``i`` takes action ``a``: ``(reward, event, over, won, x, z, G)``.

    ``last``: the round's last robot; then the clock advances and ``over`` says whether the
    run is over, ``won`` whether every puck is home. (x, z, G) is the robot's state after.
    """
    move = act(sim, i, a, forced)
    over = False
    won = False
    if last:
        tick(sim.floor.clock, sim.protocol)
        over = run_over(sim.floor.tally, sim.floor.clock, sim.site.n_pucks, sim.protocol)
        won = all_home(sim.floor.tally, sim.site.n_pucks)
    return move.r, move.event, over, won, move.nx, move.nz, move.ng


def _take_then_select(sim, i, a, forced, last, k, handle, sight, seen):
    """``take``, then (unless the run is over) ``select`` the k-th robot: one call for both.

    Returns ``take``'s tuple, then the next robot and repulsion's verdict (-1, -1 when the run
    is over); ``seen`` gets the next robot's observation (``observe_into``), ``sight`` what it
    senses. Compiled once per kind of observation (``take_then_select``).
    """
    r, event, over, won, x, z, g = take(sim, i, a, forced, last)
    j = -1
    forced_next = -1
    if not over:
        j, forced_next = select(sim, k, handle, sight)
        observe_into(sim, j, seen)
    return r, event, over, won, x, z, g, j, forced_next


@rule
def play_round(sim, actions, rewards, moves, sight, handle):
    """A round with every robot's action given: each in the shuffled order, as in the AEC env.

    ``actions[i]`` is robot i's; repulsion may override it. Writes ``rewards[i]`` and
    ``moves[i]`` = (action taken, repelled, event, turn in the round); ``sight`` is scratch.
    Returns ``(over, won)``.
    """
    n = sim.swarm.order.shape[0]
    over = False
    won = False
    for k in range(n):
        i, forced = select(sim, k, handle, sight)
        a = forced if forced >= 0 else actions[i]
        r, event, over, won, _, _, _ = take(sim, i, a, forced >= 0, k == n - 1)
        rewards[i] = r
        moves[i, 0] = a
        moves[i, 1] = forced >= 0
        moves[i, 2] = event
        moves[i, 3] = k
    return over, won


# --- what robots observe ---------------------------------------------------------------------


@rule
def local_view(sim, i, out):
    """Robot i's egocentric view into ``out[channel, row, column]`` (``VIEW_CHANNELS``).

    The robot is at the centre; row 0 is north, column 0 west, as the rendered arena. Outside
    the arena counts as wall; ``robots`` marks the others; ``carrying`` is G everywhere.
    """
    grid = cells(sim.site, sim.floor)
    width, height = grid.obstacle.shape
    k = out.shape[1]
    r = k // 2
    x0 = sim.swarm.pos[i, 0]
    z0 = sim.swarm.pos[i, 1]
    g = float(sim.swarm.carrying[i])
    for row in range(k):
        z = z0 + r - row
        for col in range(k):
            x = x0 - r + col
            out[4, row, col] = g
            if x < 0 or z < 0 or x >= width or z >= height:
                out[0, row, col] = 1.0
                out[1, row, col] = 0.0
                out[2, row, col] = 0.0
                out[3, row, col] = 0.0
            else:
                j = grid.occupant[x, z]
                out[0, row, col] = 1.0 if grid.obstacle[x, z] else 0.0
                out[1, row, col] = 1.0 if grid.puck[x, z] else 0.0
                out[2, row, col] = 1.0 if j >= 0 and j != i else 0.0
                out[3, row, col] = 1.0 if grid.home[x, z] else 0.0


@rule
def local_views(sim, out):
    """Every robot's ``local_view``, ``out[i]`` for robot i."""
    for i in range(out.shape[0]):
        local_view(sim, i, out[i])


@rule
def states(sim, out):
    """Every robot's state (x, z, G) into ``out[i]``."""
    for i in range(out.shape[0]):
        out[i, 0] = sim.swarm.pos[i, 0]
        out[i, 1] = sim.swarm.pos[i, 1]
        out[i, 2] = sim.swarm.carrying[i]


@rule
def state_of(sim, i, out):
    """Robot i's state (x, z, G) into ``out``."""
    out[0] = sim.swarm.pos[i, 0]
    out[1] = sim.swarm.pos[i, 1]
    out[2] = sim.swarm.carrying[i]


#: ``_take_then_select`` for each kind of observation.
take_then_select = {
    "state": specialise(_take_then_select, "state", observe_into=state_of),
    "local": specialise(_take_then_select, "local", observe_into=local_view),
}


def _unbound(*args):  # pragma: no cover - bound by specialise
    raise NotImplementedError("bound per observation by take_then_select")


observe_into = _unbound
