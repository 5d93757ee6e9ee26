"""Mutation testing helpers for tools/mutation.sh, run inside its copy of the package.

    python mutation.py test              cosmic-ray's test command: the tests of the one mutated
                                         module (the map in mutation.toml, [forage.tests])
    python mutation.py baseline          record the pristine sources; run each mapped test group
                                         of the (sampled) session once, as it will run per mutant,
                                         unless it passed already on these sources and tests
    python mutation.py sample N SEED     keep a seeded random sample of N mutants, drawn from all
                                         the session's mutants (every package) alike
    python mutation.py report            kill rate per package, and each survivor's diff
    python mutation.py digest            names the list of all mutants (cosmic-ray init's input)
    python mutation.py gaps              what no test of a module's group runs, from the
                                         baseline's record: its branches never taken, and the
                                         functions never seen run as Python

A mutant runs only the tests mapped to its module, with the environment its group names: the
compiled rulebook's groups run with NUMBA_DISABLE_JIT=1 (a mutant costs a test run, not a
recompile of every kernel); the other packages run compiled, from the numba cache the baseline
filled (their mutants change no compiled source, and every unmutated file gets its pristine
timestamp back before the tests run, so neither numba's nor Python's caches go stale).

What a sample costs: the baseline runs each group the sample's mutants need once, and a group
that passed on the same sources, tests and map in an earlier session of the same work folder
(``baseline.json``) is not run again. The baseline records each test's duration
(``durations.json``, updated by every run with the latest time of each test that passed); a
mutant's run then takes first its group's test files that import the mutated module, then the
others, each in the map's order, and within a file its tests fastest first, stopping at the
first failure (``-x``): a killed mutant costs about its quickest failing test, a survivor all
the tests it runs. Each mutant's run is timed in ``mutants.log``. A mutant that changes only
annotations of a module that defers them (``from __future__ import annotations``: nothing here
evaluates them) is equivalent by construction, and reported as such without a test run.

Who runs what: the baseline records, with sys.monitoring, which of its tests run each line of
the package (``covers-<group>.json``; a fixture's lines count for every test that uses it).
A mutant then runs only the tests that run a line it changed, and the tests that start other
processes (whose lines are not seen); none of either, and it survives without a test run. It
runs its whole group where the record cannot say: a line run at import or outside any
function, in a cached function or one a cached function's call ran (a cache miss: only the
first test to ask is on record), or in a function no test was seen to run as Python (compiled
code, another process). What the record still misses: state one test leaves for another in a
cache of the package's own (a module-level dict), where only the first test to fill it is on
record.
"""

from __future__ import annotations

import ast
import difflib
import fnmatch
import functools
import hashlib
import json
import math
import os
import random
import re
import sqlite3
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

HERE = Path.cwd()
CONFIG = HERE / "mutation.toml"
PRISTINE = HERE / "pristine.json"
SESSION = HERE / os.environ.get("MUTATION_SESSION", "session.sqlite")
BROKEN = "error: expected one mutated module"
ANNOTATION = "equivalent: the mutant changes only annotations, which this module never evaluates"
PASSED = HERE / "baseline.json"
DURATIONS = HERE / "durations.json"
PYTEST = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "mutation"]


def groups() -> list[dict]:
    """The test map: each group's module patterns, test files and environment, in file order."""
    return tomllib.loads(CONFIG.read_text())["forage"]["tests"]


def group_of(module: str) -> dict:
    for group in groups():
        if any(fnmatch.fnmatch(module, pattern) for pattern in group["modules"]):
            return group
    sys.exit(f"error: no test group in mutation.toml maps {module}")


def package_of(module: str) -> str:
    """``swarm_forage/experiments/score.py`` -> ``experiments``; the CLI is ``cli``."""
    parts = Path(module).parts
    return parts[1] if len(parts) > 2 else Path(parts[1]).stem


def _digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def _sources() -> list[Path]:
    return sorted((HERE / "swarm_forage").rglob("*.py"))


def _env(group: dict) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("NUMBA_DISABLE_JIT", None)
    env.update({k: str(v) for k, v in group.get("env", {}).items()})
    return env


