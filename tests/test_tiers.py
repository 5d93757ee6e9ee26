"""``SWARM_FORAGE_ENGINES=tiered``, the default: the kernel runs a paper policy's own engine
once numba's cache holds it, the shared engine until then, and ``forage`` compiles the own ones
in the background (``experiments.tiers``). The suite itself runs ``shared`` (conftest)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from swarm_forage.agents.policies import PAPER_POLICIES
from swarm_forage.experiments import protocol, tiers
from swarm_forage.model import engine as engines
from swarm_forage.model import jit
from swarm_forage.model.engine import engine, kernel_engine, own_kernel_engine
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import readings

FREE = {"available_actions": "free"}  # readings no other test compiles an own engine for


@pytest.fixture
def tiered(monkeypatch):
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "tiered")
    monkeypatch.setattr(tiers, "_HANDED", set())  # what this process has started already


def kinds(scenarios: list[ForagingScenario]) -> list[tuple]:
    """Each scenario's policy and readings R4-R6: what an own engine is compiled for."""
    return [tiers._kind(s) for s in scenarios]


def unlocked(kind: tuple) -> bool:
    """Could a process take ``kind``'s lock now (no other holds it)?"""
    held = tiers._hold(kind)
    if held is not None:
        held.close()
    return held is not None


def cached_when(monkeypatch, held: set) -> None:
    """numba's cache holds exactly the advance dispatchers in ``held`` (no file is read)."""
    answer = lambda dispatcher: dispatcher in held  # noqa: E731
    monkeypatch.setattr(engines, "on_disk", answer)
    monkeypatch.setattr(jit, "on_disk", answer)


def test_the_kernel_runs_a_policys_own_engine_once_the_cache_holds_it(tiered, monkeypatch):
    """Not cached: the shared engine, which the Mesa model runs too. Cached: the policy's own,
    for these readings only. ``shared`` and ``per-policy`` do not ask the cache."""
    greedy = readings(ForagingScenario(policy="greedy"))
    free = readings(ForagingScenario(policy="greedy", **FREE))
    own = own_kernel_engine("greedy", greedy)
    assert own is not engine("greedy") and own.advance is not engine("greedy").advance
    cached_when(monkeypatch, set())
    assert kernel_engine("greedy", greedy) is engine("greedy")
    cached_when(monkeypatch, {own.advance})
    assert kernel_engine("greedy", greedy) is own
    assert kernel_engine("greedy", free) is engine("greedy")  # another kind, not cached
    assert kernel_engine("random", greedy) is engine("random")
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "shared")
    assert kernel_engine("greedy", greedy) is engine("greedy")
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "per-policy")
    cached_when(monkeypatch, set())
    assert kernel_engine("greedy", greedy) is own


def test_warm_up_compiles_the_shared_engine_then_hands_the_own_engines_to_the_background(
    tiered, monkeypatch, capsys
):
    """One background process for all of a warm-up's kinds (a policy and its readings),
    started after the shared compile, at idle priority, in a process group of its own, asked to
    compile each kind once; a kind already handed over or cached is not asked again, and the
    Mesa model's warm-up and the ``shared`` choice start nothing."""
    started, compiles, locked = [], [], []

    def start(argv, **how):  # the process is not started; what launch holds meanwhile is seen
        started.append((argv, how))
        handed = json.loads(argv[3])
        locked.extend(unlocked(tuple(v for f, v in k.items() if f != tiers.LOCK)) for k in handed)

    monkeypatch.setattr(tiers.subprocess, "Popen", start)
    monkeypatch.setattr(protocol, "compiled", lambda item, engine="kernel": False)
    monkeypatch.setattr(protocol, "_tiny_set", lambda tiny, engine: compiles.append(engine))
    cached_when(monkeypatch, set())
    free = ForagingScenario(policy="greedy", **FREE)
    protocol.warm_up(["greedy", free, "greedy", "rmax"], say=True)
    assert compiles == ["kernel"]  # the shared engine, once for all
    ((argv, how),) = started
    assert argv[:3] == [sys.executable, "-m", "swarm_forage.experiments.tiers"]
    assert tiers.NOW not in argv
    kinds = json.loads(argv[3])
    assert [(k["policy"], k["available_actions"]) for k in kinds] == [
        ("greedy", "all"),
        ("greedy", "free"),
        ("rmax", "all"),
    ]
    assert how["process_group"] == 0 and how["stdin"] == tiers.subprocess.DEVNULL
    # each kind's lock, taken for the process and handed to it (let go of here afterwards)
    assert how["pass_fds"] == [k[tiers.LOCK] for k in kinds] and len(set(how["pass_fds"])) == 3
    assert locked == [False, False, False]
    assert all(unlocked(tiers._kind(protocol._tiny(s))) for s in ("greedy", free, "rmax"))
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("compiling the kernel code of the paper's nine policies")
    assert lines[1].startswith(
        "compiling the faster kernel code of greedy, greedy (available_actions=free), rmax "
        "in the background"
    )
    protocol.warm_up(["greedy", "random"], say=True)  # greedy was handed over already
    assert [k["policy"] for k in json.loads(started[-1][0][3])] == ["random"]
    own = own_kernel_engine("boltzmann", readings(ForagingScenario(policy="boltzmann")))
    cached_when(monkeypatch, {own.advance})
    protocol.warm_up(["boltzmann"])
    protocol.warm_up(["epsilon-greedy"], "mesa")
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "shared")
    protocol.warm_up(["probability-matching"])
    assert len(started) == 2


