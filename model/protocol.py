"""Running sets: seeds from one root, either engine, in parallel processes, with progress.

A *task* is one set (fresh Q-tables, ``runs`` runs) of one parameter combination with one
seed. Seeds come from the task, never from the worker, so results do not depend on how many
processes (or Dask workers) run them.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from model.results import tidy_runs
from model.scenario import ForagingScenario

ENGINES = ("kernel", "mesa")


@dataclass(frozen=True)
class SetTask:
    """One set to run: parameters (public names), which set it is, its seed, the engine."""

    params: dict[str, Any]
    set_index: int
    seed: int
    engine: str = "kernel"
    labels: dict[str, Any] = field(default_factory=dict)

    def scenario(self) -> ForagingScenario:
        return ForagingScenario(rng=self.seed, **self.params)


def set_seeds(root_seed: int, count: int) -> list[int]:
    """``count`` independent seeds spawned from ``root_seed`` (``numpy.random.SeedSequence``)."""
    children = np.random.SeedSequence(root_seed).spawn(count)
    return [int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for c in children]


def run_task(task: SetTask) -> pd.DataFrame:
    """Run one set and return its tidy per-run rows (``model.results.RUN_COLUMNS``)."""
    scenario = task.scenario()
    if task.engine == "kernel":
        from model.kernel import simulate_set

        frame = simulate_set(scenario, task.seed).runs
    elif task.engine == "mesa":
        from model.model import ForagingModel

        frame = ForagingModel(scenario=scenario, collect_steps=False).run_set()
    else:
        raise ValueError(f"unknown engine {task.engine!r} (known: {', '.join(ENGINES)})")
    return tidy_runs(scenario, frame, set_index=task.set_index, seed=task.seed,
                     engine=task.engine, labels=task.labels)  # fmt: skip


def warm_up(policies: Iterable[str]) -> None:
    """Compile (or load from cache) the kernel for each policy in this process."""
    from model.kernel import simulate_set

    for name in dict.fromkeys(policies):
        simulate_set(ForagingScenario(policy=name, runs=1, steps_per_run=1), 0)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


def run_tasks(
    tasks: list[SetTask],
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
) -> Iterator[tuple[SetTask, pd.DataFrame]]:
    """Run tasks, yielding ``(task, rows)`` as each finishes (in completion order).

    ``workers`` > 1 uses that many processes (``spawn``: each loads the compiled kernel from
    numba's cache). ``progress(1)`` is called after every task.
    """
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            rows = run_task(task)
            if progress:
                progress(1)
            yield task, rows
        return
    if any(t.engine == "kernel" for t in tasks):
        warm_up(t.params.get("policy", "fifo-list") for t in tasks if t.engine == "kernel")
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        pending = {pool.submit(run_task, task): task for task in tasks}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    task = pending.pop(future)
                    rows = future.result()
                    if progress:
                        progress(1)
                    yield task, rows
        finally:
            for future in pending:
                future.cancel()
