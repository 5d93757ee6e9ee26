"""The rulebook: every rule of the foraging task, once, as small compiled functions.

Both drivers call these and nothing else for the task's rules: ``ForagingModel`` (Mesa, one
robot at a time) and ``model.kernel`` (whole sets in one compiled loop). The state they read
and change is the ``Sim`` record of ``model.state``. Every random draw goes through
``rng.random()`` on the numpy ``Generator`` passed in, which numba advances exactly as numpy
does; hence the same seed gives the same trajectory in both drivers.

A robot's step has three phases, each written once:

``decide``  repulsion (``repulsion``) overrides the policy when another robot is near;
            otherwise the policy chooses (``choose``) from what the robot senses (``sense``);
``act``     the move, its reward, the world's update (pucks, occupancy, visits, counts, mode,
            the event log);
``learn``   Q-learning (eq. 15), then the policy's own bookkeeping.

``choose``, ``decide``, ``learn`` and ``robot_step`` (all three phases in a row) are templates
compiled by ``model.engine.engine``, which binds ``policy_choose``, ``policy_learn`` and
``policy_senses`` (to one policy's rules, or to the paper's nine behind tests of which one
runs). The RL environments (``swarm_forage.envs``) call the same phases one at a time.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_forage.model.jit import rule
from swarm_forage.model.state import (
    COLLISION,
    COLLISIONS,
    DEPOSIT,
    PICKUP,
    PICKUPS,
    PUCKS_HOME,
    REPULSION,
    REPULSIONS,
    ROBOT_COLLISIONS,
    ROUND,
    RUN,
    RUN_STEP,
    SET_STEP,
    STARTED,
    WALL_COLLISIONS,
    Grid,
    Learned,
    Move,
    Robot,
    Sight,
)

# Actions, in the paper's order. NORTH is +z.
NORTH, SOUTH, EAST, WEST = 0, 1, 2, 3
ACTIONS = ("NORTH", "SOUTH", "EAST", "WEST")
N_ACTIONS = 4
ALL_ACTIONS = 0b1111  # the bit mask of every action
DX = (0, 0, 1, -1)
DZ = (1, -1, 0, 0)

# What a move did.
MOVED, COLLIDED, PICKED, DEPOSITED = 0, 1, 2, 3

# Robot modes (paper, section II-A).
SEARCHING, GRABBING, HOMING, DEPOSIT_MODE = 0, 1, 2, 3
MODES = ("Searching", "Grabbing", "Homing", "Deposit")

# What the policies' clock t counts (``temperature_clock``, reading R3), as Protocol holds it.
TIME_STEPS, DECISIONS, RUNS = 0, 1, 2


# --- random choices -------------------------------------------------------------------------


@rule
def random_index(n, rng):
    """A uniform integer in [0, n) from one ``rng.random()`` draw."""
    return min(int(rng.random() * n), n - 1)


@rule
def activation_order(order, rng):
    """Shuffle ``order`` in place (Fisher-Yates): each round, robots act in a random order."""
    for i in range(order.shape[0] - 1, 0, -1):
        j = random_index(i + 1, rng)
        order[i], order[j] = order[j], order[i]


@rule
def best_action(values, allowed, rng):
    """Index of the largest of ``values[a]`` over actions in the bit mask ``allowed``.

    Ties break uniformly at random (one draw, only when there is a tie); -1 if none is allowed,
    the first allowed if every allowed value is NaN.
    All four allowed (the usual case) is a branch of its own, where the mask is a constant.
    """
    if allowed == ALL_ACTIONS:
        return _best_among(values, ALL_ACTIONS, rng)
    return _best_among(values, allowed, rng)


@rule(inline=True)
def _best_among(values, allowed, rng):
    """``best_action``'s search, inlined at each call so that a constant mask folds away."""
    best = -np.inf
    ties = 0
    for a in range(N_ACTIONS):
        if allowed & (1 << a):
            v = values[a]
            if v > best:
                best = v
                ties = 1
            elif v == best:
                ties += 1
    if ties == 0:
        # none allowed (-1), or every allowed value NaN, which has no largest: the first allowed
        # (never -1 for a caller to index with)
        for a in range(N_ACTIONS):
            if allowed & (1 << a):
                return a
        return -1
    pick = random_index(ties, rng) if ties > 1 else 0
    for a in range(N_ACTIONS):
        if allowed & (1 << a) and values[a] == best:
            if pick == 0:
                return a
            pick -= 1
    return -1


