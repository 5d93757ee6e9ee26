"""Properties on generated worlds: what must hold for any map, parameters, policy and seed.

Worlds are small random maps (size, walls and boxes, a home, pucks, starts, robots), built as
map text; parameters are drawn from their declared ranges (``PARAMETERS``), so a range that
admits a value the rules cannot handle shows up here. Examples per property: 100 in CI, the
same ones every run (the derandomized ``settings`` profile "ci" in ``conftest.py``); ``pytest
--hypothesis-profile long`` draws 20 times as many at random. A failure found so is to be kept
here as an ``@example`` regression.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from hypothesis import assume, given, note
from hypothesis import strategies as st

from swarm_forage.agents.khepera import Mode
from swarm_forage.agents.policies import PAPER_POLICIES, get_policy
from swarm_forage.model import ForagingModel
from swarm_forage.model.arena import Arena, flood
from swarm_forage.model.check import compare
from swarm_forage.model.declarations import SCENARIO_PARAMS
from swarm_forage.model.layout import register_arena
from swarm_forage.model.params import Param
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from tests.conftest import budget

# what the world strategy decides itself (the rest is drawn from the declarations)
WORLD = ("policy", "world", "map", "robots", "pucks", "puck_placement", "runs", "steps_per_run")


@st.composite
def worlds(draw) -> str:
    """Map text of a small world in which every puck and start can be reached."""
    width, height = draw(st.integers(3, 7)), draw(st.integers(3, 7))
    hw, hh = draw(st.integers(1, 2)), draw(st.integers(1, 2))
    hx, hz = draw(st.integers(0, width - hw)), draw(st.integers(0, height - hh))
    home = np.zeros((width, height), bool)
    home[hx : hx + hw, hz : hz + hh] = True
    density = draw(st.sampled_from([0.0, 0.15, 0.3, 0.45]))
    walls = np.array(
        draw(st.lists(st.floats(0, 1), min_size=width * height, max_size=width * height))
    ).reshape(width, height)
    obstacle = (walls < density) & ~home
    reach = flood(obstacle, np.array([[hx, hz]]))
    floor = [tuple(c) for c in np.argwhere(reach & ~home)]
    assume(floor)
    pucks = draw(st.lists(st.sampled_from(floor), min_size=1, max_size=4, unique=True))
    spare = [c for c in floor if c not in pucks] + [tuple(c) for c in np.argwhere(home)]
    starts = draw(st.lists(st.sampled_from(spare), max_size=3, unique=True))
    grid = np.full((width, height), ".")
    grid[home] = "H"
    grid[obstacle] = "#"
    for c in pucks:
        grid[c] = "P"
    for c in starts:
        grid[c] = "R" if home[c] else "S"
    return "\n".join("".join(grid[:, z]) for z in range(height - 1, -1, -1)) + "\n"


def values(param: Param) -> st.SearchStrategy:
    """Any value of the parameter's declared range (finite floats of any size, ends included)."""
    if param.choices:
        return st.sampled_from(param.choices)
    if param.kind is bool:
        return st.booleans()
    if param.kind is str:  # a name (a world, a map): the world strategy's business
        return st.just(param.default)
    if param.kind is int:
        low = int(param.low) if param.low is not None else -(2**63)
        return st.integers(low, int(param.high) if param.high is not None else low + 50)
    drawn = st.floats(
        param.low,
        param.high,
        exclude_min=param.low_open and param.low is not None,
        exclude_max=param.high_open and param.high is not None,
        allow_nan=False,
        allow_infinity=False,
    )
    return st.none() | drawn if param.optional else drawn


