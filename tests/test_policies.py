"""Each policy's choice distribution against its formula in the paper, and its bookkeeping."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from swarm_forage.agents.policies import (
    PAPER_POLICIES,
    REGISTRY,
    Policy,
    get_policy,
    register,
    unregister,
)
from swarm_forage.agents.policies.adaptive_pursuit import AdaptivePursuit
from swarm_forage.agents.policies.boltzmann import Boltzmann
from swarm_forage.agents.policies.epsilon_greedy import EpsilonGreedy
from swarm_forage.agents.policies.fifo_list import FifoList, remember
from swarm_forage.agents.policies.greedy import Greedy
from swarm_forage.agents.policies.probability_matching import ProbabilityMatching
from swarm_forage.agents.policies.random_search import RandomSearch
from swarm_forage.agents.policies.rmax import RMax
from swarm_forage.agents.policies.simulated_annealing import SimulatedAnnealing
from swarm_forage.model import rules
from swarm_forage.model.params import Param
from swarm_forage.model.state import Learned, Robot
from tests.conftest import Bench

X, Z, G = 5, 5, 0
DRAWS = 40_000
TOL = 0.012  # about 5 standard errors of a frequency estimated from DRAWS draws


class Setup:
    """One robot at (X, Z) on an open 12 x 12 floor, with its policy's state."""

    def __init__(self, policy: type[Policy], **params) -> None:
        self.policy = policy
        self.bench = Bench(12, 12, robots=1, policy=policy.NAME, **params)
        self.bench.place(0, X, Z)
        self.scenario = self.bench.scenario
        self.params = self.bench.params
        swarm = self.bench.sim.swarm
        self.q, self.table, self.memory = swarm.q[0], swarm.table[0], swarm.memory[0]
        policy.start_run(self.me(), self.params)
        self.rng = np.random.default_rng(7)

    def me(self) -> Robot:
        return Robot(0, X, Z, G, self.q, self.table, self.memory, self.bench.sim.swarm.gauge[0])

    def choose(self, t: int = 0) -> int:
        sim = self.bench.sim
        sight = rules.sense(rules.cells(sim.site, sim.floor), X, Z, G)
        return self.policy.choose(self.me(), sight, self.params, t, self.rng)

    def frequencies(self, t: int = 0, draws: int = DRAWS) -> np.ndarray:
        counts = np.bincount([self.choose(t) for _ in range(draws)], minlength=4)
        return counts / draws

    def learn(self, a: int, q_old: float, q_new: float, nx: int, nz: int, ng: int) -> None:
        step = Learned(a, q_old, q_new, nx, nz, ng)
        self.policy.learn(self.me(), step, self.params, self.rng)


def test_registry_has_the_papers_nine_policies():
    assert PAPER_POLICIES == (
        "random",
        "greedy",
        "epsilon-greedy",
        "boltzmann",
        "simulated-annealing",
        "probability-matching",
        "adaptive-pursuit",
        "rmax",
        "fifo-list",
    )
    for name in PAPER_POLICIES:
        assert "eq" in (REGISTRY[name].__doc__ or "").lower() or name == "rmax"
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        get_policy("nope")


