"""A sweep task's key (``sweepspec.task_key``) names what the task computes: it changes with
anything that changes the result (any parameter, the world or map file's contents, the seed,
the engine, the rulebook's digest) and stays the same when nothing does, so that a resumed
sweep never mixes up results. A key that missed one of them would resume a changed task with
stale results; one that changed without cause would compute a stored task again.

Properties (Hypothesis): parameters are drawn from their declared ranges, as in
``test_properties``; maps are that file's random worlds.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import assume, given, note
from hypothesis import strategies as st

from swarm_forage.agents.policies import PAPER_POLICIES, get_policy
from swarm_forage.cli import main
from swarm_forage.experiments.score import score
from swarm_forage.experiments.sweeps import export_frame
from swarm_forage.experiments.sweepspec import load_spec, parse_spec, stale, task_key
from swarm_forage.model.declarations import MAX_SEED, SCENARIO_PARAMS
from swarm_forage.model.jit import SOURCE_DIGEST
from swarm_forage.model.params import Param
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario, coerce
from swarm_forage.paths import data_file
from tests.conftest import budget
from tests.test_properties import values, worlds
from tests.test_sweeps import TINY, write

ENGINES = ("kernel", "mesa")
#: the shipped worlds and maps, by name: values of the parameters ``world`` and ``map``
NAMES = {
    "world": tuple(p.stem for p in data_file("worlds", "literal.toml").parent.glob("*.toml")),
    "map": (None, *(p.stem for p in data_file("maps", "default.txt").parent.glob("*.txt"))),
    "policy": tuple(PAPER_POLICIES),
}
#: every parameter a task has: the scenario's and every paper policy's
EVERY = list(
    {
        p.name: p
        for p in [*SCENARIO_PARAMS, *(q for n in PAPER_POLICIES for q in get_policy(n).PARAMS)]
    }.values()
)


def value_of(param: Param) -> st.SearchStrategy:
    """Any valid value of ``param``: a shipped name for the world, the map and the policy.

    The cell size is kept to grids of at most a few thousand cells: every key builds the
    scenario's layout, and a finer grid only makes that slow (the key hashes the number).
    """
    if param.name in NAMES:
        return st.sampled_from(NAMES[param.name])
    if param.name == "cell_mm":
        return st.floats(25.0, 400.0)
    return values(param)


@st.composite
def tasks(draw) -> dict:
    """A task's parameters: the defaults with any few of them drawn from their ranges."""
    names = draw(st.lists(st.sampled_from([p.name for p in EVERY]), max_size=4, unique=True))
    changed = {name: draw(value_of(PARAMETERS[name])) for name in names}
    try:
        params = ForagingScenario(**changed).params()
    except ValueError:  # e.g. n0 outside [n_min, n_max]: not a task
        assume(False)
    note(f"changed: {changed}")
    return params


seeds = st.integers(0, MAX_SEED)
digests = st.text("0123456789abcdef", min_size=12, max_size=12)


def key(params: dict, seed: int = 7, engine: str = "kernel", **rest) -> str:
    return task_key(params, seed, engine, **rest)


# --- it stays the same when nothing changes ---------------------------------------------------


@budget(60)
@given(params=tasks(), seed=seeds, engine=st.sampled_from(ENGINES))
def test_the_same_task_written_any_way_has_the_same_key(params, seed, engine):
    """As the store keeps it (JSON), in any order, built again, or as text (``--param``)."""
    same = key(params, seed, engine)
    assert same == key(json.loads(json.dumps(params)), seed, engine)
    assert same == key(dict(reversed(list(params.items()))), seed, engine)
    assert same == key(ForagingScenario(**params).params(), seed, engine)
    text = {
        k: "none" if v is None else v if isinstance(v, str) else repr(v) for k, v in params.items()
    }
    as_text = {k: coerce(k, v) for k, v in text.items()}
    assert same == key(ForagingScenario(**as_text).params(), seed, engine)
    assert same == key(params, seed, engine, rulebook=SOURCE_DIGEST)  # this code's rules