@rule
def greedy_action(values, rng):
    """Paper eq. (2): argmax over all four actions, ties at random."""
    return best_action(values, ALL_ACTIONS, rng)


@rule
def random_member(allowed, rng):
    """A uniformly random action among those in the bit mask ``allowed`` (-1 if empty).

    All four allowed: ``random_index(N_ACTIONS)``, the same draw, without counting."""
    if allowed == ALL_ACTIONS:
        return random_index(N_ACTIONS, rng)
    count = 0
    for a in range(N_ACTIONS):
        if allowed & (1 << a):
            count += 1
    if count == 0:
        return -1
    pick = random_index(count, rng)
    for a in range(N_ACTIONS):
        if allowed & (1 << a):
            if pick == 0:
                return a
            pick -= 1
    return -1


@rule
def sample_weights(w0, w1, w2, w3, rng):
    """Draw an action with probability proportional to the four non-negative weights."""
    total = w0 + w1 + w2 + w3
    u = rng.random() * total
    if u < w0:
        return 0
    if u < w0 + w1:
        return 1
    if u < w0 + w1 + w2:
        return 2
    return 3


@rule
def sample_among(w0, w1, w2, w3, allowed, rng):
    """``sample_weights`` among the actions in the bit mask ``allowed``: the others weigh 0.

    All four allowed: ``sample_weights`` itself, draw for draw. Should every allowed action
    weigh 0, uniform among them (``random_member``).
    """
    if allowed == ALL_ACTIONS:
        return sample_weights(w0, w1, w2, w3, rng)
    v0 = w0 if allowed & 1 else 0.0
    v1 = w1 if allowed & 2 else 0.0
    v2 = w2 if allowed & 4 else 0.0
    v3 = w3 if allowed & 8 else 0.0
    if v0 + v1 + v2 + v3 <= 0.0:
        return random_member(allowed, rng)
    return sample_weights(v0, v1, v2, v3, rng)


@rule
def best_value(values, allowed):
    """The largest of ``values[a]`` over the actions in the bit mask ``allowed`` (-inf if none)."""
    best = -np.inf
    for a in range(N_ACTIONS):
        if allowed & (1 << a):
            best = max(best, values[a])
    return best


@rule
def temperature(t_max, decay, t):
    """Paper eq. (6) read in closed form: T = Tmax * exp(-d t) + 1."""
    return t_max * math.exp(-decay * t) + 1.0


@rule
def temperature_recursive(t_max, decay, n):
    """Paper eq. (6) read as a recursion, "Tnew = e^-dt Tmax + 1" applied at each decision:
    T <- exp(-d) T + 1 from T = Tmax, after ``n`` decisions. Summed in closed form,
    T = Tmax exp(-d n) + (1 - exp(-d n)) / (1 - exp(-d)), which settles at 1 / (1 - exp(-d))
    (about 112 for d = 0.009); with d = 0 it grows by 1 a decision."""
    if decay == 0.0:
        return t_max + n
    # expm1, not 1 - exp: for a decay too small for 1 - exp(-d) to differ from 0 the sum is n
    return t_max * math.exp(-decay * n) + math.expm1(-decay * n) / math.expm1(-decay)


