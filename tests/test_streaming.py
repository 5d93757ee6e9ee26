"""Bounded memory and crash-safe results: forage run streams, forage reproduce resumes."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest

from swarm_forage.cli import main
from swarm_forage.errors import UsageError
from swarm_forage.experiments import protocol
from swarm_forage.experiments.output import CsvStream, save_frames
from swarm_forage.experiments.protocol import SetTask, run_task, stream_task
from swarm_forage.experiments.sweeps import export_frame
from swarm_forage.experiments.sweepspec import load_spec
from swarm_forage.experiments.tables import run_columns
from swarm_forage.model import kernel
from swarm_forage.model.jit import SOURCE_DIGEST
from swarm_forage.model.scenario import ForagingScenario
from tests.test_sweeps import live_group_members, one_line_error, stored_tasks

ROOT = Path(__file__).resolve().parent.parent
FORAGE = [sys.executable, "-m", "swarm_forage.cli"]


# --- streaming: chunks, never the whole set -----------------------------------------------------


def test_a_csv_stopped_before_any_row_leaves_nothing_and_one_closed_twice_stays_whole(tmp_path):
    """CsvStream: an error before the first row keeps neither the file nor a ``.partial`` one;
    a second close (or an abandon after it) changes nothing."""
    with pytest.raises(RuntimeError), CsvStream(tmp_path / "runs.csv") as empty:
        raise RuntimeError("before any row")
    assert empty.kept is None and list(tmp_path.iterdir()) == []
    csv = CsvStream(tmp_path / "runs.csv")
    csv.write(pd.DataFrame({"run": [1, 2]}))
    csv.close()
    csv.close()
    assert csv.abandon() == tmp_path / "runs.csv" == csv.kept
    assert [p.name for p in tmp_path.iterdir()] == ["runs.csv"]
    assert (tmp_path / "runs.csv").read_text() == "run\n1\n2\n"


def test_a_write_that_fails_keeps_the_old_file_and_leaves_no_temporary_one(tmp_path):
    from swarm_forage.experiments.output import write_atomic

    path = tmp_path / "runs.csv"
    path.write_text("old\n")

    def half(tmp: Path) -> None:
        tmp.write_text("half a ta")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomic(path, half)
    assert path.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["runs.csv"]
    write_atomic(path, lambda tmp: tmp.write_text("new\n"))
    assert path.read_text() == "new\n" and [p.name for p in tmp_path.iterdir()] == ["runs.csv"]


@pytest.mark.parametrize("engine", ["kernel", "mesa"])
def test_a_set_streams_in_chunks_of_at_most_chunk_runs(monkeypatch, engine):
    monkeypatch.setattr(kernel, "CHUNK_RUNS", 4)
    task = SetTask({"policy": "epsilon-greedy", "runs": 11, "steps_per_run": 60}, 1, 5, engine)
    chunks = list(stream_task(task))
    assert [len(c) for c in chunks] == [4, 4, 3]
    whole = pd.concat(chunks, ignore_index=True)
    assert tuple(whole.columns) == run_columns() and whole["run"].tolist() == list(range(1, 12))
    monkeypatch.setattr(kernel, "CHUNK_RUNS", 1024)
    assert whole.equals(run_task(task))  # chunking changes nothing


def test_a_csv_written_chunk_by_chunk_has_the_bytes_of_the_whole_table(tmp_path, monkeypatch):
    monkeypatch.setattr(kernel, "CHUNK_RUNS", 3)
    task = SetTask({"policy": "adaptive-pursuit", "runs": 10, "steps_per_run": 80}, 1, 2)
    with CsvStream(tmp_path / "runs.csv") as csv:
        for chunk in stream_task(task):
            csv.write(chunk)
    (tmp_path / "whole").mkdir()
    save_frames(tmp_path / "whole", {"runs.csv": run_task(task)})
    assert (tmp_path / "runs.csv").read_bytes() == (tmp_path / "whole" / "runs.csv").read_bytes()
    assert not list(tmp_path.glob(".runs.csv.*"))  # no temporary file left behind


def test_tables_that_cannot_be_written_where_asked_are_kept_in_a_folder_the_refusal_names(
    tmp_path, monkeypatch
):
    """save_frames: a folder that cannot take the CSVs (here a file where it should be) loses
    none of them: each is written to a fresh folder, and the one-line refusal says where."""
    frames = {"table1.csv": pd.DataFrame({"policy": ["a", "b"], "pucks": [1.5, 2.0]})}
    frames["other.csv"] = pd.DataFrame({"x": [1]})
    blocked = tmp_path / "results"
    blocked.write_text("a file, not a folder")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the fresh folder goes here
    with pytest.raises(UsageError) as refused:
        save_frames(blocked, frames)
    said = str(refused.value)
    assert said.startswith(f"cannot write results to {blocked} (") and "\n" not in said
    rescue = Path(said.rsplit("they are safe in ", 1)[1])
    assert rescue.parent == tmp_path and rescue.name.startswith("forage-rescue-")
    for name, frame in frames.items():
        pd.testing.assert_frame_equal(pd.read_csv(rescue / name), frame)


@pytest.mark.parametrize("chunk", [None, 3], ids=["one-chunk", "chunks-of-3"])
def test_forage_run_prints_the_ends_of_a_long_set_and_writes_every_run(
    tmp_path, capsys, monkeypatch, chunk
):
    if chunk:  # the first ten runs then come in four chunks
        monkeypatch.setattr(kernel, "CHUNK_RUNS", chunk)
    out = tmp_path / "run"
    assert main(["run", "--runs", "30", "--steps", "50", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert "(the first and last runs of 30; runs.csv has every one)" in printed
    shown = [int(line.split()[0]) for line in printed[1:21]]
    assert shown == [*range(1, 11), *range(21, 31)]
    assert pd.read_csv(out / "runs.csv")["run"].tolist() == list(range(1, 31))


def ctrl_c_after(monkeypatch, chunks: int) -> None:
    """``forage run`` interrupted (Ctrl-C) once ``chunks`` chunks of 5 runs are in."""
    import swarm_forage.experiments.runner as runner

    def interrupted(watch):
        yield from itertools_islice(watch.chunks(), chunks)
        raise KeyboardInterrupt

    monkeypatch.setattr(kernel, "CHUNK_RUNS", 5)
    monkeypatch.setattr(runner, "watch_chunks", interrupted)


def test_ctrl_c_keeps_the_finished_runs_under_a_name_that_is_not_complete(
    tmp_path, capsys, monkeypatch
):
    ctrl_c_after(monkeypatch, 2)
    out = tmp_path / "run"
    assert main(["run", "--runs", "40", "--steps", "50", "--out", str(out)]) == 130
    assert "the 10 finished runs are in" in capsys.readouterr().err
    assert not (out / "runs.csv").exists()
    assert pd.read_csv(out / "runs.csv.partial")["run"].tolist() == list(range(1, 11))
    meta = json.loads((out / "provenance.json").read_text())
    assert meta["status"] == "interrupted" and meta["runs_finished"] == 10
    assert meta["files"] == ["runs.csv.partial"]


def test_ctrl_c_keeps_the_event_log_so_far_beside_the_finished_runs(tmp_path, capsys, monkeypatch):
    ctrl_c_after(monkeypatch, 1)
    out = tmp_path / "run"
    args = ["run", "--runs", "40", "--steps", "50", "--events", "--out", str(out)]
    assert main(args) == 130
    assert not (out / "events.csv").exists()
    events = pd.read_csv(out / "events.csv.partial")
    assert len(events) and set(events["run"]) <= set(range(1, 6))
    meta = json.loads((out / "provenance.json").read_text())
    assert meta["status"] == "interrupted"
    assert sorted(meta["files"]) == ["events.csv.partial", "runs.csv.partial"]


def test_a_map_with_cells_the_starts_cannot_reach_says_so_and_runs(tmp_path, capsys):
    pocket = tmp_path / "pocket.txt"
    pocket.write_text(".P...\n##RH.\n.#...\n")  # the south-west cell walled off
    out = tmp_path / "run"
    args = ["run", "--map", str(pocket), "--param", "robots=1", "--param", "pucks=1", "--runs", "2"]
    assert main([*args, "--steps", "50", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"map {pocket}: 1 free cell(s) cannot be reached from the starts" in err
    assert len(pd.read_csv(out / "runs.csv")) == 2


def test_ctrl_c_while_drawing_the_trajectory_leaves_provenance_marked_interrupted(
    tmp_path, capsys, monkeypatch
):
    import swarm_forage.experiments.runner as runner

    def drawing(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "trajectory_figure", drawing)
    out = tmp_path / "run"
    assert main(["run", "--runs", "3", "--steps", "50", "--out", str(out)]) == 130
    meta = json.loads((out / "provenance.json").read_text())
    assert meta["status"] == "interrupted" and meta["runs_finished"] == 3
    assert meta["files"] == ["runs.csv"]  # complete; no trajectory.png
    assert pd.read_csv(out / "runs.csv")["run"].tolist() == [1, 2, 3]
    assert not (out / "trajectory.png").exists()


@pytest.mark.parametrize("engine", ["kernel", "mesa"])
def test_forage_run_computes_its_set_once(tmp_path, monkeypatch, engine):
    from swarm_forage.model import drivers

    opened = []
    real = drivers.open_set

    def counted(*args, **kwargs):
        opened.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(drivers, "open_set", counted)
    for module in ("swarm_forage.experiments.observe", "swarm_forage.experiments.protocol"):
        monkeypatch.setattr(f"{module}.open_set", counted)
    out = tmp_path / "run"
    args = ["run", "--runs", "3", "--steps", "200", "--engine", engine, "--events"]
    assert main([*args, "--out", str(out)]) == 0
    # runs.csv, events.csv and trajectory.png from one pass (a first use also compiles the
    # policy on a one-step set: not this one)
    assert [args[0].runs for args in opened if args[0].steps_per_run > 1] == [3]
    meta = json.loads((out / "provenance.json").read_text())
    assert meta["status"] == "complete" and meta["runs_finished"] == 3
    assert meta["files"] == ["runs.csv", "events.csv", "trajectory.png"]


def itertools_islice(iterable, n):
    import itertools

    return itertools.islice(iterable, n)


def test_a_billion_runs_are_refused_in_one_line_before_any_work(tmp_path, capsys):
    out = tmp_path / "big"
    one_line_error(capsys, ["run", "--runs", "1000000000", "--out", str(out)], "of disk")
    assert not (out / "runs.csv").exists() and not list(out.glob(".runs.csv*"))
    args = ["reproduce", "--runs", "1000000000", "--out", str(tmp_path / "rep")]
    one_line_error(capsys, args, "would take about")
    assert not (tmp_path / "rep" / "sweep.sqlite").exists()


@pytest.mark.parametrize(
    ("policy", "steps"), [("greedy", 800), ("epsilon-greedy", 1500), ("adaptive-pursuit", 600)]
)
def test_the_size_estimate_is_at_least_what_a_real_set_takes(policy, steps):
    """row_sizes is what refuses a request that cannot fit: its estimate of a set's runs.csv
    lines and of its table in memory is at least the bytes a real set of the same task takes,
    and not much more (within a quarter), so that a request that fits is not refused."""
    scenario = ForagingScenario(policy=policy, runs=5, steps_per_run=steps)
    task = SetTask(scenario.params(), 1, 7, "kernel")
    line, held = protocol.row_sizes(task, scenario)
    rows = run_task(task)
    written = len(rows.to_csv(index=False, header=False).encode())
    in_memory = rows.memory_usage(index=False, deep=False).sum()
    assert written <= line * len(rows) <= 1.25 * written
    assert in_memory <= held * len(rows) <= 1.25 * in_memory


def test_sets_too_large_to_hold_on_several_workers_are_refused(tmp_path, capsys, monkeypatch):
    import swarm_forage.experiments.reproduce as rep

    monkeypatch.setattr(rep, "_available_memory", lambda: 50_000_000)
    args = ["reproduce", "--runs", "100000", "--policies", "greedy", "--sets", "2"]
    one_line_error(capsys, [*args, "--workers", "2", "--out", str(tmp_path)], "--workers 1")
    # one worker streams each set into the store: no set is held whole, nothing to refuse
    sets = [SetTask({"policy": "greedy", "runs": 100_000}, k, k) for k in (1, 2)]
    rep._check_size(tmp_path, sets, workers=1)
    with pytest.raises(UsageError, match="on 2 workers would hold about"):
        rep._check_size(tmp_path, sets, workers=2)
    rep._check_size(tmp_path, sets[:1], workers=2)  # one set: run here, streamed as well


def test_the_memory_available_is_counted_in_bytes_from_meminfo_or_the_free_pages(monkeypatch):
    """reproduce._available_memory: Linux's MemAvailable (kB in /proc/meminfo) in bytes, which
    lies between the free memory and all of it; where /proc/meminfo cannot be read, the free
    pages' bytes."""
    import builtins

    import swarm_forage.experiments.reproduce as rep

    page = os.sysconf("SC_PAGE_SIZE")
    free, total = os.sysconf("SC_AVPHYS_PAGES") * page, os.sysconf("SC_PHYS_PAGES") * page
    available = rep._available_memory()
    assert free // 2 <= available <= total and available % 1024 == 0
    real_open = builtins.open

    def no_meminfo(path, *args, **kwargs):
        if str(path) == "/proc/meminfo":
            raise PermissionError(path)
        return real_open(path, *args, **kwargs)

    def meminfo(path, *args, **kwargs):  # MemAvailable's line, not the first (MemTotal)
        if str(path) == "/proc/meminfo":
            text = "MemTotal:  1000 kB\nMemFree:  100 kB\nMemAvailable:  250 kB\nBuffers: 5 kB\n"
            return io.StringIO(text)
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", meminfo)
    assert rep._available_memory() == 250 * 1024
    monkeypatch.setattr(builtins, "open", no_meminfo)
    assert abs(rep._available_memory() - free) <= total // 10  # the free pages, moments apart

    def unknown(name):  # a system that does not say either (sysconf raises OSError there)
        raise OSError(22, "Invalid argument", name)

    monkeypatch.setattr(rep.os, "sysconf", unknown)
    assert rep._available_memory() is None  # not known: the check is skipped, not failed


