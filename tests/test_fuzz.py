"""Fuzzed inputs: every entry point works or says one line (exit code 2), never a traceback,
never a partial output file that looks complete. Hypothesis generates map files (random text
and bytes, wrong encodings, empty rows, large sizes), sweep files (random TOML structures,
wrong types, empty lists, unknown keys), ``--param`` strings, and store files for ``forage
export`` (truncated, corrupted or foreign SQLite), and results and reference tables for ``forage
score`` (truncated, edited cells, random bytes, other encodings)."""

from __future__ import annotations

import contextlib
import shutil
import sqlite3
import tempfile
from pathlib import Path

import pytest
from hypothesis import event, example, given
from hypothesis import strategies as st

from swarm_forage.cli import main, parse_params
from swarm_forage.experiments.sweepspec import parse_spec
from swarm_forage.model.arena import LEGEND
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from tests.conftest import budget


def run_cli(capsys, args: list[str]) -> tuple[int, str]:
    try:
        code = main(args)
    except SystemExit as exit_:  # argparse's own one-line errors
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.err


def assert_one_line_or_success(code: int, err: str, command: str) -> None:
    assert code in (0, 2), (code, err)
    assert "Traceback" not in err
    if code == 2:
        lines = [line for line in err.strip().splitlines() if line.strip()]
        assert len(lines) == 1 and lines[-1].startswith(f"forage {command}: error: "), err


def no_partial_results(out: Path, code: int) -> None:
    if code != 0 and out.exists():
        assert not (out / "runs.csv").exists()
        assert not list(out.glob(".runs.csv*")) and not list(out.glob("*.partial"))


# --- map files ----------------------------------------------------------------------------------

MAP_CHARS = st.sampled_from([*LEGEND, "\n", " ", ";", "x", "\t", "\r"])
map_texts = st.one_of(
    st.text(MAP_CHARS, max_size=200),
    st.lists(st.text(st.sampled_from(list(LEGEND)), min_size=3, max_size=12), max_size=10).map(
        lambda rows: "\n\n".join(rows)  # empty rows between
    ),
    st.text(max_size=80),
)


@budget(60)
@given(text=map_texts, encoding=st.sampled_from(["utf-8", "latin-1", "utf-16"]))
def test_any_map_file_runs_or_is_refused_in_one_line(capsys, text, encoding):
    with tempfile.TemporaryDirectory() as tmp:
        path, out = Path(tmp) / "fuzz.txt", Path(tmp) / "out"
        try:
            path.write_bytes(text.encode(encoding))
        except UnicodeEncodeError:
            path.write_bytes(text.encode("utf-8", "replace"))
        args = ["run", "--map", str(path), "--runs", "1", "--steps", "5", "--out", str(out)]
        code, err = run_cli(capsys, [*args, "--seed", "1"])
        assert_one_line_or_success(code, err, "run")
        no_partial_results(out, code)


@budget(30)
@given(data=st.binary(max_size=300))
def test_any_bytes_as_a_map_are_refused_in_one_line_or_run(capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.txt"
        path.write_bytes(data)
        code, err = run_cli(
            capsys,
            [
                "run",
                "--map",
                str(path),
                "--runs",
                "1",
                "--steps",
                "3",
                "--out",
                str(Path(tmp) / "out"),
            ],
        )
        assert_one_line_or_success(code, err, "run")


def test_a_large_map_with_empty_rows_runs(tmp_path, capsys):
    rows = ["H" + "." * 298 + "P"] + ["." * 300] * 149
    path = tmp_path / "large.txt"
    path.write_text("\n\n".join(rows) + "\n")
    out = tmp_path / "out"
    args = ["run", "--map", str(path), "--runs", "1", "--steps", "20", "--param", "pucks=1"]
    code, err = run_cli(capsys, [*args, "--out", str(out)])
    assert code == 0, err
    assert (out / "runs.csv").is_file()


# --- --param strings ----------------------------------------------------------------------------

keys = st.one_of(st.sampled_from(list(PARAMETERS)), st.text(max_size=10))
raw_values = st.one_of(
    st.text(max_size=12),
    st.sampled_from(["inf", "-inf", "nan", "1e400", "-0", "1e30", "9" * 30, "None", "True"]),
    st.integers().map(str),
    st.floats().map(repr),
)


@budget(300)
@given(pairs=st.lists(st.tuples(keys, raw_values), max_size=3), sep=st.sampled_from(["=", ""]))
def test_any_param_strings_are_accepted_or_refused_in_one_sentence(pairs, sep):
    strings = [f"{k}{sep}{v}" for k, v in pairs]
    try:
        params = parse_params(strings)
        ForagingScenario(**{**params, "runs": 1, "steps_per_run": 1})
    except ValueError as err:
        assert str(err) and "\n" not in str(err).strip()


# --- sweep files ------------------------------------------------------------------------------

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(),
    st.text(max_size=8),
    st.sampled_from(list(PARAMETERS)),
)
leaf = st.one_of(scalars, st.lists(scalars, max_size=3))
tables = st.dictionaries(
    st.one_of(st.sampled_from([*PARAMETERS, "name", "seeds", "root_seed", "metrics"]), st.text()),
    st.one_of(leaf, st.dictionaries(st.sampled_from(["start", "stop", "step", "x"]), scalars)),
    max_size=4,
)
specs = st.dictionaries(
    st.one_of(st.sampled_from(["sweep", "fixed", "vary"]), st.text(max_size=5)),
    st.one_of(tables, scalars),
    max_size=3,
)


