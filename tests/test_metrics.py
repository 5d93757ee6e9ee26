"""Each metric's rule, pinned to exact values on hand-made states; the set-level metrics."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from swarm_forage.agents.policies.fifo_list import SIZE
from swarm_forage.errors import UsageError
from swarm_forage.experiments.tables import set_values, summarise
from swarm_forage.model import ForagingModel
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.scenario import ForagingScenario
from tests.conftest import Bench


def test_state_and_area_exploration_have_their_own_denominators():
    b = Bench(4, 3, robots=1)  # 12 cells, no home: 12 states with G = 0, 12 with G = 1
    b.home[0, 0] = True  # now 12 + 11 reachable states, 12 cells
    b.sim = sim = b.sim._replace(site=b.sim.site._replace(n_states=23, n_cells=12))
    sim.floor.visited[:] = False
    sim.floor.visited[1, 1, 0] = sim.floor.visited[1, 1, 1] = True  # one cell, both states
    sim.floor.visited[2, 2, 1] = True
    sim.floor.seen[:] = False
    sim.floor.seen[3, 0, 0] = sim.floor.seen[1, 1, 0] = True  # one new cell, one known state
    now = b.measure()
    assert now["explored_states"] == pytest.approx(3 / 23)
    assert now["explored_area"] == pytest.approx(2 / 12)
    assert now["explored_states_cumulative"] == pytest.approx(4 / 23)
    assert now["explored_area_cumulative"] == pytest.approx(3 / 12)


def test_counts_and_reward_come_from_the_runs_tally():
    b = Bench()
    # collisions, pucks home, pickups, repulsions, into robots, into walls or boxes
    b.sim.floor.tally[:] = (7, 3, 4, 9, 2, 5)
    b.sim.floor.clock[1] = 123
    b.sim.floor.reward[0] = -41.5
    now = b.measure()
    assert (now["steps"], now["pucks_home"], now["collisions"]) == (123, 3, 7)
    assert (now["collisions_robot"], now["collisions_wall"]) == (2, 5)
    assert now["reward"] == -41.5


def test_the_policy_gauge_is_fifo_lists_mean_list_size():
    model = ForagingModel(policy="fifo-list", runs=1, steps_per_run=300, rng=3, n0=9)
    sizes = []
    while model.running:
        before = model.sim.swarm.memory[:, SIZE].copy()
        model.step()
        sizes += list(model.sim.swarm.memory[:, SIZE])  # each robot's N_t after its update
        assert before.shape == (3,)
    frame = model.runs_frame()
    assert frame["policy_gauge"].iloc[0] == pytest.approx(np.mean(sizes))
    assert math.isnan(
        ForagingModel(policy="greedy", runs=1, steps_per_run=50, rng=3)
        .run_set()["policy_gauge"]
        .iloc[0]
    )


def test_a_set_metric_is_its_source_at_the_sets_last_run():
    runs = pd.DataFrame(
        {
            "policy": "p",
            "set": [1, 1, 1, 2, 2, 2],
            "seed": [5, 5, 5, 6, 6, 6],
            "run": [1, 2, 3, 1, 2, 3],
            "explored_states_cumulative": [0.2, 0.5, 0.6, 0.1, 0.3, 0.9],
            "explored_area_cumulative": [0.3, 0.6, 0.7, 0.2, 0.4, 1.0],
            "pucks_home": [1, 2, 3, 4, 5, 6],
        }
    )
    sets = set_values(runs.sample(frac=1, random_state=1), ["explored_states_set", "pucks_home"])
    assert sets["explored_states_set"].tolist() == [0.6, 0.9]
    assert sets["pucks_home"].tolist() == [2.0, 5.0]
    table = summarise(runs, metrics=["explored_area_set", "pucks_home"])
    assert table["explored_area_set_mean"].iloc[0] == pytest.approx(0.85)
    assert table["pucks_home_mean"].iloc[0] == pytest.approx(3.5)


@pytest.mark.parametrize(
    ("cell", "says"),
    [
        ("x", "row 3, column 'pucks_home': 'x' is not a number"),
        (None, "row 3, column 'pucks_home' is empty"),
        (math.inf, "row 3, column 'pucks_home' is infinite (inf)"),
    ],
)
def test_the_tables_refuse_a_damaged_metric_cell_in_one_line(cell, says):
    # a library caller's frame: the same refusal as forage score's, without a file to name
    runs = pd.DataFrame(
        {
            "policy": "p",
            "set": [1, 1, 2],
            "seed": [5, 5, 6],
            "run": [1, 2, 1],
            "pucks_home": pd.Series([1, 2, cell], dtype=object),
        }
    )
    for table in (
        lambda: set_values(runs, ["pucks_home"]),
        lambda: summarise(runs, metrics=["pucks_home"]),
    ):
        with pytest.raises(UsageError) as refused:
            table()
        assert str(refused.value) == f"the results: {says}"


def test_a_table_of_a_metric_the_results_lack_is_one_line_naming_it():
    runs = pd.DataFrame({"policy": "p", "set": [1, 2], "seed": [5, 6], "run": [1, 1]})
    for table in (
        lambda: set_values(runs, ["pucks_home"]),
        lambda: summarise(runs, metrics=["pucks_home"]),
    ):
        with pytest.raises(UsageError, match=r"^the results: there is no 'pucks_home' column$"):
            table()


def test_of_several_damaged_cells_the_refusal_names_the_first_by_row_then_column():
    """check_numbers: the first damaged cell by row, then in the columns' order, whichever
    column is checked first, so that fixing the file from the top meets them in turn."""
    runs = pd.DataFrame(
        {
            "policy": "p",
            "set": [1, 1, 2, 2],
            "seed": [5, 5, 6, 6],
            "run": [1, 2, 1, 2],
            "pucks_home": pd.Series([1, 2, "x", 4], dtype=object),  # row 3
            "collisions": pd.Series([3, "y", 1, None], dtype=object),  # rows 2 and 4
        }
    )
    with pytest.raises(UsageError, match=r"^the results: row 2, column 'collisions': 'y' is not"):
        set_values(runs, ["pucks_home", "collisions"])
    later = runs.assign(collisions=pd.Series([3, 2, 1, None], dtype=object))
    with pytest.raises(UsageError, match=r"^the results: row 3, column 'pucks_home': 'x' is not"):
        set_values(later, ["pucks_home", "collisions"])
    same_row = runs.assign(collisions=pd.Series([3, 2, "z", 4], dtype=object))
    with pytest.raises(UsageError, match=r"^the results: row 3, column 'pucks_home'"):
        set_values(same_row, ["pucks_home", "collisions"])
    earlier = runs.assign(collisions=pd.Series([3, "y", 1, "w"], dtype=object))  # rows 2, 4
    with pytest.raises(UsageError, match=r"^the results: row 2, column 'collisions': 'y' is not"):
        set_values(earlier, ["pucks_home", "collisions"])  # before pucks_home's row 3
    twice = runs.assign(collisions=pd.Series([3, "y", "w", 4], dtype=object))  # one column
    with pytest.raises(UsageError, match=r"^the results: row 2, column 'collisions': 'y' is not"):
        set_values(twice, ["collisions"])


def test_a_long_damaged_cell_is_quoted_in_part_to_keep_the_refusal_one_short_line():
    """A whole damaged CSV line can land in one cell: the refusal quotes no more than 40
    characters of it, its start, marked as cut."""
    damaged = "1.5,2.25,3.125,4.0625," * 10
    runs = pd.DataFrame(
        {"policy": "p", "set": [1, 2], "seed": [5, 6], "run": [1, 1], "pucks_home": [1, damaged]}
    )
    with pytest.raises(UsageError) as refused:
        set_values(runs, ["pucks_home"])
    said = str(refused.value)
    head = "the results: row 2, column 'pucks_home': "
    assert said.startswith(head) and said.endswith(" is not a number")
    quoted = said[len(head) : -len(" is not a number")]
    assert len(quoted) <= 40 and quoted.endswith("...'")
    assert repr(damaged).startswith(quoted[: -len("...'")])
    short = runs.assign(pucks_home=[1, "1.5,2"])  # one that fits is quoted whole
    with pytest.raises(UsageError, match=r": '1\.5,2' is not a number$"):
        set_values(short, ["pucks_home"])
    for length, whole in ((38, True), (39, False)):  # quoted, 40 characters fit, 41 do not
        cell = "x" * length
        with pytest.raises(UsageError) as refused:
            set_values(runs.assign(pucks_home=[1, cell]), ["pucks_home"])
        quoted = str(refused.value)[len(head) : -len(" is not a number")]
        assert (quoted == repr(cell)) == whole and len(quoted) <= 40, quoted


def test_collisions_split_into_robots_and_walls_or_boxes_in_every_run():
    # repulsion off: with it, three robots hardly ever meet
    scenario = ForagingScenario(policy="random", runs=3, steps_per_run=2000, repulsion_mm=0.0)
    runs = simulate_set(scenario, 3).runs
    assert (runs["collisions_robot"] + runs["collisions_wall"]).equals(runs["collisions"])
    assert (runs["collisions_robot"] > 0).all() and (runs["collisions_wall"] > 0).all()


def test_a_confidence_interval_is_students_t_from_two_values_on():
    """tables.confidence_interval: the mean, and the Student-t half-width (n - 1 degrees of
    freedom, the sample's standard deviation); no width below two values."""
    from scipy import stats

    from swarm_forage.experiments.tables import confidence_interval

    values = np.array([3.0, 7.5, 4.0, 9.0, 1.5, 6.0, 2.0, 8.5])
    assert all(math.isnan(x) for x in confidence_interval(values[:0]))
    mean, half = confidence_interval(values[:1])
    assert mean == 3.0 and math.isnan(half)
    for n in range(2, len(values) + 1):
        sample = values[:n]
        mean, half = confidence_interval(sample)
        sd = float(np.std(sample, ddof=1))
        assert mean == pytest.approx(sample.mean())
        assert half == pytest.approx(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)), n
    assert confidence_interval(values, 0.5)[1] < confidence_interval(values)[1]
