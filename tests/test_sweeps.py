"""Parameter sweeps: batch_run, sweep files, crash-safe resume, Dask, export, bad input."""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from swarm_forage.cli import main
from swarm_forage.experiments import sweeps
from swarm_forage.experiments.sweeps import export_columns, export_frame
from swarm_forage.experiments.sweepspec import SpecError, load_spec, parse_spec, spread
from swarm_forage.experiments.tables import run_columns
from swarm_forage.model.jit import SOURCE_DIGEST
from swarm_forage.model.metrics import table_metrics
from swarm_forage.model.scenario import PARAMETERS
from swarm_forage.paths import data_file
from tests.conftest import own_clock

ROOT = Path(__file__).resolve().parent.parent
FORAGE = [sys.executable, "-m", "swarm_forage.cli"]

# 2 policies x 4 alphas x 5 seeds = 40 tasks of 10 runs: a few seconds on the kernel
SWEEP = """
[sweep]
name = "resume-test"
seeds = 5
root_seed = 11

[fixed]
runs = 10
steps_per_run = 20000

[vary]
policy = ["epsilon-greedy", "fifo-list"]
alpha = { start = 0.1, stop = 0.4, step = 0.1 }
"""
TASKS = 40

TINY = """
[sweep]
name = "tiny"
seeds = [3, 4]

[fixed]
runs = 2
steps_per_run = 200

[vary]
policy = ["epsilon-greedy", "fifo-list"]
"""


def write(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def export_text(folder: Path, per: str = "run") -> str:
    return export_frame(folder, per=per).to_csv(index=False)


def stored_tasks(db: Path) -> int:
    try:
        with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)) as con:
            return con.execute("SELECT COUNT(*) FROM tasks").fetchone()[0]
    except sqlite3.Error:
        return 0


