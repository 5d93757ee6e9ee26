"""Extension points: a metric is one declaration plus its rule; a policy of your own, with its
own declared parameter, works from --param, a sweep file and check_policy."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from swarm_forage.agents.policies import REGISTRY, unregister
from swarm_forage.errors import UsageError
from swarm_forage.experiments import plugins
from swarm_forage.experiments.protocol import SetTask, run_task
from swarm_forage.experiments.sweeps import export_frame, sweep
from swarm_forage.model import ForagingModel
from swarm_forage.model.jit import rule
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.metrics import Metric, register_metric, unregister_metric
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from swarm_forage.model.state import REPULSIONS

FORAGE = [sys.executable, "-m", "swarm_forage.cli"]


@rule
def repulsions(sim):
    return float(sim.floor.tally[REPULSIONS])


@pytest.fixture
def repulsion_metric():
    """The one declaration a new metric needs (its rule is just above)."""
    metric = register_metric(
        Metric(
            "repulsions",
            repulsions,
            "repulsions per run",
            "moves chosen by repulsion",
            integer=True,
        )
    )
    yield metric
    unregister_metric("repulsions")


def test_a_new_metric_reaches_every_table(repulsion_metric, tmp_path):
    scenario = ForagingScenario(policy="greedy", runs=2, steps_per_run=400)
    kernel = simulate_set(scenario, seed=3, events=True).runs
    assert kernel["repulsions"].dtype == np.int64
    model = ForagingModel(policy="greedy", runs=2, steps_per_run=400, rng=3, events=True)
    mesa = model.run_set()
    assert mesa.equals(kernel)  # both drivers measure it alike
    events = model.events_frame()
    counted = events[events["kind"] == "repulsion"].groupby("run").size()
    assert kernel["repulsions"].tolist() == counted.reindex([1, 2], fill_value=0).tolist()
    assert kernel["repulsions"].sum() > 0
    per_step = model.datacollector.get_model_vars_dataframe()
    assert "repulsions" in per_step.columns and per_step["repulsions"].max() > 0
    rows = run_task(SetTask(scenario.params(), 1, 3))
    assert rows["repulsions"].tolist() == kernel["repulsions"].tolist()
    spec = tmp_path / "m.toml"
    spec.write_text(
        textwrap.dedent("""
        [sweep]
        seeds = [3]
        metrics = ["pucks_home", "repulsions"]
        [fixed]
        policy = "greedy"
        runs = 2
        steps_per_run = 400
    """)
    )
    assert sweep(spec, out=tmp_path / "out", workers=1) == 0
    runs = export_frame(tmp_path / "out")
    assert runs["repulsions"].tolist() == kernel["repulsions"].tolist()
    sets = export_frame(tmp_path / "out", per="set")
    assert sets["repulsions_mean"].iloc[0] == pytest.approx(kernel["repulsions"].mean())


PLUGIN = '''
from swarm_forage.agents.policies import Policy, register
from swarm_forage.model.jit import rule
from swarm_forage.model.params import Param
from swarm_forage.model.rules import N_ACTIONS, greedy_action, random_index

WANDER = Param("wander", float, 0.5, label="wander", doc="random share while searching",
               low=0.0, high=1.0)


@register
class GreedyHoming(Policy):
    """Random moves (share ``wander``) while searching; greedy while carrying."""

    NAME = "greedy-homing"
    PARAMS = (WANDER,)

    @staticmethod
    @rule
    def choose(me, sight, params, t, rng):
        if me.g == 0 and rng.random() < params.wander:
            return random_index(N_ACTIONS, rng)
        return greedy_action(me.q[me.x, me.z, me.g], rng)
'''


@pytest.fixture
def plugin_file(tmp_path: Path) -> Path:
    path = tmp_path / "my_policies.py"
    path.write_text(PLUGIN)
    return path


def test_a_plugin_is_a_module_name_or_a_python_file(tmp_path, monkeypatch):
    """plugins.load_plugin: a name without ".py" is a module on the import path (imported
    once); a ".py" name is a file, and a missing one is said to be a missing file."""
    (tmp_path / "lab_plugin_for_test.py").write_text("IMPORTS = []\nIMPORTS.append(1)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path / "..")  # not where the module lies: found by its name
    try:
        module = plugins.load_plugin("lab_plugin_for_test")
        assert module.__name__ == "lab_plugin_for_test" and module.IMPORTS == [1]
        assert plugins.load_plugin("lab_plugin_for_test") is module and module.IMPORTS == [1]
    finally:
        plugins._LOADED.pop("lab_plugin_for_test", None)
        sys.modules.pop("lab_plugin_for_test", None)
    with pytest.raises(UsageError, match="plugin no_such_lab_module failed to import"):
        plugins.load_plugin("no_such_lab_module")
    with pytest.raises(UsageError, match=r"plugin file no_such_file\.py not found"):
        plugins.load_plugin("no_such_file.py")


def test_plugin_files_become_absolute_paths_and_module_names_stay_names(tmp_path, monkeypatch):
    """plugins.absolute: what a worker started elsewhere is handed. A file (".py") is named by
    its absolute path, so that another working folder finds the same file; a module name is
    left as it is, to be found on the import path (resolving it would make it a file name)."""
    monkeypatch.chdir(tmp_path)
    named = plugins.absolute(["lab/my_policies.py", "lab_policies", "pkg.policies"])
    assert named == (str(tmp_path / "lab" / "my_policies.py"), "lab_policies", "pkg.policies")
    assert plugins.absolute([]) == ()


def test_an_own_policy_with_its_own_parameter_passes_check_policy(plugin_file):
    from swarm_forage.model.check import check_policy

    try:
        plugins.load_plugin(str(plugin_file))
        assert PARAMETERS["wander"].default == 0.5
        (result,) = check_policy(
            "greedy-homing", settings={"s": {"runs": 2, "steps_per_run": 300}}, wander=0.2
        )
        assert result.identical and result.scenario.wander == 0.2
        with pytest.raises(ValueError, match=r"wander = 2.0 must be in \[0, 1\]"):
            ForagingScenario(policy="greedy-homing", wander=2.0)
    finally:
        unregister("greedy-homing")
        plugins._LOADED.pop(str(plugin_file), None)
    assert "wander" not in PARAMETERS and "greedy-homing" not in REGISTRY


def test_an_own_parameter_works_from_param(plugin_file, tmp_path):
    out = tmp_path / "run"
    cmd = [
        *FORAGE,
        "run",
        "--plugin",
        str(plugin_file),
        "--policy",
        "greedy-homing",
        "--param",
        "wander=0.25",
        "--runs",
        "2",
        "--steps",
        "300",
        "--out",
        str(out),
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    runs = pd.read_csv(out / "runs.csv")
    assert (runs["wander"] == 0.25).all() and (runs["policy"] == "greedy-homing").all()
    without = subprocess.run(
        [*FORAGE, "run", "--param", "wander=0.25", "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert without.returncode == 2 and "unknown parameter 'wander'" in without.stderr


def test_an_own_parameter_works_in_a_sweep_file_across_processes(plugin_file, tmp_path):
    spec = tmp_path / "own.toml"
    spec.write_text(
        textwrap.dedent("""
        [sweep]
        seeds = 2
        plugins = ["my_policies.py"]
        [fixed]
        policy = "greedy-homing"
        runs = 2
        steps_per_run = 300
        [vary]
        wander = [0.1, 0.9]
    """)
    )
    out = tmp_path / "out"
    for workers in ("1", "2"):
        target = out / workers
        cmd = [*FORAGE, "sweep", str(spec), "--out", str(target), "--workers", workers]
        result = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd="/")
        assert result.returncode == 0, result.stderr
    exported = [
        subprocess.run(
            [*FORAGE, "export", str(out / w)], capture_output=True, text=True, check=True
        ).stdout
        for w in ("1", "2")
    ]
    assert exported[0] == exported[1]  # the same numbers in one process and in two
    frame = pd.read_csv(__import__("io").StringIO(exported[0]))
    assert sorted(frame["wander"].unique()) == [0.1, 0.9] and len(frame) == 2 * 2 * 2
