"""``forage run``: one set of one scenario, its table of runs and its provenance."""

from __future__ import annotations

import sys
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import pandas as pd

from swarm_forage.experiments.figures import trajectory_figure
from swarm_forage.experiments.observe import observe_set
from swarm_forage.experiments.output import CsvStream, check_room, prepare_out, write_json
from swarm_forage.experiments.plugins import absolute, load_plugins
from swarm_forage.experiments.protocol import SetTask, check_seed, row_sizes, stream_task
from swarm_forage.experiments.tables import provenance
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
    """Run one set (fresh Q-tables, then ``runs`` runs) and write ``runs.csv`` to ``out``, with
    ``trajectory.png`` (and ``events.csv`` when ``events``): see ``record_set``.

    Rows are streamed to ``runs.csv`` as runs finish, so memory does not grow with ``runs``;
    the table returned holds every run of a set of up to ``2 * SHOWN`` runs, else the first
    and last ``SHOWN`` (``rows.attrs["runs"]`` is the set's count).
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
    line, _ = row_sizes(task)
    check_room(out, line * scenario.runs, f"runs.csv of {scenario.runs} runs")
    rows = stream_set(task, out / "runs.csv")
    record_set(scenario, seed, rows, out, events)
    write_json(
        out / "provenance.json",
        provenance(
            seed=seed,
            engine=engine,
            parameters=scenario.params(),
            plugins=plugins,
            reachable_cells=where.n_cells,
            unreachable_cells=where.unreachable,
            trajectory_engine="kernel",
        ),
    )
    return rows, out


def stream_set(task: SetTask, path: Path) -> pd.DataFrame:
    """Run the set, appending its rows to ``path`` chunk by chunk; return the rows to show.

    Ctrl-C keeps the runs finished so far in ``<path>.partial`` and says so (exit 130).
    """
    from tqdm.auto import tqdm

    runs = task.params["runs"]
    head = tail = pd.DataFrame()
    steps = 0
    with (
        tqdm(total=runs, desc=f"{task.params['policy']} set", unit="run", file=sys.stderr) as bar,
        CsvStream(path) as csv,
    ):
        try:
            for rows in stream_task(task):
                csv.write(rows)
                bar.update(len(rows))
                steps += int(rows["steps"].sum())
                if len(head) < SHOWN:
                    head = pd.concat([head, rows.iloc[: SHOWN - len(head)]], ignore_index=True)
                tail = pd.concat([tail, rows], ignore_index=True).iloc[-SHOWN:]
        except KeyboardInterrupt:
            kept = csv.abandon()
            where = f"; the {csv.rows} finished runs are in {kept}" if kept else ""
            print(f"interrupted{where}", file=sys.stderr)
            raise
    first = head.iloc[: max(0, runs - len(tail))]  # a short set: no row twice
    frame = pd.concat([first, tail], ignore_index=True)
    frame.attrs["runs"] = runs
    frame.attrs["steps"] = steps  # time-steps of all its runs
    return frame


def record_set(
    scenario: ForagingScenario, seed: int, rows: pd.DataFrame, out: Path, events: bool
) -> None:
    """``trajectory.png`` (and, with ``events``, ``events.csv``) of the set just run, from the
    kernel (the same trajectory whichever engine ran it, which the runs' count and total steps
    confirm), streamed like ``runs.csv``."""
    with CsvStream(out / "events.csv") if events else nullcontext() as log:
        seen = observe_set(scenario, seed, log.write if log else None)
        if (seen.runs, seen.steps) != (rows.attrs["runs"], rows.attrs["steps"]):
            raise RuntimeError(
                "the kernel's trajectory of this set disagrees with the engine's runs"
            )
    trajectory_figure(seen, f"{scenario.policy}, seed {seed}", out / "trajectory.png")
