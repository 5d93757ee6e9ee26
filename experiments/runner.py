"""``forage run``: one set of one scenario, its table of runs, its picture and its provenance.

The set is computed once (``observe.Watch``): its runs stream to ``runs.csv`` as they finish
while its visits are counted for ``trajectory.png``. ``provenance.json`` says whether the run
completed or was interrupted (Ctrl-C), and what was kept.
"""

from __future__ import annotations

import sys
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from swarm_forage.experiments.figures import trajectory_figure
from swarm_forage.experiments.observe import Observed, Watch
from swarm_forage.experiments.output import CsvStream, check_room, prepare_out, write_json
from swarm_forage.experiments.plugins import absolute, load_plugins
from swarm_forage.experiments.protocol import SetTask, check_seed, row_sizes, warm_up
from swarm_forage.experiments.tables import provenance, tidy_runs
from swarm_forage.model.layout import layout
from swarm_forage.model.metrics import metric_names
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.paths import results_dir


def shown() -> list[str]:
    """The columns ``forage run`` prints: the run, then every metric."""
    return ["run", *metric_names()]


SHOWN = 10  # runs printed at each end of a longer set (runs.csv has them all)


def run_set(
    params: dict[str, Any],
    seed: int = 0,
    engine: str = "kernel",
    out: Path | None = None,
    plugins: tuple[str, ...] = (),
    events: bool = False,
) -> tuple[pd.DataFrame, Path]:
    """Run one set (fresh Q-tables, then ``runs`` runs) once, and write to ``out``: ``runs.csv``,
    ``trajectory.png`` (``events.csv`` too, with ``events``) and ``provenance.json``.

    Rows are streamed to ``runs.csv`` as runs finish, so memory does not grow with ``runs``;
    the table returned holds every run of a set of up to ``2 * SHOWN`` runs, else the first
    and last ``SHOWN`` (``rows.attrs["runs"]`` is the set's count). Ctrl-C at any point keeps
    the finished runs in ``runs.csv.partial`` and writes ``provenance.json`` marked interrupted.
    """
    check_seed(seed)
    load_plugins(plugins)
    scenario = ForagingScenario(**params)  # validates before any work
    out = prepare_out(out or results_dir("run"))
    where = layout(scenario)
    if where.unreachable:
        print(
            f"map {where.arena.name}: {where.unreachable} free cell(s) cannot be reached from the "
            "starts; exploration counts reachable states only",
            file=sys.stderr,
        )
    task = SetTask(scenario.params(), 1, seed, engine, plugins=absolute(plugins))
    line, _ = row_sizes(task, scenario)
    check_room(out, line * scenario.runs, f"runs.csv of {scenario.runs} runs")
    meta = {
        "seed": seed,
        "engine": engine,
        "parameters": scenario.params(),
        "plugins": plugins,
        "reachable_cells": where.n_cells,
        "unreachable_cells": where.unreachable,
    }
    finished = Finished()
    try:
        rows, seen = stream_set(task, scenario, out, events, finished)
        trajectory_figure(seen, f"{scenario.policy}, seed {seed}", out / "trajectory.png")
        finished.files.append("trajectory.png")
    except KeyboardInterrupt:
        write_json(out / "provenance.json", provenance(**meta, **finished.record(True)))
        raise
    write_json(out / "provenance.json", provenance(**meta, **finished.record(False)))
    return rows, out


@dataclass
class Finished:
    """What a ``forage run`` has written so far, for its provenance."""

    runs: int = 0
    files: list[str] = field(default_factory=list)

    def record(self, interrupted: bool) -> dict[str, Any]:
        status = "interrupted" if interrupted else "complete"
        return {"status": status, "runs_finished": self.runs, "files": list(self.files)}


def stream_set(
    task: SetTask,
    scenario: ForagingScenario,
    out: Path,
    events: bool,
    finished: Finished | None = None,
) -> tuple[pd.DataFrame, Observed]:
    """Run the set once, appending its rows to ``runs.csv`` (and its log to ``events.csv``)
    chunk by chunk; return the rows to show and what the set did.

    Ctrl-C keeps the runs finished so far in ``runs.csv.partial`` and says so (exit 130).
    """
    from tqdm.auto import tqdm

    finished = Finished() if finished is None else finished
    warm_up([scenario], task.engine, say=True)  # before the bar: it times the work
    runs = task.params["runs"]
    head = tail = pd.DataFrame()
    with (
        tqdm(total=runs, desc=f"{task.params['policy']} set", unit="run", file=sys.stderr) as bar,
        CsvStream(out / "runs.csv") as csv,
        CsvStream(out / "events.csv") if events else nullcontext() as log,
    ):
        watch = Watch(scenario, task.seed, task.engine, log.write if log else None)
        try:
            for frame in watch_chunks(watch):
                rows = tidy_runs(
                    scenario, frame, set_index=task.set_index, seed=task.seed, engine=task.engine
                )
                csv.write(rows)
                finished.runs += len(rows)
                bar.update(len(rows))
                if len(head) < SHOWN:
                    head = pd.concat([head, rows.iloc[: SHOWN - len(head)]], ignore_index=True)
                tail = pd.concat([tail, rows], ignore_index=True).iloc[-SHOWN:]
        except KeyboardInterrupt:
            kept = csv.abandon()
            if log is not None and log.abandon():
                finished.files.append("events.csv.partial")
            if kept:
                finished.files.append(kept.name)
            where = f"; the {csv.rows} finished runs are in {kept}" if kept else ""
            print(f"interrupted{where}", file=sys.stderr)
            raise
    finished.files += ["runs.csv", *(["events.csv"] if events else [])]
    first = head.iloc[: max(0, runs - len(tail))]  # a short set: no row twice
    frame = pd.concat([first, tail], ignore_index=True)
    frame.attrs["runs"] = runs
    frame.attrs["steps"] = watch.steps  # time-steps of all its runs
    return frame, watch.observed()


def watch_chunks(watch: Watch) -> Any:
    """The set's chunks of runs (a seam for tests that interrupt a run part-way)."""
    return watch.chunks()
