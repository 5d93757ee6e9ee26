"""Parameter sweeps: ``forage sweep`` runs a sweep file's tasks, ``forage export`` writes CSV.

``run_planned`` and ``open_store`` are the one run loop and store claim of every command that
runs a sweep: ``forage sweep``, and ``forage reproduce`` (whose protocol is a sweep). Tasks run
in local processes (default) or on a ``dask.distributed`` cluster (``--scheduler``); either way
each finished task is stored at once in the output folder's ``sweep.sqlite``
(``experiments.store``), so a sweep stopped in any way resumes where it was. Seeds come from the
sweep file, never from the worker: 1 process, N processes and Dask give the same numbers.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import socket
import sqlite3
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from swarm_forage.errors import UsageError
from swarm_forage.experiments.output import prepare_out, write_atomic
from swarm_forage.experiments.protocol import (
    SetTask,
    compile_kinds,
    default_workers,
    run_task,
    run_tasks,
    stream_task,
    warm_up,
)
from swarm_forage.experiments.store import (
    FILENAME,
    LABEL_COLUMNS,
    Store,
    StoreError,
    now,
    stored_run,
)
from swarm_forage.experiments.sweepspec import Planned, SweepSpec, load_spec, stale, sweep_source
from swarm_forage.experiments.tables import (
    NUMBER_IDS,
    check_numbers,
    metric_columns,
    param_columns,
    run_columns,
    source_columns,
    summarise,
)
from swarm_forage.model.jit import SOURCE_DIGEST
from swarm_forage.paths import results_dir

Result = dict[str, Any]


def export_columns() -> tuple[str, ...]:
    """The columns of ``forage export --per-run``: every run column, then the labels
    (``sweep``, ``task``, ``rulebook``)."""
    return (*run_columns(), *LABEL_COLUMNS)


# --- running tasks ----------------------------------------------------------------------------


def execute(task: SetTask) -> Result:
    """Run one task wherever it lands (this process, a pool process, a Dask worker), timed.

    Returns ``rows``, ``started``, ``finished``, ``host`` and ``rulebook`` (the rules this
    process runs: a Dask worker may run another version); or ``error`` if the task raised.
    """
    started = now()
    try:
        rows = run_task(task)
    except Exception as err:
        return {"error": f"{type(err).__name__}: {err}"}
    return {
        "rows": rows,
        "started": started,
        "finished": now(),
        "host": socket.gethostname(),
        "rulebook": SOURCE_DIGEST,
    }


def execute_planned(p: Planned) -> Result:
    return execute(p.task)


def run_local(planned: list[Planned], workers: int) -> Iterator[tuple[Planned, Result]]:
    """Run tasks here (``workers`` = 1) or in a pool of processes, yielding as they finish."""
    kernel = compile_kinds(p.task for p in planned if p.task.engine == "kernel")
    return run_tasks(planned, fn=execute_planned, workers=workers, warm=kernel)


def connect(address: str):
    """A ``dask.distributed`` client of the scheduler at ``address``, or a one-line error."""
    try:
        from distributed import Client
    except ImportError:
        raise UsageError(
            "--scheduler needs dask.distributed: pip install 'swarm-forage[cluster]'"
        ) from None
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as err:
        raise UsageError(f"cannot reach the Dask scheduler at {address}: {err}") from None


def run_dask(planned: list[Planned], client) -> Iterator[tuple[Planned, Result]]:
    """Send tasks to a Dask cluster, yielding as they finish; closes ``client`` at the end.

    About twice as many tasks as the cluster has threads are in flight (rechecked every few
    seconds, as workers come and go), so tasks start in the sweep's order.
    """
    from distributed import as_completed

    todo, owner, queue = iter(planned), {}, as_completed()
    checked, window = -math.inf, 4

    def fill() -> None:
        nonlocal checked, window
        if time.monotonic() - checked > 5:
            checked, window = time.monotonic(), max(4, 2 * sum(client.nthreads().values()))
        for p in itertools.islice(todo, max(0, window - len(owner))):
            future = client.submit(execute, p.task, key=f"forage-{p.key}", pure=False)
            owner[future.key] = p
            queue.add(future)

    try:
        fill()
        for future in queue:
            try:
                result = future.result()
            except Exception as err:  # e.g. KilledWorker: the task took down its workers
                result = {"error": f"{type(err).__name__}: {err}"}
            future.release()
            yield owner.pop(future.key), result
            fill()
    finally:
        client.close()


# --- the run loop and the store's claim: forage sweep's and forage reproduce's ---------------


@dataclass
class Outcome:
    """What one session of ``run_planned`` did."""

    stored: int = 0
    interrupted: bool = False
    failures: list[str] = field(default_factory=list)

    @property
    def code(self) -> int:
        """The command's exit code: 130 stopped, 1 tasks failed, 0 done."""
        return 130 if self.interrupted else 1 if self.failures else 0


