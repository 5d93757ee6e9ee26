"""Every name the README and docs/ put in backticks exists: columns, metrics, parameters,
commands and their flags, modules, functions and files.

The docs drifted once (columns renamed in code, old names left in the README); this test is
what keeps them from drifting again. Each backticked token is classified:

- ``forage X ...`` (inline, or a line of a shell block): X must be a subcommand of the real
  parser (``swarm_forage.cli.build_parser``) and every ``--flag`` in it one of X's flags;
- ``--flag`` alone: a flag of some subcommand;
- a lowercase identifier (``pucks_home``, ``alpha``), or a comma-separated list of them: a
  column, metric, parameter, store column, or a name the project's code defines (module,
  function, class, argument, attribute, dict key), or one of ``OTHER_WORDS`` below. Where the
  docs say they list columns (a section headed "... columns", a table whose first header is
  "column", a sentence about the DataCollector's reporters) it must be a column that some
  output really has: ``exploration`` is still a property of ``ForagingModel``, but no CSV,
  store or reporter has such a column;
- a dotted name (``swarm_forage.envs.policy_agent.play_set``, ``model.rules.NORTH``): imports
  and resolves, attribute by attribute;
- a path (``model/rules.py``, ``data/worlds/*.toml``): exists in the tree, or is a file the
  commands write (its name is a string in the package's code), or a folder under ``results/``.
- a class or constant (``ForagingModel``, ``NORTH``): the project's, or Mesa's, Gymnasium's
  spaces', numpy.random's or PettingZoo's;
- a kebab-case word (``fifo-list``): a policy, overlay, shipped map, world or sweep, or a choice
  of a text parameter;
- a setting (``cell_mm = 50``, ``repulsion=False``): a parameter's value must be one the
  parameter takes; any other name must exist;
- a column pattern (``penalty_*``, ``<metric>_mean``): some column matches it.

Anything else (``fifo-list``, ``0.1``, ``Discrete(4)``, ``make test``) is prose, not checked.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import re
import sqlite3
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# the folders the package is built from, and the project's scripts (their names are public:
# the docs tell readers to run and read them)
SOURCES = ["model", "agents", "experiments", "envs", "visualization", "swarm_forage", "data"]
SCRIPTS = ["tools", "benchmarks", "examples"]

# Words the docs put in backticks that are none of the project's names, each with why it is
# not one. Keep this short: a column or parameter name never belongs here.
OTHER_WORDS = {
    "rng": "Mesa's seed keyword (ForagingModel(rng=...)) and a column of batch_run's rows",
    "batch_run": "mesa.batch_run",
    "data_collection_period": "an argument of mesa.batch_run",
    "read.csv": "R's function that reads a CSV",
    "synchronous": "SQLite's PRAGMA synchronous (the store's durability)",
    "__pycache__": "Python's folder of compiled files, where numba caches too",
    "robot_0": "an agent's name in the environments (robot_<k>)",
    "my_policies.py": "the file the README's plugin example asks the reader to write",
    "ci": "the hypothesis settings profile tests/conftest.py registers and loads",
    ".hypothesis/": "hypothesis' own folder of examples (its database)",
    "lint-imports": "import-linter's command",
}
# What the synopses write for a value the reader supplies.
PLACEHOLDERS = {"FILE", "DIR", "OUT", "ADDR", "SPEC", "N"}
# Flags the docs name that belong to other programs' command lines.
OTHER_FLAGS = {
    "--nworkers": "dask worker's (docs/sweeps.md, Dask)",
    "--warm-kernels": "pytest's, added by tests/conftest.py (make test)",
    "--dist": "pytest-xdist's (make test: --dist loadgroup)",
}
# Columns of mesa.batch_run's rows that are Mesa's own, not the model's reporters.
BATCH_RUN_COLUMNS = {"RunId", "iteration", "Step", "rng"}


# --- what exists ----------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    from swarm_forage.cli import build_parser

    return build_parser()


@cache
def subcommands() -> dict[str, set[str]]:
    """Each subcommand's flags (``--out``, ``-o``, ...), and the top level's under ``""``."""
    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    flags = {"": {o for a in parser._actions for o in a.option_strings}}
    for name, subparser in sub.choices.items():
        flags[name] = {o for a in subparser._actions for o in a.option_strings}
    return flags


def _store_columns() -> set[str]:
    """The sweep store's columns, read from the schema it creates."""
    from swarm_forage.experiments.store import _ddl

    db = sqlite3.connect(":memory:")
    db.executescript(_ddl())
    tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")]
    columns = {c[1] for t in tables for c in db.execute(f"PRAGMA table_info({t})")}
    return {*tables, *columns}


