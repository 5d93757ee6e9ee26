"""The forage command: outputs, provenance, and one clear line (exit 2) for bad input."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from swarm_forage.cli import main
from swarm_forage.experiments.protocol import set_seeds
from swarm_forage.experiments.sweepspec import load_spec
from swarm_forage.experiments.tables import run_columns
from swarm_forage.model.declarations import DEFAULT_ROOT_SEED
from tests.test_sweeps import one_line_error

FORAGE = [sys.executable, "-m", "swarm_forage.cli"]
README = Path(__file__).resolve().parent.parent / "README.md"


def test_run_writes_the_per_run_csv_and_provenance(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "--policy",
            "greedy",
            "--runs",
            "3",
            "--steps",
            "400",
            "--seed",
            "9",
            "--param",
            "epsilon=0.1",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "the first and last runs" not in printed  # three runs: all of them are shown
    runs = pd.read_csv(out / "runs.csv")
    assert tuple(runs.columns) == run_columns()
    assert runs["run"].tolist() == [1, 2, 3]
    assert (runs["set"] == 1).all()  # its one set, numbered from 1 as a sweep's sets are
    assert (runs["policy"] == "greedy").all() and (runs["seed"] == 9).all()
    assert (runs["epsilon"] == 0.1).all() and (runs["steps_per_run"] == 400).all()
    meta = json.loads((out / "provenance.json").read_text())
    assert meta["seed"] == 9 and meta["parameters"]["epsilon"] == 0.1
    assert meta["swarm_forage_version"]


def test_provenance_names_the_commit_of_the_checkout_or_none_outside_one(tmp_path, monkeypatch):
    """Results carry the git commit of the source tree they came from; an install that is not
    a checkout says so (None), rather than an empty or a made-up name."""
    import shutil
    import subprocess

    from swarm_forage.experiments import tables

    if shutil.which("git") is None:
        pytest.skip("needs git")
    outside = tmp_path / "installed"
    outside.mkdir()
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))  # no checkout above it
    monkeypatch.setattr(tables, "ROOT", outside)
    assert tables.provenance()["git_commit"] is None
    checkout = tmp_path / "checkout"
    git = ["git", "-C", str(checkout), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run(["git", "init", "-q", str(checkout)], check=True)
    subprocess.run([*git, "commit", "-q", "--allow-empty", "-m", "one"], check=True)
    head = subprocess.run(
        [*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    monkeypatch.setattr(tables, "ROOT", checkout)
    assert tables.provenance()["git_commit"] == head
    # no git on this machine, or one that hangs: no commit, and the results still written
    for fault in (FileNotFoundError("git"), subprocess.TimeoutExpired("git", 5)):

        def run(*args, fault=fault, **kwargs):
            raise fault

        monkeypatch.setattr(tables.subprocess, "run", run)
        assert tables.provenance()["git_commit"] is None


def test_run_on_either_engine_gives_the_same_numbers(tmp_path):
    for engine in ("kernel", "mesa"):
        assert (
            main(
                [
                    "run",
                    "--policy",
                    "adaptive-pursuit",
                    "--runs",
                    "2",
                    "--steps",
                    "300",
                    "--engine",
                    engine,
                    "--out",
                    str(tmp_path / engine),
                ]
            )
            == 0
        )
    metrics = ["steps", "pucks_home", "collisions", "explored_states", "reward"]
    kernel = pd.read_csv(tmp_path / "kernel" / "runs.csv")[metrics]
    mesa = pd.read_csv(tmp_path / "mesa" / "runs.csv")[metrics]
    pd.testing.assert_frame_equal(kernel, mesa)


def test_reproduce_writes_the_table_and_pictures(tmp_path):
    out = tmp_path / "rep"
    code = main(
        [
            "reproduce",
            "--sets",
            "2",
            "--runs",
            "3",
            "--steps",
            "300",
            "--workers",
            "1",
            "--policies",
            "greedy",
            "fifo-list",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    for name in ("runs.csv", "table1.csv", "table1.md", "table1.png", "learning_curves.png"):
        assert (out / name).stat().st_size > 0, name
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 2 * 2 * 3
    assert runs.groupby("policy")["seed"].nunique().tolist() == [2, 2]
    table = pd.read_csv(out / "table1.csv")
    assert table["policy"].tolist() == ["greedy", "fifo-list"]
    assert table.loc[0, "paper_pucks_home"] == pytest.approx(5.92)
    greedy = runs[runs.policy == "greedy"]
    assert table.loc[0, "pucks_home_mean"] == pytest.approx(greedy["pucks_home"].mean())
    assert "| fifo-list |" in (out / "table1.md").read_text()
    # no --seed: the sweep files' root seed, and the folder's sweep.toml is that sweep
    assert json.loads((out / "provenance.json").read_text())["root_seed"] == DEFAULT_ROOT_SEED
    spec = load_spec(out / "sweep.toml")
    assert spec.seeds == tuple(set_seeds(DEFAULT_ROOT_SEED, 2))
    assert spec.vary == {"policy": ("greedy", "fifo-list")}
    assert set(runs["seed"]) == set(spec.seeds)


def test_reproduce_does_not_depend_on_the_number_of_workers(tmp_path):
    args = ["reproduce", "--sets", "3", "--runs", "2", "--steps", "200", "--policies", "rmax"]
    assert main([*args, "--workers", "1", "--out", str(tmp_path / "one")]) == 0
    assert main([*args, "--workers", "2", "--out", str(tmp_path / "two")]) == 0
    one = pd.read_csv(tmp_path / "one" / "runs.csv")
    two = pd.read_csv(tmp_path / "two" / "runs.csv")
    pd.testing.assert_frame_equal(one, two)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "--policy", "nope"], "unknown policy 'nope'"),
        (["run", "--runs", "0"], "runs = 0"),
        (["run", "--param", "epsilon=2"], "epsilon = 2.0"),
        (["run", "--param", "colour=red"], "unknown parameter 'colour'"),
        (["run", "--param", "epsilon"], "not of the form key=value"),
        (["run", "--map", "atlantis"], "map 'atlantis' not found"),
        (["run", "--runs", "many"], "invalid int value"),
        (["reproduce", "--policies", "greedy,nope"], "unknown policy 'nope'"),
        (["reproduce", "--sets", "0"], "--sets 0"),
    ],
)
def test_bad_input_gets_one_line_and_exit_code_2(args, message, tmp_path, capsys):
    try:
        code = main([*args, "--out", str(tmp_path / "x")])
    except SystemExit as exit_:  # argparse's own checks
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x" / "runs.csv").exists()


@pytest.mark.parametrize("command", ["run", "record", "reproduce", "sweep"])
def test_the_engine_flags_help_says_which_is_which_and_which_is_the_default(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    said = " ".join(capsys.readouterr().out.split())  # argparse wraps its lines
    assert "kernel: the compiled kernel (default), or mesa: the Mesa model" in said


def test_unwritable_out_is_refused_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["run", "--runs", "1", "--steps", "10", "--out", str(blocker)]) == 2
    assert (
        capsys.readouterr().err.strip()
        == f"forage run: error: --out {blocker} is a file, not a folder"
    )
    if os.geteuid() != 0:  # root can write anywhere; a read-only folder only stops others
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert main(["run", "--out", str(locked / "sub")]) == 2
        assert "cannot write" in capsys.readouterr().err
    assert main(["run", "--out", "/proc/forage"]) == 2  # an exception would fail the test here
    err = capsys.readouterr().err
    assert err.startswith("forage run: error: cannot write to --out /proc/forage")
    assert len(err.strip().splitlines()) == 1


def test_module_entry_point_exists():
    assert Path(sys.executable).exists()
    result = subprocess.run([*FORAGE, "--help"], capture_output=True, text=True, check=False)
    assert result.returncode == 0 and "reproduce" in result.stdout


def _scenario_actions(parser):
    """Every subcommand's scenario flags: (subcommand, flag, argparse action)."""
    from swarm_forage.cli import SCENARIO_FLAGS

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command, subparser in sub.choices.items():
        chosen = subparser.get_default("scenario_flags") or ()
        for action in subparser._actions:
            for option in action.option_strings:
                flag = option.removeprefix("--")
                if flag in SCENARIO_FLAGS and SCENARIO_FLAGS[flag] in chosen:
                    yield command, flag, action