class _TaskFailed(Exception):
    """A streamed task raised: an error of the task, told apart from one of the store."""


def _streamed(task: SetTask) -> Iterator[pd.DataFrame]:
    try:
        yield from stream_task(task)
    except Exception as err:
        raise _TaskFailed(f"{type(err).__name__}: {err}") from err


def run_planned(
    store: Store,
    todo: list[Planned],
    total: int,
    session: dict[str, Any],
    workers: int = 1,
    client: Any = None,
    desc: str = "tasks",
    unit: str = "task",
) -> Outcome:
    """Run ``todo`` (the ``total`` planned tasks not stored yet), storing each as it finishes.

    ``session`` is this invocation's provenance (the ``sessions`` row). In one local process
    each task's rows stream straight into its transaction, so memory is bounded by
    ``kernel.CHUNK_RUNS`` runs whatever a set's length; several processes or a Dask ``client``
    send each task's table back whole. A task that raises is not stored (the next session
    retries it); Ctrl-C ends the session with what is stored. ``unit`` names a task in the
    progress bar and the messages (``forage reproduce`` calls them sets).
    """
    from tqdm.auto import tqdm

    store.begin_session(**session)
    digest, outcome = store.meta()["sweep_hash"], Outcome()
    here = client is None and (workers <= 1 or len(todo) <= 1)
    if client is None:  # compile first, saying so, so that the bar's rate and ETA are the work's
        for engine in dict.fromkeys(p.task.engine for p in todo):
            kinds = compile_kinds(p.task for p in todo if p.task.engine == engine)
            warm_up(kinds, engine, say=True, here=here)
    results = None if here else run_dask(todo, client) if client else run_local(todo, workers)
    bar = tqdm(
        total=total,
        initial=total - len(todo),
        desc=desc,
        unit=unit,
        dynamic_ncols=True,
        file=sys.stderr,
    )

    def failed(p: Planned, error: str) -> None:
        outcome.failures.append(f"{unit} {p.key} (combination {p.combination}): {error}")

    try:
        if results is None:
            for p in todo:
                try:
                    outcome.stored += store.add(task_info(p, None, digest), _streamed(p.task))
                except _TaskFailed as err:
                    failed(p, str(err))
                bar.update(1)
        else:
            for p, result in results:
                if "error" in result:
                    failed(p, result["error"])
                elif result["rulebook"] != SOURCE_DIGEST:  # its key says these rules computed it
                    failed(
                        p,
                        f"{result['host']} runs rulebook {result['rulebook']}, not this "
                        f"one's {SOURCE_DIGEST} (install the same swarm-forage there)",
                    )
                elif store.add(task_info(p, result, digest), result["rows"]):
                    outcome.stored += 1
                bar.update(1)
    except KeyboardInterrupt:
        outcome.interrupted = True
        bar.close()
        print(
            f"interrupted: {outcome.stored} {unit}s stored this time; run the same command "
            "again to resume",
            file=sys.stderr,
        )
    finally:
        bar.close()
        if results is not None:
            results.close()
        store.end_session(outcome.stored)
    if outcome.failures and not outcome.interrupted:
        print(
            f"{len(outcome.failures)} {unit}(s) failed and were not stored (run again to "
            f"retry); first: {outcome.failures[0]}",
            file=sys.stderr,
        )
    return outcome


def task_info(p: Planned, result: Result | None, digest: str) -> dict[str, Any]:
    """The ``tasks`` row of a task: finished elsewhere (``result``), or streamed here (None).

    A streamed task's ``version``, ``host`` and ``finished`` are filled in by ``Store.add`` as
    its last chunk is stored.
    """
    info = {
        "key": p.key,
        "combination": p.combination,
        "seed_index": p.task.set_index,
        "seed": p.task.seed,
        "engine": p.task.engine,
        "params": p.task.params,
        "sweep_hash": digest,
        "rulebook": SOURCE_DIGEST if result is None else result["rulebook"],
    }
    if result is None:
        return {**info, "started": now()}
    return {
        **info,
        "version": str(result["rows"]["version"].iloc[0]),
        "host": result["host"],
        "started": result["started"],
        "finished": result["finished"],
    }