@st.composite
def scenarios(draw, runs: int = 2, steps: int = 40) -> ForagingScenario:
    text = draw(worlds())
    name = "prop-" + hashlib.sha1(text.encode()).hexdigest()[:12]
    register_arena(name, Arena.from_text(text, name=name))
    note(text)
    policy = draw(st.sampled_from(PAPER_POLICIES))
    own = {p.name for p in get_policy(policy).PARAMS}
    params = {
        name: draw(values(p))
        for name, p in PARAMETERS.items()
        if name not in WORLD and (name in own or p in SCENARIO_PARAMS)
    }
    if policy == "fifo-list":
        params["n_min"], params["n0"], params["n_max"] = sorted(
            (params["n_min"], params["n0"], params["n_max"])
        )
        params["n_min"] = min(params["n_min"], 10_000)
    room = int(Arena.from_text(text).region().sum())  # free cells robots can reach
    map_pucks = text.count("P")
    world = {
        "policy": policy,
        "map": name,
        "robots": draw(st.integers(1, max(1, min(4, room - map_pucks)))),
        "pucks": draw(st.integers(1, map_pucks)),
        "puck_placement": draw(st.sampled_from(["fixed", "random"])),
        "runs": runs,
        "steps_per_run": draw(st.integers(1, steps)),
    }
    params["move_steps"] = draw(st.integers(1, min(3, world["steps_per_run"])))
    note(f"{world} {params}")
    try:
        return ForagingScenario(**world, **params)
    except ValueError as err:  # only a world too small for what was asked may be refused
        assert "do not fit" in str(err) and "\n" not in str(err), err
        assume(False)


# --- conservation, bounds, sane numbers, tallies ------------------------------------------------


def check_step(model: ForagingModel) -> None:
    robots = model.robots
    total = model.sim.site.n_pucks
    carried = sum(int(r.carrying) for r in robots)
    assert int(model.puck.sum()) + carried + model.pucks_home == total, "pucks not conserved"
    cells = [tuple(int(v) for v in p) for p in model.positions]
    assert len(set(cells)) == len(cells), "two robots share a cell"
    assert not any(model.obstacle[c] for c in cells), "a robot stands on a wall or box"
    assert cells == [r.cell.coordinate for r in robots]
    assert int((model.occupant >= 0).sum()) == len(cells)
    for r in robots:
        assert r.carrying == (r.mode in (Mode.GRABBING, Mode.HOMING)), "mode disagrees with G"
        assert int(model.sim.swarm.mode[r.index]) == int(r.mode)
    assert np.isfinite(model.q).all(), "a Q-value is not finite"
    assert 0.0 <= model.exploration <= 1.0


@given(scenario=scenarios(), seed=st.integers(0, 2**32))
def test_invariants_hold_at_every_step_of_any_world(scenario, seed):
    model = ForagingModel(scenario=ForagingScenario(rng=seed, **scenario.params()), events=True)
    check_step(model)
    while model.running:
        model.step()
        check_step(model)
    runs = model.runs_frame()
    for kind in ("states", "area"):
        each, cumulative = runs[f"explored_{kind}"], runs[f"explored_{kind}_cumulative"]
        assert each.between(0, 1).all() and cumulative.between(0, 1).all()
        assert (cumulative >= each - 1e-12).all() and cumulative.is_monotonic_increasing
    assert (runs["pucks_home"] <= scenario.pucks).all()
    assert np.isfinite(runs["reward"]).all()
    events = model.events_frame()
    for run in runs.itertuples():
        mine = events[events["run"] == run.run]["kind"].value_counts()
        assert run.collisions == mine.get("collision", 0)
        assert run.pucks_home == mine.get("deposit", 0)
        assert mine.get("deposit", 0) <= mine.get("pickup", 0) <= scenario.pucks
        assert run.steps <= scenario.steps_per_run


@given(scenario=scenarios(runs=3, steps=60), seed=st.integers(0, 2**32))
def test_both_drivers_agree_on_any_world(scenario, seed):
    result = compare(scenario, seed, every=3)
    assert result.identical, result.mismatches


# --- what the generated worlds and ranges say about the declarations -------------------------