def test_scenario_flags_say_what_their_declarations_say():
    from swarm_forage.cli import SCENARIO_FLAGS, build_parser
    from swarm_forage.model.scenario import PARAMETERS

    seen = set()
    for command, flag, action in _scenario_actions(build_parser()):
        param = PARAMETERS[SCENARIO_FLAGS[flag]]
        default = param.none_means if param.default is None else param.default
        assert action.help == f"{param.doc} (default: {default})".replace("%", "%%")
        assert action.default is None  # a flag not typed leaves --param and the world be
        assert action.type is param.kind
        seen.add((command, flag))
    # record's --runs picks the runs to film: not the scenario's --runs
    assert ("record", "runs") not in seen
    assert {("run", f) for f in SCENARIO_FLAGS} <= seen
    assert {("reproduce", "steps"), ("record", "steps"), ("record", "policy")} <= seen


def test_steps_sets_steps_per_run_and_a_flag_beats_param(monkeypatch):
    import swarm_forage.experiments.runner as runner

    seen = {}

    def fake_run_set(params, seed, engine, out, plugins, events):
        seen.update(params, seed=seed)
        raise KeyboardInterrupt  # stop before any work: only the parsing is under test

    monkeypatch.setattr(runner, "run_set", fake_run_set)
    args = ["run", "--steps", "77", "--param", "steps_per_run=5", "--param", "runs=3"]
    assert main([*args, "--seed", "4"]) == 130
    assert seen == {"steps_per_run": 77, "runs": 3, "seed": 4}


