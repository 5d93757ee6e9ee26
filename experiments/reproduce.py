"""``forage reproduce``: the paper's protocol for every policy, and Table I beside the paper's.

The protocol is a sweep: the paper's policies x ``sets`` seeds spawned from the root seed, with
the chosen runs, steps and parameters. Reproduce builds that sweep's spec and runs it through
``forage sweep``'s run loop and store (``experiments.sweeps``, ``experiments.store``): every
finished set is stored at once, in one transaction, in the output folder's ``sweep.sqlite``,
beside the spec as ``sweep.toml``. A reproduce stopped in any way (Ctrl-C, SIGKILL, a power cut)
loses only the sets in flight: run the same command again and it resumes with the sets not yet
stored. What is reproduce's own is written from the store, streamed (memory does not grow with
the number of runs): ``runs.csv``, Table I, its figures and the provenance.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from swarm_forage.agents.policies import PAPER_POLICIES, get_policy
from swarm_forage.errors import UsageError
from swarm_forage.experiments.figures import learning_curves_figure, table1_figure
from swarm_forage.experiments.output import (
    CsvStream,
    check_room,
    prepare_out,
    save_frames,
    size,
    write_atomic,
    write_json,
)
from swarm_forage.experiments.plugins import absolute, load_plugins
from swarm_forage.experiments.protocol import (
    SetTask,
    check_count,
    check_seed,
    default_workers,
    row_sizes,
    set_seeds,
)
from swarm_forage.experiments.score import (
    NEEDED,
    load_reference,
    scored_columns,
    verdict_lines,
)
from swarm_forage.experiments.store import FILENAME, Store
from swarm_forage.experiments.sweeps import open_store, pending, run_planned
from swarm_forage.experiments.sweepspec import SweepSpec
from swarm_forage.experiments.tables import provenance, run_columns, table1, table1_markdown
from swarm_forage.model.declarations import DEFAULT_ROOT_SEED
from swarm_forage.model.jit import SOURCE_DIGEST
from swarm_forage.model.metrics import table_metrics
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.paths import results_dir

QUICK = {"sets": 2, "runs": 5, "steps_per_run": 3000}
FULL = {"sets": 10, "runs": 40, "steps_per_run": 30_000}
NAME = "reproduce"  # the sweep's name: its store's, and every run's ``sweep`` label


@dataclass
class Reproduction:
    """What ``reproduce`` wrote."""

    out: Path
    table: pd.DataFrame
    markdown: str
    complete: bool
    sets_done: int
    sets_planned: int
    sets_resumed: int  # sets found stored already (an earlier, stopped reproduce)
    code: int  # the exit code: 0 complete, 1 some sets failed, 130 interrupted


def reproduce(
    sets: int | None = None,
    runs: int | None = None,
    steps_per_run: int | None = None,
    policies: list[str] | None = None,
    seed: int | None = None,
    workers: int | None = None,
    quick: bool = False,
    engine: str = "kernel",
    params: dict[str, Any] | None = None,
    out: Path | None = None,
    plugins: tuple[str, ...] = (),
) -> Reproduction:
    """Run ``sets`` sets of every policy and write runs.csv, Table I and its figures.

    ``seed`` is the root seed (default: a sweep file's, ``DEFAULT_ROOT_SEED``). Sets already
    stored in ``out`` by an earlier reproduce with the same arguments are kept, not run again.
    """
    load_plugins(plugins)
    preset = QUICK if quick else FULL
    sets = preset["sets"] if sets is None else sets
    runs = preset["runs"] if runs is None else runs
    steps = preset["steps_per_run"] if steps_per_run is None else steps_per_run
    seed = DEFAULT_ROOT_SEED if seed is None else seed
    policies = list(dict.fromkeys(policies or PAPER_POLICIES))
    extra = dict(params or {})
    # the policy is what the sweep varies; one given among the parameters is overridden
    fixed = {k: v for k, v in extra.items() if k != "policy"} | {
        "runs": runs,
        "steps_per_run": steps,
    }
    for name in policies:  # checked here, so that a mistake reads as reproduce's, not a file's
        get_policy(name)
        ForagingScenario(**{**fixed, "policy": name})
    check_count(sets, "--sets")
    check_seed(seed)
    workers = default_workers() if workers is None else check_count(workers, "--workers")
    spec = SweepSpec(
        name=NAME,
        seeds=tuple(set_seeds(seed, sets)),
        root_seed=seed,
        fixed=fixed,
        vary={"policy": tuple(policies)},
        metrics=table_metrics(),
        plugins=absolute(plugins),
    )
    planned = spec.plan(engine)
    arguments = {
        "sets": sets,
        "runs": runs,
        "steps": steps,  # so named in the stores older reproduces made (their hash)
        "policies": policies,
        "seed": seed,
        "engine": engine,
        "parameters": extra,
        "plugins": list(plugins),
    }
    out = prepare_out(out or results_dir(NAME))
    _check_size(out, [p.task for p in planned], workers)
    # fresh, not force: a store of other arguments is replaced, one of another sweep refused
    aliases = [_digest_before_sweeps(arguments)]
    text = spec.to_toml()
    store = open_store(out, spec, engine, text, force=False, fresh=True, aliases=aliases)
    try:
        todo = pending(store, planned, unit="set")
        print(
            f"{len(policies)} policies x {sets} sets x {runs} runs x up to {steps} steps "
            f"on the {engine} engine, {workers} worker(s)"
            + (
                f"; {len(planned) - len(todo)} sets stored already"
                if len(todo) < len(planned)
                else ""
            ),
            file=sys.stderr,
        )
        session = {**arguments, "workers": workers}
        outcome = run_planned(store, todo, len(planned), session, workers, desc="sets", unit="set")
        finished = len(store.done_keys() & {p.key for p in planned})
        if finished == 0:
            raise UsageError(
                "interrupted before any set finished; nothing to write"
                if outcome.interrupted
                else "no set finished (see the failure above); nothing to write"
            )
        complete = outcome.code == 0
        table, markdown = _write_outputs(store, out, arguments, spec.seeds, workers, complete)
    finally:
        store.close()
    resumed = len(planned) - len(todo)
    return Reproduction(
        out, table, markdown, complete, finished, len(planned), resumed, outcome.code
    )


def _digest_before_sweeps(arguments: dict[str, Any]) -> str:
    """The identity a reproduce's store had before reproduce was a sweep: its arguments hashed.

    A folder written then holds the same tasks (the keys are ``sweepspec.task_key``'s), so it
    is resumed, not started afresh (``sweeps.open_store``'s ``aliases``).
    """
    return hashlib.sha256(json.dumps(arguments, sort_keys=True, default=str).encode()).hexdigest()


def _check_size(out: Path, tasks: list[SetTask], workers: int) -> None:
    """Refuse, before any work, a reproduce whose results cannot fit the disk or memory.

    On disk: every run once in the store and once in runs.csv. In memory: with several
    workers, each set's table travels whole from its worker to the store (about two sets per
    worker at a time); one worker streams each set into the store instead.
    """
    runs = tasks[0].params["runs"]
    line, held = row_sizes(tasks[0])
    what = f"the results of {len(tasks)} sets of {runs} runs"
    check_room(out, 2 * line * runs * len(tasks), what)
    if workers > 1 and len(tasks) > 1:
        in_flight = 2 * min(workers, len(tasks)) + 1
        needed = 3 * held * runs * in_flight  # the worker's table, its pickle, the copy here
        available = _available_memory()
        if available is not None and needed > available:
            raise UsageError(
                f"sets of {runs} runs on {workers} workers would hold about {size(needed)} of "
                f"memory at once, more than the {size(available)} available; use --workers 1 "
                "(each set then streams into the store) or fewer --runs"
            )


def _available_memory() -> int | None:
    """The memory the system can give without swapping (Linux's MemAvailable), if known."""
    try:
        with open("/proc/meminfo", encoding="ascii") as info:
            for line in info:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _write_outputs(
    store: Store,
    out: Path,
    arguments: dict[str, Any],
    seeds: tuple[int, ...],
    workers: int,
    complete: bool,
) -> tuple[pd.DataFrame, str]:
    """runs.csv (streamed from the store), Table I, its figures and the provenance: of the sets
    these rules computed (sets of other rules, kept in the store, are left out)."""
    scored = [*NEEDED, *scored_columns(load_reference(None))]
    kept = []  # the columns the verdict reads, a few per run, kept while runs.csv streams
    with CsvStream(out / "runs.csv") as csv:
        for chunk in store.iter_runs(run_columns(), rulebook=SOURCE_DIGEST):
            csv.write(chunk)
            kept.append(chunk[scored])
    metrics = [*table_metrics(), "steps"]
    means = store.set_means(metrics, rulebook=SOURCE_DIGEST).assign(run=1)  # a row per set
    # Every set has the same number of runs, so the mean of the set means is the mean over runs.
    table = table1(means)
    table["runs"] = means.groupby("policy", sort=False)["n_runs"].sum().to_numpy()
    note = (
        f"{arguments['sets']} sets x {arguments['runs']} runs x up to {arguments['steps']} steps "
        f"per policy; root seed {arguments['seed']}; engine {arguments['engine']}. "
        "Ours: mean over runs ± 95% CI over set means."
    )
    verdict = verdict_lines(pd.concat(kept, ignore_index=True))
    markdown = table1_markdown(table, note) + "\n" + "\n".join(verdict) + "\n"
    save_frames(out, {"table1.csv": table})
    write_atomic(out / "table1.md", lambda p: p.write_text(markdown, encoding="utf-8"))
    table1_figure(table, out / "table1.png")
    curves = store.run_means(metrics, rulebook=SOURCE_DIGEST)
    learning_curves_figure(curves, out / "learning_curves.png", sets=int(means["set"].nunique()))
    write_json(
        out / "provenance.json",
        provenance(
            root_seed=arguments["seed"],
            set_seeds=list(seeds),
            sets=arguments["sets"],
            runs=arguments["runs"],
            steps=arguments["steps"],
            policies=arguments["policies"],
            engine=arguments["engine"],
            workers=workers,
            parameters=arguments["parameters"],
            plugins=arguments["plugins"],
            complete=complete,
            store=str(out / FILENAME),
        ),
    )
    return table, markdown
