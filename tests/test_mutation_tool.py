"""tools/mutation.py's record of who runs what, and the tests it picks for a mutant from it.

A mutant runs only the tests that run a line it changed: a test the record leaves out that
would have killed it makes a survivor of a killed mutant. So the record is checked on a small
package of its own, run by pytest with the tool's plugin as the baseline runs it: each test's
lines, a module fixture's lines for every test that uses it, module-level code as import, what
a cached function's call runs (for the first test to miss the cache only), and the tests that
start another process.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parent.parent / "tools" / "mutation.py"
RECHECK = TOOL.with_name("mutation_recheck.py")

MODULE = """\
import functools
import subprocess
import sys

LIMIT = 3


def double(x):
    if x > LIMIT:
        return 2 * x
    return x


def prepared():
    return [double(k) for k in range(2)]


@functools.cache
def table():
    return double(10)


def part():
    return 7


@functools.lru_cache
def looked_up():
    return part() + 1


def spawn():
    subprocess.run([sys.executable, "-c", "pass"], check=True)


def sign(x):
    "-1 below 0, else 1: a docstring, no line that runs"
    if x < 0:
        return -1
    return 1


def unused():
    return 1
"""

TESTS = """\
import pytest

from swarm_forage import mini


@pytest.fixture(scope="module")
def ready():
    return mini.prepared()


def test_small():
    assert mini.double(1) == 1
    assert mini.sign(1) == 1


def test_large():
    assert mini.double(5) == 10


def test_ready_one(ready):
    assert ready == [0, 1]


def test_ready_two(ready):
    assert len(ready) == 2


def test_spawns():
    mini.spawn()


def test_looks_up_first():
    assert mini.looked_up() == 8


def test_looks_up_again():
    assert mini.looked_up() == 8  # the cache's: part() does not run again