# --- a pytest plugin (-p mutation): each file's tests fastest first; the baseline times them --


def pytest_collection_modifyitems(config, items) -> None:
    """Within each test file, fastest first by the baseline's durations (files keep their order:
    module-scoped fixtures are then set up once, as in a plain run)."""
    if not DURATIONS.exists():
        return
    took = json.loads(DURATIONS.read_text())
    files = list(dict.fromkeys(item.nodeid.split("::")[0] for item in items))
    rank = {f: k for k, f in enumerate(files)}
    items.sort(key=lambda item: (rank[item.nodeid.split("::")[0]], took.get(item.nodeid, math.inf)))


_took: dict[str, float] = {}


def pytest_runtest_logreport(report) -> None:
    """Time each test that passes (setup, call and teardown): a failed one says nothing of what
    it costs unmutated."""
    took = _took.setdefault(report.nodeid, 0.0)
    _took[report.nodeid] = took + report.duration if report.passed else math.nan


def pytest_sessionfinish(session, exitstatus) -> None:
    """Keep the latest durations: the baseline's first ones may include compiling."""
    if RECORDING:
        _save_record()
    took = json.loads(DURATIONS.read_text()) if DURATIONS.exists() else {}
    took.update({k: v for k, v in _took.items() if not math.isnan(v)})
    DURATIONS.write_text(json.dumps(took, indent=0, sort_keys=True))


# --- who runs what (-p mutation with MUTATION_RECORD=FILE, in the baseline) ------------------
# Each test's lines of the package are recorded with sys.monitoring: a LINE event per line and
# test (DISABLE after the first, restart_events at each test), so recording costs little. A
# fixture's lines count for every test that uses the fixture (a module's fixture runs once for
# all of them); what runs before the first test (imports, module-level code) is "import".

RECORDING = os.environ.get("MUTATION_RECORD")  # the file the record goes to, if recording
_ROOT = str(HERE) + os.sep
_OURS = str(HERE / "swarm_forage") + os.sep
_record: dict = {"import": set(), "tests": {}, "fixtures": {}, "spawns": set(), "cached": set()}
_bucket: list[set] = []  # the innermost recording: the fixture being set up, or the test
_test: list[str] = []  # the running test's node id
_cached_codes: set = set()  # the code of the package's cached functions (what a miss runs)
_in_cached = [0]  # how many calls of them are running now


def _on_line(code, line: int):
    if code.co_filename.startswith(_OURS):
        where = (code.co_filename[len(_ROOT) :], line)
        _bucket[-1].add(where)
        if _in_cached[0]:  # run for whichever test missed the cache first: it stands for all
            _record["cached"].add(where)
    return sys.monitoring.DISABLE


def _on_start(code, offset: int):
    if code in _cached_codes:
        _in_cached[0] += 1
        sys.monitoring.restart_events()  # the lines this test ran already fire again: marked


def _on_end(code, offset: int, value):  # PY_RETURN's value, PY_UNWIND's exception
    if code in _cached_codes:
        _in_cached[0] = max(0, _in_cached[0] - 1)


def _cached_functions():
    """The code of every function of the package that ``functools.cache``/``lru_cache`` or
    ``cached_property`` wraps, at module level or in a class (imported by then)."""
    for module in list(sys.modules.values()):
        if not (getattr(module, "__file__", None) or "").startswith(_OURS):
            continue
        for value in list(vars(module).values()):
            members = list(vars(value).values()) if isinstance(value, type) else []
            for member in [value, *members]:
                member = getattr(member, "__func__", member)  # staticmethod, classmethod
                if isinstance(member, functools.cached_property):
                    member = member.func
                elif hasattr(member, "cache_info"):
                    member = getattr(member, "__wrapped__", None)
                else:
                    continue
                code = getattr(member, "__code__", None)
                if code is not None and code.co_filename.startswith(_OURS):
                    yield code


def _spawning(original):
    def spawn(*args, **kwargs):  # code run in another process is not seen: note who starts one
        if _test:
            _record["spawns"].add(_test[-1])
        return original(*args, **kwargs)

    return spawn


