"""The Mesa model: run and set protocol, invariants, determinism, batch_run, bad input."""

from __future__ import annotations

import mesa
import numpy as np
import pandas as pd
import pytest

from swarm_forage.agents.khepera import Mode
from swarm_forage.agents.policies import PAPER_POLICIES
from swarm_forage.model import ForagingModel
from swarm_forage.model.arena import Arena
from swarm_forage.model.metrics import METRICS
from swarm_forage.model.model import NumberCollector

# One puck beside home, reachable: a random walker brings it home well within the limit.
NEAR_MAP = """
.....
.PRH.
.....
"""
# The puck is far from home: no run of a few steps can bring it back.
FAR_MAP = """
P....
.....
..RH.
"""
# Walled-off regions: the puck in the north-west corner cannot be reached.
WALLED_MAP = """
P#...
##RH.
.....
"""
# A walled-off floor cell (south-west), but the puck is reachable.
POCKET_MAP = """
.P...
##RH.
.#...
"""


def write_map(tmp_path, text: str) -> str:
    path = tmp_path / "tiny.txt"
    path.write_text(text)
    return str(path)


def test_a_run_ends_when_every_puck_is_home(tmp_path):
    model = ForagingModel(
        policy="random",
        map=write_map(tmp_path, NEAR_MAP),
        robots=1,
        pucks=1,
        runs=5,
        steps_per_run=5000,
        rng=1,
    )
    frame = model.run_set()
    assert list(frame["run"]) == [1, 2, 3, 4, 5]
    assert (frame["pucks_home"] == 1).all()
    assert (frame["steps"] < 5000).all()
    assert not model.running


def test_a_run_ends_at_the_step_limit(tmp_path):
    model = ForagingModel(
        policy="random",
        map=write_map(tmp_path, FAR_MAP),
        robots=1,
        pucks=1,
        runs=3,
        steps_per_run=3,
        rng=1,
    )
    frame = model.run_set()
    assert list(frame["steps"]) == [3, 3, 3]
    assert (frame["pucks_home"] == 0).all()
    assert model.steps == 9


def test_a_world_with_an_unreachable_puck_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"the puck at \(0, 2\) cannot be reached"):
        ForagingModel(map=write_map(tmp_path, WALLED_MAP), robots=1, pucks=1)


def test_a_boxed_in_start_is_refused(tmp_path):
    boxed = "R#...\n##.H.\n..R..\n..P..\n"
    with pytest.raises(ValueError, match=r"the start cell \(2, 1\) is boxed in"):
        ForagingModel(map=write_map(tmp_path, boxed), robots=2, pucks=1)


def test_exploration_counts_reachable_states_only(tmp_path):
    model = ForagingModel(
        policy="random",
        map=write_map(tmp_path, POCKET_MAP),
        robots=1,
        pucks=1,
        runs=1,
        steps_per_run=2000,
        rng=1,
    )
    # 15 cells, 3 walls, 1 walled off (0, 0): 11 reachable cells, 9 of them outside home
    assert model.where.unreachable == 1
    assert model.sim.site.n_cells == 11 and model.sim.site.n_states == 11 + 9
    model.visited[:] = False
    model.visited[2, 1, 0] = model.visited[0, 2, 1] = True
    assert model.exploration == pytest.approx(2 / 20)


def test_q_tables_survive_into_the_next_run_and_the_arena_resets():
    one = ForagingModel(policy="epsilon-greedy", runs=1, steps_per_run=300, rng=5)
    one.run_set()
    two = ForagingModel(policy="epsilon-greedy", runs=2, steps_per_run=300, rng=5)
    while two.run == 1:
        two.step()
    assert two.run_step == 0
    assert np.array_equal(two.q, one.q) and np.abs(two.q).sum() > 0
    assert int(two.puck.sum()) == two.scenario.pucks
    assert two.pucks_home == 0 and two.collisions == 0
    for robot, start in zip(two.robots, two.where.starts, strict=True):
        assert robot.cell.coordinate == tuple(start)
        assert robot.mode is Mode.SEARCHING and not robot.carrying
    assert int(two.visited.sum()) == two.scenario.robots
    assert two.runs_frame()["run"].tolist() == [1]


def test_a_new_set_starts_from_fresh_q_tables():
    model = ForagingModel(policy="greedy", runs=1, steps_per_run=200, rng=5)
    model.run_set()
    assert np.abs(model.q).sum() > 0
    assert not ForagingModel(policy="greedy", rng=5).q.any()
    assert (ForagingModel(policy="rmax", rng=5).q == 100.0).all()