"""


def load_tool(where: Path, tool: Path = TOOL):
    spec = importlib.util.spec_from_file_location(tool.stem, tool)
    module = importlib.util.module_from_spec(spec)
    cwd = Path.cwd()
    os.chdir(where)  # the tool's paths are its work folder's
    try:
        spec.loader.exec_module(module)
    finally:
        os.chdir(cwd)
    return module


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    work = tmp_path_factory.mktemp("mutation")
    (work / "swarm_forage").mkdir()
    (work / "swarm_forage" / "__init__.py").write_text("")
    (work / "swarm_forage" / "mini.py").write_text(MODULE)
    (work / "tests").mkdir()
    (work / "tests" / "test_mini.py").write_text(TESTS)
    shutil.copy(TOOL, work / "mutation.py")
    record = work / "covers.json"
    env = {**os.environ, "PYTHONPATH": str(work), "MUTATION_RECORD": str(record)}
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "mutation"]
    result = subprocess.run(
        [*command, "tests/test_mini.py"], cwd=work, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr
    shutil.copytree(work / "swarm_forage", work / "pristine" / "swarm_forage")
    return work, json.loads(record.read_text())


def line_of(text: str) -> int:
    return MODULE.splitlines().index(text) + 1


def runners_of(record: dict, text: str) -> set[str]:
    return {t.split("::")[1] for t in record["lines"]["swarm_forage/mini.py"][str(line_of(text))]}


def test_each_line_is_recorded_with_the_tests_that_run_it(recorded) -> None:
    _, record = recorded
    assert runners_of(record, "        return 2 * x") == {"test_large"}
    assert runners_of(record, "    return x") == {"test_small", "test_ready_one", "test_ready_two"}
    # a module fixture runs once, in the first test that uses it, for every test that uses it
    assert runners_of(record, "    return [double(k) for k in range(2)]") == {
        "test_ready_one",
        "test_ready_two",
    }
    assert record["spawns"] == ["tests/test_mini.py::test_spawns"]
    assert line_of("LIMIT = 3") in record["import"]["swarm_forage/mini.py"]
    assert str(line_of("LIMIT = 3")) not in record["lines"]["swarm_forage/mini.py"]
    # what a cached call runs is on record for the test that missed the cache first only,
    # so it is marked: the cached function's lines and those of the functions it calls
    assert runners_of(record, "    return 7") == {"test_looks_up_first"}
    assert record["cached"]["swarm_forage/mini.py"] == sorted(
        [line_of("    return part() + 1"), line_of("    return 7")]
    )


def test_a_mutant_runs_the_tests_of_its_lines_or_its_whole_group_where_the_record_cannot_say(
    recorded,
) -> None:
    work, record = recorded
    tool = load_tool(work)
    name = "swarm_forage/mini.py"

    def picked(old: str, new: str) -> list[str] | None:
        mutant = MODULE.replace(old, new, 1)
        assert mutant != MODULE
        lines = tool.changed_lines(MODULE, mutant)
        tests, why = tool.covering_tests(name, lines, record)
        assert why
        return None if tests is None else sorted(t.split("::")[1] for t in tests)

    # the tests that run the changed statement, and the one that starts a process
    assert picked("return 2 * x", "return 3 * x") == ["test_large", "test_spawns"]
    assert picked("if x > LIMIT:", "if x >= LIMIT:") == [
        "test_large",
        "test_ready_one",
        "test_ready_two",
        "test_small",
        "test_spawns",
    ]
    # the record cannot say: module-level code, a cached function, a function nobody ran
    assert picked("LIMIT = 3", "LIMIT = 4") is None
    assert picked("return double(10)", "return double(11)") is None
    assert picked("return 7", "return 6") is None  # run by a cached function's call
    assert picked("    return 1\n\n\ndef unused", "    return 2\n\n\ndef unused") == [
        "test_small",
        "test_spawns",
    ]
    assert picked("def unused():\n    return 1", "def unused():\n    return 2") is None
    # a line no test runs, in a function some test does: only a process started may run it
    assert picked("return -1", "return 0") == ["test_spawns"]
    record = {**record, "spawns": []}  # and where no test starts one
    assert picked("return -1", "return 0") == []  # it survives without a test run
    assert picked("return 2 * x", "return 3 * x") == ["test_large"]


def test_a_groups_baseline_is_kept_only_for_the_same_sources_tests_and_tool(
    recorded, tmp_path
) -> None:
    """A work folder's baseline of a group is run again when what its record depends on
    changes: the sources, the group's tests, or this tool, which makes the record."""
    work, _ = recorded
    group = {"name": "mini", "modules": ["swarm_forage/*"], "tests": ["tests/test_mini.py"]}
    first = load_tool(work)._fingerprint(group)
    assert load_tool(work)._fingerprint(group) == first
    other = tmp_path / "mutation.py"
    other.write_text(TOOL.read_text(encoding="utf-8") + "\n# another way of recording\n")
    assert load_tool(work, other)._fingerprint(group) != first
    tests = work / "tests" / "test_mini.py"
    kept = tests.read_text()
    try:
        tests.write_text(kept + "\n\ndef test_more():\n    assert mini.double(0) == 0\n")
        assert load_tool(work)._fingerprint(group) != first
    finally:
        tests.write_text(kept)


DIFF = """\
--- mutation diff ---
--- a/swarm_forage/model/mini.py
+++ b/swarm_forage/model/mini.py
@@ -1,2 +1,2 @@
-LIMIT = 3
+LIMIT = 4
 X = 1
"""


def session_of(path: Path, results: list[tuple[str, str, str, str]]) -> Path:
    """A cosmic-ray session of the columns the tools read: (job, module, outcome, output)."""
    with sqlite3.connect(path) as db:
        db.execute(
            "CREATE TABLE mutation_specs (job_id, module_path, operator_name, occurrence, "
            "start_pos_row)"
        )
        db.execute("CREATE TABLE work_results (job_id, test_outcome, diff, output)")
        for job, module, outcome, output in results:
            db.execute(
                "INSERT INTO mutation_specs VALUES (?, ?, 'core/NumberReplacer', 0, 1)",
                (job, module),
            )
            db.execute("INSERT INTO work_results VALUES (?, ?, ?, ?)", (job, outcome, DIFF, output))
    return path