def test_random_is_uniform():
    s = Setup(RandomSearch)
    s.q[X, Z, G] = [9.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(s.frequencies(), 0.25, atol=TOL)


def test_greedy_takes_the_best_and_breaks_ties_uniformly():
    s = Setup(Greedy)
    s.q[X, Z, G] = [1.0, 3.0, 2.0, -1.0]
    assert {s.choose() for _ in range(200)} == {1}
    s.q[X, Z, G] = [3.0, 3.0, 2.0, 3.0]
    np.testing.assert_allclose(s.frequencies(), [1 / 3, 1 / 3, 0, 1 / 3], atol=TOL)


def test_epsilon_greedy_explores_with_probability_epsilon():
    s = Setup(EpsilonGreedy, epsilon=0.2)
    s.q[X, Z, G] = [0.0, 0.0, 5.0, 0.0]
    expected = np.full(4, 0.2 / 4)
    expected[2] += 0.8
    np.testing.assert_allclose(s.frequencies(), expected, atol=TOL)


@pytest.mark.parametrize("t", [0, 300, 5000])
def test_boltzmann_probabilities_follow_eqs_4_to_6(t):
    s = Setup(Boltzmann, t_max=500.0, decay=0.009)
    q = np.array([1.0, 4.0, 0.0, -2.0]) * 50
    s.q[X, Z, G] = q
    temp = 500.0 * math.exp(-0.009 * t) + 1.0
    expected = np.exp(q / temp) / np.exp(q / temp).sum()
    np.testing.assert_allclose(s.frequencies(t), expected, atol=TOL)


def test_simulated_annealing_follows_the_metropolis_criterion():
    s = Setup(SimulatedAnnealing, t_max=2.0, decay=0.0)
    q = np.array([0.0, 2.0, 1.0, -1.0])
    s.q[X, Z, G] = q
    temp = 2.0 + 1.0
    accept = np.minimum(1.0, np.exp((q - q.max()) / temp))
    expected = accept / 4
    expected[1] = 0.25 + ((1 - accept) / 4).sum()
    np.testing.assert_allclose(s.frequencies(), expected, atol=TOL)


def test_probability_matching_with_negative_q_stays_within_pmin_pmax():
    s = Setup(ProbabilityMatching, p_min=0.1, gamma=0.9)
    floor = -2.0 / (1 - 0.9)  # collision (-1) plus carry or home penalty (-1), discounted
    assert s.params.floor == pytest.approx(floor)
    q = np.array([-5.0, -1.0, 3.0, 0.0])
    s.q[X, Z, G] = q
    w = q - floor
    expected = 0.1 + (1 - 4 * 0.1) * w / w.sum()
    freq = s.frequencies()
    np.testing.assert_allclose(freq, expected, atol=TOL)
    # At the extremes the probabilities reach exactly Pmin and Pmax = 1 - (K-1) Pmin.
    s.q[X, Z, G] = [floor, floor, floor, 100.0]
    np.testing.assert_allclose(s.frequencies(), [0.1, 0.1, 0.1, 0.7], atol=TOL)
    # No information (all Q at the floor): uniform.
    s.q[X, Z, G] = floor
    np.testing.assert_allclose(s.frequencies(), 0.25, atol=TOL)


def test_adaptive_pursuit_moves_probabilities_by_eqs_11_and_12():
    s = Setup(AdaptivePursuit, p_min=0.1, alpha=0.1)
    assert s.params.beta == pytest.approx(0.1)  # beta defaults to alpha
    np.testing.assert_allclose(s.table[X, Z, G], 0.25)
    s.q[X, Z, G] = [0.0, 0.0, 1.0, 0.0]
    s.learn(2, 0.0, 1.0, X + 1, Z, G)
    p = s.table[X, Z, G]
    np.testing.assert_allclose(p[2], 0.25 + 0.1 * (0.7 - 0.25))
    np.testing.assert_allclose(p[[0, 1, 3]], 0.25 + 0.1 * (0.1 - 0.25))
    assert p.sum() == pytest.approx(1.0)
    for _ in range(400):
        s.learn(2, 0.0, 1.0, X + 1, Z, G)
    np.testing.assert_allclose(s.table[X, Z, G], [0.1, 0.1, 0.7, 0.1], atol=1e-9)
    np.testing.assert_allclose(s.frequencies(), [0.1, 0.1, 0.7, 0.1], atol=TOL)
    assert Setup(AdaptivePursuit, beta=0.5).params.beta == 0.5


def test_rmax_is_optimistic_and_prefers_unvisited_pairs():
    s = Setup(RMax, rmax_c=5, rmax_value=100.0, epsilon=0.2)
    assert np.all(s.q == 100.0)
    s.table[X, Z, G] = [5, 5, 2, 5]
    assert {s.choose() for _ in range(200)} == {2}
    s.table[X, Z, G] = [0, 5, 4, 5]
    np.testing.assert_allclose(s.frequencies(), [0.5, 0, 0.5, 0], atol=TOL)
    s.table[X, Z, G] = 5  # all known: epsilon-greedy
    s.q[X, Z, G] = [100.0, 90.0, 80.0, 70.0]
    np.testing.assert_allclose(s.frequencies(), [0.85, 0.05, 0.05, 0.05], atol=TOL)
    s.learn(3, 0.0, 0.0, X - 1, Z, G)
    assert s.table[X, Z, G, 3] == 6


def target(a: int) -> tuple[int, int, int]:
    return X + rules.DX[a], Z + rules.DZ[a], G


def test_fifo_list_skips_listed_states_and_falls_back_to_greedy():
    s = Setup(FifoList)
    s.q[X, Z, G] = [4.0, 1.0, 3.0, 2.0]  # NORTH best, then EAST
    assert s.choose() == rules.NORTH
    remember(s.memory, *target(rules.NORTH))
    assert {s.choose() for _ in range(100)} == {rules.EAST}
    remember(s.memory, *target(rules.EAST))
    assert {s.choose() for _ in range(100)} == {rules.WEST}
    remember(s.memory, *target(rules.WEST))
    remember(s.memory, *target(rules.SOUTH))
    assert {s.choose() for _ in range(100)} == {rules.NORTH}  # all listed: greedy over all
    assert FifoList.listed_states(s.memory)[0] == target(rules.SOUTH)


def test_fifo_list_masks_exactly_the_listed_actions_each_alone():
    """FIFO-list's tabu mask: each action's resulting state, listed alone, masks that action
    and no other (the next best is chosen, whichever action it is)."""
    for listed in (rules.NORTH, rules.SOUTH, rules.EAST, rules.WEST):
        s = Setup(FifoList)
        values = np.array([1.0, 2.0, 3.0, 4.0])
        values[listed], values[(listed + 1) % 4] = 9.0, 8.0  # listed best, the next after
        s.q[X, Z, G] = values
        assert s.choose() == listed
        remember(s.memory, *target(listed))
        assert {s.choose() for _ in range(20)} == {(listed + 1) % 4}, listed


def test_fifo_list_treats_a_blocked_move_as_staying_put():
    s = Setup(FifoList)
    s.q[X, Z, G] = [4.0, 1.0, 3.0, 2.0]
    s.bench.obstacle[target(rules.NORTH)[:2]] = True
    assert s.choose() == rules.NORTH  # colliding keeps the robot at (X, Z): not listed yet
    remember(s.memory, X, Z, G)
    assert {s.choose() for _ in range(100)} == {rules.EAST}


def test_fifo_list_size_follows_eq_14_within_bounds():
    s = Setup(FifoList, n0=7, n_min=2, n_max=15)
    assert s.memory[0] == 7
    s.learn(0, 0.0, 1.0, *target(0))  # Q rose: exploit more
    assert s.memory[0] == 6
    s.learn(0, 1.0, 1.0, *target(0))  # unchanged
    assert s.memory[0] == 6
    learned = float(np.mean([0.5, 1.5]))  # unchanged again, a value computed as a Q update's is
    s.learn(0, 1.0, learned, *target(0))
    assert s.memory[0] == 6
    s.learn(0, 1.0, 0.5, *target(0))  # Q fell: explore more
    assert s.memory[0] == 7
    for _ in range(30):
        s.learn(0, 1.0, 0.0, *target(0))
    assert s.memory[0] == 15
    for _ in range(30):
        s.learn(0, 0.0, 1.0, *target(0))
    assert s.memory[0] == 2


def test_fifo_list_holds_only_the_last_n_states():
    s = Setup(FifoList, n0=2, n_min=2, n_max=4)
    states = [(1, 1, 0), (2, 1, 0), (3, 1, 0), (4, 1, 0), (5, 1, 1)]
    for state in states:
        remember(s.memory, *state)
    assert FifoList.listed_states(s.memory) == [(5, 1, 1), (4, 1, 0)]
    s.memory[0] = 4  # a longer list reaches back to older states, oldest leave first
    assert FifoList.listed_states(s.memory) == states[::-1][:4]
    FifoList.start_run(s.me(), s.params)
    assert FifoList.listed_states(s.memory) == [] and s.memory[0] == 2


def test_a_tenth_policy_registers_without_touching_the_model():
    from swarm_forage.model.check import check_policy
    from swarm_forage.model.jit import rule

    @register
    class AlwaysEast(Policy):
        """A test policy: always EAST."""

        NAME = "always-east"

        @staticmethod
        @rule
        def choose(me, sight, params, t, rng):
            return 2

    try:
        (result,) = check_policy("always-east", settings={"one": {"runs": 1, "steps_per_run": 40}})
        assert result.identical
        assert result.mesa_runs["collisions"].iloc[0] > 0  # it runs into the east wall
    finally:
        unregister("always-east")


def policy_of(**attributes):
    """A policy class that always goes NORTH, its declarations ``attributes`` (NAME "bad")."""
    from swarm_forage.model.jit import rule

    @rule
    def choose(me, sight, params, t, rng):
        return 0

    namespace = {"NAME": "bad", "choose": staticmethod(choose), **attributes}
    return type("Bad", (Policy,), namespace)


@pytest.mark.parametrize(
    ("attributes", "message"),
    [
        ({"NAME": ""}, "has no NAME"),
        ({"choose": staticmethod(lambda me, sight, params, t, rng: 0)}, "must be a compiled rule"),
        ({"CAPABILITIES": frozenset({"telepathy"})}, "unknown capability 'telepathy'"),
        ({"CAPABILITIES": frozenset({"tabu-list"})}, "tabu-list capability but no listed_states"),
        ({"PARAMS": ("epsilon",)}, "must hold Param declarations"),
        ({"PARAMS": (Param("alpha", float, 0.5, "a", "a"),)}, "is a scenario parameter already"),
        (
            {"PARAMS": (Param("epsilon", float, 0.5, "e", "another epsilon"),)},
            "declares 'epsilon' unlike another policy does",
        ),
        (
            {"PARAMS": (Param("zeal", float, 0.5, "z", "z"), Param("zeal", float, 0.5, "z", "z"))},
            "declares 'zeal' twice",
        ),
    ],
)
def test_register_refuses_inconsistent_declarations(attributes, message):
    with pytest.raises(ValueError, match=message):
        register(policy_of(**attributes))
    assert "bad" not in REGISTRY


def test_the_papers_policies_cannot_be_unregistered():
    """``unregister`` forgets only policies of your own: the nine stay, whatever code asks."""
    for name in PAPER_POLICIES:
        with pytest.raises(ValueError, match=f"'{name}' is one of the paper's policies"):
            unregister(name)
        assert name in REGISTRY


@pytest.mark.parametrize("thing", [type("Loose", (), {"NAME": "loose"}), "greedy", len])
def test_register_refuses_what_is_not_a_policy_class(thing):
    """A class that does not derive from Policy, or no class at all: one sentence saying so."""
    with pytest.raises(ValueError, match=r"is not a subclass of swarm_forage\.agents\.policies"):
        register(thing)
    assert "loose" not in REGISTRY


def test_a_wrong_rule_signature_is_refused():
    from swarm_forage.model.jit import rule

    @rule
    def choose(q, x, z, g, table, memory, params, t, obstacle, home, puck, occupant, rng):
        return 0

    with pytest.raises(ValueError, match="choose takes 13 arguments, not 5"):
        register(policy_of(choose=staticmethod(choose)))


def test_params_are_named_records_of_the_declared_values():
    from swarm_forage.model.scenario import ForagingScenario

    scenario = ForagingScenario(policy="rmax", rmax_c=3, epsilon=0.3)
    params = RMax.pack(scenario)
    assert params._fields == ("rmax_c", "rmax_value", "epsilon")
    assert (params.rmax_c, params.rmax_value, params.epsilon) == (3, 100.0, 0.3)
    assert type(params.rmax_c) is int
    assert FifoList.pack(ForagingScenario())._fields == ("n0", "n_min", "n_max")


_CLASH = """
import sys
if sys.argv[1] == "scenario-first":
    import swarm_forage.model.scenario
from swarm_forage.agents.policies import Policy, register
from swarm_forage.model.jit import rule
from swarm_forage.model.params import Param

@rule
def choose(me, sight, params, t, rng):
    return 0

class Clash(Policy):
    NAME = "clash"
    PARAMS = (Param("alpha", float, 0.5, "a", "a policy's own alpha"),)
    choose = staticmethod(choose)

try:
    register(Clash)
except ValueError as err:
    print("refused:", err)
from swarm_forage.model.scenario import ForagingScenario
print("alpha:", ForagingScenario().alpha)
"""


@pytest.mark.parametrize("order", ["registry-first", "scenario-first"])
def test_a_policy_parameter_named_like_the_scenarios_is_refused_in_either_import_order(
    order, tmp_path
):
    # a fresh interpreter: here the scenario is imported already, which hid the bug
    script = tmp_path / "clash.py"  # a file, so that numba can cache the rule
    script.write_text(_CLASH)
    result = subprocess.run(
        [sys.executable, str(script), order], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert "refused: policy 'clash': 'alpha' is a scenario parameter already" in result.stdout
    assert "alpha: 0.1" in result.stdout  # the scenario's own default, not the policy's 0.5


# --- the paper's nine share one compiled engine ---------------------------------------------


def test_the_paper_policies_share_one_compiled_engine_and_an_own_policy_has_its_own():
    from swarm_forage.model.engine import engine
    from swarm_forage.model.scenario import ForagingScenario

    shared = {id(engine(name).advance) for name in PAPER_POLICIES}
    assert len(shared) == 1

    class OwnGreedy(Greedy):
        NAME = "own-greedy"

    assert id(engine(OwnGreedy).advance) not in shared
    assert engine(OwnGreedy).pack(ForagingScenario()) == Greedy.Params()


@pytest.mark.parametrize("name", PAPER_POLICIES)
def test_the_shared_engine_runs_each_paper_policy_on_its_own_rules_and_parameters(name):
    """For each of the nine, the shared engine's choose, learn and starts of a set and a run do
    exactly what the policy's own rules do, with its own parameter values, draw for draw."""
    from swarm_forage.model.state import CLOCK_SLOTS, Move

    policy = get_policy(name)
    bench = Bench(6, 6, robots=2, policy=name, epsilon=0.3, decay=0.5)
    engine, shared, sim = bench.engine, bench.params, bench.sim
    own = policy.pack(bench.scenario)
    assert shared.policy == PAPER_POLICIES.index(name)
    assert shared.senses == ("senses" in policy.CAPABILITIES)
    assert {f: getattr(shared, f) for f in own._fields} == own._asdict()

    swarm, noise = sim.swarm, np.random.default_rng(7)
    # the set's start: the engine's on the set, the policy's on a copy of each robot's arrays
    q, table, memory = swarm.q.copy(), swarm.table.copy(), swarm.memory.copy()
    engine.start_set(sim, shared)
    for i in range(2):
        policy.start_set(Robot(i, 0, 0, 0, q[i], table[i], memory[i], np.zeros(2)), own)
    assert np.array_equal(q, swarm.q) and np.array_equal(table, swarm.table)
    assert np.array_equal(memory, swarm.memory)
    engine.start_run(sim, shared, np.random.default_rng(0))  # the world reset, then the policy's
    for i in range(2):
        policy.start_run(Robot(i, 0, 0, 0, q[i], table[i], memory[i], np.zeros(2)), own)
    assert np.array_equal(memory, swarm.memory)

    clock = np.zeros(CLOCK_SLOTS, np.int64)
    clock[rules.SET_STEP] = clock[rules.RUN_STEP] = 40
    t = rules.policy_clock(clock, sim.protocol)
    sight = rules.sense(rules.cells(sim.site, sim.floor), 2, 3, 0)
    seen = sight if "senses" in policy.CAPABILITIES else rules.unsensed(2, 3, 0, sight.free)
    for draw in range(30):
        swarm.q[0] = noise.normal(size=swarm.q[0].shape)
        swarm.table[0] = noise.uniform(0.1, 1.0, size=swarm.table[0].shape)
        me = Robot(0, 2, 3, 0, swarm.q[0], swarm.table[0], swarm.memory[0], swarm.gauge[0])
        mine = Robot(0, 2, 3, 0, *(a.copy() for a in me[4:]))
        got = engine.choose(me, sight, clock, sim.protocol, shared, np.random.default_rng(draw))
        assert got == policy.choose(mine, seen, own, t, np.random.default_rng(draw))
        move = Move(got, False, rules.MOVED, -1.0, 2, 3, 0, 2 + rules.DX[got], 3 + rules.DZ[got], 0)
        engine.learn(me, move, sim.physics, shared, np.random.default_rng(draw))
        old, new = rules.q_update(mine, move, sim.physics)
        step = Learned(move.a, old, new, move.nx, move.nz, move.ng)
        policy.learn(mine, step, own, np.random.default_rng(draw))
        assert all(np.array_equal(a, b) for a, b in zip(me[4:], mine[4:], strict=True))


def test_a_paper_policy_on_its_own_engine_runs_the_set_the_shared_engine_runs(monkeypatch):
    """``SWARM_FORAGE_ENGINES=per-policy`` compiles FIFO-list alone (the last of the nine in
    the shared engine's tree, the one that senses); the set is the same to the last number."""
    from swarm_forage.model.engine import engine
    from swarm_forage.model.kernel import simulate_set
    from swarm_forage.model.scenario import ForagingScenario

    scenario = ForagingScenario(policy="fifo-list", runs=3, steps_per_run=2_000)
    shared = simulate_set(scenario, 11, trace_every=5, events=True)
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "per-policy")
    assert engine("fifo-list").pack(scenario) == FifoList.pack(scenario)
    own = simulate_set(scenario, 11, trace_every=5, events=True)
    assert own.runs.equals(shared.runs) and own.events.equals(shared.events)
    assert np.array_equal(own.trace, shared.trace) and np.array_equal(own.q, shared.q)
    assert np.array_equal(own.memory, shared.memory)
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "fastest")
    refused = "SWARM_FORAGE_ENGINES='fastest' is not one of tiered, shared, per-policy"
    with pytest.raises(ValueError, match=refused):
        engine("fifo-list")


def test_fifo_lists_sizes_may_start_and_shrink_to_nothing():
    """FIFO-list's N0 and N min are declared from 0: a list that starts empty (N0 = 0) and may
    stay so is a scenario; a negative size is refused."""
    from swarm_forage.model.scenario import ForagingScenario

    scenario = ForagingScenario(policy="fifo-list", n0=0, n_min=0, runs=1, steps_per_run=50)
    assert (scenario.n0, scenario.n_min) == (0, 0)
    with pytest.raises(ValueError, match="n0"):
        ForagingScenario(policy="fifo-list", n0=-1, n_min=0)