@rule
def schedule(params, t):
    """The temperature of Boltzmann and simulated annealing at clock ``t``, by the reading of
    eq. (6) their ``temperature_form`` names (0 closed, 1 recursive); ``t`` counts what their
    ``temperature_clock`` says (``policy_clock``: time-steps, decisions or runs).

    Recursive: each tick of the clock first updates T ("Tnew"), then T is used, so the n-th
    tick sees n + 1 updates and T >= 1, as in the closed form (with Tmax = 0 the first T is 1,
    not 0). In time-steps a tick is a decision, ``move_steps`` of them (n = t / ``move_steps``);
    otherwise it is one of the decisions or runs ``t`` counts (n = t)."""
    if params.temperature_form == 1:
        ticks = t // params.move_steps if params.temperature_clock == TIME_STEPS else t
        return temperature_recursive(params.t_max, params.decay, ticks + 1)
    return temperature(params.t_max, params.decay, t)


# --- sensing and moving ---------------------------------------------------------------------


@rule(inline=True)
def cells(site, floor):
    """The ``Grid`` of a set's state: what a move is resolved against."""
    return Grid(site.obstacle, site.home, floor.puck, floor.occupant)


@rule
def blocked(grid, x, z):
    """A cell a robot cannot enter: outside the arena, an obstacle, or another robot."""
    width, height = grid.obstacle.shape
    if x < 0 or z < 0 or x >= width or z >= height:
        return True
    return grid.obstacle[x, z] or grid.occupant[x, z] >= 0


@rule(inline=True)
def resolve_move(grid, x, z, g, a):
    """Where action ``a`` takes a robot in state (x, z, G), and what happens.

    Returns ``(x', z', G', event)``. A collision leaves the robot where it was. A searching robot
    entering a puck's cell picks it up; a carrying robot entering home deposits its puck.
    """
    tx = x + DX[a]
    tz = z + DZ[a]
    if blocked(grid, tx, tz):
        return x, z, g, COLLIDED
    if g == 0 and grid.puck[tx, tz]:
        return tx, tz, 1, PICKED
    if g == 1 and grid.home[tx, tz]:
        return tx, tz, 0, DEPOSITED
    return tx, tz, g, MOVED


@rule
def sense(grid, x, z, g):
    """What a robot in (x, z, G) senses: the state each of its four actions would lead to.

    The paper's robot "observes the available states S_t from the current state s_t": for each
    neighbouring cell, whether it is blocked, holds a puck or is home (assumption A29). Every
    action is in ``free`` here; ``choose`` narrows it (``available_actions``).
    """
    x0, z0, g0, _ = resolve_move(grid, x, z, g, 0)
    x1, z1, g1, _ = resolve_move(grid, x, z, g, 1)
    x2, z2, g2, _ = resolve_move(grid, x, z, g, 2)
    x3, z3, g3, _ = resolve_move(grid, x, z, g, 3)
    return Sight((x0, x1, x2, x3), (z0, z1, z2, z3), (g0, g1, g2, g3), ALL_ACTIONS)


@rule
def unsensed(x, z, g, free):
    """The ``Sight`` a policy that does not sense gets: every action leads nowhere new; the
    actions it may choose among are ``free``."""
    return Sight((x, x, x, x), (z, z, z, z), (g, g, g, g), free)


@rule
def free_moves(sight, x, z):
    """The bit mask of the moves a robot at (x, z) senses as free: those its ``sight`` says
    lead elsewhere (a blocked move leaves it where it is). All four when none is free: a
    collision cannot be avoided then (reading R6)."""
    free = 0
    for a in range(N_ACTIONS):
        if sight.x[a] != x or sight.z[a] != z:
            free |= 1 << a
    return free if free else ALL_ACTIONS


@rule
def hits_robot(grid, x, z):
    """A move into cell (x, z) that collides hits another robot (not a wall or a box)."""
    width, height = grid.occupant.shape
    return 0 <= x < width and 0 <= z < height and grid.occupant[x, z] >= 0


# The readings the step tests, each read through a rule of its own: so that an engine may bind
# a set's readings as constants instead (``model.engine.kernel_engine``, with
# ``SWARM_FORAGE_ENGINES=per-policy``), and its step then holds no test of them at all.


