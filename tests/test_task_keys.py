"""A sweep task's key (``sweepspec.task_key``) names what the task computes: it changes with
anything that changes the result (any parameter, the world or map file's contents, the seed,
the engine) and stays the same when nothing does, so that a resumed sweep never mixes up
results. A key that missed one of them would resume a changed task with stale results."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_forage.agents.policies import PAPER_POLICIES, get_policy
from swarm_forage.experiments.sweepspec import task_key
from swarm_forage.model.declarations import SCENARIO_PARAMS
from swarm_forage.model.params import Param
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.paths import data_file

# parameters whose values are names of files (covered by the file tests below) or the policy
NAMED = {"world", "map", "policy"}


def other_value(param: Param) -> object:
    """A valid value of ``param`` other than its default."""
    if param.choices:
        return next(c for c in param.choices if c != param.default)
    if param.kind is bool:
        return not param.default
    if param.default is None:  # optional, standing for another value: any number in range
        return 0.5 if param.kind is float else 1
    if param.kind is int:
        return param.default + 1
    step = 0.05 if param.high is not None and param.high <= 1 else 1.0
    value = param.default - step if param.high is not None else param.default + step
    if param.low is not None and value <= param.low:
        value = param.default + step
    return value


def key(**params: object) -> str:
    return task_key(ForagingScenario(**params).params(), seed=7, engine="kernel")


CHANGED = [p for p in SCENARIO_PARAMS if p.name not in NAMED]
CHANGED += [p for name in PAPER_POLICIES for p in get_policy(name).PARAMS]


@pytest.mark.parametrize("param", list({p.name: p for p in CHANGED}.values()), ids=lambda p: p.name)
def test_every_parameter_is_part_of_the_key(param):
    ForagingScenario(**{param.name: other_value(param)})  # a valid value
    assert key(**{param.name: other_value(param)}) != key()


def test_the_same_task_has_the_same_key():
    assert key() == key() == task_key(ForagingScenario().params(), 7, "kernel")
    assert key(policy="greedy", alpha=0.2) == key(alpha=0.2, policy="greedy")


def test_the_seed_the_engine_and_the_policy_are_part_of_the_key():
    params = ForagingScenario().params()
    assert task_key(params, 7, "kernel") != task_key(params, 8, "kernel")
    assert task_key(params, 7, "kernel") != task_key(params, 7, "mesa")
    assert key(policy="greedy") != key(policy="random")


def test_a_world_files_contents_are_part_of_the_key(tmp_path: Path):
    path = tmp_path / "mine.toml"
    literal = data_file("worlds", "literal.toml").read_text()
    path.write_text(literal)
    before = key(world=str(path))
    # the same file name with other contents, read afresh (a new process would)
    # a box moved: the same parameters, another world
    path.write_text(literal.replace("centre_mm = [450, 1250]", "centre_mm = [450, 1350]"))
    _forget(str(path))
    assert key(world=str(path)) != before


def test_a_map_files_contents_are_part_of_the_key(tmp_path: Path):
    path = tmp_path / "mine.txt"
    text = data_file("maps", "default.txt").read_text()
    path.write_text(text)
    before = key(map=str(path))
    path.write_text(text.replace("..P.............P...", "..P..............P.."))
    _forget(str(path))
    assert key(map=str(path)) != before


def _forget(spec: str) -> None:
    """Drop what this process has read of a world or map file, as a new process would."""
    from swarm_forage.model import layout

    layout._WORLDS.pop(spec, None)
    layout._ARENAS.pop(spec, None)
    for cached in [k for k in layout._LAYOUTS if spec in k]:
        del layout._LAYOUTS[cached]