def test_reproduce_takes_runs_and_steps_as_its_presets_overrides(monkeypatch):
    import swarm_forage.experiments.reproduce as reproduce

    seen = {}

    def fake_reproduce(**arguments):
        seen.update(arguments)
        raise KeyboardInterrupt  # stop before any work: only the parsing is under test

    monkeypatch.setattr(reproduce, "reproduce", fake_reproduce)
    args = ["reproduce", "--runs", "3", "--world", "calibrated", "--param", "alpha=0.2"]
    assert main(args) == 130
    assert (seen["runs"], seen["steps_per_run"], seen["seed"]) == (3, None, 2013)
    assert seen["params"] == {"alpha": 0.2, "world": "calibrated"}


@pytest.mark.parametrize(
    ("outcome", "says"),
    [
        ({"interrupted": True}, "interrupted before any set finished; nothing to write"),
        ({"failures": ["set x: boom"]}, "no set finished (see the failure above); nothing to"),
    ],
)
def test_a_reproduce_that_finishes_no_set_says_why_and_writes_no_table(
    tmp_path, capsys, monkeypatch, outcome, says
):
    from swarm_forage.experiments import reproduce
    from swarm_forage.experiments.sweeps import Outcome

    monkeypatch.setattr(reproduce, "run_planned", lambda *args, **kwargs: Outcome(**outcome))
    out = tmp_path / "out"
    args = ["reproduce", "--sets", "2", "--runs", "2", "--steps", "100", "--policies", "greedy"]
    assert main([*args, "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()  # the plan's line, then the refusal
    assert len(err) == 2 and err[1].startswith(f"forage reproduce: error: {says}"), err
    assert not (out / "table1.csv").exists() and not (out / "runs.csv").exists()


def test_reproduce_prints_the_verdict_of_forage_score_under_its_table(tmp_path, capsys):
    from swarm_forage.experiments.score import beat_random_line, load_reference, score

    out = tmp_path / "out"
    args = ["reproduce", "--sets", "3", "--runs", "2", "--steps", "400", "--workers", "1"]
    assert main([*args, "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    at = next(k for k, line in enumerate(printed) if line.startswith("verdict (forage score)"))
    assert at > next(k for k, line in enumerate(printed) if line.startswith("| fifo-list |"))
    # the verdict is forage score's row for the table's own readings (exploration: states)
    table = score(pd.read_csv(out / "runs.csv"), load_reference(None))
    row = table[table["measure_exploration"] == "explored_states"].iloc[0]
    assert printed[at].startswith(
        f"verdict (forage score), exploration read as explored_states: "
        f"{row['findings_held']}/6 findings held; tau pucks_home {row['tau_pucks_home']:+.2f}"
    )
    assert printed[at + 2] == "  " + beat_random_line(row)
    assert "verdict (forage score)" in (out / "table1.md").read_text()
    # without every policy Table I ranks there is no verdict, and the line says why
    assert main([*args, "--policies", "greedy", "rmax", "--out", str(tmp_path / "two")]) == 0
    assert "verdict: not scored" in capsys.readouterr().out


def test_an_unknown_engines_setting_gets_one_line_and_exit_code_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "fastest")
    args = ["run", "--policy", "greedy", "--runs", "1", "--steps", "20", "--out", str(tmp_path)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "SWARM_FORAGE_ENGINES='fastest' is not one of" in err[0]


def test_sizes_read_as_a_person_reads_them():
    """output.size: bytes in the largest unit they fill, to one decimal; bytes below a kB."""
    from swarm_forage.experiments.output import size

    shown = [size(n) for n in (0, 999, 1000, 20e3, 512e6, 3.1e9, 2.5e12, 7e15)]
    assert shown == [
        "0 bytes",
        "999 bytes",
        "1.0 kB",
        "20.0 kB",
        "512.0 MB",
        "3.1 GB",
        "2.5 TB",
        "7000.0 TB",
    ]
    # each unit from its first whole one: a million bytes are 1.0 MB, not 1000.0 kB
    assert [size(10**k) for k in (6, 9, 12)] == ["1.0 MB", "1.0 GB", "1.0 TB"]


def test_reproduces_defaults_are_the_papers_protocol_as_the_readme_gives_it():
    """``forage reproduce`` without --sets, --runs or --steps runs what the README's synopsis
    says: 10 sets of 40 runs of 30,000 time-steps (the paper's protocol); --quick its own."""
    import re

    from swarm_forage.experiments.reproduce import FULL

    readme = README.read_text()
    found = re.search(r"forage reproduce \[--sets (\d+) --runs (\d+) --steps (\d+)\]", readme)
    assert found, "the README's synopsis of forage reproduce"
    sets, runs, steps = map(int, found.groups())
    assert (FULL["sets"], FULL["runs"], FULL["steps_per_run"]) == (sets, runs, steps)
    assert (sets, runs, steps) == (10, 40, 30_000)


def test_the_numbers_the_readmes_synopsis_gives_for_an_option_are_its_defaults():
    """Each ``[--option N]`` of the README's synopsis (``forage record ... --robot 0] [--fps
    30]``) is what the command does without the option (reproduce's preset: the test above)."""
    from swarm_forage.cli import build_parser

    readme = README.read_text()
    block = readme.split("## The `forage` command", 1)[1].split("```sh", 1)[1].split("```")[0]
    subparsers = next(
        a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)
    ).choices
    checked = set()
    for line in block.replace("\\\n", " ").splitlines():
        if not line.startswith("forage "):
            continue
        command = line.split()[1]
        for optional in re.findall(r"\[([^\]]*)\]", line):
            for flag, number in re.findall(r"(--[a-z-]+) (\d+(?:\.\d+)?)\b", optional):
                default = subparsers[command].get_default(flag[2:].replace("-", "_"))
                if command == "reproduce" and default is None:
                    continue  # the paper's preset
                assert default == float(number), (command, flag, number, default)
                checked.add((command, flag))
    assert {("record", "--robot"), ("record", "--fps"), ("record", "--every")} <= checked
    assert {("app", "--port"), ("reproduce", "--seed")} <= checked


def test_reproduce_quick_runs_the_small_preset_its_help_gives(tmp_path, capsys):
    """--quick without --sets, --runs or --steps: the preset ``forage reproduce --help`` gives
    (2 sets x 5 runs x 3000 steps); without --quick, the paper's (above)."""
    import re

    with pytest.raises(SystemExit):
        main(["reproduce", "--help"])
    found = re.search(r"(\d+) sets x (\d+) runs x (\d+) steps", capsys.readouterr().out)
    assert found, "--quick's help gives its preset"
    sets, runs, steps = map(int, found.groups())
    out = tmp_path / "quick"
    args = ["reproduce", "--quick", "--policies", "greedy", "--workers", "1", "--out", str(out)]
    assert main(args) == 0
    stored = pd.read_csv(out / "runs.csv")
    assert stored.groupby("set")["run"].nunique().to_dict() == dict.fromkeys(
        range(1, sets + 1), runs
    )
    assert f"{sets} sets x {runs} runs x up to {steps} steps" in (out / "table1.md").read_text()


@pytest.mark.parametrize("runs", [2, 13, 20, 23])
def test_a_run_shows_every_run_of_a_short_set_once_and_the_ends_of_a_long_one(tmp_path, runs):
    """runner.run_set's table: every run of a set of up to 2 x SHOWN runs, each once; else the
    first and the last SHOWN runs (runs.csv has them all)."""
    from swarm_forage.experiments.runner import SHOWN, run_set

    params = {"policy": "greedy", "runs": runs, "steps_per_run": 20}
    rows, out = run_set(params, 3, out=tmp_path / "out")
    if runs <= 2 * SHOWN:
        expected = list(range(1, runs + 1))
    else:
        expected = [*range(1, SHOWN + 1), *range(runs - SHOWN + 1, runs + 1)]
    assert rows["run"].tolist() == expected and rows.attrs["runs"] == runs
    assert pd.read_csv(out / "runs.csv")["run"].tolist() == list(range(1, runs + 1))


def test_table_i_in_markdown_writes_means_with_their_ci_and_fractions_as_percentages():
    """tables.table1_markdown: a count to two decimals with its 95% CI (none for one set), a
    fraction as a percentage to one decimal; a missing mean is a dash."""
    from swarm_forage.experiments.tables import table1_markdown

    row = {"policy": "greedy", "sets": 2, "runs": 40}
    row |= {"pucks_home_mean": 3.25, "pucks_home_ci95": 0.5, "paper_pucks_home": 2.8}
    row |= {"collisions_mean": 12.0, "collisions_ci95": float("nan"), "paper_collisions": 30.0}
    row |= {"explored_states_mean": 0.4567, "explored_states_ci95": 0.01}
    row |= {"paper_exploration": float("nan")}
    text = table1_markdown(pd.DataFrame([row]))
    line = next(x for x in text.splitlines() if x.startswith("| greedy"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells == ["greedy", "3.25 ± 0.50", "2.80", "12.00", "30.00", "45.7 ± 1.0%", "-"]
    # a well-formed table: a header naming each column, its rule, then rows as wide
    lines = text.splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    assert head == [
        "policy",
        "pucks (ours)",
        "pucks (paper)",
        "collisions (ours)",
        "collisions (paper)",
        "exploration (ours)",
        "exploration (paper)",
    ]
    assert lines[1] == "|" + "---|" * len(head) and lines.index(line) == 2


def test_a_seed_is_a_whole_number_from_0_to_the_largest_numpy_takes():
    from swarm_forage.errors import UsageError
    from swarm_forage.experiments.protocol import check_seed
    from swarm_forage.model.declarations import MAX_SEED

    assert MAX_SEED == 2**63 - 1
    assert check_seed(0) == 0 and check_seed(MAX_SEED) == MAX_SEED
    for bad in (-1, MAX_SEED + 1, True, 1.0):
        with pytest.raises(
            UsageError, match=r"--seed .* must be a whole number in \[0, 2\*\*63 - 1\]"
        ):
            check_seed(bad)


def test_reproduce_asks_for_disk_room_for_its_results_twice(tmp_path, monkeypatch):
    """reproduce: room for the sets' rows twice (the store and runs.csv), refused before any
    work where the disk has less."""
    import shutil

    import swarm_forage.experiments.output as output
    import swarm_forage.experiments.reproduce as rep
    from swarm_forage.errors import UsageError
    from swarm_forage.experiments.protocol import SetTask, row_sizes
    from swarm_forage.model.scenario import ForagingScenario

    scenario = ForagingScenario(policy="greedy", runs=500, steps_per_run=100)
    tasks = [SetTask(scenario.params(), k, k, "kernel") for k in range(1, 4)]
    line, _ = row_sizes(tasks[0])
    needed = 2 * line * 500 * 3
    usage = shutil.disk_usage(tmp_path)
    for free, fits in ((needed, True), (needed - 1, False)):
        monkeypatch.setattr(
            output.shutil, "disk_usage", lambda _, free=free: usage._replace(free=free)
        )
        if fits:
            rep._check_size(tmp_path, tasks, 1)
        else:
            with pytest.raises(UsageError, match="would take about"):
                rep._check_size(tmp_path, tasks, 1)


def test_forage_app_serves_this_app_with_solara_offline_and_stops_quietly(monkeypatch):
    """``forage app``: ``solara run`` of this package's app on the port and host asked, in
    production, opening no browser and asking nothing of the internet, with the server's
    settings as defaults that the user's environment overrides; Ctrl-C ends it with 0."""
    import swarm_forage.visualization as served

    monkeypatch.setenv("SOLARA_KERNEL_CULL_TIMEOUT", "5s")
    monkeypatch.delenv("MALLOC_ARENA_MAX", raising=False)
    code, command, env = app_call(monkeypatch, served, ["--port", "8800", "--host", "0.0.0.0"])
    assert code == 3  # the server's own exit code
    assert command[:5] == [sys.executable, "-m", "solara", "run", str(served.APP)]
    assert served.APP.name == "app.py" and served.APP.is_file()
    flags = command[5:]
    assert (
        flags[flags.index("--port") + 1] == "8800" and flags[flags.index("--host") + 1] == "0.0.0.0"
    )
    assert {"--production", "--no-open", "--no-check-version"} <= set(flags)
    assert env["SOLARA_KERNEL_CULL_TIMEOUT"] == "5s"  # the user's setting wins
    assert env["MALLOC_ARENA_MAX"] == served.SERVER_ENV["MALLOC_ARENA_MAX"]
    assert env["PATH"] == served.os.environ["PATH"]

    def interrupted(command, env):
        raise KeyboardInterrupt

    monkeypatch.setattr(served.subprocess, "call", interrupted)
    assert main(["app"]) == 0
    # by default, where the README's synopsis says (``forage app [--port 8765]``), locally
    readme = README.read_text()
    port = re.search(r"forage app \[--port (\d+)\]", readme).group(1)
    for command in (served.server_command(), app_call(monkeypatch, served, [])[1]):
        flags = command[5:]
        assert flags[flags.index("--port") + 1] == port
        assert flags[flags.index("--host") + 1] == "localhost"


def app_call(monkeypatch, served, args: list[str]) -> tuple[int, list[str], dict]:
    """``forage app ARGS`` with a server that exits at once with 3: the command's exit code,
    and the command line and environment the server was started with."""
    calls = []

    def call(command, env):
        calls.append((command, env))
        return 3

    monkeypatch.setattr(served.subprocess, "call", call)
    code = main(["app", *args])
    ((command, env),) = calls
    return code, command, env


def test_a_map_file_that_is_not_utf8_is_one_line_naming_it(tmp_path, capsys):
    latin = tmp_path / "latin.txt"
    latin.write_bytes("P..é\n.RH.\n".encode("latin-1"))
    args = ["run", "--map", str(latin), "--runs", "1", "--out", str(tmp_path / "out")]
    one_line_error(capsys, args, f"map {str(latin)!r} cannot be read")


def test_results_go_to_results_and_the_command_in_the_current_folder_by_default(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--runs", "2", "--steps", "60"]) == 0
    assert len(pd.read_csv(tmp_path / "results" / "run" / "runs.csv")) == 2