@rule(inline=True)
def pays_in_mode(physics):
    """Reading R4 (``reward_timing``): pick-up and deposit are paid at the robot's next step, in
    Grabbing or Deposit mode, not for the move that enters the puck's cell or home."""
    return physics.reward_in_mode


@rule(inline=True)
def learns_repelled(physics):
    """Reading R5 (``repulsion_learning``): a move repulsion chose is learned from."""
    return physics.learn_repelled


@rule(inline=True)
def chooses_free_only(protocol):
    """Reading R6 (``available_actions``): a policy chooses only among the moves it senses as
    free."""
    return protocol.free_moves_only


@rule
def reward(physics, g_before, mode_before, event, home_after):
    """The paper's rewards, added up when several apply in one step.

    +100 picking up, +100 depositing, -1 a collision, -1 a step carrying a puck, -1 a step that
    leaves a robot without a puck in the home region. The pick-up and deposit rewards are paid
    for the move that enters the puck's cell or home, or (``reward_timing``, reading R4) for
    the robot's next step, the one it takes in Grabbing or Deposit mode (``mode_before``).
    """
    # the reading is read where it is tested, not once ahead: read ahead, it cost the shared
    # engine 12-14 instructions a robot-step (callgrind, benchmarks/instructions.py)
    r = 0.0
    if event == COLLIDED:
        r += physics.penalty_collision
    elif event == PICKED and not pays_in_mode(physics):
        r += physics.reward_pickup
    elif event == DEPOSITED and not pays_in_mode(physics):
        r += physics.reward_deposit
    if pays_in_mode(physics):
        if mode_before == GRABBING:
            r += physics.reward_pickup
        elif mode_before == DEPOSIT_MODE:
            r += physics.reward_deposit
    if g_before == 1:
        r += physics.penalty_carry
    elif home_after:
        r += physics.penalty_home
    return r


@rule
def lowest_step_reward(physics):
    """The most negative reward one step can give (collision plus carry or home penalty)."""
    return min(0.0, physics.penalty_collision) + min(
        0.0, physics.penalty_carry, physics.penalty_home
    )


@rule
def _nearer(m, x, z, nx, nz):
    """Fold a neighbour at (nx, nz) into each action's squared distance to the nearest one."""
    return (
        min(m[0], (x + DX[0] - nx) ** 2 + (z + DZ[0] - nz) ** 2),
        min(m[1], (x + DX[1] - nx) ** 2 + (z + DZ[1] - nz) ** 2),
        min(m[2], (x + DX[2] - nx) ** 2 + (z + DZ[2] - nz) ** 2),
        min(m[3], (x + DX[3] - nx) ** 2 + (z + DZ[3] - nz) ** 2),
    )


@rule(inline=True)
def repulsion_action(grid, pos, i, reach2, rng):
    """Repulsion: with another robot within the radius, move as far from it as possible.

    For each action whose target cell is free, take the squared distance from the target to the
    nearest robot within ``reach2`` (squared cells, between cell centres); the largest wins,
    ties at random. Returns -1 when no robot is near or no target is free; then the policy
    decides. Neighbours are found by checking every robot's position when the swarm is smaller
    than the disc, else by scanning the disc's cells: the same set either way, so the cost per
    robot never grows with the swarm.
    """
    x = pos[i, 0]
    z = pos[i, 1]
    width, height = grid.occupant.shape
    r2 = int(reach2)  # squared distances between cells are whole numbers
    reach = int(math.sqrt(r2))
    big = 1 << 40
    m = (big, big, big, big)
    if 2 * pos.shape[0] <= (2 * reach + 1) ** 2:
        for j in range(pos.shape[0]):
            nx = pos[j, 0]
            nz = pos[j, 1]
            if j != i and (nx - x) ** 2 + (nz - z) ** 2 <= r2:
                m = _nearer(m, x, z, nx, nz)
    else:
        for dx in range(max(-reach, -x), min(reach, width - 1 - x) + 1):
            span = reach
            while dx * dx + span * span > r2:
                span -= 1
            nx = x + dx
            for nz in range(max(z - span, 0), min(z + span, height - 1) + 1):
                j = grid.occupant[nx, nz]
                if j >= 0 and j != i:
                    m = _nearer(m, x, z, nx, nz)
    if m[0] == big:
        return -1
    free = 0
    for a in range(N_ACTIONS):
        if not blocked(grid, x + DX[a], z + DZ[a]):
            free |= 1 << a
    return best_action(m, free, rng)