def test_a_sweep_plans_its_tasks_under_this_codes_rules():
    planned = parse_spec({"sweep": {"seeds": [3]}, "fixed": {"policy": "greedy"}}).plan()
    (task,) = [p.task for p in planned]
    assert planned[0].key == task_key(task.params, 3, "kernel", SOURCE_DIGEST)
    assert planned[0].key != task_key(task.params, 3, "kernel", None)


# --- it changes with anything that changes the result -----------------------------------------


@pytest.mark.parametrize("param", EVERY, ids=lambda p: p.name)
@budget(8)
@given(data=st.data())
def test_any_change_of_any_parameter_changes_the_key(param, data):
    params = data.draw(tasks(), label="task")
    changed = None
    for _ in range(20):  # a value the others allow (n_min, n0, n_max must stay in order)
        other = data.draw(value_of(param).filter(lambda v: v != params[param.name]))
        try:
            changed = ForagingScenario(**{**params, param.name: other}).params()
            break
        except ValueError:
            continue
    assume(changed is not None)
    assert key(changed) != key(params)


@given(params=tasks(), seeds=st.lists(seeds, min_size=2, max_size=2, unique=True))
def test_the_seed_is_part_of_the_key(params, seeds):
    assert key(params, seeds[0]) != key(params, seeds[1])


@given(params=tasks(), seed=seeds)
def test_the_engine_is_part_of_the_key(params, seed):
    assert key(params, seed, "kernel") != key(params, seed, "mesa")


@given(params=tasks(), rulebooks=st.lists(st.none() | digests, min_size=2, max_size=2, unique=True))
def test_the_rulebook_is_part_of_the_key(params, rulebooks):
    """Results of other rules (another version of the compiled sources) are other results;
    None is a key from before keys held the rulebook."""
    first, second = rulebooks
    assert key(params, rulebook=first) != key(params, rulebook=second)


@budget(30)
@given(maps=st.lists(worlds(), min_size=2, max_size=2, unique=True))
def test_a_map_files_contents_are_part_of_the_key(tmp_path_factory, maps):
    """Another map in the same file is another task; the same map again is the same task."""
    path = tmp_path_factory.mktemp("map") / "mine.txt"

    def key_of(text: str) -> str:
        path.write_text(text)
        _forget(str(path))  # read afresh, as a new process would
        try:
            return key(ForagingScenario(map=str(path), robots=1, pucks=1).params())
        except ValueError:  # a map without room for a robot and a puck: not a task
            assume(False)

    first = key_of(maps[0])
    assert key_of(maps[1]) != first
    assert key_of(maps[0]) == first


def test_a_world_files_contents_are_part_of_the_key(tmp_path: Path):
    path = tmp_path / "mine.toml"
    literal = data_file("worlds", "literal.toml").read_text()
    path.write_text(literal)
    params = ForagingScenario(world=str(path)).params()
    before = key(params)
    # a box moved: the same parameters, another world (the file read afresh)
    path.write_text(literal.replace("centre_mm = [450, 1250]", "centre_mm = [450, 1350]"))
    _forget(str(path))
    assert key(params) != before
    path.write_text(literal)
    _forget(str(path))
    assert key(params) == before


# --- a resumed sweep recomputes what other rules computed -------------------------------------

OTHER_RULES = "0123456789ab"  # the digest of some other version of the compiled sources


def as_if_computed_by(db: Path, rulebook: str) -> None:
    """Make a store's tasks look as another version of the rules stored them: their rulebook
    and the keys that version gave them (every other part of each key the same)."""
    with contextlib.closing(sqlite3.connect(db)) as con, con:
        tasks = con.execute("SELECT key, params, seed, engine FROM tasks").fetchall()
        for old, params, seed, engine in tasks:
            new = task_key(json.loads(params), seed, engine, rulebook)
            con.execute(
                "UPDATE tasks SET key = ?, rulebook = ? WHERE key = ?", (new, rulebook, old)
            )
            con.execute("UPDATE runs SET task = ? WHERE task = ?", (new, old))