def open_store(
    out: Path,
    spec: SweepSpec,
    engine: str,
    text: str,
    force: bool,
    fresh: bool = False,
    aliases: Iterable[str] = (),
) -> Store:
    """The folder's store, claimed for ``spec``, whose sweep file ``text`` is kept as sweep.toml.

    A store of another sweep file or engine is refused (nothing touched), unless:

    - ``force``: it is taken over; its tasks stay and this spec's missing ones are added.
    - ``fresh``: a store of the same name (``forage reproduce`` with other arguments) is
      deleted and started afresh, as a folder's ``runs.csv`` always was replaced; one of
      another name is still refused.
    - its digest is one of ``aliases``, digests this same spec had in an earlier release (a
      reproduce folder written before reproduce was a sweep): it is resumed, its tasks kept,
      and claimed under ``spec.digest`` from then on.
    """
    meta = {
        "name": spec.name,
        "sweep_hash": spec.digest,
        "engine": engine,
        "metrics": json.dumps(list(spec.metrics)),
        "sweep_file": text,
    }
    store = None
    try:
        store = Store(out)
        old = store.meta()
        if old and old.get("sweep_hash") in set(aliases) and old.get("engine") == engine:
            force = True
        elif old and fresh:
            if old.get("name") != spec.name:
                raise StoreError(
                    f"{out} holds the results of sweep {old.get('name')!r} ({FILENAME}); "
                    "use another --out"
                )
            if (old.get("sweep_hash"), old.get("engine")) != (spec.digest, engine):
                store.close()
                store = None
                print(
                    f"{out} held a {spec.name} with other arguments; starting afresh",
                    file=sys.stderr,
                )
                for suffix in ("", "-journal", "-wal", "-shm"):
                    (out / (FILENAME + suffix)).unlink(missing_ok=True)
                store = Store(out)
        store.claim(meta, force=force)
        (out / "sweep.toml").write_text(text, encoding="utf-8")
        return store
    except (StoreError, OSError, sqlite3.Error) as err:
        if store is not None:
            store.close()
        if isinstance(err, StoreError):
            raise UsageError(str(err)) from None
        raise UsageError(f"cannot write results to {out / FILENAME}: {err}") from None


def pending(store: Store, planned: list[Planned], unit: str = "task") -> list[Planned]:
    """The ``planned`` tasks not stored yet, in order.

    Those stored under other rules (``sweepspec.stale``) are among them, said in one line: a
    task's key holds the rulebook, so results of other rules are recomputed, never reused;
    their rows stay in the store, labelled by their rulebook.
    """
    done = store.done_keys()
    todo = [p for p in planned if p.key not in done]
    old = stale(todo, done, store.rulebooks())
    if old:
        n = len(old)
        unrecorded = any(rulebook is None for _, rulebook in old)
        print(
            f"{n} stored {unit}{'s were' if n != 1 else ' was'} computed by another version "
            f"of the rules{' (or by one that did not record it)' if unrecorded else ''}; "
            f"recomputing {'them' if n != 1 else 'it'} (the old rows stay in {FILENAME})",
            file=sys.stderr,
        )
    return todo


# --- forage sweep -----------------------------------------------------------------------------


def sweep(
    spec_path: Path | str,
    out: Path | None = None,
    workers: int | None = None,
    engine: str = "kernel",
    scheduler: str | None = None,
    force: bool = False,
) -> int:
    """``forage sweep SPEC``: run what is not yet stored; 0 done, 1 tasks failed, 130 stopped.

    ``spec_path`` is a sweep file, or the name of one shipped in ``data/sweeps``.
    """
    source = sweep_source(spec_path)
    spec = load_spec(source)
    planned = spec.plan(engine)  # checks every combination before anything is written
    if scheduler and workers is not None:
        raise UsageError("give --workers (local processes) or --scheduler (Dask), not both")
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise UsageError(f"--workers {workers} must be at least 1")
    client = connect(scheduler) if scheduler else None
    try:
        out = prepare_out(out or results_dir(spec.name))
        store = open_store(out, spec, engine, source.read_text(encoding="utf-8"), force)
    except BaseException:
        if client is not None:
            client.close()
        raise
    try:
        todo = pending(store, planned)
        where = (
            f"Dask scheduler {scheduler}"
            if scheduler
            else f"{min(workers, max(1, len(todo)))} local process(es)"
        )
        print(
            f"sweep {spec.name}: {len(planned)} tasks ({len(planned) // len(spec.seeds)} "
            f"combinations x {len(spec.seeds)} seeds), {len(planned) - len(todo)} already "
            f"stored, {len(todo)} to run on {where}",
            file=sys.stderr,
        )
        if todo:
            session = {
                "sweep_file": str(spec_path),
                "engine": engine,
                "scheduler": scheduler,
                "workers": None if scheduler else workers,
                "sweep_file_sha256": hashlib.sha256(source.read_bytes()).hexdigest(),
            }
            outcome = run_planned(store, todo, len(planned), session, workers, client, spec.name)
            if outcome.code:
                return outcome.code
        print(f"all {len(planned)} tasks stored in {store.path}; see: forage export {out}")
        return 0
    finally:
        store.close()
        if client is not None:
            client.close()  # closing twice is harmless