# --- learning -------------------------------------------------------------------------------


@rule
def max_q(q, x, z, g):
    """max_a Q(s, a) for s = (x, z, G)."""
    best = q[x, z, g, 0]
    for a in range(1, N_ACTIONS):
        best = max(best, q[x, z, g, a])
    return best


@rule(inline=True)
def q_update(me, move, physics):
    """Paper eq. (15), Q-learning: Q(s,a) += alpha (r + gamma max_a' Q(s',a') - Q(s,a)).

    ``me`` is the robot in s = (x, z, G) before the move; returns the old and new Q(s, a).
    """
    old = me.q[me.x, me.z, me.g, move.a]
    target = move.r + physics.gamma * max_q(me.q, move.nx, move.nz, move.ng)
    new = old + physics.alpha * (target - old)
    me.q[me.x, me.z, me.g, move.a] = new
    return old, new


@rule
def next_mode(mode, event):
    """The mode state machine: Searching -> Grabbing -> Homing -> Deposit -> Searching."""
    if event == PICKED:
        return GRABBING
    if event == DEPOSITED:
        return DEPOSIT_MODE
    if mode == GRABBING:
        return HOMING
    if mode == DEPOSIT_MODE:
        return SEARCHING
    return mode


# --- the clock and the run ------------------------------------------------------------------


@rule
def policy_clock(clock, protocol):
    """The ``t`` of the temperature schedules (reading R3, ``temperature_clock``): time-steps
    (the run's, or the set's with ``global_t``), the robot's decisions (one a move: every robot
    makes one a round, so the run's or the set's rounds), or the runs finished in the set."""
    if protocol.temperature_clock == RUNS:
        return clock[RUN]
    steps = clock[SET_STEP] if protocol.global_t else clock[RUN_STEP]
    if protocol.temperature_clock == DECISIONS:
        return steps // protocol.move_steps
    return steps


@rule
def tick(clock, protocol):
    """A round is over: every robot has made one move, which took ``move_steps`` time-steps."""
    clock[RUN_STEP] += protocol.move_steps
    clock[SET_STEP] += protocol.move_steps
    clock[ROUND] += 1


@rule
def reset_world(sim, rng):
    """Start a run: pucks back on the floor, robots at their start cells, counters at zero.

    The world's ``puck_cells`` are the fixed puck cells; when there are none, ``n_pucks`` pucks
    go to distinct cells drawn uniformly from ``floor_cells`` (a partial Fisher-Yates shuffle).
    """
    site, floor, swarm = sim.site, sim.floor, sim.swarm
    floor.puck[:, :] = False
    floor.occupant[:, :] = -1
    floor.visited[:, :, :] = False
    floor.tally[:] = 0
    floor.reward[0] = 0.0
    if site.puck_cells.shape[0] > 0:
        for k in range(site.puck_cells.shape[0]):
            floor.puck[site.puck_cells[k, 0], site.puck_cells[k, 1]] = True
    else:
        pool = floor.pool
        for k in range(pool.shape[0]):
            pool[k] = k
        for k in range(site.n_pucks):
            j = k + random_index(pool.shape[0] - k, rng)
            pool[k], pool[j] = pool[j], pool[k]
            floor.puck[site.floor_cells[pool[k], 0], site.floor_cells[pool[k], 1]] = True
    for i in range(site.starts.shape[0]):
        x = site.starts[i, 0]
        z = site.starts[i, 1]
        swarm.pos[i, 0] = x
        swarm.pos[i, 1] = z
        swarm.carrying[i] = 0
        swarm.mode[i] = SEARCHING
        swarm.gauge[i, 0] = 0.0
        swarm.gauge[i, 1] = 0.0
        floor.occupant[x, z] = i
        floor.visited[x, z, 0] = True
    floor.clock[RUN_STEP] = 0
    floor.clock[STARTED] = 1