def test_a_survivor_is_rechecked_through_the_packages_links_and_counted_as_the_suite_found_it(
    tmp_path: Path,
) -> None:
    recheck = load_tool(tmp_path, RECHECK)
    # git apply will not patch through a link: the patch names the file the link leads to
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "mini.py").write_text("LIMIT = 3\nX = 1\n")
    (tmp_path / "swarm_forage").mkdir()
    (tmp_path / "swarm_forage" / "model").symlink_to("../model")
    patch, target = recheck.as_patch(DIFF, tmp_path)
    assert target == tmp_path / "model" / "mini.py"
    assert patch.splitlines()[:2] == ["--- a/model/mini.py", "+++ b/model/mini.py"]
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    subprocess.run(["git", "apply", "-"], cwd=tmp_path, input=patch, text=True, check=True)
    assert target.read_text() == "LIMIT = 4\nX = 1\n"
    # the suite as make test runs it: its pytest line's options, then -x
    makefile = (TOOL.parent.parent / "Makefile").read_text()
    [line] = [x for x in makefile.splitlines() if "-m pytest" in x]
    options = line.split("-m pytest", 1)[1].replace("$(TEST_WORKERS)", "auto").split()
    options = [o for o in options if not o.startswith("--durations")]  # a report, not a run
    assert " ".join(options) in " ".join(recheck.SUITE) and "-x" in recheck.SUITE
    assert recheck.first_failure("x\nFAILED tests/test_a.py::test_b - assert 1\n") == (
        "tests/test_a.py::test_b"
    )
    # the survivors to recheck: not the killed, not those of annotations only
    annotated = load_tool(tmp_path).ANNOTATION  # what mutation.py test prints for them
    session = session_of(
        tmp_path / "session-60-1.sqlite",
        [
            ("a", "swarm_forage/model/mini.py", "SURVIVED", "tests: 3 tests"),
            ("b", "swarm_forage/model/mini.py", "SURVIVED", "tests: 2 tests"),
            ("c", "swarm_forage/model/mini.py", "KILLED", "tests: 1 test"),
            ("d", "swarm_forage/model/mini.py", "SURVIVED", annotated),
        ],
    )
    assert [s["job"] for s in recheck.survivors(session)] == ["a", "b"]
    # the report counts a survivor the whole suite killed as killed, and says so
    (tmp_path / "recheck-session-60-1.json").write_text(
        json.dumps({"commit": "0" * 40, "jobs": {"a": {"outcome": "killed"}}})
    )
    shutil.copy(TOOL, tmp_path / "mutation.py")
    report = subprocess.run(
        [sys.executable, "mutation.py", "report"],
        cwd=tmp_path,
        env={**os.environ, "MUTATION_SESSION": session.name},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    row = next(line for line in report.splitlines() if line.startswith("model"))
    # mutants, killed (c, and a by the suite), survived (b), annotations (d), other, %, suite
    assert row.split()[1:] == ["4", "2", "1", "1", "0", "67%", "1"]
    assert report.count("survived: ") == 1


def test_the_gaps_are_the_branches_no_test_takes_and_the_functions_none_runs(recorded) -> None:
    """mutation.py gaps: ``sign``'s ``return -1`` is never reached, though ``sign`` runs;
    ``table`` and ``unused`` are never run; every other statement is."""
    work, record = recorded
    tool = load_tool(work)
    lines, unseen = tool.untaken("swarm_forage/mini.py", record)
    assert lines == [line_of("        return -1")]
    assert sorted(unseen) == ["table", "unused"]