def _code_names() -> set[str]:
    """Names the project's code defines: modules, functions, classes, arguments, attributes,
    assigned names, keyword arguments and literal dict keys (``info["sight"]``)."""
    names: set[str] = set()
    for folder in [*SOURCES, *SCRIPTS]:
        for path in (ROOT / folder).rglob("*.py"):
            names.add(path.stem)
            names.update(p.name for p in path.relative_to(ROOT).parents if p.name)
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    names.add(node.name)
                elif isinstance(node, ast.arg) or (isinstance(node, ast.keyword) and node.arg):
                    names.add(node.arg)
                elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                    names.add(node.id)
                elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                    names.add(node.attr)
                elif isinstance(node, ast.Dict):
                    names.update(
                        k.value
                        for k in node.keys
                        if isinstance(k, ast.Constant) and isinstance(k.value, str)
                    )
                elif (
                    isinstance(node, ast.Subscript)
                    and isinstance(node.slice, ast.Constant)
                    and isinstance(node.slice.value, str)
                ):
                    names.add(node.slice.value)
                elif _reads_environment(node):  # os.environ.get("SWARM_FORAGE_ENGINES", ...)
                    names.add(node.args[0].value)
    return names


def _reads_environment(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and ast.unparse(node.func) in ("os.environ.get", "os.getenv")
        and bool(node.args)
        and isinstance(node.args[0], ast.Constant)
        and isinstance(node.args[0].value, str)
    )


def _example_names() -> set[str]:
    """Names the docs' own Python examples define (the README's ``wander`` parameter): the
    prose after an example may name them."""
    names: set[str] = set()
    for doc in DOCS:
        for block in re.findall(r"```python\n(.*?)```", doc.read_text(), flags=re.S):
            for node in ast.walk(ast.parse(block)):
                if isinstance(node, ast.Constant) and isinstance(node.value, str):
                    names.add(node.value)  # Param("wander", ...) declares by a string
                elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                    names.add(node.id)
    return names


def _values() -> set[str]:
    """Values the docs may name as words: a text parameter's choices, the engines, overlays,
    policies, and the shipped maps, worlds and sweep files (by name)."""
    from swarm_forage.agents.policies import REGISTRY
    from swarm_forage.cli import ENGINES
    from swarm_forage.model.scenario import PARAMETERS
    from swarm_forage.visualization.overlays import OVERLAYS

    shipped = {
        p.stem for kind in ("maps", "worlds", "sweeps") for p in (ROOT / "data" / kind).iterdir()
    }
    choices = {c for p in PARAMETERS.values() for c in p.choices}
    return {*choices, *ENGINES, *OVERLAYS, *REGISTRY, *shipped}


@cache
def known_names() -> frozenset[str]:
    from swarm_forage.experiments.tables import run_columns
    from swarm_forage.model.metrics import METRICS, SET_METRICS
    from swarm_forage.model.scenario import PARAMETERS

    return frozenset(
        {
            *run_columns(),
            *(m.name for m in (*METRICS, *SET_METRICS)),
            *PARAMETERS,
            *_store_columns(),
            *_code_names(),
            *_example_names(),
            *_values(),
            *OTHER_WORDS,
        }
    )