@rule
def all_home(tally, n_pucks):
    """Every puck is home: the run is won (an RL episode terminates, rather than truncates)."""
    return tally[PUCKS_HOME] >= n_pucks


@rule
def run_over(tally, clock, n_pucks, protocol):
    """A run ends when every puck is home, or when the next move would not fit its budget."""
    if all_home(tally, n_pucks):
        return True
    return clock[RUN_STEP] + protocol.move_steps > protocol.steps_per_run


@rule
def finish_run(sim):
    """After the run's metrics are written: fold its visits into the set's, count it."""
    floor = sim.floor
    for x in range(floor.visited.shape[0]):
        for z in range(floor.visited.shape[1]):
            for g in range(2):
                floor.seen[x, z, g] = floor.seen[x, z, g] or floor.visited[x, z, g]
    floor.clock[RUN] += 1
    floor.clock[STARTED] = 0


@rule
def set_over(clock, protocol):
    """Every run of the set is done."""
    return clock[RUN] >= protocol.runs


# --- one robot's step -----------------------------------------------------------------------


@rule(inline=True)
def robot(swarm, i):
    """Robot ``i`` as a rule sees it: its state and its rows of the swarm's arrays."""
    return Robot(
        i,
        swarm.pos[i, 0],
        swarm.pos[i, 1],
        swarm.carrying[i],
        swarm.q[i],
        swarm.table[i],
        swarm.memory[i],
        swarm.gauge[i],
    )


@rule(inline=True)
def record_event(log, clock, i, kind, x, z):
    """Append an event to the log, if the log is on (capacity > 0) and has room."""
    k = log.count[0]
    if k < log.rows.shape[0]:
        row = log.rows[k]
        row[0] = clock[RUN] + 1
        row[1] = clock[RUN_STEP]
        row[2] = i
        row[3] = kind
        row[4] = x
        row[5] = z
        log.count[0] = k + 1


@rule(inline=True)
def act(sim, i, a, forced):
    """Robot ``i`` takes action ``a``: the move, its reward, and the world's update.

    On a collision the robot stays and the collision counters rise (all, and into a robot or
    into a wall or box); otherwise it moves, a
    picked-up puck leaves the floor, a delivered one is counted. The state after the move is
    marked visited, the mode advances, and the event log (when on) records what happened.
    """
    site, floor, swarm = sim.site, sim.floor, sim.swarm
    x = swarm.pos[i, 0]
    z = swarm.pos[i, 1]
    g = swarm.carrying[i]
    logging = sim.log.rows.shape[0] > 0
    grid = cells(site, floor)
    if forced:
        floor.tally[REPULSIONS] += 1
        if logging:
            record_event(sim.log, floor.clock, i, REPULSION, x, z)
    nx, nz, ng, event = resolve_move(grid, x, z, g, a)
    r = reward(sim.physics, g, swarm.mode[i], event, site.home[nx, nz])
    if event == COLLIDED:
        floor.tally[COLLISIONS] += 1
        if hits_robot(grid, x + DX[a], z + DZ[a]):
            floor.tally[ROBOT_COLLISIONS] += 1
        else:
            floor.tally[WALL_COLLISIONS] += 1
    else:
        floor.occupant[x, z] = -1
        floor.occupant[nx, nz] = i
        swarm.pos[i, 0] = nx
        swarm.pos[i, 1] = nz
        if event == PICKED:
            floor.puck[nx, nz] = False
            floor.tally[PICKUPS] += 1
        elif event == DEPOSITED:
            floor.tally[PUCKS_HOME] += 1
    if logging and event != MOVED:
        kind = COLLISION if event == COLLIDED else PICKUP if event == PICKED else DEPOSIT
        record_event(sim.log, floor.clock, i, kind, nx, nz)
    floor.visited[nx, nz, ng] = True
    floor.reward[0] += r
    swarm.carrying[i] = ng
    swarm.mode[i] = next_mode(swarm.mode[i], event)
    return Move(a, forced, event, r, x, z, g, nx, nz, ng)


