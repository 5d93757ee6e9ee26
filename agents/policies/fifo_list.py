"""FIFO-list: the paper's own policy, a tabu list of recently visited states."""

from agents.policies.base import Policy
from model.jit import rule
from model.rules import N_ACTIONS, best_action, greedy_action, resolve_move

# memory layout: [N_t, entries stored, next slot, then (x, z, G) for each of n_max slots]
SIZE, COUNT, HEAD, SLOTS = 0, 1, 2, 3


@rule
def listed(memory, x, z, g):
    """Is (x, z, G) among the N_t most recently visited states?"""
    capacity = (memory.shape[0] - SLOTS) // 3
    slot = memory[HEAD]
    for _ in range(min(memory[SIZE], memory[COUNT])):
        slot = slot - 1 if slot > 0 else capacity - 1
        base = SLOTS + 3 * slot
        if memory[base] == x and memory[base + 1] == z and memory[base + 2] == g:
            return True
    return False


@rule
def remember(memory, x, z, g):
    """Push a visited state; the oldest leaves first."""
    capacity = (memory.shape[0] - SLOTS) // 3
    base = SLOTS + 3 * memory[HEAD]
    memory[base] = x
    memory[base + 1] = z
    memory[base + 2] = g
    memory[HEAD] = memory[HEAD] + 1 if memory[HEAD] + 1 < capacity else 0
    memory[COUNT] = min(memory[COUNT] + 1, capacity)


class FifoList(Policy):
    """FIFO-list (the paper's proposal), paper eqs. (13)-(14).

    Actions whose resulting state is among the last N_t visited states are ignored; greedy
    (eq. 2) among the rest (eq. 13); if every action is listed, greedy over all. After each Q
    update: Q rose -> N_t - 1, fell -> N_t + 1, else unchanged (eq. 14), kept in
    [Nmin, Nmax] = [2, 15], N_0 = 7. The list holds full states (x, z, G) and empties at each
    run start; the state pushed is the one after the move (assumptions).
    """

    NAME = "fifo-list"
    PARAMS = ("n0", "n_min", "n_max")

    @classmethod
    def memory_size(cls, scenario):
        return SLOTS + 3 * scenario.n_max

    @classmethod
    def listed_states(cls, memory):
        """The tabu list, newest first: the last N_t states pushed."""
        capacity = (len(memory) - SLOTS) // 3
        span = min(int(memory[SIZE]), int(memory[COUNT]))
        slots = [(int(memory[HEAD]) - 1 - k) % capacity for k in range(span)]
        return [tuple(int(v) for v in memory[SLOTS + 3 * s : SLOTS + 3 * s + 3]) for s in slots]

    @staticmethod
    @rule
    def start_run(memory, params):
        memory[:] = 0
        memory[SIZE] = int(params[0])

    @staticmethod
    @rule
    def choose(q, x, z, g, table, memory, params, t, obstacle, home, puck, occupant, rng):
        open_actions = 0
        for a in range(N_ACTIONS):
            nx, nz, ng, _ = resolve_move(x, z, g, a, obstacle, home, puck, occupant)
            if not listed(memory, nx, nz, ng):
                open_actions |= 1 << a
        if open_actions == 0:
            return greedy_action(q[x, z, g], rng)
        return best_action(q[x, z, g], open_actions, rng)

    @staticmethod
    @rule
    def learn(q, x, z, g, a, q_old, q_new, nx, nz, ng, table, memory, params, rng):
        if q_new > q_old:
            memory[SIZE] = max(memory[SIZE] - 1, int(params[1]))
        elif q_new < q_old:
            memory[SIZE] = min(memory[SIZE] + 1, int(params[2]))
        remember(memory, nx, nz, ng)