@cache
def column_names() -> frozenset[str]:
    """Columns some output really has: per-run CSVs and exports, the per-set export, the
    sweep store's tables, and the Mesa model's DataCollector reporters (batch_run's rows)."""
    import pandas as pd

    from swarm_forage.experiments.sweeps import export_columns, per_set
    from swarm_forage.experiments.tables import run_columns
    from swarm_forage.model import ForagingModel
    from swarm_forage.model.metrics import metric_names

    model = ForagingModel(policy="random", runs=1, steps_per_run=10, rng=1)
    reporters = model.datacollector.model_reporters
    return frozenset(
        {
            *run_columns(),
            *export_columns(),
            *per_set(pd.DataFrame(), list(metric_names())).columns,
            *_store_columns(),
            *reporters,
            *BATCH_RUN_COLUMNS,
        }
    )


@cache
def written_files() -> frozenset[str]:
    """File names the package's code writes or reads: its string constants (not docstrings,
    which may cite anything) that end so."""
    found = set()
    for folder in SOURCES:
        for path in (ROOT / folder).rglob("*.py"):
            tree = ast.parse(path.read_text())
            docstrings = {
                id(node.value)
                for node in ast.walk(tree)
                if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
            }
            for node in ast.walk(tree):
                if id(node) in docstrings:
                    continue
                if isinstance(node, ast.Constant) and isinstance(node.value, str):
                    found.update(
                        re.findall(r"[\w.-]+\.(?:csv|png|md|json|sqlite|toml)\b", node.value)
                    )
    return frozenset(found)


# --- what the docs name ---------------------------------------------------------------------

FENCE = re.compile(r"^```(\w*)\n(.*?)^```", flags=re.S | re.M)
IDENTIFIER = re.compile(r"[a-z_][a-z0-9_]*")
DOTTED = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)+(\(\))?")
PATH = re.compile(r"[\w.*<>-]+(/[\w.*<>-]*)+|[\w*-]+\.(py|md|csv|png|json|toml|txt|sqlite)")
ALIASES = {"np": "numpy", "pd": "pandas"}


SPAN = re.compile(r"(?<!`)`([^`]+)`(?!`)")


def backticked(text: str) -> Iterator[tuple[str, bool]]:
    """The inline code spans of a Markdown text (fenced blocks left out), whitespace folded,
    each with whether it stands where the docs list columns (see the module's docstring)."""
    heading = ""
    for paragraph in re.split(r"\n\s*\n", FENCE.sub("", text)):
        if paragraph.lstrip().startswith("#"):
            heading = paragraph.strip().splitlines()[0].lower()
        rows = [r for r in paragraph.strip().splitlines() if r.startswith("|")]
        if rows and rows[0].strip("| ").split("|")[0].strip() == "column":
            for row in rows[2:]:
                first = row.strip("|").split("|")[0]
                for span in SPAN.findall(first):
                    yield " ".join(span.split()), True
            strict_spans = set()
        else:
            strict_spans = set()
            if "column" in heading:
                strict_spans = set(SPAN.findall(paragraph))
            for sentence in re.split(r"(?<=[.;])\s", paragraph):
                if "reporter" in sentence:
                    strict_spans |= set(SPAN.findall(sentence))
        for span in SPAN.findall(paragraph):
            yield " ".join(span.split()), span in strict_spans


def shell_commands(text: str) -> Iterator[str]:
    """The ``forage`` lines of a Markdown text's shell blocks (continuations joined)."""
    for language, body in FENCE.findall(text):
        if language not in ("", "sh", "bash", "console"):
            continue
        for line in body.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0].strip()
            if re.match(r"(\.venv/bin/)?forage\b", line):
                yield line