@rule(inline=True)
def repulsion(sim, i, rng):
    """Repulsion's half of ``decide``: the action it imposes on robot ``i`` now, or -1.

    -1 when no other robot is near, or when robot ``i`` carries a puck and repulsion applies
    only while searching (``repulsion_scope``). Its draws (ties) come before the policy's.
    """
    if sim.physics.repulsion_searching_only and sim.swarm.carrying[i] == 1:
        return -1
    grid = cells(sim.site, sim.floor)
    return repulsion_action(grid, sim.swarm.pos, i, sim.physics.repulsion_r2, rng)


def choose(me, sight, clock, protocol, params, rng):
    """The policy's half of ``decide``: its action when repulsion has not decided.

    ``sight`` is what the robot senses (``sense``); a policy that does not sense gets
    ``unsensed`` instead. ``sight.free`` is the actions it may choose among: all four, or
    (``available_actions = "free"``, reading R6) the moves ``sight`` shows as free. The policy
    also sees the clock ``t`` of eq. (6). Compiled by ``engine``; the RL
    environment's ``PolicyAgent`` calls it too.
    """
    free = free_moves(sight, me.x, me.z) if chooses_free_only(protocol) else ALL_ACTIONS
    if policy_senses(params):
        sight = Sight(sight.x, sight.z, sight.g, free)
    else:
        sight = unsensed(me.x, me.z, me.g, free)
    return policy_choose(me, sight, params, policy_clock(clock, protocol), rng)


def decide(sim, i, params, rng):
    """Robot ``i``'s action: repulsion's when another robot is near, else the policy's.

    Returns ``(a, forced)``. The policy sees the robot's own state and arrays, what it senses
    (only if the policy senses, ``policy_senses``) and the clock ``t``. Compiled by ``engine``.
    """
    a = repulsion(sim, i, rng)
    if a >= 0:
        return a, True
    me = robot(sim.swarm, i)
    # sensing costs four neighbour lookups; a policy that does not sense never pays for them,
    # unless it may choose only among the free moves (which it senses then)
    if policy_senses(params) or chooses_free_only(sim.protocol):
        sight = sense(cells(sim.site, sim.floor), me.x, me.z, me.g)
    else:
        sight = unsensed(me.x, me.z, me.g, ALL_ACTIONS)
    return choose(me, sight, sim.floor.clock, sim.protocol, params, rng), False


def learn(me, move, physics, params, rng):
    """Learning from a move: Q-learning (eq. 15), then the policy's bookkeeping.

    ``me`` is the robot as it was before the move. The policy learns from the action actually
    taken, also when repulsion chose it; unless ``repulsion_learning = "skipped"`` (reading R5),
    when a move repulsion chose is not learned from at all: no Q update, no bookkeeping.
    Compiled by ``engine``.
    """
    if move.forced and not learns_repelled(physics):
        return
    old, new = q_update(me, move, physics)
    policy_learn(me, Learned(move.a, old, new, move.nx, move.nz, move.ng), params, rng)


def robot_step(sim, i, params, rng):
    """One robot's step: decide, act, learn. Returns the ``Move``. Compiled by ``engine``."""
    a, forced = decide(sim, i, params, rng)
    me = robot(sim.swarm, i)
    move = act(sim, i, a, forced)
    learn(me, move, sim.physics, params, rng)
    return move


def _unbound(*args):  # pragma: no cover - replaced by model.engine.engine
    raise NotImplementedError("bound by swarm_forage.model.engine.engine")


# Bound by ``engine``; the names exist here so that the module reads (and lints) whole.
policy_choose = policy_learn = policy_senses = _unbound
