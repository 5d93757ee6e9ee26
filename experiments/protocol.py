"""Running sets: seeds from one root, either engine, in parallel processes, with progress.

A *task* is one set (fresh Q-tables, ``runs`` runs) of one parameter combination with one
seed. Seeds come from the task, never from the worker, so results do not depend on how many
processes (or Dask workers) run them.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from swarm_forage.errors import UsageError
from swarm_forage.experiments import tiers
from swarm_forage.experiments.plugins import load_plugins
from swarm_forage.experiments.tables import tidy_runs

# A set of one step on the code an item's sets run on, its readings named, and that set run
# (which compiles the code, or loads it from numba's cache): shared with the background tier.
from swarm_forage.experiments.tiers import one_step as _tiny
from swarm_forage.experiments.tiers import readings_named as _readings_named
from swarm_forage.experiments.tiers import run_one_step as _tiny_set
from swarm_forage.model.declarations import MAX_SEED
from swarm_forage.model.drivers import open_set
from swarm_forage.model.scenario import ForagingScenario


@dataclass(frozen=True)
class SetTask:
    """One set to run: parameters (public names), which set it is, its seed, the engine."""

    params: dict[str, Any]
    set_index: int
    seed: int
    engine: str = "kernel"
    labels: dict[str, Any] = field(default_factory=dict)
    plugins: tuple[str, ...] = ()  # imported first, wherever the task runs

    def scenario(self) -> ForagingScenario:
        load_plugins(self.plugins)
        return ForagingScenario(rng=self.seed, **self.params)


def set_seeds(root_seed: int, count: int) -> list[int]:
    """``count`` independent seeds spawned from ``root_seed`` (``numpy.random.SeedSequence``)."""
    children = np.random.SeedSequence(root_seed).spawn(count)
    return [int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for c in children]


def stream_task(task: SetTask, scenario: ForagingScenario | None = None) -> Iterator[pd.DataFrame]:
    """Run one set, yielding its tidy per-run rows (``tables.run_columns()``) chunk by chunk.

    At most ``kernel.CHUNK_RUNS`` runs' rows are held at a time, whatever the set's length.
    """
    scenario = task.scenario() if scenario is None else scenario
    for frame in _run_chunks(scenario, task.seed, task.engine):
        yield tidy_runs(
            scenario,
            frame,
            set_index=task.set_index,
            seed=task.seed,
            engine=task.engine,
            labels=task.labels,
        )


def run_task(task: SetTask) -> pd.DataFrame:
    """Run one set and return all its tidy per-run rows (``tables.run_columns()``)."""
    return pd.concat(list(stream_task(task)), ignore_index=True)


def _run_chunks(scenario: ForagingScenario, seed: int, engine: str) -> Iterator[pd.DataFrame]:
    """A set's table of runs (``run`` and every metric), a chunk at a time, on either engine."""
    yield from open_set(scenario, seed, engine).chunks()


def row_sizes(task: SetTask, scenario: ForagingScenario | None = None) -> tuple[int, int]:
    """About how many bytes one run of ``task`` takes: as a CSV line, and held in a table.

    Measured on a row of typical values (a run at its step budget, fractions with 16 digits),
    so that a request whose output cannot fit is refused before any work starts.
    """
    from swarm_forage.model.metrics import METRICS

    scenario = task.scenario() if scenario is None else scenario
    typical = {"run": [scenario.runs]}
    for metric in METRICS:
        if metric.integer:
            typical[metric.name] = [scenario.steps_per_run]
        elif metric.fraction:
            typical[metric.name] = [1 / 3]
        else:
            typical[metric.name] = [-float(scenario.steps_per_run)]
    row = tidy_runs(
        scenario,
        pd.DataFrame(typical),
        set_index=task.set_index,
        seed=task.seed,
        engine=task.engine,
        labels=task.labels,
    )
    line = len(row.to_csv(index=False, header=False).encode())
    return line, int(row.memory_usage(index=False, deep=False).sum())


def check_seed(seed: int, flag: str = "--seed") -> int:
    """A seed numpy and the stores accept, or ``UsageError`` naming the flag."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise UsageError(f"{flag} {seed} must be a whole number in [0, 2**63 - 1]")
    return seed


def check_count(value: int, flag: str) -> int:
    """A count given on the command line (``--sets``, ``--workers``): a whole number >= 1."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UsageError(f"{flag} {value} must be a whole number of at least 1")
    return value


def compiled(item: str | ForagingScenario, engine: str = "kernel") -> bool:
    """Is the code ``engine`` runs ``item``'s sets on (a policy's name: its default scenario)
    in numba's on-disk cache already?

    Asked of the dispatcher that engine runs (``Engine.advance``), whose cache index numba
    writes once it has compiled it. True where nothing compiles (``NUMBA_DISABLE_JIT``) or the
    question cannot be asked of this numba.
    """
    from swarm_forage.model.jit import on_disk

    return on_disk(_advance(_tiny(item), engine)) is not False


