"""Worlds in millimetres, rasterised at any cell size; move duration; the world's parameters."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from numba import typeof

from swarm_forage.agents.policies import Policy, get_policy, register, unregister
from swarm_forage.cli import main
from swarm_forage.model import ForagingModel
from swarm_forage.model.arena import Arena
from swarm_forage.model.check import compare
from swarm_forage.model.jit import rule
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.layout import Layout, layout
from swarm_forage.model.params import Param
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import allocate, set_up
from swarm_forage.model.world import load_world, rasterise

ROOT = Path(__file__).resolve().parent.parent


def test_the_literal_world_is_todays_default_map_at_100_mm():
    world = rasterise(load_world("literal"), 100)
    text = Arena.load("default")
    for name in ("obstacle", "home", "puck_cells", "start_cells"):
        assert np.array_equal(getattr(world, name), getattr(text, name)), name
    by_world = simulate_set(ForagingScenario(policy="fifo-list", runs=2, steps_per_run=800), 4)
    by_map = simulate_set(
        ForagingScenario(policy="fifo-list", runs=2, steps_per_run=800, map="default"), 4
    )
    assert by_world.runs.equals(by_map.runs)


@pytest.mark.parametrize("cell", [67, 50, 40])
def test_rasterising_finer_keeps_everything_in_place(cell):
    world = load_world("literal")
    arena = rasterise(world, cell)
    assert arena.obstacle.shape == (round(2000 / cell), round(2000 / cell))
    centres = (np.arange(arena.width) + 0.5) * cell
    for box in world.boxes:  # every box covers cells, all with centres inside it
        inside = np.outer(
            (centres >= box.x0) & (centres < box.x1), (centres >= box.z0) & (centres < box.z1)
        )
        assert inside.any() and arena.obstacle[inside].all()
    assert arena.obstacle.sum() == sum(
        int(
            np.outer(
                (centres >= b.x0) & (centres < b.x1), (centres >= b.z0) & (centres < b.z1)
            ).sum()
        )
        for b in world.boxes
    )
    h = world.home
    home = np.outer((centres >= h.x0) & (centres < h.x1), (centres >= h.z0) & (centres < h.z1))
    assert np.array_equal(arena.home, home)
    for (px, pz), (x, z) in zip(world.pucks, arena.puck_cells, strict=True):
        assert x * cell <= px < (x + 1) * cell and z * cell <= pz < (z + 1) * cell
    for (px, pz), (x, z) in zip(world.starts, arena.start_cells, strict=True):
        assert x * cell <= px < (x + 1) * cell and z * cell <= pz < (z + 1) * cell


@pytest.mark.parametrize(("cell", "reach2"), [(100, 9.0), (50, 36.0), (40, 56.25)])
def test_repulsion_stays_300_mm_at_any_cell_size(cell, reach2):
    scenario = ForagingScenario(cell_mm=cell)
    sim = set_up(scenario).sim
    assert sim.physics.repulsion_r2 == pytest.approx(reach2)


def test_a_world_file_sets_parameters_and_the_caller_overrides_them(tmp_path):
    text = load_world("literal").source.replace("move_steps = 1", "move_steps = 4")
    text = text.replace('repulsion_scope = "all"', 'repulsion_scope = "searching"')
    path = tmp_path / "slow.toml"
    path.write_text(text)
    scenario = ForagingScenario(world=str(path))
    assert (scenario.move_steps, scenario.repulsion_scope) == (4, "searching")
    assert ForagingScenario(world=str(path), move_steps=2).move_steps == 2


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("[arena]", "[arenas]"), "unknown key 'arenas'"),
        (lambda t: t.replace("size_mm = [2000, 2000]", "size_mm = [2000]"), "must be a pair"),
        (lambda t: t.replace("[950, 950]", "[550, 650]"), "lies on a box"),
        (lambda t: t.replace("[550, 150]", "[1000, 1000]"), "lies in home"),
        (lambda t: t.replace("[1150, 250]", "[250, 1750]"), "shares cell (2, 17) with puck 0"),
        (lambda t: t.replace("move_steps = 1", "move_steps = 0"), "move_steps = 0 must be"),
        (lambda t: t.replace("move_steps = 1", "moves = 1"), "'moves' is not a parameter"),
        (lambda t: t + "\n[oops\n", "is not valid TOML"),
    ],
)
def test_bad_world_files_get_one_line_and_exit_code_2(tmp_path, capsys, edit, message):
    path = tmp_path / "bad.toml"
    path.write_text(edit(load_world("literal").source))
    code = main(
        [
            "run",
            "--world",
            str(path),
            "--runs",
            "1",
            "--steps",
            "10",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err


@pytest.mark.parametrize(
    ("cell", "says"),
    [
        ("0.1", "would be 20000 x 20000 cells, more than 4000000"),
        # found by tests/test_task_keys.py: a cell so small that the count is infinite was a
        # traceback (OverflowError) from rounding it
        ("1e-320", "would be inf x inf cells, more than 4000000"),
        ("1000", "is only 2 x 2 cells"),
    ],
)
def test_a_cell_size_the_grid_cannot_have_is_one_line(capsys, tmp_path, cell, says):
    args = ["run", "--param", f"cell_mm={cell}", "--runs", "1", "--steps", "10"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err


def test_an_unknown_world_is_refused_naming_the_known_ones(capsys, tmp_path):
    assert main(["run", "--world", "atlantis", "--out", str(tmp_path)]) == 2
    assert "world 'atlantis' not found (known worlds: " in capsys.readouterr().err


CLOCK = Param("slots", int, 400, label="slots", doc="recorded decisions", low=1)


class ClockRecorder(Policy):
    """Records the clock t it is given at each decision (and moves at random)."""

    NAME = "clock-recorder"
    PARAMS = (CLOCK,)
    CAPABILITIES = frozenset({"clock"})

    @classmethod
    def memory_size(cls, scenario):
        return 1 + scenario.slots

    @staticmethod
    @rule
    def choose(me, sight, params, t, rng):
        k = me.memory[0]
        if k + 1 < me.memory.shape[0]:
            me.memory[1 + k] = t
            me.memory[0] = k + 1
        return 0


@pytest.fixture
def recorder():
    register(ClockRecorder)
    yield "clock-recorder"
    unregister("clock-recorder")


@pytest.mark.parametrize("k", [1, 3, 7])
def test_a_move_takes_move_steps_and_the_clock_counts_time_steps(recorder, k):
    scenario = ForagingScenario(
        policy="clock-recorder", robots=1, runs=1, steps_per_run=100, move_steps=k, repulsion_mm=0.0
    )
    result = simulate_set(scenario, 1)
    decisions = 100 // k
    assert result.runs["steps"].iloc[0] == decisions * k
    memory = result.memory[0]
    assert memory[0] == decisions  # one decision per move: steps_per_run // k
    assert list(memory[1 : 1 + decisions]) == [n * k for n in range(decisions)]
    from swarm_forage.model.rules import temperature

    # Boltzmann's temperature at decision n is eq. (6) at t = n k
    assert temperature(500.0, 0.009, memory[1 + 5]) == pytest.approx(500 * np.exp(-0.045 * k) + 1)


@pytest.mark.parametrize(
    "setting",
    [
        {"move_steps": 5, "cell_mm": 100},
        {"move_steps": 1, "cell_mm": 50},
        {"move_steps": 3, "cell_mm": 67, "repulsion_scope": "searching", "global_t": True},
    ],
    ids=["k5", "50mm", "k3-67mm"],
)
@pytest.mark.parametrize("policy", ["boltzmann", "fifo-list"])
def test_the_drivers_agree_on_other_worlds(policy, setting):
    scenario = ForagingScenario(policy=policy, runs=2, steps_per_run=1500, **setting)
    result = compare(scenario, seed=9)
    assert result.identical, result.mismatches


def test_the_calibrated_world_is_the_literal_layout_with_the_studys_pick():
    literal, calibrated = (rasterise(load_world(name), 100) for name in ("literal", "calibrated"))
    for name in ("obstacle", "home", "puck_cells", "start_cells"):
        assert np.array_equal(getattr(literal, name), getattr(calibrated, name)), name
    # the world and its readings are the second calibration study's pick, as its summary
    # (docs/readings-summary.json, written by tools/readings_study.py report) records it
    summary = json.loads((ROOT / "docs" / "readings-summary.json").read_text())
    pick = {k: v for k, v in summary["stage2_selection"].items() if k != "measure"}
    scenario = ForagingScenario(world="calibrated")
    assert {k: getattr(scenario, k) for k in pick} == pick
    assert (scenario.cell_mm, scenario.global_t) == (100, False)


def test_reproduce_runs_on_the_calibrated_world_and_records_it(tmp_path):
    out = tmp_path / "rep"
    args = ["reproduce", "--world", "calibrated", "--sets", "2", "--runs", "2", "--steps", "640"]
    assert main([*args, "--workers", "1", "--policies", "fifo-list", "--out", str(out)]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["world"]) == {"calibrated"}
    # a run's budget of 640 time-steps holds at most 640 / move_steps decisions per robot
    assert (runs["steps"] <= 640).all() and len(runs) == 4
    literal = tmp_path / "lit"
    args[2] = "literal"
    assert main([*args, "--workers", "1", "--policies", "fifo-list", "--out", str(literal)]) == 0
    assert not pd.read_csv(literal / "runs.csv")["collisions"].equals(runs["collisions"])


@pytest.mark.parametrize(
    "params",
    [{"map": "second", "robots": 5, "pucks": 8}, {"map": "default"}, {"world": "calibrated"}],
    ids=["second-map", "default-map", "calibrated-world"],
)
def test_a_set_on_any_map_or_world_has_the_record_types_one_compile_serves(params):
    # The engine is compiled for the record's types: a map read by rows and transposed, or
    # cells from np.argwhere, are arrays in Fortran order, another type, another compile of the
    # whole engine (20-25 s each, three of them in the test suite before this)
    def record_type(scenario, where=None):
        return typeof(allocate(scenario, where or layout(scenario), get_policy(scenario.policy)))

    default = record_type(ForagingScenario(policy="greedy"))
    scenario = ForagingScenario(policy="greedy", **params)
    assert record_type(scenario) == default  # the batch kernel's set
    model = ForagingModel(policy="greedy", rng=1, **params)  # the Mesa model's, its own layers
    assert typeof(model.sim) == default
    by_hand = layout(scenario)  # and a layout made in code, every array in Fortran order
    transposed = Arena(
        "by-hand",
        np.asfortranarray(by_hand.arena.obstacle),
        np.asfortranarray(by_hand.arena.home),
        by_hand.arena.puck_cells,
        by_hand.arena.start_cells,
    )
    fortran = Layout(
        transposed,
        np.asfortranarray(by_hand.starts),
        np.asfortranarray(by_hand.puck_cells),
        np.argwhere(by_hand.reachable),
        by_hand.n_pucks,
        np.asfortranarray(by_hand.reachable),
    )
    assert not fortran.floor_cells.flags.c_contiguous  # what np.argwhere gives
    assert not fortran.reachable.flags.c_contiguous
    assert record_type(scenario, fortran) == default