@given(scenario=scenarios())
def test_every_generated_world_is_accepted_and_counts_its_reachable_states(scenario):
    from swarm_forage.model.layout import layout

    where = layout(scenario)
    reach = flood(where.arena.obstacle, where.starts)
    assert where.n_cells == int(reach.sum())
    assert where.n_states == int(reach.sum() + (reach & ~where.arena.home).sum())
    assert where.unreachable == int((~where.arena.obstacle & ~reach).sum())
    assert all(reach[x, z] for x, z in where.starts)
    assert all(reach[x, z] for x, z in where.puck_cells)
    assert all(reach[x, z] for x, z in where.floor_cells)


@pytest.mark.parametrize("name", list(PARAMETERS))
def test_every_declared_range_reads_as_a_sentence(name):
    param = PARAMETERS[name]
    if param.kind not in (int, float):
        return
    for bad in (math.inf, -math.inf, math.nan):
        with pytest.raises(ValueError) as err:
            param.check(bad)
        message = str(err.value)
        assert message.startswith(f"{name} = ") and "\n" not in message
        assert "must be" in message and "any finite number" not in message


@budget(300)
@given(name=st.sampled_from(list(PARAMETERS)), text=st.text(max_size=12))
def test_any_text_for_any_parameter_is_accepted_or_refused_in_one_sentence(name, text):
    param = PARAMETERS[name]
    try:
        param.check(param.coerce(text))
    except ValueError as err:
        assert str(err).startswith(name) and "\n" not in str(err)


# --- regressions: what the properties found ------------------------------------------------------


def test_regression_trace_samples_at_run_boundaries_agree():
    """Found by test_both_drivers_agree_on_any_world: with a sample due on the round that ends a
    run, the kernel recorded the positions before the next run's reset, the Mesa model after."""
    scenario = ForagingScenario(
        policy="random", map="second", robots=1, pucks=1, runs=3, steps_per_run=3
    )
    result = compare(scenario, 0, every=3)
    assert result.identical, result.mismatches


def test_regression_robots_and_pucks_are_never_placed_in_a_walled_off_cell(tmp_path):
    """Found by test_invariants_hold_at_every_step_of_any_world: a robot (or puck) the map does
    not place went to the free cell nearest home even inside a walled-off pocket, and the world
    was then refused as boxed in (or its puck unreachable) though there was room elsewhere."""
    text = "......\n.##...\n.#.#..\nHH#...\n"  # (2, 1) is walled off, right beside home
    path = tmp_path / "pocket.txt"
    path.write_text(text)
    model = ForagingModel(map=str(path), robots=4, pucks=3, runs=1, steps_per_run=5, rng=1)
    assert model.where.unreachable == 1
    region = model.arena.region()
    assert all(region[x, z] for x, z in model.where.starts)
    assert all(region[x, z] for x, z in model.where.puck_cells)
    with pytest.raises(ValueError, match="robots = 19 do not fit"):
        ForagingModel(map=str(path), robots=19, pucks=1)


def test_regression_rewards_too_large_for_finite_q_values_are_refused():
    """Found by test_invariants_hold_at_every_step_of_any_world: penalty_home = 1.2e308 (then
    unbounded) made Q-values and the run's reward infinite. Rewards are now within 1e6."""
    with pytest.raises(ValueError, match=r"penalty_home = 1.2e\+308 must be in \[-1000000"):
        ForagingScenario(penalty_home=1.2e308)
    model = ForagingModel(penalty_home=1e6, reward_pickup=-1e6, gamma=0.999999, runs=2, rng=3)
    model.run_set()
    assert np.isfinite(model.q).all() and np.isfinite(model.runs_frame()["reward"]).all()


def test_regression_a_move_longer_than_the_run_is_refused():
    """Found by test_both_drivers_agree_on_any_world: with move_steps > steps_per_run the kernel
    ended every run at once, while the Mesa model played one round past the budget."""
    with pytest.raises(ValueError, match="move_steps = 2 does not fit a run of steps_per_run = 1"):
        ForagingScenario(move_steps=2, steps_per_run=1)
    result = compare(ForagingScenario(move_steps=2, steps_per_run=2, runs=2), 0, every=1)
    assert result.identical and (result.kernel_runs["steps"] == 2).all()