def warm_up(
    items: Iterable[str | ForagingScenario],
    engine: str = "kernel",
    say: bool = False,
    here: bool = True,
) -> None:
    """Compile the code ``engine`` runs each item's sets on (a policy's name: its default
    scenario) that numba has not cached yet; with ``here``, load the cached code into this
    process too.

    The paper's nine policies share one compiled engine (``model.engine``), so one compile
    serves all nine; a policy registered from your own code has its own, and so has each of
    the nine with ``SWARM_FORAGE_ENGINES=per-policy`` (and there the kernel's, for each set of
    readings R4-R6 the items have). With ``say``, each compile gets a line on stderr (seconds,
    once), so that a progress bar started afterwards times only the work.

    With ``SWARM_FORAGE_ENGINES=tiered`` (the default) the kernel's items also get their
    policies' own kernel engines, the faster second tier, compiled in a background process on
    idle CPU (``experiments.tiers``, started after the compiles here), and with ``say`` a line
    that says so; the kernel runs each once it is in numba's cache.
    """
    from swarm_forage.model.engine import engine_choice, shares_engine

    items = list(items)
    seen: set[int] = set()  # engines met already, by their compiled entry's identity
    for item in items:
        tiny = _tiny(item)
        unit = id(_advance(tiny, engine))
        if unit in seen:
            continue
        seen.add(unit)
        if not compiled(tiny, engine):
            name = tiny.policy
            what = "the paper's nine policies" if shares_engine(name) else f"policy {name}"
            if engine == "kernel" and engine_choice() == "per-policy":
                what += _readings_named(tiny)
            _say(say, f"compiling the {engine} code of {what}, first use only ...", end="")
            start = time.perf_counter()
            _tiny_set(tiny, engine)
            _say(say, f" {time.perf_counter() - start:.0f} s")
        elif here:
            _tiny_set(tiny, engine)
    # after the compile above, which it would slow down (two vCPUs may share one core)
    later = tiers.launch(items) if engine == "kernel" else []
    if later:
        names = ", ".join(dict.fromkeys(t.policy + _readings_named(t) for t in later))
        _say(
            say,
            f"compiling the faster kernel code of {names} in the background on idle CPU, "
            "first use only (about 5 s each; sets run on the shared code until then)",
        )


def compile_kinds(tasks: Iterable[SetTask]) -> list[ForagingScenario]:
    """One scenario for each kind of compiled code ``tasks`` run on: a policy and its readings
    R4-R6 (``warm_up``'s items, a scenario made for the first task of each kind only). A world
    may set readings too: tasks in other worlds are other kinds."""
    from swarm_forage.model.setup import READING_PARAMETERS

    named = ("policy", "world", *READING_PARAMETERS)
    kinds: dict[tuple, SetTask] = {}
    for task in tasks:
        kind = tuple(task.params.get(name) for name in named)
        kinds.setdefault(kind, task)
    return [task.scenario() for task in kinds.values()]


def _say(say: bool, text: str, end: str = "\n") -> None:
    if say:
        print(text, end=end, file=sys.stderr, flush=True)


def _advance(tiny: ForagingScenario, engine: str) -> Any:
    """The compiled ``advance`` that ``engine`` runs ``tiny``'s sets on."""
    from swarm_forage.model.engine import engine as compile_engine
    from swarm_forage.model.engine import kernel_engine
    from swarm_forage.model.setup import readings

    if engine == "kernel":
        return kernel_engine(tiny.policy, readings(tiny)).advance
    return compile_engine(tiny.policy).advance


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


def exit_with_parent(parent: int) -> None:
    """Pool initializer: end this worker when the process that started it is gone (SIGKILL)."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def run_tasks[T, R](
    items: list[T],
    fn: Callable[[T], R] = run_task,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    warm: Iterable[str | ForagingScenario] = (),
) -> Iterator[tuple[T, R]]:
    """``fn`` over ``items``, yielding ``(item, result)`` as each finishes.

    ``workers`` > 1 uses that many processes (``spawn``; each loads the compiled code that
    ``warm``'s items run on from numba's cache, compiled here first: ``warm_up``). At most two
    items per worker are in flight, so items start in the order given: an interrupted batch
    has covered the first ones. ``progress(1)`` is called after every item.
    """
    if workers <= 1 or len(items) <= 1:
        for item in items:
            result = fn(item)
            if progress:
                progress(1)
            yield item, result
        return
    warm_up(warm, here=False)
    pool = ProcessPoolExecutor(
        workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=exit_with_parent,
        initargs=(os.getpid(),),
    )
    todo, pending = iter(items), {}
    try:
        while True:
            for item in itertools.islice(todo, 2 * workers - len(pending)):
                pending[pool.submit(fn, item)] = item
            if not pending:
                return
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                item = pending.pop(future)
                result = future.result()
                if progress:
                    progress(1)
                yield item, result
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