# --- forage export ----------------------------------------------------------------------------


def export(folder: Path | str, per: str = "run", output: str = "-") -> int:
    """``forage export FOLDER``: the stored runs (or per-combination summaries) as CSV."""
    frame = export_frame(Path(folder), per=per)
    if output == "-":
        try:
            frame.to_csv(sys.stdout, index=False)
            sys.stdout.flush()
        except BrokenPipeError:  # e.g. `forage export DIR | head`
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    try:
        write_atomic(Path(output), lambda p: frame.to_csv(p, index=False))
    except OSError as err:
        raise UsageError(f"cannot write {output}: {err.strerror or err}") from None
    print(f"wrote {len(frame)} rows to {output}", file=sys.stderr)
    return 0


def export_frame(folder: Path, per: str = "run") -> pd.DataFrame:
    """A sweep folder's results: one row per run, or per parameter combination (``per="set"``).

    Per run: ``run_columns()`` (less metrics the sweep file leaves out), then ``sweep``, ``task``,
    ``rulebook``. Per set: ``sweep``, ``policy``, ``engine``, ``rulebook``, every parameter,
    ``sets``, ``n_runs``, then ``<metric>_mean`` (over runs) and ``<metric>_ci95`` (95% CI over
    the sets' means).
    """
    if not folder.is_dir():
        raise UsageError(f"{folder} is not a folder")
    if not (folder / FILENAME).is_file():
        raise UsageError(f"{folder} holds no sweep results ({FILENAME} is missing)")
    try:
        store = Store(folder)
        try:
            meta = store.meta()
            metrics = json.loads(meta.get("metrics", "[]")) or list(metric_columns())
            late = json.loads(meta.get("late_metrics", "[]"))  # declared after runs were stored
            runs = store.runs()
        finally:
            store.close()
    except (StoreError, sqlite3.Error) as err:
        raise UsageError(f"cannot read {folder / FILENAME}: {err}") from None
    # a damaged cell is refused naming its run, not exported as is or averaged into a summary
    columns = [*NUMBER_IDS, *source_columns(metrics)]
    runs = check_numbers(runs, columns, str(folder / FILENAME), stored_run(runs), late)
    if per == "set":
        # a metric declared after some runs were stored is summarised once all have it
        summarised = [m for m in metrics if m not in late or runs[m].notna().all()]
        return per_set(runs, summarised)
    # per run, a set metric (explored_states_set) is shown by the per-run column it is read from
    shown = set(source_columns(metrics))
    dropped = [m for m in metric_columns() if m not in shown]
    return runs.drop(columns=[m for m in dropped if m in runs])


def per_set(runs: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    """One row per parameter combination and rulebook: mean and 95% CI (``tables.summarise``).

    Sets computed by other rules (kept in a store whose tasks were recomputed) are other rows,
    never averaged with this code's.
    """
    by = ["sweep", "policy", "engine", "rulebook", *param_columns()]
    out_columns = [*by, "sets", "n_runs", *(f"{m}_{s}" for m in metrics for s in ("mean", "ci95"))]
    if runs.empty:
        return pd.DataFrame(columns=out_columns)
    # the parameter ``runs`` would clash with summarise's count of runs
    frame = runs.rename(columns={"runs": "runs_per_set"})
    keys = ["runs_per_set" if c == "runs" else c for c in by]
    table = summarise(frame, by=keys, metrics=metrics).rename(columns={"runs": "n_runs"})
    table = table.rename(columns={"runs_per_set": "runs"})
    return table[out_columns]