@budget(300)
@given(data=specs)
def test_any_sweep_structure_is_planned_or_refused_in_one_sentence(data):
    try:
        spec = parse_spec(data)
        planned = spec.plan()
    except ValueError as err:  # a name may hold a newline; the CLI prints it on one line
        assert " ".join(str(err).split()), err
    else:
        assert planned and all(p.task.params["runs"] >= 1 for p in planned)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


@budget(40)
@given(
    fixed=st.dictionaries(
        st.sampled_from(list(PARAMETERS)),
        st.one_of(st.integers(-5, 50), st.floats(-2, 2), st.text(max_size=4), st.booleans()),
        max_size=3,
    ),
    vary=st.dictionaries(
        st.sampled_from(list(PARAMETERS)),
        st.lists(st.one_of(st.integers(0, 20), st.floats(0, 1), st.text(max_size=3)), max_size=3),
        max_size=2,
    ),
    garbage=st.sampled_from(["", "[sweep\n", "= 3\n", '[sweep]\nseeds = "x"\n', "[vary]\n"]),
)
def test_any_sweep_file_runs_or_is_refused_in_one_line(capsys, fixed, vary, garbage):
    fixed = {**fixed, "runs": 1, "steps_per_run": 5}
    text = "[sweep]\nseeds = 1\n[fixed]\n"
    text += "".join(f"{k} = {toml_value(v)}\n" for k, v in fixed.items() if k not in vary)
    text += "[vary]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in vary.items())
    text += garbage
    with tempfile.TemporaryDirectory() as tmp:
        path, out = Path(tmp) / "fuzz.toml", Path(tmp) / "out"
        path.write_text(text, encoding="utf-8")
        code, err = run_cli(capsys, ["sweep", str(path), "--out", str(out), "--workers", "1"])
        assert code in (0, 1, 2), err  # 1: a task failed (said, not stored)
        assert "Traceback" not in err
        if code == 2:
            assert len(err.strip().splitlines()) == 1, err
            assert not out.exists()  # nothing written for a file that cannot run


# --- forage export: truncated, corrupted and foreign stores ---------------------------------------


@pytest.fixture(scope="module")
def store_bytes(tmp_path_factory) -> bytes:
    from tests.test_sweeps import TINY, write

    folder = tmp_path_factory.mktemp("store")
    assert (
        main(["sweep", str(write(folder, TINY)), "--out", str(folder / "out"), "--workers", "1"])
        == 0
    )
    # The store holds clock times, the commit and the command line; fixed here, it is the same
    # bytes in every run, so the damage drawn over it (by position) is the same damage too.
    db, when = folder / "out" / "sweep.sqlite", "2000-01-01T00:00:00.000+00:00"
    with contextlib.closing(sqlite3.connect(db)) as con:
        with con:
            con.execute("UPDATE meta SET value = ? WHERE key = 'created'", (when,))
            con.execute(
                "UPDATE sessions SET started = ?, finished = ?, provenance = '{}'", (when,) * 2
            )
            con.execute(
                "UPDATE tasks SET host = 'host', started = ?, finished = ?, stored = ?", (when,) * 3
            )
        con.execute("VACUUM")
    return db.read_bytes()


@budget(60)
@given(
    cut=st.floats(0, 1),
    flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), max_size=8),
    per=st.sampled_from(["--per-run", "--per-set"]),
)
def test_a_damaged_store_exports_or_is_refused_in_one_line(capsys, store_bytes, cut, flips, per):
    data = bytearray(store_bytes[: max(1, int(len(store_bytes) * cut))] if cut < 1 else store_bytes)
    for where, byte in flips:
        data[int(where * (len(data) - 1))] = byte
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "sweep.sqlite").write_bytes(bytes(data))
        output = folder / "export.csv"
        code, err = run_cli(capsys, ["export", str(folder), per, "-o", str(output)])
        assert_one_line_or_success(code, err, "export")
        if code != 0:
            assert not output.exists()


@pytest.mark.parametrize(
    "schema",
    [
        "CREATE TABLE other (a)",
        "CREATE TABLE meta (key TEXT, value TEXT); CREATE TABLE runs (x)",
        "CREATE TABLE runs (task TEXT, run INTEGER)",
        "CREATE TABLE meta (key TEXT, value TEXT); INSERT INTO meta VALUES ('metrics', '{')",
    ],
)
def test_a_foreign_sqlite_file_is_refused_in_one_line(tmp_path, capsys, schema):
    with sqlite3.connect(tmp_path / "sweep.sqlite") as con:
        con.executescript(schema)
    code, err = run_cli(capsys, ["export", str(tmp_path)])
    assert_one_line_or_success(code, err, "export")