def live_group_members(group: int) -> list[int]:
    """Processes (not zombies) of a process group, from /proc."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if fields[0] != "Z" and int(fields[2]) == group:
                members.append(int(stat.parent.name))
    return members


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, str]:
    """The sweep run uninterrupted in this process with one worker, and its export."""
    folder = tmp_path_factory.mktemp("reference")
    spec = write(folder, SWEEP)
    assert main(["sweep", str(spec), "--out", str(folder / "out"), "--workers", "1"]) == 0
    return spec, export_text(folder / "out")


# --- sweep files ------------------------------------------------------------------------------


def test_a_2x2_grid_with_3_seeds_gives_12_tasks_with_the_right_parameters(tmp_path):
    spec = load_spec(
        write(
            tmp_path,
            """
        [sweep]
        seeds = 3
        root_seed = 5
        [fixed]
        runs = 2
        steps_per_run = 100
        [vary]
        policy = ["greedy", "boltzmann"]
        gamma = [0.8, 0.95]
    """,
        )
    )
    planned = spec.plan()
    assert len(planned) == 12 and len({p.key for p in planned}) == 12
    grid = {(p.task.params["policy"], p.task.params["gamma"], p.task.seed) for p in planned}
    assert grid == {
        (pol, g, s) for pol in ("greedy", "boltzmann") for g in (0.8, 0.95) for s in spec.seeds
    }
    assert len(set(spec.seeds)) == 3
    for p in planned:
        assert p.task.params["runs"] == 2 and p.task.params["steps_per_run"] == 100
        assert p.task.params["alpha"] == PARAMETERS["alpha"].default  # the rest are defaults
        assert p.task.seed == spec.seeds[p.task.set_index - 1]
    # seed-major: every 4 consecutive tasks are the 4 combinations with one seed
    for start in range(0, 12, 4):
        chunk = planned[start : start + 4]
        assert len({p.combination for p in chunk}) == 4 and len({p.task.seed for p in chunk}) == 1
    assert spec.name == "sweep"  # the file's name when [sweep] name is absent


def test_ranges_include_stop_without_float_noise_and_seeds_are_reproducible():
    spec = parse_spec(
        {
            "sweep": {"seeds": 2, "root_seed": 1},
            "vary": {
                "alpha": {"start": 0.1, "stop": 0.3, "step": 0.1},
                "n0": {"start": 3, "stop": 9, "step": 3},
            },
        }
    )
    assert spec.vary == {"alpha": (0.1, 0.2, 0.3), "n0": (3, 6, 9)}
    again = parse_spec({"sweep": {"seeds": 2, "root_seed": 1}, "vary": {"n0": [3, 6, 9]}})
    assert again.seeds == spec.seeds
    assert parse_spec({"sweep": {"seeds": 2, "root_seed": 2}}).seeds != spec.seeds


def test_tasks_within_a_round_are_spread_over_the_grid():
    assert spread(6) == [0, 4, 2, 1, 5, 3]
    assert sorted(spread(13)) == list(range(13))
    spec = parse_spec({"vary": {"policy": ["greedy", "boltzmann"], "alpha": [0.1, 0.2, 0.3]}})
    first = [p.task.params for p in spec.plan()[:3]]
    assert {q["policy"] for q in first} == {"greedy", "boltzmann"}
    assert {q["alpha"] for q in first} == {0.1, 0.2, 0.3}


def test_a_spec_written_as_toml_reads_back_to_the_same_spec_and_tasks(tmp_path):
    """``SweepSpec.to_toml`` is how reproduce leaves a sweep file ``forage sweep`` can run."""
    shipped = sorted(p.stem for p in data_file("sweeps", "tiny.toml").parent.glob("*.toml"))
    assert {"tiny", "calibration", "readings-pm"} <= set(shipped)
    specs = [load_spec(name) for name in shipped]  # every shipped file loads and round-trips
    specs.append(
        parse_spec(
            {
                "sweep": {"name": "odd-one", "seeds": [9, 2**63 - 1, 0], "metrics": ["steps"]},
                "fixed": {"global_t": True, "alpha": 1e-05, "map": 'a "quoted" café'},
                "vary": {"gamma": [0.5, 1.0], "repulsion_mm": {"start": 1, "stop": 3, "step": 1}},
            }
        )
    )
    for spec in specs:
        text = spec.to_toml()
        again = load_spec(write(tmp_path, text, f"{spec.name}.toml"))
        assert again == spec and again.digest == spec.digest, text
    # a spec's plugin files are written with it (and no plugins line without them)
    import tomllib
    from dataclasses import replace

    plugged = replace(specs[-1], plugins=("/somewhere/my_policies.py",))
    assert tomllib.loads(plugged.to_toml())["sweep"]["plugins"] == ["/somewhere/my_policies.py"]
    assert "plugins" not in tomllib.loads(specs[-1].to_toml())["sweep"]
    # seeds spawned from a root are written as the count and the root, and spawn the same
    root = parse_spec({"sweep": {"seeds": 3, "root_seed": 11}}).to_toml()
    assert "seeds = 3\nroot_seed = 11\n" in root
    # any other seeds as their list, even beside a root (a spec made in Python, not parsed)
    for seeds in [(0,), (0, 1, 2), (2**63 - 1,)]:
        other = replace(parse_spec({"sweep": {"seeds": 3, "root_seed": 11}}), seeds=seeds)
        assert load_spec(write(tmp_path, other.to_toml())).seeds == seeds
    assert [p.key for p in load_spec(write(tmp_path, root)).plan()] == [
        p.key for p in parse_spec({"sweep": {"seeds": 3, "root_seed": 11}}).plan()
    ]


# --- crash-safe results, resume, same numbers everywhere -----------------------------------------


def test_a_sigkilled_sweep_resumed_ends_with_exactly_the_uninterrupted_rows(tmp_path, reference):
    spec_ref, expected = reference
    spec = write(tmp_path, spec_ref.read_text())
    out, db = tmp_path / "out", tmp_path / "out" / "sweep.sqlite"
    command = [*FORAGE, "sweep", str(spec), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while stored_tasks(db) < 4 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)  # the sweep's own process, not its pool
        proc.wait()
        at_kill = stored_tasks(db)
        if sys.platform == "linux":  # orphaned pool processes notice and exit by themselves
            deadline = time.monotonic() + 30
            while live_group_members(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not live_group_members(proc.pid), "pool processes outlived the sweep"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert 0 < at_kill < TASKS, f"the kill should land mid-sweep ({at_kill} of {TASKS} stored)"
    with contextlib.closing(sqlite3.connect(db)) as con:  # every stored task is whole
        per_task = con.execute("SELECT COUNT(*) FROM runs GROUP BY task").fetchall()
    assert per_task == [(10,)] * at_kill

    resumed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{at_kill} already stored, {TASKS - at_kill} to run" in resumed.stderr
    assert export_text(out) == expected  # 2 processes, killed and resumed == 1 worker at once
    runs = pd.read_csv(io.StringIO(expected))
    assert len(runs) == TASKS * 10 and not runs.duplicated(["task", "run"]).any()

    again = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and f"{TASKS} already stored, 0 to run" in again.stderr
    assert export_text(out) == expected


def threads_cluster(distributed):
    """A Dask cluster of two one-thread workers in this process, over TCP on localhost."""
    return distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    )


def test_a_dask_local_cluster_gives_the_same_export_as_local_processes(tmp_path, reference):
    distributed = pytest.importorskip("distributed")
    spec, expected = reference
    with threads_cluster(distributed) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        code = main(["sweep", str(spec), "--out", str(tmp_path / "dask"), "--scheduler", address])
    assert code == 0
    assert export_text(tmp_path / "dask") == expected
    with contextlib.closing(sqlite3.connect(tmp_path / "dask" / "sweep.sqlite")) as con:
        session = con.execute("SELECT provenance FROM sessions").fetchone()[0]
    assert address in session


def test_a_sweep_given_a_scheduler_runs_its_tasks_on_the_clusters_workers(tmp_path, monkeypatch):
    """--scheduler sends every task to the cluster (run_dask), none to the sweep's own
    process: also a sweep of one task, and on a machine of one core. The workers here are
    threads of this process, so their counts can be read."""
    distributed = pytest.importorskip(
        "distributed", reason="needs dask.distributed: pip install -e '.[cluster]'"
    )
    one = TINY.replace("seeds = [3, 4]", "seeds = [3]").replace(', "fifo-list"]', "]")
    with threads_cluster(distributed) as cluster:

        def executed() -> int:
            return sum(w.state.executed_count for w in cluster.workers.values())

        for name, text, cores in (("one-task", one, 2), ("four-tasks", TINY, 1)):
            monkeypatch.setattr(sweeps, "default_workers", lambda cores=cores: cores)
            before, out = executed(), tmp_path / name
            spec = write(tmp_path, text, f"{name}.toml")
            args = ["sweep", str(spec), "--out", str(out), "--scheduler", cluster.scheduler_address]
            assert main(args) == 0
            tasks = stored_tasks(out / "sweep.sqlite")
            assert tasks == len(load_spec(spec).plan("kernel")) > 0
            assert executed() - before == tasks  # each task once, on a worker of the cluster


class _Scheduler:
    """Enough of a ``distributed.Client`` and its ``as_completed`` to watch run_dask's window:
    futures finish in the order they were sent, each when run_dask asks for the next."""

    def __init__(self, threads: int, failing: frozenset = frozenset()) -> None:
        self.threads, self.asked, self.sent, self.in_flight, self.most = threads, 0, [], 0, 0
        self.closed, self.failing = False, failing

    def nthreads(self) -> dict[str, int]:
        self.asked += 1
        return {f"worker-{i}": 1 for i in range(self.threads)}

    def submit(self, fn, task, key: str, pure: bool):
        self.sent.append(task)
        self.in_flight += 1
        self.most = max(self.most, self.in_flight)
        return _Future(self, key, task)

    def close(self) -> None:
        self.closed = True

    def as_completed(self):
        return _Finished()


class _Future:
    def __init__(self, scheduler: _Scheduler, key: str, task) -> None:
        self.scheduler, self.key, self.task = scheduler, key, task

    def result(self):
        if self.task in self.scheduler.failing:
            raise RuntimeError(f"worker lost while running {self.key}")  # as KilledWorker does
        return {"task": self.task}

    def release(self) -> None:
        self.scheduler.in_flight -= 1


class _Finished(list):
    def add(self, future) -> None:
        self.append(future)

    def __iter__(self):
        while self:
            yield self.pop(0)


def test_a_task_the_cluster_loses_is_an_error_of_that_task_and_the_others_go_on(monkeypatch):
    """A future that raises (KilledWorker: the task took its workers down) is that task's
    failure, said as run_planned says any (not stored, retried on resume); run_dask goes on."""
    distributed = pytest.importorskip(
        "distributed", reason="needs dask.distributed: pip install -e '.[cluster]'"
    )
    from types import SimpleNamespace

    cluster = _Scheduler(2, failing=frozenset({3}))
    monkeypatch.setattr(distributed, "as_completed", cluster.as_completed)
    planned = [SimpleNamespace(task=i, key=f"t{i}") for i in range(6)]
    done = {p.key: r for p, r in sweeps.run_dask(planned, cluster)}
    assert done.pop("t3") == {"error": "RuntimeError: worker lost while running forage-t3"}
    assert done == {f"t{i}": {"task": i} for i in (0, 1, 2, 4, 5)}
    assert cluster.in_flight == 0 and cluster.closed  # the lost task's future released too


def test_a_cluster_keeps_twice_its_threads_in_flight_rechecked_every_few_seconds(monkeypatch):
    """run_dask sends tasks in the sweep's order, with about twice as many in flight as the
    cluster has threads (4 at least), and asks the scheduler again only every 5 s or more."""
    distributed = pytest.importorskip(
        "distributed", reason="needs dask.distributed: pip install -e '.[cluster]'"
    )
    from types import SimpleNamespace

    clock = [1000.0]
    monkeypatch.setattr(sweeps.time, "monotonic", lambda: clock[0])
    planned = [SimpleNamespace(task=i, key=f"t{i}") for i in range(60)]
    for threads, window in ((1, 4), (3, 6)):
        cluster = _Scheduler(threads)
        monkeypatch.setattr(distributed, "as_completed", cluster.as_completed)
        done = [(p.key, r["task"]) for p, r in sweeps.run_dask(planned, cluster)]
        assert done == [(f"t{i}", i) for i in range(60)]  # every task once, in order
        assert cluster.sent == list(range(60)) and cluster.closed
        assert cluster.most == window and cluster.asked == 1  # the clock stood still

    cluster = _Scheduler(3)  # workers join while the sweep runs, then leave, as time passes
    monkeypatch.setattr(distributed, "as_completed", cluster.as_completed)
    for n, _ in enumerate(sweeps.run_dask(planned, cluster)):
        if n == 10:
            cluster.threads, clock[0] = 10, clock[0] + 4.9
        if n == 20:
            assert (cluster.most, cluster.asked) == (6, 1)  # not yet rechecked
            clock[0] += 0.2
        if n == 30:
            assert (cluster.most, cluster.asked) == (20, 2)
            cluster.threads, clock[0] = 1, clock[0] + 5.1
        if n == 50:
            assert cluster.in_flight < 4  # no more sent until the window has room again
    assert cluster.asked == 3


def test_a_dask_worker_sigkilled_mid_sweep_leaves_a_complete_store_and_the_local_export(
    tmp_path, reference
):
    """A real scheduler and two workers, each its own process; one worker is SIGKILLed while
    it holds tasks. Dask reruns them on the other: the sweep ends (exit 0) with every task
    stored whole, once, and an export byte-identical to the uninterrupted local run."""
    distributed = pytest.importorskip(
        "distributed", reason="needs dask.distributed: pip install -e '.[cluster]'"
    )
    spec, expected = reference
    address_file = tmp_path / "scheduler.json"
    out, db = tmp_path / "dask", tmp_path / "dask" / "sweep.sqlite"
    started: list[subprocess.Popen] = []

    def start(*command: str) -> subprocess.Popen:
        log = tmp_path / f"{len(started)}.log"  # a file: a pipe no one reads could fill up
        with log.open("wb") as err:
            proc = subprocess.Popen(
                command,
                cwd=ROOT,
                stdout=subprocess.DEVNULL,
                stderr=err,
                start_new_session=True,  # a group of its own, ended by its id below
            )
        started.append(proc)
        return proc

    python = [sys.executable, "-m"]
    try:
        start(
            *python,
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(address_file),
        )
        for _ in range(2):
            start(
                *python,
                "distributed.cli.dask_worker",
                "--scheduler-file",
                str(address_file),
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
            )
        deadline = time.monotonic() + 120
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        with distributed.Client(scheduler_file=str(address_file), timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
            address = client.scheduler.address
            pids = client.run(os.getpid)  # worker address -> its process
            sweep = start(*FORAGE, "sweep", str(spec), "--out", str(out), "--scheduler", address)
            deadline, victim = time.monotonic() + 240, None
            while victim is None and sweep.poll() is None and time.monotonic() < deadline:
                if stored_tasks(db) >= 4:
                    busy = {w: keys for w, keys in client.processing().items() if keys}
                    if busy:
                        victim = next(iter(busy))
                        held = [k.removeprefix("forage-") for k in busy[victim]]
                        os.kill(pids[victim], signal.SIGKILL)
                        at_kill = stored_tasks(db)
                        continue
                time.sleep(0.005)
            assert victim is not None, "the kill should land while a worker holds tasks"
            assert at_kill < TASKS, f"the kill should land mid-sweep ({at_kill} stored)"
            sweep.wait(timeout=300)
            assert sweep.returncode == 0, (tmp_path / f"{started.index(sweep)}.log").read_text()
            assert len(client.nthreads()) == 1  # the killed worker stayed dead
    finally:
        for proc in started:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    with contextlib.closing(sqlite3.connect(db)) as con:  # complete: every task, whole, once
        per_task = dict(con.execute("SELECT task, COUNT(*) FROM runs GROUP BY task"))
        tasks = {k for (k,) in con.execute("SELECT key FROM tasks")}
    assert len(tasks) == TASKS and set(per_task) == tasks and set(per_task.values()) == {10}
    assert set(held) <= tasks  # what the killed worker held was run again elsewhere
    assert export_text(out) == expected


def test_a_result_computed_by_other_rules_is_a_failed_task_not_stored(
    tmp_path, monkeypatch, capsys
):
    """A worker running another version of the rules (another install on a Dask worker)
    sends results that the task's key (which holds this code's rulebook) does not name."""

    def elsewhere(planned, workers):
        for p in planned:
            yield p, {**sweeps.execute(p.task), "rulebook": "0123456789ab", "host": "old-host"}

    monkeypatch.setattr(sweeps, "run_local", elsewhere)
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "2"]) == 1
    err = capsys.readouterr().err
    assert "4 task(s) failed and were not stored (run again to retry)" in err
    assert f"old-host runs rulebook 0123456789ab, not this one's {SOURCE_DIGEST}" in err
    assert stored_tasks(out / "sweep.sqlite") == 0


@pytest.mark.parametrize("workers", ["1", "2"])
def test_the_sweep_bar_counts_each_task_once_and_ends_full(
    tmp_path, monkeypatch, capsys, progress_bars, workers
):
    """forage sweep's progress bar, in tasks, run here or by workers: it starts at the tasks
    stored already and each task finished moves it one, so that it ends at its total."""

    def in_turn(planned, workers):  # the workers' path, without starting processes
        for p in planned:
            yield p, sweeps.execute(p.task)

    monkeypatch.setattr(sweeps, "run_local", in_turn)
    out, spec = tmp_path / "out", write(tmp_path, TINY)
    assert main(["sweep", str(spec), "--out", str(out), "--workers", workers]) == 0
    more = write(tmp_path, TINY.replace("seeds = [3, 4]", "seeds = [3, 4, 5]"))
    assert main(["sweep", str(more), "--out", str(out), "--workers", workers, "--force"]) == 0
    # the second: a seed more, its four tasks of the first two seeds stored already
    assert [(b.total, b.initial, b.n) for b in progress_bars] == [(4, 0, 4), (6, 4, 6)]


def test_a_sweep_files_plugin_files_are_found_beside_it_wherever_it_is_run(tmp_path, monkeypatch):
    """[sweep] plugins: a .py file is named relative to the sweep file's folder (not the
    working folder) and kept as its absolute path; a module name stays a name."""
    lab = tmp_path / "lab"
    lab.mkdir()
    (lab / "lab_extras_for_test.py").write_text("LOADED = True\n")
    spec = write(
        lab,
        TINY.replace(
            'name = "tiny"', 'name = "tiny"\nplugins = ["lab_extras_for_test.py", "json"]'
        ),
    )
    monkeypatch.chdir(tmp_path)  # elsewhere: the file is not in the working folder
    try:
        loaded = load_spec(spec)
    finally:
        from swarm_forage.experiments import plugins

        for key in [k for k in plugins._LOADED if "lab_extras_for_test" in k]:
            plugins._LOADED.pop(key)
        sys.modules.pop("lab_extras_for_test", None)
    assert loaded.plugins == (str(lab / "lab_extras_for_test.py"), "json")


def test_export_is_tidy_csv_per_run_and_per_set(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    assert main(["export", str(out)]) == 0
    runs = pd.read_csv(io.StringIO(capsys.readouterr().out))
    labels = ("sweep", "task", "rulebook")
    assert tuple(runs.columns) == export_columns() == (*run_columns(), *labels)
    assert (runs["rulebook"] == SOURCE_DIGEST).all()  # the rules that computed each run
    assert len(runs) == 2 * 2 * 2 and set(runs["seed"]) == {3, 4}
    assert (runs["sweep"] == "tiny").all() and runs["global_t"].dtype == bool

    assert main(["export", str(out), "--per-set", "-o", str(tmp_path / "sets.csv")]) == 0
    sets = pd.read_csv(tmp_path / "sets.csv")
    assert len(sets) == 2 and (sets["sets"] == 2).all() and (sets["n_runs"] == 4).all()
    assert (sets["runs"] == 2).all() and set(PARAMETERS) <= set(sets.columns)
    for metric in table_metrics():
        for policy, row in sets.set_index("policy").iterrows():
            mine = runs[runs["policy"] == policy]
            assert row[f"{metric}_mean"] == pytest.approx(mine[metric].mean())
        assert sets[f"{metric}_ci95"].notna().all()


def test_export_to_a_file_writes_what_it_prints(tmp_path, capsys):
    """forage export -o FILE holds the bytes forage export prints, per run and per set."""
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]) == 0
    for per in ([], ["--per-set"]):
        capsys.readouterr()
        assert main(["export", str(out), *per]) == 0
        printed = capsys.readouterr().out
        assert main(["export", str(out), *per, "-o", str(tmp_path / "file.csv")]) == 0
        assert (tmp_path / "file.csv").read_text() == printed


def test_metrics_in_the_sweep_file_choose_the_exported_metrics(tmp_path):
    text = TINY.replace("seeds = [3, 4]", 'seeds = [3, 4]\nmetrics = ["reward", "pucks_home"]')
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, text)), "--out", str(out), "--workers", "1"]) == 0
    runs = export_frame(out)
    assert {"reward", "pucks_home"} <= set(runs.columns)
    assert not {"collisions", "explored_states", "steps"} & set(runs.columns)
    sets = export_frame(out, per="set")
    assert list(sets.columns[-4:]) == [
        "reward_mean",
        "reward_ci95",
        "pucks_home_mean",
        "pucks_home_ci95",
    ]


# --- bad input: one clear line, exit code 2, nothing touched -----------------------------------


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[sweep\nseeds = 2\n", "not valid TOML"),
        ("[vary]\nalpah = [0.1, 0.2]\n", "unknown parameter 'alpah' (did you mean 'alpha'?)"),
        ("[fixed]\nrobotz = 3\n", "unknown parameter 'robotz'"),
        ("[vary]\nalpha = { start = 0.3, stop = 0.1, step = 0.1 }\n", "is empty"),
        ("[vary]\nalpha = []\n", "is empty"),
        ("[vary]\nalpha = { start = 0.1, stop = 0.3, step = 0 }\n", "non-zero step"),
        ("[vary]\nalpha = { start = 0.1, stop = 0.3 }\n", "needs exactly start, stop and step"),
        (
            "[vary]\nalpha = { start = 0.1, stop = 0.3, step = 0.1, by = 2 }\n",
            "needs exactly start, stop and step",
        ),
        ('[sweep]\nseeds = "five"\n', "must be a count"),
        ('[sweep]\nseeds = [1, "x"]\n', "seeds[1] = 'x' is not an integer"),
        ("[sweep]\nseeds = [1, -1]\n", "seeds[1] = -1 is not an integer in [0, 2**63)"),
        (f"[sweep]\nseeds = [{2**63}]\n", f"seeds[0] = {2**63} is not an integer in [0, 2**63)"),
        ("[sweep]\nseeds = [1, 1]\n", "lists 1 twice"),
        ('[vary]\nepsilon = [0.1, "lots"]\n', "epsilon = 'lots' is not a number"),
        (
            "[vary]\nepsilon = [0.1, 1.5]\n",
            "combination epsilon=1.5: epsilon = 1.5 must be in [0, 1]",
        ),
        ('[fixed]\npolicy = "no-such"\n', "no-such"),
        ("[sweeep]\nseeds = 2\n", "unknown table [sweeep]"),
        ('[sweep]\nname = "a/b"\n', "must be letters"),
        ("[sweep]\nseedz = 2\n", "unknown key [sweep] seedz (did you mean 'seeds'?)"),
        ("fixed = 3\n", "fixed must be a table [fixed], not a value"),
        ("[fixed]\nalpha = 0.1\n[vary]\nalpha = [0.2, 0.3]\n", "alpha is both in [fixed] and"),
        ("[sweep]\nseeds = [1, 2]\nroot_seed = 3\n", "root_seed only applies when seeds"),
        ("[sweep]\nseeds = []\n", "seeds = [] is empty"),
        ("[sweep]\nseeds = 0\n", "seeds = 0 must be a count (an integer >= 1)"),
        ("[sweep]\nroot_seed = -1\n", "root_seed = -1 is not a non-negative integer"),
        ("[sweep]\nroot_seed = true\n", "root_seed = True is not a non-negative integer"),
        ("[sweep]\nmetrics = []\n", "metrics = [] must be a non-empty list of names"),
        ('[sweep]\nmetrics = "reward"\n', "metrics = 'reward' must be a non-empty list"),
        ('[sweep]\nmetrics = ["rewrd"]\n', "unknown metric 'rewrd' (did you mean 'reward'?)"),
        ("[fixed]\nalpha = [0.1]\n", "[fixed] alpha must be a single value, not [0.1]"),
        ("[vary]\nalpha = 0.1\n", "[vary] alpha must be a list or a range"),
        ("[vary]\nalpha = [0.1, 0.1]\n", "[vary] alpha lists a value twice"),
        ('[sweep]\nplugins = ["no_such_plugin_here"]\n', "[sweep] plugin no_such_plugin_here"),
    ],
)
def test_a_bad_sweep_file_is_one_clear_line_and_exit_2(tmp_path, capsys, text, words):
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, text)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("forage sweep: error: ")
    assert words in err[0]
    assert not out.exists()  # nothing written for a file that cannot run


def test_a_sweeps_listed_seeds_may_be_any_of_0_to_2_to_the_63_less_1():
    assert parse_spec({"sweep": {"seeds": [0, 2**63 - 1]}}).seeds == (0, 2**63 - 1)


def test_a_sweep_of_one_seed_drawn_from_root_seed_0_is_taken():
    spec = parse_spec({"sweep": {"seeds": 1, "root_seed": 0}})
    assert len(spec.seeds) == 1 and spec.root_seed == 0


def test_a_sweep_file_that_is_not_utf8_is_one_clear_line(tmp_path, capsys):
    spec = tmp_path / "latin.toml"
    spec.write_bytes('[sweep]\nname = "café"\n'.encode("latin-1"))
    _sweep_fails(capsys, [str(spec), "--out", str(tmp_path / "out")], "cannot read sweep file")


def test_spec_errors_are_value_errors_with_one_line():
    with pytest.raises(SpecError, match="range start = 'a' is not a number"):
        parse_spec({"vary": {"alpha": {"start": "a", "stop": 1, "step": 1}}})


def one_line_error(capsys, args: list[str], words: str) -> str:
    """``forage args`` exits 2 with one line on stderr holding ``words``; returns the line."""
    try:
        code = main(args)
    except SystemExit as exit_:  # argparse's own checks
        code = exit_.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err
    return err[0]


def _sweep_fails(capsys, args: list[str], words: str) -> None:
    one_line_error(capsys, ["sweep", *args], words)


def test_an_output_folder_that_is_a_file_or_unwritable_is_refused(tmp_path, capsys):
    spec = str(write(tmp_path, TINY))
    afile = write(tmp_path, "precious", name="results")
    _sweep_fails(capsys, [spec, "--out", str(afile)], "is a file, not a folder")
    _sweep_fails(capsys, [spec, "--out", str(afile / "sub")], "cannot write to --out")
    assert afile.read_text() == "precious"
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        try:
            _sweep_fails(capsys, [spec, "--out", str(locked)], "cannot write to --out")
        finally:
            locked.chmod(0o700)


def test_a_folder_whose_results_cannot_be_written_is_refused_naming_the_file(tmp_path, capsys):
    """open_store: a failure to write that is not the store's own refusal (here its copy of the
    sweep file, ``sweep.toml``, is a folder) is one line naming the results file."""
    spec, out = str(write(tmp_path, TINY)), tmp_path / "out"
    (out / "sweep.toml").mkdir(parents=True)
    _sweep_fails(capsys, [spec, "--out", str(out)], f"cannot write results to {out}/sweep.sqlite")


def test_a_store_whose_runs_cannot_be_read_is_refused_in_one_line(tmp_path, capsys):
    """A tasks table that lost a column (a store damaged or written by hand): ``forage export``
    says the results database cannot be read and why (SQLite's first line), and writes nothing."""
    spec, out = str(write(tmp_path, TINY)), tmp_path / "out"
    assert main(["sweep", spec, "--out", str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    with contextlib.closing(sqlite3.connect(out / "sweep.sqlite")) as con:
        con.execute('ALTER TABLE tasks DROP COLUMN "seed_index"')
        con.commit()
    csv = tmp_path / "export.csv"
    line = one_line_error(
        capsys, ["export", str(out), "-o", str(csv)], "the results database cannot be read ("
    )
    assert line.endswith("(no such column: t.seed_index)") and not csv.exists()


def test_a_changed_sweep_file_over_old_results_is_refused_unless_forced(tmp_path, capsys):
    spec, out = write(tmp_path, TINY), tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    said = capsys.readouterr().err  # where they run: here, in one process (no scheduler)
    assert "4 tasks (2 combinations x 2 seeds), 0 already stored, 4 to run on 1 local" in said
    spec.write_text(TINY + "\n# a comment does not change the sweep\n")
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    assert "4 already stored, 0 to run" in capsys.readouterr().err
    before = {p.name: digest(p) for p in out.iterdir()}
    export = export_text(out)

    spec.write_text(TINY.replace("steps_per_run = 200", "steps_per_run = 300"))
    _sweep_fails(capsys, [str(spec), "--out", str(out)], "holds results of a different sweep")
    _sweep_fails(capsys, [str(spec), "--out", str(out), "--engine", "mesa"], "different sweep")
    spec.write_text(TINY)
    _sweep_fails(capsys, [str(spec), "--out", str(out), "--engine", "mesa"], "'kernel' engine")
    assert {p.name: digest(p) for p in out.iterdir()} == before  # untouched
    assert export_text(out) == export

    spec.write_text(TINY.replace("steps_per_run = 200", "steps_per_run = 300"))
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--force"]) == 0
    runs = export_frame(out)
    assert sorted(runs["steps_per_run"].unique()) == [200, 300] and len(runs) == 16


@pytest.mark.parametrize(
    ("value", "says"),
    [("'x'", ": 'x' is not a number"), ("NULL", " is empty"), ("1e999", " is infinite (inf)")],
)
def test_a_damaged_stored_cell_is_one_line_naming_its_run_for_export_and_score(
    tmp_path, capsys, value, says
):
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]) == 0
    with contextlib.closing(sqlite3.connect(out / "sweep.sqlite")) as con, con:
        task = con.execute("SELECT key FROM tasks ORDER BY combination, seed_index").fetchone()[0]
        con.execute(f"UPDATE runs SET collisions = {value} WHERE task = ? AND run = 2", (task,))
    capsys.readouterr()
    expected = f"{out / 'sweep.sqlite'}: run 2 of task {task[:12]}, column 'collisions'{says}"
    for command in (["export", str(out)], ["export", str(out), "--per-set"], ["score", str(out)]):
        assert main(command) == 2, command
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"forage {command[0]}: error: {expected}"], command