def pytest_configure(config) -> None:
    if not RECORDING:
        return
    import multiprocessing.process

    tool = sys.monitoring.COVERAGE_ID
    sys.monitoring.use_tool_id(tool, "forage-mutation")
    events = sys.monitoring.events
    sys.monitoring.register_callback(tool, events.LINE, _on_line)
    sys.monitoring.register_callback(tool, events.PY_START, _on_start)
    sys.monitoring.register_callback(tool, events.PY_RETURN, _on_end)
    sys.monitoring.register_callback(tool, events.PY_UNWIND, _on_end)  # a cached call raising
    sys.monitoring.set_events(tool, events.LINE | events.PY_UNWIND)
    _bucket.append(_record["import"])
    subprocess.Popen.__init__ = _spawning(subprocess.Popen.__init__)
    start = multiprocessing.process.BaseProcess.start
    multiprocessing.process.BaseProcess.start = _spawning(start)


def pytest_collection_finish(session) -> None:
    """Import every module of the package now, so that no module-level line runs in a test."""
    if not RECORDING:
        return
    import importlib

    for path in _sources():
        if path.name != "__main__.py":
            dotted = ".".join(path.relative_to(HERE).with_suffix("").parts)
            importlib.import_module(dotted.removesuffix(".__init__"))
    tool, events = sys.monitoring.COVERAGE_ID, sys.monitoring.events
    _cached_codes.update(_cached_functions())
    for code in _cached_codes:
        sys.monitoring.set_local_events(tool, code, events.PY_START | events.PY_RETURN)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if not RECORDING:
        return (yield)
    lines: set = set()
    _bucket.append(lines)
    _test.append(item.nodeid)
    _in_cached[0] = 0
    sys.monitoring.restart_events()
    try:
        return (yield)
    finally:
        _bucket.pop()
        _test.pop()
        _record["tests"][item.nodeid] = {"lines": lines, "fixtures": set(item.fixturenames)}


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef, request):
    """A fixture's lines are recorded apart: they count for every test that uses it."""
    if not RECORDING:
        return (yield)
    lines = _record["fixtures"].setdefault(f"{fixturedef.baseid}::{fixturedef.argname}", set())
    _bucket.append(lines)
    sys.monitoring.restart_events()
    try:
        return (yield)
    finally:
        _bucket.pop()
        sys.monitoring.restart_events()  # the test sees again what the fixture ran


def _save_record() -> None:
    """Write, per source line, the tests that run it: {"import": {file: [line]}, "lines": {file:
    {line: [test]}}, "spawns": [test]}; a fixture's lines go to every test that uses it.

    The recording stops first: a thread a test left running (the app's play loop) would
    otherwise still add lines while the record is read."""
    tool = sys.monitoring.COVERAGE_ID  # and before the interpreter's shutdown
    sys.monitoring.set_events(tool, 0)
    for code in _cached_codes:
        sys.monitoring.set_local_events(tool, code, 0)
    for event in ("LINE", "PY_START", "PY_RETURN", "PY_UNWIND"):
        sys.monitoring.register_callback(tool, getattr(sys.monitoring.events, event), None)
    sys.monitoring.free_tool_id(tool)
    users: dict[str, set] = {}
    for test, seen in _record["tests"].items():
        for key in _record["fixtures"]:
            base, name = key.rsplit("::", 1)
            if name in seen["fixtures"] and test.startswith(base):
                users.setdefault(key, set()).add(test)
    lines: dict[str, dict[int, set]] = {}
    for test, seen in _record["tests"].items():
        for file, line in seen["lines"]:
            lines.setdefault(file, {}).setdefault(line, set()).add(test)
    for key, ran in _record["fixtures"].items():
        for file, line in ran:
            lines.setdefault(file, {}).setdefault(line, set()).update(users.get(key, ()))
    out = {
        "import": _by_file(_record["import"]),
        "cached": _by_file(_record["cached"]),
        "lines": {f: {str(k): sorted(v) for k, v in by.items()} for f, by in lines.items()},
        "spawns": sorted(_record["spawns"]),
    }
    Path(RECORDING).write_text(json.dumps(out))


