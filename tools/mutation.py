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
first failure (``-x``): a killed mutant costs about its quickest failing test, a survivor its
whole group. Each mutant's run is timed in ``mutants.log``. A mutant that changes only
annotations of a module that defers them (``from __future__ import annotations``: nothing here
evaluates them) is equivalent by construction, and reported as such without a test run.
"""

from __future__ import annotations

import ast
import fnmatch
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
    took = json.loads(DURATIONS.read_text()) if DURATIONS.exists() else {}
    took.update({k: v for k, v in _took.items() if not math.isnan(v)})
    DURATIONS.write_text(json.dumps(took, indent=0, sort_keys=True))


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
    """What a baseline of ``group`` depends on: its map entry, the sources and its tests."""
    h = hashlib.sha1(json.dumps(group, sort_keys=True).encode())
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
    code = subprocess.call([*PYTEST, *likeliest_first(mutated[0], group)], env=_env(group))
    with open(HERE / "mutants.log", "a") as log:
        took = time.monotonic() - start
        print(f"{mutated[0]}\t{group['name']}\t{took:.1f}\t{code}", file=log)
    return code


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
        if passed.get(name) == fingerprint:
            print(f"baseline: {name}: passed already on these sources and tests", flush=True)
            continue
        print(f"baseline: {name}: {' '.join(group['tests'])}", flush=True)
        start = time.monotonic()
        tests = [*PYTEST, "--durations=5", *group["tests"]]
        if subprocess.call(tests, env=_env(group)):
            print(f"error: the unmutated tests of {name} fail", file=sys.stderr)
            return 2
        print(f"baseline: {name}: {time.monotonic() - start:.0f} s", flush=True)
        passed[name] = fingerprint
        PASSED.write_text(json.dumps(passed, indent=1, sort_keys=True))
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
            "SELECT s.module_path, s.operator_name, s.occurrence, s.start_pos_row, "
            "r.test_outcome, r.diff, r.output FROM mutation_specs s "
            "LEFT JOIN work_results r ON r.job_id = s.job_id "
            "ORDER BY s.module_path, s.start_pos_row"
        ).fetchall()
    counts: dict[str, list[int]] = {}
    survivors = []
    for module, operator, occurrence, row, outcome, diff, output in rows:
        # mutants, killed, survived, equivalent (annotations only), other
        c = counts.setdefault(package_of(module), [0, 0, 0, 0, 0])
        c[0] += 1
        if output and BROKEN in output:
            c[4] += 1  # the copy, not the mutant, was wrong: counted as neither
        elif outcome == "SURVIVED" and output and ANNOTATION in output:
            c[3] += 1
        elif outcome == "KILLED":
            c[1] += 1
        elif outcome == "SURVIVED":
            c[2] += 1
            survivors.append((module, row, operator, occurrence, diff))
        else:
            c[4] += 1  # pending, incompetent or no mutation possible
    print(
        f"{'package':<14}{'mutants':>8}{'killed':>8}{'survived':>9}{'annot.':>7}{'other':>7}"
        f"{'killed %':>10}"
    )
    total = [0, 0, 0, 0, 0]
    for package in [*sorted(counts), "all"]:
        c = total if package == "all" else counts[package]
        if package != "all":
            total = [a + b for a, b in zip(total, c, strict=True)]
        rate = 100 * c[1] / max(1, c[1] + c[2])
        print(f"{package:<14}{c[0]:>8}{c[1]:>8}{c[2]:>9}{c[3]:>7}{c[4]:>7}{rate:>9.0f}%")
    print("killed %: of the killed and survived (annot.: changes only unevaluated annotations)")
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
    sys.exit(f"error: unknown command {command!r} (test, baseline, sample, report)")