def test_a_store_that_is_a_folder_or_empty_is_refused(tmp_path, capsys):
    (tmp_path / "sweep.sqlite").mkdir()
    code, err = run_cli(capsys, ["export", str(tmp_path)])
    assert code == 2 and len(err.strip().splitlines()) == 1
    shutil.rmtree(tmp_path / "sweep.sqlite")
    (tmp_path / "sweep.sqlite").write_bytes(b"")
    code, err = run_cli(capsys, ["export", str(tmp_path)])
    assert_one_line_or_success(code, err, "export")


# --- forage score: results and reference tables -------------------------------------------------

SCORE_RUNS = "policy,set,seed,run,pucks_home,collisions\n" + "".join(
    f"{p},{s},{100 + s},1,{v + 0.1 * s},{2 * v - 0.1 * s}\n"
    for p, v in (("A", 9.0), ("B", 5.0), ("C", 2.0))
    for s in range(1, 5)
)
SCORE_REFERENCE = "policy,pucks_home,collisions\nA,10,8\nB,5,4\nC,2.5,2\n"
CSV_PIECES = st.sampled_from(
    [
        ",",
        "\n",
        "\r\n",
        '"',
        "A",
        "B",
        "x",
        "1",
        "-1",
        "nan",
        "inf",
        "1e309",
        "policy",
        "set",
        "seed",
        "run",
        "pucks_home",
        "collisions",
        "",
        " ",
        "\x00",
        "é",
    ]
)


def one_cell(text: str, row: int, column: int, value: str) -> bytes:
    rows = [line.split(",") for line in text.splitlines()]
    row %= len(rows)
    rows[row][column % len(rows[row])] = value
    return "\n".join(",".join(cells) for cells in rows).encode()


def edited_csv(text: str) -> st.SearchStrategy[bytes]:
    """A valid CSV unchanged, with one cell rewritten, truncated, with a line replaced by random
    pieces, as random bytes, or in another encoding."""
    lines = text.splitlines(keepends=True)
    cell = st.sampled_from(["", "nan", "inf", "-inf", "-1", "0", "1e309", "x", "A", "9" * 30])
    return st.one_of(
        st.just(text.encode()),
        st.builds(one_cell, st.just(text), st.integers(0, 99), st.integers(0, 9), cell),
        st.integers(0, len(text)).map(lambda cut: text[:cut].encode()),
        st.tuples(st.integers(0, len(lines) - 1), st.lists(CSV_PIECES, max_size=8)).map(
            lambda e: "".join([*lines[: e[0]], "".join(e[1]) + "\n", *lines[e[0] + 1 :]]).encode()
        ),
        st.binary(max_size=200),
        st.sampled_from(["utf-16", "latin-1"]).map(lambda enc: text.replace("A", "Ä").encode(enc)),
    )


def without_column(text: str, column: int) -> bytes:
    return "".join(
        ",".join(cells[:column] + cells[column + 1 :]) + "\n"
        for cells in (line.split(",") for line in text.splitlines())
    ).encode()


REFERENCE_BYTES = SCORE_REFERENCE.encode()
# Damaged results, each always tried (issue 20: only some draws found the first) and refused.
DAMAGED = {
    "text metric": one_cell(SCORE_RUNS, 3, 5, "x"),  # a hand-edited collisions cell
    "empty metric": one_cell(SCORE_RUNS, 5, 4, ""),
    "infinite metric": one_cell(SCORE_RUNS, 2, 5, "1e309"),
    "missing column": without_column(SCORE_RUNS, 5),  # no collisions
    "empty file": b"",
    "header only": SCORE_RUNS.splitlines(keepends=True)[0].encode(),
}


@budget(80)
@given(results=edited_csv(SCORE_RUNS), reference=edited_csv(SCORE_REFERENCE))
@example(results=DAMAGED["text metric"], reference=REFERENCE_BYTES)
@example(results=DAMAGED["empty metric"], reference=REFERENCE_BYTES)
@example(results=DAMAGED["infinite metric"], reference=REFERENCE_BYTES)
@example(results=DAMAGED["missing column"], reference=REFERENCE_BYTES)
@example(results=DAMAGED["empty file"], reference=REFERENCE_BYTES)
@example(results=DAMAGED["header only"], reference=REFERENCE_BYTES)
def test_any_results_and_reference_score_or_are_refused_in_one_line(capsys, results, reference):
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        (out / "runs.csv").write_bytes(results)
        (out / "ref.csv").write_bytes(reference)
        code, err = run_cli(capsys, ["score", str(out), "--against", str(out / "ref.csv")])
        event(f"exit code {code}")
        assert_one_line_or_success(code, err, "score")
        if results in DAMAGED.values() and reference == REFERENCE_BYTES:
            assert code == 2, err
        if code != 0:
            assert not (out / "scores.csv").exists()