def problem(token: str, columns: bool = False) -> str | None:
    """Why ``token`` names nothing that exists, or None (also for prose nobody checks).

    ``columns``: the token stands where the docs list columns, so a name must be a column.
    """
    if token in OTHER_WORDS or token in OTHER_FLAGS:
        return None
    if re.match(r"(\.venv/bin/)?forage( |$)", token):
        return command_problem(token)
    if token.startswith("-") and re.match(r"--?[a-z]", token):
        flag = re.split(r"[ =]", token)[0]
        everywhere = set().union(*subcommands().values())
        if flag in everywhere or flag in OTHER_FLAGS:
            return None
        return f"{flag} is no flag of any forage subcommand"
    parts = [p.strip() for p in token.split(",")]
    if all(IDENTIFIER.fullmatch(p) for p in parts if p) and any(parts):
        names = column_names() if columns else known_names()
        unknown = [p for p in parts if p and p not in names]
        what = "no output has such a column" if columns else "no such name"
        return f"{', '.join(unknown)}: {what}" if unknown else None
    if PATH.fullmatch(token):
        return path_problem(token)
    if DOTTED.fullmatch(token):
        return dotted_problem(token.removesuffix("()"))
    if token in PLACEHOLDERS:
        return None
    if CLASS_LIKE.fullmatch(token):
        return None if token in known_names() | outside_names() else f"{token}: no such name"
    if KEBAB.fullmatch(token):
        return None if token in _values() else f"{token}: no such policy, world, map or value"
    setting = SETTING.fullmatch(token)
    if setting:
        return setting_problem(*setting.groups())
    pattern = PATTERN.fullmatch(token)
    if pattern:  # penalty_*, <metric>_mean: some column must match
        glob = re.escape(token).replace(r"\*", r"\w+").replace(re.escape("<metric>"), r"\w+")
        matched = any(re.fullmatch(glob, c) for c in column_names())
        return None if matched else f"{token}: no column matches"
    return None


# ``ForagingModel``, ``NORTH``: a class or constant (single letters are the maps' and the
# equations' symbols, not names)
CLASS_LIKE = re.compile(r"[A-Z][A-Za-z0-9_]+")
KEBAB = re.compile(r"[a-z]+(-[a-z0-9]+)+")  # fifo-list, max-q-0
# cell_mm = 50, repulsion=False, observation="local" (not an equation: its right side is a value)
SETTING = re.compile(r"([a-z_][a-z0-9_]*) ?= ?([\w.+-]+|\"[^\"]*\"|'[^']*')")
PATTERN = re.compile(r"[a-z_<>]*(\*|<metric>)[a-z0-9_<>*]*")


@cache
def outside_names() -> frozenset[str]:
    """Class and constant names of the libraries the docs talk about (Mesa, Gymnasium's
    spaces, numpy's random, PettingZoo)."""
    import gymnasium.spaces
    import mesa
    import mesa.discrete_space
    import numpy.random
    import pettingzoo

    modules = (mesa, mesa.discrete_space, gymnasium.spaces, numpy.random, pettingzoo)
    return frozenset(name for module in modules for name in dir(module))


def setting_problem(name: str, value: str) -> str | None:
    """``name = value``: a parameter's value must be one it takes; another name must exist."""
    from swarm_forage.model.scenario import PARAMETERS

    if name not in PARAMETERS:
        return None if name in known_names() else f"{name}: no such name"
    text = value.strip().strip("'\"")
    if text in ("...", "N"):
        return None  # a placeholder
    try:
        PARAMETERS[name].check(PARAMETERS[name].coerce(text))
    except ValueError as err:
        return f"{name} = {value}: {err}"
    return None


def command_problem(line: str) -> str | None:
    words = line.removeprefix(".venv/bin/").split()[1:]
    if not words or words[0].startswith("-"):
        return None if all(w in subcommands()[""] for w in words) else f"{line}: bad flag"
    name = words[0]
    if name not in subcommands():
        return f"forage {name} is no subcommand"
    flags = subcommands()[name]
    # [run's options] in record's synopsis stands for run's flags, which record also takes
    bad = [
        w.split("=")[0]
        for w in (re.sub(r"^[\[(]+|[\])]+$", "", w) for w in words[1:])
        if re.match(r"--?[a-z]", w) and w.split("=")[0] not in flags
    ]
    return f"forage {name} has no {', '.join(bad)}" if bad else None