@pytest.mark.parametrize("workers", [2, 3])
def test_the_memory_check_holds_two_sets_a_worker_and_one_more(tmp_path, monkeypatch, workers):
    """reproduce's check, with several workers: about two sets a worker in flight, and one
    more, each held three times (the worker's table, its pickle, the copy here). It refuses
    a request just over that estimate of the memory available, and lets one within it run."""
    import swarm_forage.experiments.reproduce as rep

    scenario = ForagingScenario(policy="greedy", runs=1000, steps_per_run=500)
    tasks = [SetTask(scenario.params(), k, k, "kernel") for k in range(1, 6)]
    _, held = protocol.row_sizes(tasks[0])
    needed = 3 * held * 1000 * (2 * workers + 1)
    monkeypatch.setattr(rep, "_available_memory", lambda: needed)
    rep._check_size(tmp_path, tasks, workers)  # fits
    monkeypatch.setattr(rep, "_available_memory", lambda: needed - 1)
    with pytest.raises(UsageError, match=f"on {workers} workers would hold about"):
        rep._check_size(tmp_path, tasks, workers)
    rep._check_size(tmp_path, tasks, 1)  # one worker streams each set: no memory check


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["run", "--seed", "-1"], "--seed -1 must be a whole number in [0, 2**63 - 1]"),
        (["run", "--seed", str(2**64)], "must be a whole number in [0, 2**63 - 1]"),
        (["reproduce", "--seed", "-5"], "--seed -5 must be"),
        (["reproduce", "--workers", "0"], "--workers 0 must be a whole number of at least 1"),
        (["reproduce", "--sets", "-2"], "--sets -2 must be a whole number of at least 1"),
    ],
)
def test_command_line_counts_and_seeds_out_of_range_are_one_line(tmp_path, capsys, args, words):
    one_line_error(capsys, [*args, "--out", str(tmp_path / "x")], words)
    assert not (tmp_path / "x" / "runs.csv").exists()