def test_stale_finds_every_task_stored_under_other_rules_whatever_is_stored_around_it(tmp_path):
    """sweepspec.stale: of the planned tasks, those not stored by these rules but stored by
    others, each with the rulebook that computed it, wherever a stored one sits among them."""
    planned = load_spec(write(tmp_path, TINY)).plan()
    assert len(planned) == 4

    def by_other_rules(p):
        return task_key(p.task.params, p.task.seed, p.task.engine, OTHER_RULES)

    stored = {planned[0].key, planned[2].key, by_other_rules(planned[1])}
    stored.add(by_other_rules(planned[3]))
    found = stale(planned, stored, {SOURCE_DIGEST, OTHER_RULES})
    assert [(p.key, rulebook) for p, rulebook in found] == [
        (planned[1].key, OTHER_RULES),
        (planned[3].key, OTHER_RULES),
    ]
    assert stale(planned, {p.key for p in planned}, {SOURCE_DIGEST, OTHER_RULES}) == []


def test_one_task_stored_by_other_rules_is_said_in_the_singular(tmp_path, capsys):
    one = TINY.replace("seeds = [3, 4]", "seeds = [3]").replace(', "fifo-list"]', "]")
    out = tmp_path / "out"
    command = ["sweep", str(write(tmp_path, one)), "--out", str(out), "--workers", "1"]
    assert main(command) == 0
    as_if_computed_by(out / "sweep.sqlite", OTHER_RULES)
    capsys.readouterr()
    assert main(command) == 0
    assert (
        "1 stored task was computed by another version of the rules; recomputing it "
        "(the old rows stay in sweep.sqlite)"
    ) in capsys.readouterr().err


def test_a_sweep_stored_by_other_rules_is_recomputed_on_resume_saying_why(tmp_path, capsys):
    """When the rulebook's digest changes, a resumed sweep reuses nothing it stored: every
    task is computed again, one line says why, and the old rows stay (labelled, apart)."""
    out = tmp_path / "out"
    command = ["sweep", str(write(tmp_path, TINY)), "--out", str(out), "--workers", "1"]
    assert main(command) == 0
    expected = export_frame(out)
    as_if_computed_by(out / "sweep.sqlite", OTHER_RULES)
    capsys.readouterr()

    assert main(command) == 0
    err = capsys.readouterr().err
    notice = [line for line in err.splitlines() if "another version of the rules" in line]
    assert notice == [
        "4 stored tasks were computed by another version of the rules; recomputing them "
        "(the old rows stay in sweep.sqlite)"
    ]
    assert "0 already stored, 4 to run" in err
    exported = export_frame(out)
    assert set(exported["rulebook"]) == {SOURCE_DIGEST, OTHER_RULES}
    ours = exported[exported["rulebook"] == SOURCE_DIGEST].reset_index(drop=True)
    assert ours.equals(expected)  # computed again: the same rows, under this code's keys
    old = exported[exported["rulebook"] == OTHER_RULES].reset_index(drop=True)
    labels = ["task", "rulebook"]
    assert old.drop(columns=labels).equals(expected.drop(columns=labels))  # kept, apart
    sets = export_frame(out, per="set")  # one row per combination and rulebook, never mixed
    assert sorted(sets["rulebook"]) == sorted([SOURCE_DIGEST, OTHER_RULES] * 2)
    reference = pd.DataFrame({"policy": ["epsilon-greedy", "fifo-list"], "pucks_home": [1, 2]})
    scored = score(exported, reference.set_index("policy"))  # each rulebook a world of its own
    assert sorted(scored["rulebook"]) == sorted([SOURCE_DIGEST, OTHER_RULES])

    capsys.readouterr()
    assert main(command) == 0  # the same code again: everything reused, nothing said
    err = capsys.readouterr().err
    assert "4 already stored, 0 to run" in err and "another version" not in err


def _forget(spec: str) -> None:
    """Drop what this process has read of a world or map file, as a new process would."""
    from swarm_forage.model import layout

    layout._WORLDS.pop(spec, None)
    layout._ARENAS.pop(spec, None)
    for cached in [k for k in layout._LAYOUTS if spec in k]:
        del layout._LAYOUTS[cached]