@pytest.mark.parametrize("policy", PAPER_POLICIES)
@pytest.mark.parametrize(
    "setting",
    [{}, {"map": "second", "robots": 9, "pucks": 12, "puck_placement": "random"}],
    ids=["default", "second-crowded-random"],
)
def test_invariants_over_many_steps(policy, setting):
    model = ForagingModel(policy=policy, runs=3, steps_per_run=400, rng=11, **setting)
    total = model.scenario.pucks
    while model.running:
        model.step()
        carried = sum(r.carrying for r in model.robots)
        assert int(model.puck.sum()) + carried + model.pucks_home == total
        cells = [r.cell.coordinate for r in model.robots]
        assert len(set(cells)) == len(cells)
        assert not any(model.obstacle[c] for c in cells)
        assert [tuple(p) for p in model.positions] == cells
        assert all(model.occupant[c] == r.index for c, r in zip(cells, model.robots, strict=True))
        assert int((model.occupant >= 0).sum()) == len(cells)
        assert 0.0 <= model.exploration <= 1.0
        for robot in model.robots:
            assert robot.carrying == (robot.mode in (Mode.GRABBING, Mode.HOMING))
    assert np.isfinite(model.q).all()
    frame = model.runs_frame()
    assert frame["explored_states"].between(0, 1).all()
    assert frame["explored_states_cumulative"].is_monotonic_increasing


def test_same_seed_same_runs_different_seed_different_runs():
    def play(seed):
        model = ForagingModel(policy="boltzmann", runs=3, steps_per_run=800, rng=seed)
        return model.run_set(), model.q

    a, qa = play(21)
    b, qb = play(21)
    c, qc = play(22)
    assert a.equals(b) and np.array_equal(qa, qb)
    assert not a.equals(c) and not np.array_equal(qa, qc)


def test_datacollector_gathers_every_step():
    model = ForagingModel(policy="fifo-list", runs=2, steps_per_run=150, rng=2)
    model.run_set()
    steps = model.datacollector.get_model_vars_dataframe()
    live = [m.name for m in METRICS if m.live and m.name != "steps"]
    assert list(steps.columns) == ["run", "run_step", *live]
    assert {"pucks_home", "collisions", "explored_states", "explored_area"} <= set(live)
    assert len(steps) == 1 + int(model.runs_frame()["steps"].sum())
    assert steps["run"].iloc[-1] == 2 and steps["run_step"].iloc[-1] == 150


def test_the_models_collector_records_what_mesas_own_datacollector_does():
    # NumberCollector skips Mesa's deep copy of each value: the rows must be Mesa's, value for
    # value and type for type (ints stay ints), and the collection times too
    models = [ForagingModel(policy="boltzmann", runs=2, steps_per_run=120, rng=5) for _ in "ab"]
    reporters, tables = models[1].datacollector.model_reporters, models[1].datacollector.tables
    models[1].datacollector = mesas = mesa.DataCollector(
        model_reporters=reporters, tables={name: list(table) for name, table in tables.items()}
    )
    mesas.collect(models[1])  # the first row, as the model's own collector took it
    for _ in range(200):  # past the first run's end
        models[0].step()
        models[1].step()
    ours = models[0].datacollector
    assert len(mesas.model_vars["run"]) == 201 and mesas.model_vars["run"][-1] == 2
    for name, values in mesas.model_vars.items():
        assert [type(v) for v in ours.model_vars[name]] == [type(v) for v in values], name
    assert ours._collection_steps == mesas._collection_steps
    assert ours.get_model_vars_dataframe().equals(mesas.get_model_vars_dataframe())


def test_the_models_collector_takes_only_reporters_whose_values_it_need_not_copy():
    with pytest.raises(TypeError, match="'pucks'"):
        NumberCollector(model_reporters={"pucks": ["pucks_home", []]})
    with pytest.raises(TypeError, match="'lengths'"):
        NumberCollector(model_reporters={"lengths": len})  # a builtin, not a function
    collector = NumberCollector(model_reporters={"missing": "no_such_attribute"})
    with pytest.raises(AttributeError, match="no_such_attribute"):  # Mesa's check, first
        collector.collect(ForagingModel(runs=1, steps_per_run=5))