# --- reproduce: stored set by set, resumable ----------------------------------------------------

REPRODUCE = ["reproduce", "--policies", "epsilon-greedy", "fifo-list", "--sets", "12"]
REPRODUCE += ["--runs", "10", "--steps", "20000", "--seed", "7"]
SETS = 24


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("uninterrupted")
    assert main([*REPRODUCE, "--workers", "1", "--out", str(out)]) == 0
    return (out / "runs.csv").read_bytes()


def test_a_sigkilled_reproduce_resumed_ends_with_the_same_runs_csv(tmp_path, uninterrupted):
    out = tmp_path / "out"
    db = out / "sweep.sqlite"
    command = [*FORAGE, *REPRODUCE, "--workers", "2", "--out", str(out)]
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
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        at_kill = stored_tasks(db)
        if sys.platform == "linux":
            deadline = time.monotonic() + 30
            while live_group_members(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not live_group_members(proc.pid), "pool processes outlived the reproduce"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert 0 < at_kill < SETS, f"the kill should land mid-way ({at_kill} of {SETS} stored)"
    assert not (out / "runs.csv").exists()  # nothing looks complete
    with contextlib.closing(sqlite3.connect(db)) as con:  # every stored set is whole
        assert (
            con.execute("SELECT COUNT(*) FROM runs GROUP BY task").fetchall() == [(10,)] * at_kill
        )

    resumed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{at_kill} sets stored already" in resumed.stderr
    assert (out / "runs.csv").read_bytes() == uninterrupted
    runs = pd.read_csv(io.BytesIO(uninterrupted))
    assert len(runs) == SETS * 10 and not runs.duplicated(["policy", "set", "run"]).any()


def test_a_finished_reproduce_run_again_runs_nothing_and_writes_the_same(
    tmp_path, capsys, uninterrupted
):
    out = tmp_path / "out"
    args = [*REPRODUCE, "--workers", "1", "--out", str(out)]
    assert main(args) == 0
    first = hashlib.sha256((out / "runs.csv").read_bytes()).hexdigest()
    capsys.readouterr()
    assert main(args) == 0
    assert f"{SETS} sets stored already" in capsys.readouterr().err
    assert hashlib.sha256((out / "runs.csv").read_bytes()).hexdigest() == first
    assert (out / "runs.csv").read_bytes() == uninterrupted
    with contextlib.closing(sqlite3.connect(out / "sweep.sqlite")) as con:
        assert con.execute("SELECT tasks_stored FROM sessions").fetchall() == [(SETS,), (0,)]
    # the folder is a sweep's: its sweep.toml, run by forage sweep, has every task stored
    assert main(["sweep", str(out / "sweep.toml"), "--out", str(out), "--workers", "1"]) == 0
    assert f"{SETS} already stored, 0 to run" in capsys.readouterr().err
    assert (out / "runs.csv").read_bytes() == uninterrupted
    # other arguments into the same folder: a fresh reproduce, said so
    assert main([*args[:-4], "--sets", "1", "--workers", "1", "--out", str(out)]) == 0
    assert "starting afresh" in capsys.readouterr().err
    assert len(pd.read_csv(out / "runs.csv")) == 2 * 10
    # and forage export reads a reproduce's folder like a sweep's
    assert main(["export", str(out), "-o", str(tmp_path / "export.csv")]) == 0
    assert len(pd.read_csv(tmp_path / "export.csv")) == 2 * 10


def test_a_reproduce_over_one_with_other_arguments_starts_afresh_whichever_they_are(
    tmp_path, capsys
):
    """Any change of arguments (sets, engine) over a reproduce's folder starts it afresh, said
    so, and back again: whichever way the stored arguments differ from the new ones."""
    out = tmp_path / "out"
    small = ["reproduce", "--policies", "greedy", "--runs", "2", "--steps", "100"]
    small += ["--workers", "1", "--out", str(out)]
    steps = [("1", "kernel"), ("2", "kernel"), ("1", "kernel"), ("1", "mesa"), ("1", "kernel")]
    for k, (sets, engine) in enumerate(steps):
        assert main([*small, "--sets", sets, "--engine", engine]) == 0
        err = capsys.readouterr().err
        assert ("starting afresh" in err) == (k > 0), (k, err)
        runs = pd.read_csv(out / "runs.csv")
        assert len(runs) == 2 * int(sets) and set(runs["engine"]) == {engine}, k


@pytest.mark.parametrize("name", ["tiny", "alpha"])  # a name after reproduce's, one before
def test_reproduce_refuses_a_sweeps_folder_and_leaves_it_alone(tmp_path, capsys, name):
    from tests.test_sweeps import TINY, write

    out = tmp_path / "out"
    text = TINY.replace('name = "tiny"', f'name = "{name}"')
    assert main(["sweep", str(write(tmp_path, text)), "--out", str(out), "--workers", "1"]) == 0
    before = (out / "sweep.sqlite").read_bytes()
    capsys.readouterr()
    one_line_error(
        capsys, ["reproduce", "--quick", "--out", str(out)], f"holds the results of sweep {name!r}"
    )
    assert (out / "sweep.sqlite").read_bytes() == before


def ctrl_c_at(n: int):
    """A stand-in for ``stream_task`` that runs tasks until the ``n``-th, where Ctrl-C comes."""
    calls = []

    def flaky(task):
        calls.append(task)
        if len(calls) == n:
            raise KeyboardInterrupt
        return stream_task(task)

    return flaky


def test_ctrl_c_in_reproduce_keeps_the_stored_sets(tmp_path, capsys, monkeypatch):
    import swarm_forage.experiments.sweeps as rep  # reproduce runs through the sweeps' loop

    monkeypatch.setattr(rep, "stream_task", ctrl_c_at(3))
    out = tmp_path / "out"
    args = [*REPRODUCE, "--workers", "1", "--out", str(out)]
    assert main(args) == 130
    err = capsys.readouterr().err
    assert "2 sets stored this time" in err and "interrupted: 2 of 24 sets written" in err
    assert len(pd.read_csv(out / "runs.csv")) == 2 * 10
    monkeypatch.setattr(rep, "stream_task", stream_task)
    assert main(args) == 0
    assert "2 sets stored already" in capsys.readouterr().err


def test_an_interrupted_reproduce_resumed_counts_the_sets_it_found_stored(tmp_path, monkeypatch):
    """Reproduction.sets_resumed: the sets of the plan stored before this call (here 1 of 4,
    the one that finished before Ctrl-C), not run again."""
    import swarm_forage.experiments.sweeps as rep
    from swarm_forage.experiments.reproduce import reproduce

    args = {"sets": 4, "runs": 2, "steps_per_run": 30, "policies": ["greedy"], "workers": 1}
    monkeypatch.setattr(rep, "stream_task", ctrl_c_at(2))
    first = reproduce(**args, out=tmp_path / "rep")
    assert not first.complete and (first.sets_planned, first.sets_done) == (4, 1)
    monkeypatch.setattr(rep, "stream_task", stream_task)
    again = reproduce(**args, out=tmp_path / "rep")
    assert again.complete and (again.sets_planned, again.sets_resumed) == (4, 1)


OLD_REPRODUCE = ["reproduce", "--policies", "greedy", "fifo-list", "--sets", "3", "--runs", "2"]
OLD_REPRODUCE += ["--steps", "200", "--seed", "7", "--param", "epsilon=0.2", "--workers", "1"]


def test_a_reproduce_folder_from_before_reproduce_was_a_sweep_is_taken_up_and_recomputed(
    tmp_path, capsys
):
    """An interrupted store written by the old reproduce (tests/fixtures) is taken up, not
    started afresh; but its 4 sets were computed before a task's key held the rulebook, so
    nothing says these rules computed them: they are computed again, said in one line, and
    their rows stay in the store (exported, labelled), out of runs.csv and Table I."""
    out = tmp_path / "old"
    out.mkdir()
    dump = (ROOT / "tests" / "fixtures" / "reproduce-before-sweeps.sql").read_text()
    with contextlib.closing(sqlite3.connect(out / "sweep.sqlite")) as con:
        con.executescript(dump)
    old_keys = set(stored_keys(out))
    assert main([*OLD_REPRODUCE, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert (
        "4 stored sets were computed by another version of the rules (or by one that did not "
        "record it); recomputing them (the old rows stay in sweep.sqlite)"
    ) in err
    assert "stored already" not in err and "starting afresh" not in err
    assert old_keys < set(stored_keys(out)) and len(stored_keys(out)) == 4 + 6
    fresh = tmp_path / "fresh"
    assert main([*OLD_REPRODUCE, "--out", str(fresh)]) == 0
    assert (out / "runs.csv").read_bytes() == (fresh / "runs.csv").read_bytes()
    assert (out / "table1.csv").read_bytes() == (fresh / "table1.csv").read_bytes()
    # the old rows are still there: exported, their rulebook unknown (empty)
    exported = export_frame(out)
    old = exported[exported["task"].isin(old_keys)]
    assert len(old) == 4 * 2 and old["rulebook"].isna().all()
    assert (exported.loc[~exported["task"].isin(old_keys), "rulebook"] == SOURCE_DIGEST).all()
    assert len(exported) == (4 + 6) * 2
    # claimed as the sweep it is from now on: the old and the fresh folder are the same sweep
    with contextlib.closing(sqlite3.connect(out / "sweep.sqlite")) as con:
        meta = dict(con.execute("SELECT key, value FROM meta"))
    assert meta["sweep_hash"] == load_spec(out / "sweep.toml").digest
    assert (out / "sweep.toml").read_text() == (fresh / "sweep.toml").read_text()
    capsys.readouterr()
    assert main([*OLD_REPRODUCE, "--out", str(out)]) == 0  # the same code again: all reused
    err = capsys.readouterr().err
    assert "6 sets stored already" in err and "recomputing" not in err


def stored_keys(folder: Path) -> list[str]:
    with contextlib.closing(sqlite3.connect(folder / "sweep.sqlite")) as con:
        return [r[0] for r in con.execute("SELECT key FROM tasks")]


def test_a_failing_set_is_not_stored_and_a_reproduce_run_again_retries_it(
    tmp_path, capsys, monkeypatch
):
    import swarm_forage.experiments.sweeps as sweeps

    def flaky(task):
        if task.set_index == 2 and task.params["policy"] == "fifo-list":
            raise RuntimeError("boom")
        return stream_task(task)

    monkeypatch.setattr(sweeps, "stream_task", flaky)
    out = tmp_path / "out"
    assert main([*OLD_REPRODUCE, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "1 set(s) failed and were not stored" in err and "RuntimeError: boom" in err
    assert "incomplete: 5 of 6 sets written" in err
    assert len(pd.read_csv(out / "runs.csv")) == 5 * 2
    monkeypatch.setattr(sweeps, "stream_task", stream_task)
    assert main([*OLD_REPRODUCE, "--out", str(out)]) == 0
    assert "5 sets stored already" in capsys.readouterr().err
    assert len(pd.read_csv(out / "runs.csv")) == 6 * 2


def test_protocol_checks_are_usage_errors():
    with pytest.raises(ValueError, match="--workers 0"):
        protocol.check_count(0, "--workers")
    with pytest.raises(ValueError, match="--seed True"):
        protocol.check_seed(True)


WORKER_OF = """
import os, subprocess, sys, time
worker = subprocess.Popen([sys.executable, "-c", sys.argv[1], str(os.getpid()), sys.argv[2]])
deadline = time.monotonic() + 60
while not os.path.exists(sys.argv[2]) and time.monotonic() < deadline:
    time.sleep(0.05)  # the worker's imports, then its watch begins
time.sleep(1.5)  # the worker watches its parent, this process, alive all along
print("worker alive while its parent is:", worker.poll() is None, flush=True)
"""  # and then this process ends, without waiting for the worker

WATCHING = """
import os, sys, time
from swarm_forage.experiments.protocol import exit_with_parent
exit_with_parent(int(sys.argv[1]))
print("watching", flush=True)
with open(sys.argv[2], "w") as marker:
    marker.write(str(os.getpid()))
time.sleep(600)  # far beyond the test's wait: only its watch ends it in time
"""


def test_a_pool_worker_lives_as_long_as_its_parent_and_no_longer(tmp_path):
    """protocol.exit_with_parent, a pool worker's initializer: the worker goes on while the
    process that started it lives, and ends soon after that process is gone (as when it is
    SIGKILLed), not a minute later. The worker's output is this test's pipe: its end
    (EOF) is the worker's."""
    marker = tmp_path / "watching"  # the worker's pid, once it watches
    parent = subprocess.Popen(
        [sys.executable, "-c", WORKER_OF, WATCHING, str(marker)], stdout=subprocess.PIPE, text=True
    )
    try:
        out, _ = parent.communicate(timeout=90)  # EOF: the parent and the worker both ended
    finally:
        parent.kill()
        if marker.exists() and marker.read_text():
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(marker.read_text()), signal.SIGKILL)
    assert out.splitlines() == ["watching", "worker alive while its parent is: True"]


def test_reproduce_runs_every_policy_with_the_parameters_given_but_the_policy(tmp_path):
    """reproduce(params=...): every given parameter is fixed for all the sets (the runs and the
    stored sweep say so), except a ``policy`` among them, which the sweep's own policies
    override."""
    from swarm_forage.experiments.reproduce import reproduce

    out = tmp_path / "rep"
    params = {"robots": 2, "alpha": 0.25, "policy": "rmax"}
    done = reproduce(
        sets=1, runs=2, steps_per_run=30, policies=["greedy"], workers=1, params=params, out=out
    )
    assert done.complete
    runs = pd.read_csv(out / "runs.csv")
    assert runs["policy"].unique().tolist() == ["greedy"] and len(runs) == 2
    assert (runs["robots"] == 2).all() and (runs["alpha"] == 0.25).all()
    stored = load_spec(out / "sweep.toml")
    assert stored.fixed["robots"] == 2 and stored.fixed["alpha"] == 0.25
    assert "policy" not in stored.fixed and stored.vary == {"policy": ("greedy",)}
    assert (done.sets_planned, done.sets_resumed) == (1, 0)
    again = reproduce(
        sets=1, runs=2, steps_per_run=30, policies=["greedy"], workers=1, params=params, out=out
    )
    assert (again.sets_planned, again.sets_resumed) == (1, 1)  # the stored set, not run again