def test_the_log_is_appended_to_and_started_afresh_past_its_size(tiered, monkeypatch, tmp_path):
    """Each background process appends to ``tiers.log`` in the cache folder (here a folder of
    the test's own), and the first one after it has grown past ``LOG_BYTES`` starts it anew."""
    logs = []
    monkeypatch.setattr(jit, "lock_dir", lambda: tmp_path)
    monkeypatch.setattr(tiers.subprocess, "Popen", lambda argv, **how: logs.append(how["stdout"]))
    cached_when(monkeypatch, set())
    log = tmp_path / tiers.LOG
    log.write_text("2026-12-24 compiled the kernel code of policy greedy\n")
    tiers.launch(["greedy"])
    assert logs[-1].name == str(log) and log.read_text().endswith("policy greedy\n")
    log.write_text("x" * tiers.LOG_BYTES)
    tiers.launch(["rmax"])
    assert logs[-1].name == str(log) and log.read_text() == ""
    assert any(tmp_path.glob("tier-*.lock"))  # the locks are taken there too


def test_a_kind_another_process_is_compiling_is_left_to_it(tiered, monkeypatch):
    """The lock of a kind's own engine: held elsewhere (here, another open file of this
    process), that kind is neither handed to a background process nor compiled by one."""
    compiles = []
    monkeypatch.setattr(tiers, "run_one_step", lambda tiny, engine: compiles.append(tiny.policy))
    cached_when(monkeypatch, set())
    mine = ForagingScenario(policy="adaptive-pursuit", runs=1, steps_per_run=1, **FREE)
    fields = tiers.kind_fields(mine)
    with tiers._turn(tiers._kind(mine)) as taken:
        assert taken
        left = tiers.pending([mine, "adaptive-pursuit"])
        assert kinds(left) == kinds([protocol._tiny("adaptive-pursuit")])
        assert list(tiers.compile_kinds([fields])) == []
    assert kinds(tiers.pending([mine])) == kinds([mine])
    assert list(tiers.compile_kinds([fields])) == [
        "compiled the kernel code of policy adaptive-pursuit (available_actions=free)"
    ]
    assert compiles == ["adaptive-pursuit"]


def test_the_background_process_fills_the_cache_and_the_kernel_then_runs_the_own_engine(
    tiered,
):
    """For real: the own engine's cache entry removed, ``launch`` starts the process (at the
    usual priority: the suite keeps both CPUs busy), which holds the kind's lock from the
    start (so no other command starts it again), compiles it into numba's cache, logs it and
    lets go; the kernel then runs it, and the set is the shared engine's to the last number."""
    scenario = ForagingScenario(policy="epsilon-greedy", runs=2, steps_per_run=800, **FREE)
    own = own_kernel_engine("epsilon-greedy", readings(scenario))
    Path(own.advance._cache._cache_file._index_path).unlink(missing_ok=True)
    assert jit.on_disk(own.advance) is False
    assert kernel_engine("epsilon-greedy", readings(scenario)) is engine("epsilon-greedy")
    shared = simulate_set(scenario, 5, trace_every=7, events=True)
    assert kinds(tiers.launch([scenario], idle=False)) == kinds([scenario])
    kind = tiers._kind(protocol._tiny(scenario))
    assert not unlocked(kind) and tiers.pending([scenario]) == []  # its lock is the process's
    deadline = time.monotonic() + 600
    while not (jit.on_disk(own.advance) and unlocked(kind)) and time.monotonic() < deadline:
        time.sleep(0.5)
    log = (jit.lock_dir() / tiers.LOG).read_text()
    assert jit.on_disk(own.advance) and unlocked(kind), log
    assert "compiled the kernel code of policy epsilon-greedy (available_actions=free)" in log
    assert kernel_engine("epsilon-greedy", readings(scenario)) is own
    ran = simulate_set(scenario, 5, trace_every=7, events=True)
    assert ran.runs.equals(shared.runs) and ran.events.equals(shared.events)
    assert np.array_equal(ran.trace, shared.trace) and np.array_equal(ran.q, shared.q)


@pytest.mark.skipif(
    settings.get_current_profile_name() != "long",
    reason="the long profile's (nine compiles of about 5 s); make test runs greedy's and "
    "FIFO-list's (test_equivalence, test_policies) and epsilon-greedy's (above)",
)
@pytest.mark.parametrize("policy", PAPER_POLICIES)
def test_each_paper_policys_own_kernel_engine_runs_the_shared_engines_set(monkeypatch, policy):
    """What ``tiered`` switches to is, for every one of the nine, the same set."""
    scenario = ForagingScenario(policy=policy, runs=3, steps_per_run=2_000)
    shared = simulate_set(scenario, 3, trace_every=9, events=True)
    monkeypatch.setenv("SWARM_FORAGE_ENGINES", "per-policy")
    own = simulate_set(scenario, 3, trace_every=9, events=True)
    assert own.runs.equals(shared.runs) and own.events.equals(shared.events)
    assert np.array_equal(own.trace, shared.trace) and np.array_equal(own.q, shared.q)
