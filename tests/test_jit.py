"""The rulebook's compiled code indexes as C does (``model.jit._index_as_c``), and safely so."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import settings
from numba.np import arrayobj

from swarm_forage.agents.policies import register, unregister
from swarm_forage.model import rules
from swarm_forage.model.engine import engine
from swarm_forage.model.jit import PLAIN_PYTHON, indexes_as_c, rule
from swarm_forage.model.metrics import Metric, register_metric, unregister_metric
from swarm_forage.model.state import REPULSIONS
from tests.test_policies import policy_of

pytestmark = pytest.mark.skipif(PLAIN_PYTHON, reason="plain Python indexes as Python does")

ROOT = Path(__file__).resolve().parent.parent


@rule
def at(values, i):
    """``values[i]``, compiled from outside the rulebook: it indexes as Python does."""
    return values[i]


@rule
def repulsions(sim):
    return float(sim.floor.tally[REPULSIONS])


def test_the_paper_engine_indexes_as_c_and_a_policy_of_your_own_does_not() -> None:
    assert arrayobj.fix_integer_index._as_c  # installed in this numba
    paper = engine("greedy")
    for name in ("advance", "robot_step", "choose", "decide", "learn", "close_run"):
        assert indexes_as_c(getattr(paper, name)), name
    assert indexes_as_c(rules.max_q)
    assert not indexes_as_c(at)

    # a policy of your own (always NORTH), inlined into its engine's step
    register(policy_of(NAME="northward-c-index"))
    try:
        own = engine("northward-c-index")
        # its choose is inlined into every rule it is bound into: all of them index as Python
        for name in ("advance", "robot_step", "choose", "decide"):
            assert not indexes_as_c(getattr(own, name)), name
    finally:
        unregister("northward-c-index")


def test_a_metric_of_your_own_indexes_as_python_and_leaves_the_engine_as_c() -> None:
    """A metric's rule is called, not inlined: only it indexes as Python does."""
    register_metric(Metric("repulsions_c_index", repulsions, "repulsions", "moves repelled"))
    try:
        own = engine("greedy")
        assert indexes_as_c(own.advance) and indexes_as_c(own.robot_step)
        assert not indexes_as_c(repulsions)
    finally:
        unregister_metric("repulsions_c_index")


# Run with numba's bounds checks on (a fresh cache: the cached code has none). A negative index
# is then an IndexError in code that indexes as C does, and the last element in code that
# indexes as Python does; so the protocols below would fail if the rulebook ever counted from
# the end, which without the checks would read outside an array.
BOUNDS_CHECKED = textwrap.dedent(
    """
    import numpy as np
    from swarm_forage.model import rules
    from swarm_forage.model.kernel import simulate_set
    from swarm_forage.model.model import ForagingModel
    from swarm_forage.model.scenario import ForagingScenario
    from swarm_forage.agents.policies import PAPER_POLICIES
    from swarm_forage.envs.policy_agent import play_set
    from tests.test_jit import at

    q = np.arange(2 * 2 * 2 * 4, dtype=np.float64).reshape(2, 2, 2, 4)
    assert at(np.arange(3), -1) == 2  # outside the rulebook: Python's indexing
    try:
        rules.max_q(q, -1, 0, 0)
    except IndexError:
        pass
    else:
        raise SystemExit("a negative index passed the bounds check in the rulebook")
    short = {"runs": 2, "steps_per_run": 400}
    variants = [
        {},
        {"map": "second"},
        {"world": "calibrated"},
        {"puck_placement": "random"},
        {"repulsion_scope": "searching", "repulsion_learning": "skipped"},
        {"available_actions": "free", "reward_timing": "grabbing-deposit"},
    ]
    for policy in PAPER_POLICIES:
        for extra in variants:
            simulate_set(ForagingScenario(policy=policy, **short, **extra), 7)
        # the event log and the trace; a swarm whose repulsion scans cells, not robots
        simulate_set(ForagingScenario(policy=policy, **short), 7, trace_every=5, events=True)
        simulate_set(ForagingScenario(policy=policy, robots=30, runs=1, steps_per_run=200), 7)
        for extra in (variants[0], variants[-1], variants[-2]):
            mesa = ForagingScenario(policy=policy, runs=1, steps_per_run=60, **extra)
            ForagingModel(scenario=mesa).run_set()
        # the envs' learners call the policy's rules from Python, robot by robot
        play_set(policy, 3, runs=1, steps_per_run=60)
    print("ok")
    """
)


@pytest.mark.parametrize(
    "engines",
    [
        # the shared engine, which a first use runs
        "shared",
        # the policies' own kernel engines (the kernel's once warm, SWARM_FORAGE_ENGINES=tiered):
        # the same rules bound otherwise, at a compile for each policy and set of readings
        pytest.param(
            "per-policy",
            marks=pytest.mark.skipif(
                settings.get_current_profile_name() != "long",
                reason="the long profile's (some 30 compiles of about 5 s)",
            ),
        ),
    ],
)
def test_the_rulebook_never_indexes_from_the_end(tmp_path: Path, engines: str) -> None:
    env = {
        **os.environ,
        "SWARM_FORAGE_ENGINES": engines,
        "NUMBA_BOUNDSCHECK": "1",
        "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
        "PYTHONPATH": str(ROOT),
    }
    done = subprocess.run(
        [sys.executable, "-c", BOUNDS_CHECKED],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().endswith("ok")