def test_batch_run_with_two_processes_on_the_model_as_it_is():
    rows = mesa.batch_run(
        ForagingModel,
        parameters={"policy": ["epsilon-greedy", "fifo-list"], "runs": 2, "steps_per_run": 20},
        rng=[1, 2],
        number_processes=2,
        max_steps=1000,
        data_collection_period=10,
        display_progress=False,
    )
    frame = pd.DataFrame(rows)
    expected = {
        "RunId",
        "iteration",
        "Step",
        "policy",
        "runs",
        "steps_per_run",
        "rng",
        "run",
        "run_step",
        "pucks_home",
        "collisions",
        "explored_states",
    }
    assert expected <= set(frame.columns)
    assert sorted(set(zip(frame["policy"], frame["rng"], strict=True))) == [
        ("epsilon-greedy", 1),
        ("epsilon-greedy", 2),
        ("fifo-list", 1),
        ("fifo-list", 2),
    ]
    assert sorted(frame["Step"].unique()) == [0, 10, 20, 30, 40]  # the set ends after 2 x 20
    last = frame[frame["Step"] == 40]
    assert (last["run"] == 2).all() and last["explored_states"].between(0, 1).all()
    assert (last["pucks_home"] >= 0).all() and (last["collisions"] >= 0).all()


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"policy": "nope"}, "unknown policy 'nope'"),
        ({"robots": 0}, "robots = 0"),
        ({"runs": -1}, "runs = -1"),
        ({"steps_per_run": 0}, "steps_per_run = 0"),
        ({"pucks": 0}, "pucks = 0"),
        ({"pucks": 1000}, "pucks = 1000 do not fit"),
        ({"robots": 500}, "robots = 500 do not fit"),
        ({"epsilon": 1.5}, "epsilon = 1.5"),
        ({"epsilon": "lots"}, "epsilon = 'lots' is not a number"),
        ({"alpha": 0.0}, "alpha = 0.0"),
        ({"gamma": 1.0}, "gamma = 1.0"),
        ({"n0": 20}, "n0 = 20 must lie in"),
        ({"flux": 3}, "unknown parameter 'flux'"),
        ({"map": "atlantis"}, "map 'atlantis' not found"),
    ],
)
def test_bad_parameters_raise_one_clear_value_error(params, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")) as err:
        ForagingModel(**params)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("....\n.P..\n....\n", "has no home region"),
        ("..H.\n.PX.\n", "unknown character 'X' at row 2, column 3"),
        ("..H.\n.P.\n", "row 2 has 3 cells"),
        ("", "is empty"),
    ],
)
def test_malformed_maps_are_refused(text, message):
    with pytest.raises(ValueError, match=message):
        Arena.from_text(text, name="bad")


def test_maps_parse_with_north_up():
    arena = Arena.load("default")
    assert (arena.width, arena.height) == (20, 20)
    assert int(arena.obstacle.sum()) == 5 and int(arena.home.sum()) == 4
    assert len(arena.puck_cells) == 10 and len(arena.start_cells) == 3
    assert arena.home[9, 10] and arena.home[10, 9]  # the central 2 x 2
    tiny = Arena.from_text("P..\n..H\n")
    assert tiny.home[2, 0] and tuple(tiny.puck_cells[0]) == (0, 1)
    assert Arena.from_text(arena.render()).render() == arena.render()


def test_open_field_scales_and_places_every_robot():
    arena = Arena.open_field(100, 100, home=4, pucks=500, obstacles=20)
    assert len(arena.puck_cells) == 500 and int(arena.obstacle.sum()) == 20
    starts = arena.starts(1000, pucks=arena.puck_cells)
    assert len({tuple(c) for c in starts}) == 1000
    assert not arena.obstacle[starts[:, 0], starts[:, 1]].any()


def test_after_mesa_reset_rng_the_model_draws_from_its_new_generator():
    # the compiled turns draw through a handle on the Generator; Mesa's reset_rng replaces it
    models = [ForagingModel(policy="epsilon-greedy", rng=3, steps_per_run=900) for _ in range(3)]
    for model in models[:2]:
        model.reset_rng(99)
    new = models[0].rng.bit_generator.state["state"]["state"]
    for model in models:
        for _ in range(5):
            model.step()
    assert models[0].rng.bit_generator.state["state"]["state"] != new  # it drew from it
    assert np.array_equal(models[0].q, models[1].q)  # the same new seed, the same draws
    assert not np.array_equal(models[0].q, models[2].q)  # not the old Generator's