def path_problem(token: str) -> str | None:
    if "<" in token or token.startswith(("OUT/", "DIR/", "FILE")):
        return None  # a placeholder: OUT/sweep.sqlite, results/<name>
    from swarm_forage.paths import results_dir

    if token.removeprefix("./").split("/")[0] == results_dir("x").parent.name:
        return None  # a command's output folder, or one in it: ./results/<name>
    for base in (ROOT, ROOT / "docs", ROOT / "data"):
        if list(base.glob(token.rstrip("/"))):
            return None
    if Path(token).name in written_files():
        return None
    return f"{token}: no such file, and no command writes one of that name"


def dotted_problem(token: str) -> str | None:
    first, *rest = token.split(".")
    first = ALIASES.get(first, first)
    candidates = [first, f"swarm_forage.{first}"]
    for start in candidates:
        try:
            obj = importlib.import_module(start)
        except ImportError:
            continue
        path = start
        for part in rest:
            path = f"{path}.{part}"
            try:
                obj = getattr(obj, part)
            except AttributeError:
                try:
                    obj = importlib.import_module(path)
                except ImportError:
                    return f"{token}: {path} does not exist"
        return None
    # an attribute of an instance (env.np_random, model.finish_run): each part must be a name
    unknown = [p for p in token.split(".") if p not in known_names()]
    return f"{token}: no such name {', '.join(unknown)}" if unknown else None


def _named() -> list[tuple[str, str, bool]]:
    found = []
    for doc in DOCS:
        text = doc.read_text()
        found += [(doc.name, token, columns) for token, columns in backticked(text)]
        found += [(doc.name, line, False) for line in shell_commands(text)]
    return sorted(set(found))


@pytest.mark.parametrize("doc", [d.name for d in DOCS])
def test_every_backticked_name_exists(doc):
    problems = [
        f"{name}: `{token}`: {why}"
        for name, token, columns in _named()
        if name == doc
        for why in [problem(token, columns)]
        if why
    ]
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize(
    ("token", "columns"),
    [
        ("cumulative_exploration", False),  # the old names, in any context
        ("exploration", True),  # where columns are listed (it is still a model property)
        ("policy, set, run, exploration", True),
        ("forage simulate --runs 3", False),
        ("forage run --steps 3 --nope", False),
        ("forage record --sets 2", False),  # a real flag, but not record's
        ("--sweeps", False),
        ("data/results/reproduce/", False),
        ("docs/MODEL-NOTES.md", False),
        ("swarm_forage.envs.policy_agent.LEARNERS", False),
        ("model.rules.SIDEWAYS", False),
        ("ForagingWorld", False),
        ("fifo-lists", False),
        ("cell_mm = 0", False),  # a parameter's value the model refuses
        ('puck_placement = "scattered"', False),
        ("bonus_*", False),
        ("<metric>_median", False),
    ],
)
def test_the_check_refuses_names_that_do_not_exist(token, columns):
    assert problem(token, columns), token


def test_the_docs_stale_column_names_would_fail():
    # the README's old "Output columns" sentence, as it was: the test must catch it
    old = (
        "### Output columns\n\nthe run's metrics: `steps`, `pucks_home`, `collisions`, "
        "`exploration` (fraction of reachable states),\n`cumulative_exploration` (since the "
        "set began) and `reward`.\n"
    )
    bad = [token for token, columns in backticked(old) if problem(token, columns)]
    assert bad == ["exploration", "cumulative_exploration"]


def test_the_check_finds_names_in_the_docs():
    named = _named()
    tokens = {t for _, t, _ in named}
    # a broken extraction would pass every doc vacuously
    assert {"pucks_home", "steps_per_run", "--param", "runs.csv"} <= tokens
    assert any(t.startswith("forage run ") for t in tokens)
    assert any(columns for _, _, columns in named)


def test_the_pytest_flags_the_docs_name_are_pytests_own():
    """``--warm-kernels`` (tests/conftest.py) and ``--dist`` (pytest-xdist) exist for pytest."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "pytest", "--help"], capture_output=True, text=True, cwd=ROOT
    ).stdout
    for flag in ("--warm-kernels", "--dist"):
        assert flag in out, flag