def test_export_of_a_folder_without_results_is_one_clear_line(tmp_path, capsys):
    assert main(["export", str(tmp_path)]) == 2
    assert "holds no sweep results" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "missing")]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_export_of_a_store_that_is_not_a_database_is_one_line_naming_it(tmp_path, capsys):
    """A sweep.sqlite that SQLite cannot read (truncated, overwritten) is refused by name."""
    (tmp_path / "sweep.sqlite").write_bytes(b"these bytes are no SQLite database" * 100)
    for command in (["export", str(tmp_path)], ["export", str(tmp_path), "--per-set"]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(
            f"forage export: error: cannot read {tmp_path / 'sweep.sqlite'}: "
        ), err


def test_scheduler_problems_are_one_clear_line_before_anything_is_written(tmp_path, capsys):
    spec, out = str(write(tmp_path, TINY)), tmp_path / "out"
    _sweep_fails(
        capsys,
        [spec, "--out", str(out), "--scheduler", "bogus://host:1"],
        "cannot reach the Dask scheduler at bogus://host:1",
    )
    _sweep_fails(
        capsys,
        [spec, "--out", str(out), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
        "not both",
    )
    _sweep_fails(capsys, [spec, "--out", str(out), "--workers", "0"], "must be at least 1")
    assert not out.exists()


def test_a_store_refused_or_unopenable_is_one_line_and_a_store_opened_is_closed(
    tmp_path, capsys, monkeypatch
):
    """forage sweep into a folder whose database cannot be opened (here a folder where the
    file goes) is one line naming it; into another sweep file's folder, one line too, and the
    store it opened to find that out is closed again."""
    from swarm_forage.experiments.store import Store

    spec = str(write(tmp_path, TINY))
    blocked = tmp_path / "blocked"
    (blocked / "sweep.sqlite").mkdir(parents=True)
    _sweep_fails(capsys, [spec, "--out", str(blocked)], f"cannot open {blocked / 'sweep.sqlite'}")
    other = tmp_path / "other"
    other.mkdir()
    theirs = Store(other)
    theirs.claim({"sweep_hash": "ab" * 20, "name": "tiny", "engine": "kernel"})
    theirs.close()
    closed, close = [], Store.close
    monkeypatch.setattr(Store, "close", lambda self: closed.append(self) or close(self))
    _sweep_fails(capsys, [spec, "--out", str(other)], "different sweep file")
    assert [store.path for store in closed] == [other / "sweep.sqlite"]


def test_a_scheduler_reached_is_let_go_when_the_output_folder_is_refused(
    tmp_path, capsys, monkeypatch
):
    """The client of ``--scheduler`` is closed when the sweep stops before its run loop (a
    bad ``--out``), not left open to the cluster until the process ends."""
    closed = []

    class Client:
        def close(self) -> None:
            closed.append(True)

    monkeypatch.setattr(sweeps, "connect", lambda address: Client())
    spec, afile = str(write(tmp_path, TINY)), write(tmp_path, "precious", name="results")
    _sweep_fails(capsys, [spec, "--out", str(afile), "--scheduler", "tcp://h:1"], "not a folder")
    assert closed == [True] and afile.read_text() == "precious"


def test_a_failing_task_is_not_stored_and_is_retried_on_resume(tmp_path, capsys, monkeypatch):
    import swarm_forage.experiments.sweeps

    spec, out = str(write(tmp_path, TINY)), tmp_path / "out"
    real = swarm_forage.experiments.sweeps.stream_task  # one process streams each task

    def flaky(task):
        if task.seed == 4 and task.params["policy"] == "fifo-list":
            raise RuntimeError("boom")
        return real(task)

    monkeypatch.setattr(swarm_forage.experiments.sweeps, "stream_task", flaky)
    assert main(["sweep", spec, "--out", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert "1 task(s) failed" in err and "RuntimeError: boom" in err
    assert len(export_frame(out)) == 3 * 2
    monkeypatch.setattr(swarm_forage.experiments.sweeps, "stream_task", real)
    assert main(["sweep", spec, "--out", str(out), "--workers", "2"]) == 0
    # one task left: it runs in one process, however many workers were offered
    assert "3 already stored, 1 to run on 1 local process(es)" in capsys.readouterr().err
    assert len(export_frame(out)) == 4 * 2


def test_the_paper_policies_not_cached_yet_compile_once_for_all_nine_and_say_so(
    monkeypatch, capsys
):
    from swarm_forage.experiments import protocol

    # as on a fresh install: numba has nothing cached (this test's cache has, so it is quick)
    monkeypatch.setattr(protocol, "compiled", lambda policy, engine="kernel": False)
    protocol.warm_up(["greedy", "random", "greedy", "fifo-list"], say=True)
    (line,) = capsys.readouterr().err.splitlines()  # one engine, one compile, one line
    assert line.startswith("compiling the kernel code of the paper's nine policies, first use only")
    # the line says how long the compile took: a difference of two readings of the clock,
    # whose reference point is undefined (Python's docs), so also on a clock near zero
    clock = own_clock(monkeypatch, protocol)
    clock.now = 0.5

    def compile_set(policy: str, engine: str) -> None:
        clock.now += 27.4

    monkeypatch.setattr(protocol, "_tiny_set", compile_set)
    protocol.warm_up(["rmax"], say=True)
    assert capsys.readouterr().err.endswith("first use only ... 27 s\n")


def test_per_policy_kernels_compile_once_for_each_set_of_readings_and_say_so(
    monkeypatch, capsys, tmp_path
):
    """With ``SWARM_FORAGE_ENGINES=per-policy`` the kernel's engine has a set's readings R4-R6
    compiled in: ``warm_up`` compiles the very engine each item's set will run, one for each
    policy and set of readings among its items (``compile_kinds``: the sweep's tasks, one
    scenario a kind; a world may set readings too), and says so, naming the readings; a kind
    whose engine another has compiled already is not compiled again."""
    from swarm_forage.experiments import protocol
    from swarm_forage.experiments.protocol import SetTask, compile_kinds
    from swarm_forage.model.kernel import KernelSet
    from swarm_forage.model.setup import READING_PARAMETERS

    world = tmp_path / "free.toml"
    calibrated = data_file("worlds", "calibrated.toml").read_text()
    world.write_text(calibrated.replace('available_actions = "all"', 'available_actions = "free"'))
    mode = {"reward_timing": "grabbing-deposit", "repulsion_learning": "skipped"}
    tasks = [
        SetTask({"policy": "greedy", "runs": 2}, 0, 1),
        SetTask({"policy": "greedy", "runs": 3, "available_actions": "free"}, 1, 2),
        SetTask({"policy": "greedy", "runs": 4}, 2, 3),
        SetTask({"policy": "random", "runs": 5, **mode}, 3, 4),
        SetTask({"policy": "greedy", "runs": 6, "world": str(world)}, 4, 5),
    ]
    kinds = compile_kinds(tasks)
    assert [k.runs for k in kinds] == [2, 3, 5, 6]  # the world's task is a kind of its own

    def read(scenario):
        return (scenario.policy, *(getattr(scenario, n) for n in READING_PARAMETERS))

    greedy, free = (
        ("greedy", "entering", "learned", "all"),
        ("greedy", "entering", "learned", "free"),
    )
    compiles = []
    monkeypatch.setattr(protocol, "compiled", lambda item, engine="kernel": False)
    monkeypatch.setattr(protocol, "_tiny_set", lambda tiny, engine: compiles.append(read(tiny)))
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "per-policy")
    for kind in kinds:  # what warm_up compiles is what the set runs
        assert (
            protocol._advance(protocol._tiny(kind), "kernel") is KernelSet(kind, 0).engine.advance
        )
    protocol.warm_up([*kinds, "greedy"], say=True)
    assert compiles == [greedy, free, ("random", "grabbing-deposit", "skipped", "all")]
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(", first use")[0] for line in lines] == [
        "compiling the kernel code of policy greedy",
        "compiling the kernel code of policy greedy (available_actions=free)",
        "compiling the kernel code of policy random "
        "(reward_timing=grabbing-deposit, repulsion_learning=skipped)",
    ]
    # the Mesa model's code reads the readings: one engine a policy
    compiles.clear()
    protocol.warm_up(kinds, "mesa")
    assert [c[0] for c in compiles] == ["greedy", "random"]
    # the shared engine reads them too: one compile for all
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "shared")
    compiles.clear()
    protocol.warm_up(kinds)
    assert compiles == [greedy]
    assert (
        protocol._advance(protocol._tiny(kinds[3]), "kernel")
        is KernelSet(kinds[3], 0).engine.advance
    )


def test_default_workers_are_the_cpus_this_process_may_run_on(monkeypatch):
    from swarm_forage.experiments import protocol

    monkeypatch.setattr(protocol.os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert protocol.default_workers() == 1
    monkeypatch.setattr(protocol.os, "sched_getaffinity", lambda pid: {0, 2, 5}, raising=False)
    assert protocol.default_workers() == 3
    monkeypatch.delattr(protocol.os, "sched_getaffinity", raising=False)  # not on every OS
    assert protocol.default_workers() == 1


def test_learning_curves_average_consecutive_runs_into_at_most_the_points_asked(tmp_path):
    """Store.run_means: a policy's runs averaged over consecutive runs, as many a point as it
    takes to keep to ``points`` points (rounded up), every run in one point; one run a point
    when they fit."""
    from swarm_forage.experiments.store import Store

    out = tmp_path / "out"
    seven = TINY.replace("runs = 2", "runs = 7").replace("seeds = [3, 4]", "seeds = [3]")
    assert main(["sweep", str(write(tmp_path, seven)), "--out", str(out), "--workers", "1"]) == 0
    store = Store(out)
    runs = store.runs()
    # 7 runs: ceil(7 / points) a point
    for points, width in ((2, 4), (3, 3), (4, 2), (5, 2), (7, 1), (50, 1)):
        curves = store.run_means(["pucks_home"], points=points)
        for policy, curve in curves.groupby("policy", sort=False):
            mine = runs[runs["policy"] == policy].sort_values("run")
            block = (mine["run"] - 1) // width
            expected = mine.groupby(block)[["run", "pucks_home"]].mean()
            assert len(curve) == -(-7 // width) <= points
            assert curve["run"].tolist() == expected["run"].tolist(), (points, policy)
            assert curve["pucks_home"].tolist() == pytest.approx(expected["pucks_home"].tolist())


def test_a_range_may_hold_a_single_value_and_an_empty_one_is_refused():
    """``[vary] name = { start, stop, step }``: stop included, so start = stop is one value;
    a range that reaches no value (a step the wrong way), or more than 100,000, is refused,
    naming it."""

    def ranged(name: str, start: float, stop: float, step: float) -> list:
        vary = {name: {"start": start, "stop": stop, "step": step}}
        return list(parse_spec({"sweep": {"seeds": 1}, "vary": vary}).vary[name])

    assert ranged("alpha", 0.2, 0.2, 0.1) == [0.2]
    assert ranged("n0", 3, 4, 1) == [3, 4]
    with pytest.raises(SpecError, match=r"\[vary\] alpha range .* is empty"):
        ranged("alpha", 0.3, 0.1, 0.1)
    # and at most 100,000 values, however fine its step
    assert len(ranged("steps_per_run", 1, 100_000, 1)) == 100_000
    with pytest.raises(SpecError, match=r"steps_per_run range .* has 100001 values; more than"):
        ranged("steps_per_run", 1, 100_001, 1)


def test_run_tasks_reports_each_finished_item_and_yields_it_with_its_result():
    """protocol.run_tasks in this process (one worker, or a single item): every item once, in
    order, with fn's result, and progress(1) after each."""
    from swarm_forage.experiments.protocol import run_tasks

    for items, workers in (([3, 1, 4, 1, 5], 1), ([9], 4), ([], 1)):
        ticks: list[int] = []
        done = list(run_tasks(items, lambda k: k * k, workers=workers, progress=ticks.append))
        assert done == [(k, k * k) for k in items]
        assert ticks == [1] * len(items)


def test_a_planned_task_is_a_value_whose_fields_cannot_be_reassigned():
    """A task's key is computed from its seed, engine and parameters when it is planned: none
    of them may change afterwards (a task given to a worker is the task the key names)."""
    import dataclasses

    planned = parse_spec({"sweep": {"seeds": 1}}).plan()[0]
    for name, value in (("seed", 1), ("engine", "mesa")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(planned.task, name, value)
    with pytest.raises(dataclasses.FrozenInstanceError):
        planned.key = "another"


def test_run_tasks_keeps_two_items_a_worker_in_flight_started_in_order(monkeypatch):
    """protocol.run_tasks with a pool: items go to it in the order given, and it holds two a
    worker (one running, one queued), never more, so that no worker waits and an interrupted
    batch has covered the first items. (A pool of this process stands in for the processes.)"""
    from concurrent.futures import Future

    from swarm_forage.experiments import protocol

    submitted: list[int] = []

    class Pool:
        def __init__(self, workers, **options):
            pass

        def submit(self, fn, item):
            submitted.append(item)
            future = Future()
            future.set_result(fn(item))
            return future

        def shutdown(self, wait, cancel_futures):
            pass

    monkeypatch.setattr(protocol, "ProcessPoolExecutor", Pool)
    for workers in (2, 3):
        submitted.clear()
        items, ticks, in_flight, done = list(range(11)), [], [], []
        for item, result in protocol.run_tasks(items, lambda k: k * k, workers, ticks.append):
            in_flight.append(len(submitted) - len(done))
            done.append((item, result))
        assert submitted == items and sorted(done) == [(k, k * k) for k in items]
        assert max(in_flight) == 2 * workers and ticks == [1] * len(items)


def test_a_tasks_rows_are_one_table_indexed_from_0(monkeypatch):
    """protocol.run_task: a set's per-run rows, its chunks joined into one table numbered 0 to
    n - 1 (as pandas would number it), in run order."""
    from swarm_forage.experiments.protocol import SetTask, run_task
    from swarm_forage.model import kernel

    monkeypatch.setattr(kernel, "CHUNK_RUNS", 2)  # five runs come in three chunks
    task = SetTask({"policy": "greedy", "runs": 5, "steps_per_run": 120}, set_index=0, seed=3)
    rows = run_task(task)
    assert rows.index.equals(pd.RangeIndex(5))
    assert rows["run"].tolist() == [1, 2, 3, 4, 5]


def test_seeds_are_a_count_of_one_or_more_or_a_list_of_distinct_seeds_of_any_length():
    """``[sweep] seeds``: a count (1 or more; 0 is refused, a sweep of nothing) or a list of
    distinct seeds, however long (a seed twice is refused, naming it)."""
    assert len(parse_spec({"sweep": {"seeds": 1}}).seeds) == 1
    for bad in (0, -2):
        with pytest.raises(SpecError, match=r"must be a count \(an integer >= 1\)"):
            parse_spec({"sweep": {"seeds": bad}})
    many = list(range(1000, 1300))  # more than Python keeps one object for (256)
    assert parse_spec({"sweep": {"seeds": many}}).seeds == tuple(many)
    with pytest.raises(SpecError, match="seeds lists 1007 twice"):
        parse_spec({"sweep": {"seeds": [*many, 1007]}})


def test_run_tasks_keeps_at_most_two_items_a_worker_in_flight_and_starts_them_in_order(
    monkeypatch,
):
    """protocol.run_tasks with workers: at most 2 x workers items submitted and not yet done
    (so that items start in the order given and an interrupted batch has covered the first
    ones); every item yielded once with its result. A thread pool stands in for the
    processes, which changes nothing of the bookkeeping."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from swarm_forage.experiments import protocol

    submitted: list[int] = []
    flying, most = [0], [0]
    lock = threading.Lock()

    class Pool(ThreadPoolExecutor):
        def __init__(self, workers, **_):
            super().__init__(workers)

        def submit(self, fn, item):
            with lock:
                submitted.append(item)
                flying[0] += 1
                most[0] = max(most[0], flying[0])

            def run(k):
                time.sleep(0.002)
                with lock:
                    flying[0] -= 1
                return fn(k)

            return super().submit(run, item)

    monkeypatch.setattr(protocol, "ProcessPoolExecutor", Pool)
    monkeypatch.setattr(protocol, "warm_up", lambda *a, **k: None)
    items = list(range(40))
    done = dict(protocol.run_tasks(items, lambda k: k + 1, workers=3))
    assert done == {k: k + 1 for k in items}
    assert submitted == items  # in the order given
    assert most[0] <= 2 * 3
    submitted.clear()  # two items and two workers: both to the pool, run side by side
    assert dict(protocol.run_tasks([7, 8], lambda k: k + 1, workers=2)) == {7: 8, 8: 9}
    assert submitted == [7, 8]


@pytest.mark.parametrize("plugins", ["lab_extras.py", "json", [1], [""], ["json", None], {}])
def test_a_sweep_files_plugins_that_are_not_a_list_of_names_are_refused(plugins):
    """[sweep] plugins: a list of module names or files; a bare string (whose letters would
    otherwise be taken for modules), a number or an empty name is one clear line."""
    with pytest.raises(SpecError, match=r"^\[sweep\] plugins = .* must be a list of module"):
        parse_spec({"sweep": {"seeds": 1, "plugins": plugins}})


def test_a_store_keeps_the_time_it_was_made_through_every_claim(tmp_path, monkeypatch):
    """Store.claim: ``created`` is written as the folder is made, and kept when it is claimed
    again (a resumed sweep, or one taken over with force)."""
    from swarm_forage.experiments import store as stores

    clock = iter(["2026-01-01T00:00:00.000+00:00", "2026-06-01T00:00:00.000+00:00"])
    monkeypatch.setattr(stores, "now", lambda: next(clock))
    meta = {"sweep_hash": "ab" * 20, "name": "tiny", "engine": "kernel"}
    (tmp_path / "out").mkdir()
    store = stores.Store(tmp_path / "out")
    store.claim(meta)
    assert store.meta()["created"] == "2026-01-01T00:00:00.000+00:00"
    store.claim(meta)
    store.claim({**meta, "sweep_hash": "cd" * 20}, force=True)
    assert store.meta()["created"] == "2026-01-01T00:00:00.000+00:00"
    store.close()


@pytest.mark.parametrize(("first", "then"), [("ab" * 20, "cd" * 20), ("cd" * 20, "ab" * 20)])
def test_a_store_of_one_sweep_file_refuses_anothers_unless_forced(tmp_path, first, then):
    """Store.claim: a folder holding one sweep file's results refuses another file's, whichever
    the two hashes are, before writing anything; with force it takes it."""
    from swarm_forage.experiments.store import Store, StoreError

    meta = {"sweep_hash": first, "name": "tiny", "engine": "kernel"}
    store = Store(tmp_path)
    store.claim(meta)
    with pytest.raises(StoreError, match=f"different sweep file .*this file has {then[:12]}"):
        store.claim({**meta, "sweep_hash": then})
    assert store.meta()["sweep_hash"] == first
    store.claim({**meta, "sweep_hash": then}, force=True)
    assert store.meta()["sweep_hash"] == then
    store.close()


@pytest.mark.parametrize(("first", "then"), [("kernel", "mesa"), ("mesa", "kernel")])
def test_a_store_of_one_engine_refuses_the_other_engines_sweep_unless_forced(tmp_path, first, then):
    """Store.claim: a folder holding one engine's results refuses the same sweep on the other
    engine, whichever the two are, before writing anything; with force it takes it."""
    from swarm_forage.experiments.store import Store, StoreError

    meta = {"sweep_hash": "ab" * 20, "name": "tiny", "engine": first}
    (tmp_path / "out").mkdir()
    store = Store(tmp_path / "out")
    store.claim(meta)
    store.claim(meta)  # the same sweep on the same engine: its own folder
    with pytest.raises(StoreError, match=f"results of the '{first}' engine, not '{then}'"):
        store.claim({**meta, "engine": then})
    assert store.meta()["engine"] == first
    store.claim({**meta, "engine": then}, force=True)
    store.close()


# --- the store itself --------------------------------------------------------------------------


def test_a_store_never_claimed_reads_as_empty(tmp_path):
    """A folder's store before any sweep claimed it: no meta, no tasks, no runs, and an empty
    table of the run and label columns (what export writes for it), not an SQL error."""
    from swarm_forage.experiments.store import LABEL_COLUMNS, Store

    store = Store(tmp_path)
    try:
        assert store.meta() == {} and store.done_keys() == set() and store.rulebooks() == set()
        assert list(store.iter_runs(["pucks_home"])) == []
        runs = store.runs()
        assert runs.empty and list(runs.columns) == [*run_columns(), *LABEL_COLUMNS]
    finally:
        store.close()


def test_a_store_of_another_schema_is_refused_before_anything_is_written(tmp_path):
    from swarm_forage.experiments.store import SCHEMA, Store, StoreError

    meta = {"sweep_hash": "ab" * 20, "name": "tiny", "engine": "kernel"}
    store = Store(tmp_path)
    store.claim(meta)
    store.db.execute("UPDATE meta SET value = ? WHERE key = 'schema'", (str(SCHEMA + 1),))
    store.close()
    again = Store(tmp_path)
    try:
        with pytest.raises(StoreError, match=f"has schema {SCHEMA + 1}, not {SCHEMA}"):
            again.claim(meta, force=True)
        assert again.meta()["schema"] == str(SCHEMA + 1)
    finally:
        again.close()


def test_a_task_stored_again_is_refused_and_its_first_runs_kept(tmp_path):
    """Store.add: False for a task already stored (a resumed or doubled worker's result), and
    the stored rows stay as they were."""
    import json

    from swarm_forage.experiments.store import Store

    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]) == 0
    store = Store(out)
    try:
        before = store.runs()
        cursor = store.db.execute("SELECT * FROM tasks LIMIT 1")
        info = dict(zip([d[0] for d in cursor.description], cursor.fetchone(), strict=True))
        info["params"] = json.loads(info["params"])
        rows = before[before["task"] == info["key"]][["sweep", *run_columns()]].copy()
        rows["pucks_home"] += 1
        assert store.add(info, rows) is False
        pd.testing.assert_frame_equal(store.runs(), before)
    finally:
        store.close()


def test_a_task_that_raises_in_a_worker_is_a_failed_task_not_stored(tmp_path, monkeypatch, capsys):
    """The pool's path: a worker's task that raises comes back as its error (``execute``), is
    reported and not stored; the others are."""
    real = sweeps.run_task

    def flaky(task):
        if task.seed == 4 and task.params["policy"] == "fifo-list":
            raise RuntimeError("boom")
        return real(task)

    monkeypatch.setattr(sweeps, "run_task", flaky)  # the workers, in this process
    monkeypatch.setattr(
        sweeps, "run_local", lambda todo, workers: ((p, sweeps.execute(p.task)) for p in todo)
    )
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "2"]) == 1
    err = capsys.readouterr().err
    assert "1 task(s) failed and were not stored" in err and "RuntimeError: boom" in err
    assert stored_tasks(out / "sweep.sqlite") == 3


def test_an_export_that_cannot_be_written_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    target = tmp_path / "no" / "such" / "runs.csv"
    one_line_error(capsys, ["export", str(out), "-o", str(target)], f"cannot write {target}")
    assert not target.parent.exists()


def test_an_export_into_a_pipe_closed_early_ends_quietly(tmp_path):
    """``forage export DIR | head``: the reader gone, export stops without a traceback, exit 0."""
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]) == 0
    proc = subprocess.Popen(
        [*FORAGE, "export", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    proc.stdout.close()  # before it writes: its first write finds no reader
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and err == ""


def test_an_export_of_a_store_without_runs_is_its_header_alone(tmp_path):
    """A folder whose sweep stored nothing yet (stopped before its first task) exports the
    columns it would have, per run and per set, and no row."""
    from swarm_forage.experiments.store import Store

    store = Store(tmp_path)
    store.claim({"sweep_hash": "ab" * 20, "name": "tiny", "engine": "kernel"})
    store.close()
    for per in ("run", "set"):
        frame = export_frame(tmp_path, per=per)
        assert frame.empty and {"policy", "engine"} <= set(frame.columns), per
    assert "sets" in export_frame(tmp_path, per="set").columns


def test_a_store_that_cannot_be_opened_is_one_refusal_naming_it(tmp_path):
    from swarm_forage.experiments.store import Store, StoreError

    (tmp_path / "sweep.sqlite").mkdir()  # a folder where the database goes
    with pytest.raises(StoreError, match=f"^cannot open {tmp_path / 'sweep.sqlite'}: "):
        Store(tmp_path)


def test_a_scheduler_without_the_cluster_extras_is_one_line_saying_what_to_install(monkeypatch):
    import types

    from swarm_forage.errors import UsageError

    # not installed, or one without its Client (an old or broken install)
    for stand_in in (None, types.ModuleType("distributed")):
        monkeypatch.setitem(sys.modules, "distributed", stand_in)
        with pytest.raises(UsageError, match=r"--scheduler needs dask\.distributed: pip install"):
            sweeps.connect("tcp://127.0.0.1:8786")


def test_a_sweep_files_digest_holds_its_plugins_and_only_toml_values_are_written():
    import dataclasses

    spec = parse_spec({"sweep": {"seeds": 1}})
    mine, theirs = (dataclasses.replace(spec, plugins=(p,)) for p in ("mine.py", "theirs.py"))
    assert len({spec.digest, mine.digest, theirs.digest}) == 3  # the plugins are part of it
    with pytest.raises(TypeError, match="has no TOML form"):
        dataclasses.replace(spec, fixed={"alpha": object()}).to_toml()