def _by_file(seen: set[tuple[str, int]]) -> dict[str, list[int]]:
    """(file, line) pairs as each file's sorted lines."""
    lines: dict[str, list[int]] = {}
    for file, line in sorted(seen):
        lines.setdefault(file, []).append(line)
    return lines


def _test_files(group: dict) -> list[Path]:
    """The group's test files, ``tests/conftest.py`` and the test modules they import."""
    todo = [HERE / t for t in group["tests"] if t.endswith(".py")] + [HERE / "tests/conftest.py"]
    found: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in found or not path.exists():
            continue
        found.add(path)
        text = path.read_text(encoding="utf-8")
        todo += [HERE / "tests" / f"{m}.py" for m in re.findall(r"^from tests\.(\w+) ", text, re.M)]
    return sorted(found)


def _fingerprint(group: dict) -> str:
    """What a baseline of ``group`` depends on: its map entry, the sources and its tests, and
    this tool (what its record holds)."""
    h = hashlib.sha1(json.dumps(group, sort_keys=True).encode())
    h.update(Path(__file__).read_bytes())
    for path in [*_sources(), *_test_files(group)]:
        h.update(str(path.relative_to(HERE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def likeliest_first(module: str, group: dict) -> list[str]:
    """The group's test arguments, its test files that import ``module`` first (each in the
    map's order): with ``-x``, a mutant is likelier to stop at its first, quick, failure."""
    dotted = module.removesuffix(".py").replace("/", ".")
    parent, _, leaf = dotted.rpartition(".")
    imports = re.compile(
        rf"{re.escape(dotted)}\b|from {re.escape(parent)} import (\([^)]*|[^\n]*)\b{leaf}\b"
    )
    files = [t for t in group["tests"] if t.endswith(".py")]
    options = [t for t in group["tests"] if not t.endswith(".py")]
    near = [f for f in files if imports.search((HERE / f).read_text(encoding="utf-8"))]
    return [*near, *(f for f in files if f not in near), *options]


def _without_annotations(source: str) -> str:
    """The module's syntax tree with every annotation left out (argument, return, variable)."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            node.returns = None
        elif isinstance(node, ast.arg):
            node.annotation = None
        elif isinstance(node, ast.AnnAssign):
            node.annotation = ast.Constant(None)
    return ast.dump(tree)


def only_annotations(name: str) -> bool:
    """Does the mutant of ``name`` change nothing but annotations, in a module whose annotations
    are never evaluated (``from __future__ import annotations``: they stay strings)? Such a
    mutant is equivalent by construction: it needs no test run."""
    pristine = HERE / "pristine" / name
    if not pristine.exists():
        return False
    before, after = pristine.read_text(encoding="utf-8"), (HERE / name).read_text(encoding="utf-8")
    deferred = any(
        isinstance(node, ast.ImportFrom)
        and node.module == "__future__"
        and any(alias.name == "annotations" for alias in node.names)
        for node in ast.parse(before).body
    )
    return deferred and _without_annotations(before) == _without_annotations(after)


def changed_lines(before: str, after: str) -> set[int]:
    """The lines of ``before`` (1-based) that the mutant changed."""
    matcher = difflib.SequenceMatcher(a=before.splitlines(), b=after.splitlines(), autojunk=False)
    lines: set[int] = set()
    for tag, i1, i2, _, _ in matcher.get_opcodes():
        if tag != "equal":  # an insertion sits between lines i1 and i1 + 1
            lines.update(range(i1 + 1, i2 + 1) if i2 > i1 else (i1, i1 + 1))
    return lines


def _locate(tree: ast.Module, line: int) -> tuple[ast.stmt | None, list[ast.AST]]:
    """The innermost statement that holds ``line``, and the functions whose bodies hold it."""
    stmt, functions, node = None, [], tree
    while True:
        for child in ast.iter_child_nodes(node):
            if getattr(child, "lineno", line + 1) <= line <= getattr(child, "end_lineno", 0):
                break
        else:
            return stmt, functions
        if isinstance(child, ast.stmt):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and child in node.body:
                functions.append(node)
            stmt = child
        node = child


def _header(stmt: ast.stmt) -> range:
    """The lines that run when ``stmt`` does: a compound statement's up to its body."""
    body = getattr(stmt, "body", None)
    if isinstance(body, list) and body and isinstance(body[0], ast.stmt):
        return range(stmt.lineno, max(stmt.lineno, body[0].lineno - 1) + 1)
    return range(stmt.lineno, stmt.end_lineno + 1)


CACHED = {"cache", "lru_cache", "cached_property"}


def _seen_run(function: ast.FunctionDef | ast.AsyncFunctionDef, ran: set[int]) -> bool:
    """Did a test run a line of ``function``'s body (``ran``: the lines the record saw run)?"""
    return bool(ran & set(range(function.body[0].lineno, function.end_lineno + 1)))


def covering_tests(name: str, lines: set[int], record: dict) -> tuple[list[str] | None, str]:
    """The tests that run a mutated line of ``name``, from the baseline's record, and why; None
    (run the whole group) where the record cannot say: a line that runs at import or outside
    any function, in a cached function or one that a cached call ran (its first caller's record
    would stand for all), or in a function no test was seen to run as Python (compiled, or run
    in another process only)."""
    tree = ast.parse((HERE / "pristine" / name).read_text(encoding="utf-8"))
    ran = record["lines"].get(name, {})
    imported = set(record["import"].get(name, []))
    under_cache = set(record.get("cached", {}).get(name, []))
    tests: set[str] = set()
    for line in sorted(lines):
        stmt, functions = _locate(tree, line)
        if stmt is None or not functions:
            return None, f"line {line} runs at import"
        decorators = {
            ast.unparse(d).split("(")[0].rsplit(".", 1)[-1]
            for f in functions
            for d in f.decorator_list
        }
        if decorators & CACHED:
            return None, f"line {line} is in a cached function"
        if not _seen_run(functions[-1], {int(k) for k in ran} | imported):
            return None, f"line {line}: no test was seen to run {functions[-1].name}"
        header = _header(stmt)
        if any(k in imported for k in header):
            return None, f"line {line} runs at import"
        if any(k in under_cache for k in header):
            return None, f"line {line} runs in a cached function's call"
        tests.update(t for k in header for t in ran.get(str(k), ()))
    tests.update(record["spawns"])  # what their other processes run is not seen
    return sorted(tests), f"{len(tests)} tests run the mutated lines {sorted(lines)}"


def test() -> int:
    """Run the mapped tests of the one module that differs from its pristine copy."""
    pristine = json.loads(PRISTINE.read_text())
    mutated = []
    for path in _sources():
        name = str(path.relative_to(HERE))
        digest, mtime = pristine[name]
        if _digest(path) == digest:
            os.utime(path, ns=(mtime, mtime))  # cosmic-ray's restore rewrote it: caches stay valid
        else:
            mutated.append(name)
    if len(mutated) != 1:
        sys.exit(f"{BROKEN}, found {mutated}")
    if only_annotations(mutated[0]):
        print(ANNOTATION)
        return 0
    group = group_of(mutated[0])
    start = time.monotonic()
    args, why = selected(mutated[0], group)
    print(f"tests: {why}", flush=True)
    code = subprocess.call([*PYTEST, *args], env=_env(group)) if args else 0
    with open(HERE / "mutants.log", "a") as log:
        took = time.monotonic() - start
        print(f"{mutated[0]}\t{group['name']}\t{took:.1f}\t{code}\t{why}", file=log)
    return code


def selected(name: str, group: dict) -> tuple[list[str], str]:
    """The tests a mutant of ``name`` runs, likeliest first, and why those: the group's tests
    that run a mutated line (the baseline's record), or all of them where the record cannot
    say. No test at all where none of the group runs the mutated lines: it survives."""
    everything = likeliest_first(name, group)
    record = HERE / f"covers-{group['name']}.json"
    if not record.exists():
        return everything, "the whole group (no record of who runs what)"
    before = (HERE / "pristine" / name).read_text(encoding="utf-8")
    lines = changed_lines(before, (HERE / name).read_text(encoding="utf-8"))
    tests, why = covering_tests(name, lines, json.loads(record.read_text()))
    if tests is None:
        return everything, f"the whole group: {why}"
    files = [f for f in everything if f.endswith(".py")]
    rank = {f: k for k, f in enumerate(files)}
    return sorted(tests, key=lambda t: rank.get(t.split("::")[0], len(files))), why


def baseline() -> int:
    """Record the pristine sources, then run every test group the session's mutants need."""
    stamps = {str(p.relative_to(HERE)): [_digest(p), p.stat().st_mtime_ns] for p in _sources()}
    PRISTINE.write_text(json.dumps(stamps))
    for path in _sources():  # a copy to tell a mutant that changes only annotations
        copy = HERE / "pristine" / path.relative_to(HERE)
        copy.parent.mkdir(parents=True, exist_ok=True)
        copy.write_bytes(path.read_bytes())
    with sqlite3.connect(SESSION) as db:
        modules = {m for (m,) in db.execute("SELECT DISTINCT module_path FROM mutation_specs")}
    needed = {group_of(m)["name"] for m in modules}
    passed = json.loads(PASSED.read_text()) if PASSED.exists() else {}
    for group in groups():
        if group["name"] not in needed:
            continue
        name, fingerprint = group["name"], _fingerprint(group)
        if passed.get(name) == fingerprint and (HERE / f"covers-{name}.json").exists():
            print(f"baseline: {name}: passed already on these sources and tests", flush=True)
            continue
        print(f"baseline: {name}: {' '.join(group['tests'])}", flush=True)
        start = time.monotonic()
        tests = [*PYTEST, "--durations=5", *group["tests"]]
        record = HERE / f"covers-{name}.json"  # who runs what: each mutant's tests
        if subprocess.call(tests, env={**_env(group), "MUTATION_RECORD": str(record)}):
            print(f"error: the unmutated tests of {name} fail", file=sys.stderr)
            return 2
        print(f"baseline: {name}: {time.monotonic() - start:.0f} s", flush=True)
        passed[name] = fingerprint
        PASSED.write_text(json.dumps(passed, indent=1, sort_keys=True))
    return 0


def untaken(name: str, record: dict) -> tuple[list[int], list[str]]:
    """What of ``name`` (its pristine copy) the record's tests never run: the statements, by
    line, of functions they do run (branches never taken), and the functions no test was seen
    to run as Python (compiled, run in another process, or not run at all). A mutant of either
    survives for want of a test, unless the first kind's line is held by a test elsewhere."""
    tree = ast.parse((HERE / "pristine" / name).read_text(encoding="utf-8"))
    ran = {int(k) for k in record["lines"].get(name, {})} | set(record["import"].get(name, []))
    lines, unseen = set(), []
    for function in ast.walk(tree):
        if not isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if not _seen_run(function, ran):
            unseen.append(function.name)
            continue
        for stmt in ast.walk(function):
            if not isinstance(stmt, ast.stmt) or stmt is function:
                continue
            if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
                continue  # a docstring: compiled to nothing, never a line run
            if isinstance(stmt, ast.Nonlocal | ast.Global):
                continue  # a declaration, likewise
            if _locate(tree, stmt.lineno)[1][-1:] != [function]:
                continue  # a nested function's, judged as its own
            if not ran & set(_header(stmt)):
                lines.add(stmt.lineno)
    return sorted(lines), unseen


def gaps() -> int:
    """Print, per module, what ``untaken`` finds in the record of its group's baseline."""
    pristine = json.loads(PRISTINE.read_text())
    for name in sorted(pristine):
        record = HERE / f"covers-{group_of(name)['name']}.json"
        if not record.exists():
            continue
        lines, unseen = untaken(name, json.loads(record.read_text()))
        text = (HERE / "pristine" / name).read_text(encoding="utf-8").splitlines()
        for line in lines:
            print(f"{name}:{line}: {text[line - 1].strip()}")
        if unseen:
            print(f"{name}: not seen run as Python: {', '.join(unseen)}")
    return 0


def digest() -> int:
    """Print what names the list of every mutant: the mutated paths and the sources."""
    h = hashlib.sha1(repr(tomllib.loads(CONFIG.read_text())["cosmic-ray"]).encode())
    for path in _sources():
        h.update(path.read_bytes())
    print(h.hexdigest()[:12])
    return 0


def sample(size: int, seed: int) -> int:
    with sqlite3.connect(SESSION) as db:
        jobs = sorted(j for (j,) in db.execute("SELECT job_id FROM work_items"))
        keep = set(random.Random(seed).sample(jobs, min(size, len(jobs))))
        drop = [(j,) for j in jobs if j not in keep]
        db.executemany("DELETE FROM mutation_specs WHERE job_id = ?", drop)
        db.executemany("DELETE FROM work_items WHERE job_id = ?", drop)
    print(f"kept a sample of {len(keep)} of {len(jobs)} mutants (seed {seed})")
    return 0


def report() -> int:
    """Per package: mutants, killed, survived; then every survivor's diff."""
    with sqlite3.connect(SESSION) as db:
        rows = db.execute(
            "SELECT s.job_id, s.module_path, s.operator_name, s.occurrence, s.start_pos_row, "
            "r.test_outcome, r.diff, r.output FROM mutation_specs s "
            "LEFT JOIN work_results r ON r.job_id = s.job_id "
            "ORDER BY s.module_path, s.start_pos_row"
        ).fetchall()
    rechecked = HERE / f"recheck-{SESSION.stem}.json"  # tools/mutation_recheck.py's verdicts
    suite = json.loads(rechecked.read_text())["jobs"] if rechecked.exists() else {}
    counts: dict[str, list[int]] = {}
    survivors = []
    for job, module, operator, occurrence, row, outcome, diff, output in rows:
        # mutants, killed, survived, equivalent (annotations only), other, of the killed those
        # killed only by the whole suite (tools/mutation_recheck.py)
        c = counts.setdefault(package_of(module), [0, 0, 0, 0, 0, 0])
        c[0] += 1
        if output and BROKEN in output:
            c[4] += 1  # the copy, not the mutant, was wrong: counted as neither
        elif outcome == "SURVIVED" and output and ANNOTATION in output:
            c[3] += 1
        elif outcome == "KILLED":
            c[1] += 1
        elif outcome == "SURVIVED" and suite.get(job, {}).get("outcome") == "killed":
            c[1] += 1  # the group missed it, make test's whole suite did not
            c[5] += 1
        elif outcome == "SURVIVED":
            c[2] += 1
            survivors.append((module, row, operator, occurrence, diff))
        else:
            c[4] += 1  # pending, incompetent or no mutation possible
    print(
        f"{'package':<14}{'mutants':>8}{'killed':>8}{'survived':>9}{'annot.':>7}{'other':>7}"
        f"{'killed %':>10}" + (f"{'suite':>7}" if suite else "")
    )
    total = [0, 0, 0, 0, 0, 0]
    for package in [*sorted(counts), "all"]:
        c = total if package == "all" else counts[package]
        if package != "all":
            total = [a + b for a, b in zip(total, c, strict=True)]
        rate = 100 * c[1] / max(1, c[1] + c[2])
        print(
            f"{package:<14}{c[0]:>8}{c[1]:>8}{c[2]:>9}{c[3]:>7}{c[4]:>7}{rate:>9.0f}%"
            + (f"{c[5]:>7}" if suite else "")
        )
    print("killed %: of the killed and survived (annot.: changes only unevaluated annotations)")
    if suite:
        print("suite: of the killed, those only the whole of make test's suite killed")
    for module, row, operator, occurrence, diff in survivors:
        print(f"\nsurvived: {module}:{row} {operator} #{occurrence}\n{diff}")
    return 0


if __name__ == "__main__":
    command, *args = sys.argv[1:] or ["test"]
    if command == "test":
        sys.exit(test())
    if command == "baseline":
        sys.exit(baseline())
    if command == "digest":
        sys.exit(digest())
    if command == "sample":
        sys.exit(sample(int(args[0]), int(args[1])))
    if command == "report":
        sys.exit(report())
    if command == "gaps":
        sys.exit(gaps())
    sys.exit(f"error: unknown command {command!r} (test, baseline, sample, report, gaps)")
