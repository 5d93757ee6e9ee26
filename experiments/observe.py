"""What a set did where: the cells robots spent their rounds in by mode, the Q-tables it ended
with, and (if asked) its event log, for ``forage run``'s ``trajectory.png`` and ``events.csv``.

Computed on the compiled kernel, a bounded chunk of rounds at a time: the kernel samples every
robot's (x, z, G, mode) after each round into a buffer that is folded into the visit counts and
emptied between chunks, and the event log is handed on chunk by chunk, so memory does not grow
with the set. The kernel and the Mesa driver give identical trajectories and logs for one seed
(``tests/test_equivalence.py``), so this is what either engine did.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from swarm_forage.model.frames import events_frame
from swarm_forage.model.kernel import CHUNK_RUNS, KernelSet, output
from swarm_forage.model.metrics import metric_names
from swarm_forage.model.rules import MODES, set_over
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.state import EVENT_COLUMNS

TRACE_ROUNDS = 4096  # rounds sampled per kernel call: the trace buffer's length


@dataclass
class Observed:
    """One set, seen from above."""

    runs: int  # runs finished
    steps: int  # time-steps of all its runs
    visits: np.ndarray  # int64 (modes, width, height): robot-rounds spent in each cell, by mode
    q: np.ndarray  # the Q-tables at the end of the set (robots, width, height, G, action)
    obstacle: np.ndarray  # [x, z]
    home: np.ndarray  # [x, z]
    puck_cells: np.ndarray  # (k, 2): the layout's fixed puck cells (none when placed at random)


def observe_set(
    scenario: ForagingScenario,
    seed: int,
    events: Callable[[pd.DataFrame], None] | None = None,
) -> Observed:
    """Run one set on the kernel with ``np.random.default_rng(seed)``, counting visits; with
    ``events``, hand it the event log a chunk at a time (``model.state.EVENT_COLUMNS``)."""
    kernel = KernelSet(scenario, seed, events=events is not None)
    sim = kernel.sim
    width, height = sim.site.obstacle.shape
    out = output(scenario.robots, min(scenario.runs, CHUNK_RUNS), TRACE_ROUNDS, 1, 0)
    steps = metric_names().index("steps")
    visits = np.zeros(len(MODES) * width * height, dtype=np.int64)
    runs = total = 0
    logged = False
    while not set_over(sim.floor.clock, sim.protocol):
        out.samples[0] = 0
        out.rounds[0] = TRACE_ROUNDS
        rows = kernel.advance(sim, kernel.params, out, kernel.rng)
        trace = out.trace[: out.samples[0]]
        cells = (trace[..., 3] * width + trace[..., 0]) * height + trace[..., 1]
        visits += np.bincount(cells.ravel(), minlength=visits.size)
        runs += rows
        total += int(out.metrics[:rows, steps].sum())
        log = sim.log
        if events is not None and log.count[0]:
            events(events_frame(log.rows[: log.count[0]].copy()))
            log.count[0] = 0
            logged = True
    if events is not None and not logged:  # nothing happened: still a table with its columns
        events(events_frame(np.zeros((0, len(EVENT_COLUMNS)), dtype=np.int64)))
    return Observed(
        runs=runs,
        steps=total,
        visits=visits.reshape(len(MODES), width, height),
        q=sim.swarm.q.copy(),
        obstacle=np.asarray(sim.site.obstacle).copy(),
        home=np.asarray(sim.site.home).copy(),
        puck_cells=np.asarray(sim.site.puck_cells).copy(),
    )
