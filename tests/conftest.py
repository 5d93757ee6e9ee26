"""Shared fixtures: small hand-built worlds for calling the compiled rules directly."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest

# The suite runs the shared engine unless a test says otherwise: by default (``tiered``) the
# kernel would run a policy's own engine wherever an earlier test had left one in the cache,
# and ``forage`` would start background compiles beside the tests. The tests of ``tiered``
# set it themselves (tests/test_tiers.py); the engines it picks between are proved identical.
os.environ.setdefault("SWARM_FORAGE_ENGINES", "shared")

from swarm_forage.model.arena import Arena
from swarm_forage.model.engine import BEGIN_SET, MEASURE, TURN, as_move, output
from swarm_forage.model.fastcall import rng_handle
from swarm_forage.model.layout import Layout
from swarm_forage.model.metrics import metric_names
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import set_up
from swarm_forage.model.state import Move, Sim


class Bench:
    """A blank open arena's ``Sim`` for hand-placed robots, and one policy's compiled rules.

    ``obstacle``, ``home``, ``puck``, ``occupant``, ``pos``, ``visited`` and ``tally`` are the
    record's own arrays: change them in place to set a situation up.
    """

    def __init__(
        self,
        width: int = 12,
        height: int = 12,
        robots: int = 1,
        policy: str = "greedy",
        events: int = 0,
        **params,
    ) -> None:
        self.scenario = ForagingScenario(policy=policy, robots=robots, **params)
        shape = (width, height)
        arena = Arena(
            "bench",
            np.zeros(shape, bool),
            np.zeros(shape, bool),
            np.zeros((0, 2), np.int64),
            np.zeros((0, 2), np.int64),
        )
        floor_cells = np.argwhere(np.ones(shape, bool)).astype(np.int64)
        starts = np.zeros((robots, 2), dtype=np.int64)
        layout = Layout(arena, starts, np.zeros((0, 2), np.int64), floor_cells, 1)
        opened = set_up(self.scenario, events=events > 0, log_rows=events, where=layout)
        self.policy, self.engine, self.params = opened.policy, opened.engine, opened.params
        self.sim: Sim = opened.sim
        # the drivers' own compiled code (``Engine.advance``), asked for one thing at a time,
        # drawing from ``rng`` through its handle
        self.rng = np.random.default_rng(0)
        self._out = output(robots)
        self.start_set()
        self.sim.floor.occupant[:] = -1
        self.obstacle, self.home = self.sim.site.obstacle, self.sim.site.home
        floor, swarm = self.sim.floor, self.sim.swarm
        self.puck, self.occupant, self.visited = floor.puck, floor.occupant, floor.visited
        self.tally, self.pos, self.q = floor.tally, swarm.pos, swarm.q

    def place(self, i: int, x: int, z: int, g: int = 0) -> None:
        if self.occupant[tuple(self.pos[i])] == i:
            self.occupant[tuple(self.pos[i])] = -1
        self.pos[i] = (x, z)
        self.occupant[x, z] = i
        self.sim.swarm.carrying[i] = g

    @property
    def rng(self) -> np.random.Generator:
        return self._rng

    @rng.setter
    def rng(self, rng: np.random.Generator) -> None:
        # a handle is valid only while its Generator lives: a new Generator, a new handle (the
        # old one, left behind, pointed into a freed Generator: a segfault, now and then)
        self._rng, self._handle = rng, rng_handle(rng)

    def prefer(self, i: int, action: int) -> None:
        """Make ``action`` robot i's greedy choice in its current state."""
        x, z = self.pos[i]
        g = self.sim.swarm.carrying[i]
        self.q[i, x, z, g] = 0.0
        self.q[i, x, z, g, action] = 50.0

    def _call(self, command: int, robot: int = -1) -> None:
        self._out.command[:] = (command, robot)
        self.engine.advance(self.sim, self.params, self._out, self._handle)

    def start_set(self) -> None:
        """The policy's start of a set (``start_set``), drawing nothing."""
        self._call(BEGIN_SET)

    def measure(self) -> dict[str, float]:
        """Every metric of the set now, by name (``MEASURE``: each metric's own rule, as the
        drivers call it; no compile of a rule apart for a call from Python)."""
        self._call(MEASURE)
        return dict(zip(metric_names(), self._out.metrics[0].tolist(), strict=True))

    def step(self, i: int = 0) -> Move:
        """Robot i's step (``rules.robot_step``), drawing from ``self.rng``."""
        self._call(TURN, i)
        return as_move(self._out.move)


def read_at_run_time(text: str) -> str:
    """``text`` as a value read at run time (a CLI argument, a widget's choice, a file): equal
    text, but another object than the literal, which CPython interns: for tests that a name is
    compared as text, never by identity."""
    read = "".join(list(text))
    assert read == text and read is not text
    return read


class Clock:
    """``time`` for a module that reads only ``time.perf_counter``: a clock of the test's own,
    which moves only when the test moves it (``now``), so timings are exact, not measured."""

    def __init__(self, now: float = 1000.0) -> None:
        self.now = now

    def perf_counter(self) -> float:
        return self.now


def own_clock(monkeypatch: pytest.MonkeyPatch, module: Any) -> Clock:
    """Give ``module`` a ``Clock`` for its ``time``; returns the clock."""
    clock = Clock()
    monkeypatch.setattr(module, "time", clock)
    return clock


@pytest.fixture
def scenario() -> ForagingScenario:
    return ForagingScenario()


class RecordedBar:
    """Stands in for ``tqdm.auto.tqdm``: keeps its ``total``, its ``initial`` and where
    ``update`` has taken it (``n``); draws nothing."""

    def __init__(self, kept: list, total: int, initial: int = 0, **kwargs: Any) -> None:
        self.total, self.initial, self.n = total, initial, initial
        kept.append(self)

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix(self, **kwargs: Any) -> None:
        pass

    def close(self) -> None:
        pass


@pytest.fixture
def progress_bars(monkeypatch) -> list[RecordedBar]:
    """Every progress bar the code under test opens (``tqdm.auto.tqdm``), in order."""
    import functools

    import tqdm.auto

    bars: list[RecordedBar] = []
    monkeypatch.setattr(tqdm.auto, "tqdm", functools.partial(RecordedBar, bars))
    return bars


def tiny_arena(text: str) -> Arena:
    return Arena.from_text(text, name="tiny")


# --- Hypothesis profiles ---------------------------------------------------------------------
# "ci", loaded by default (what `make test` runs): derandomized, so every run of one pytest
# command on an unchanged tree tries the same examples (for the same Hypothesis and Python),
# and no example database, so a run does not depend on what an earlier one left in
# .hypothesis/. A property or fuzz test passes or fails by the code, never by the draw.
# (Hypothesis also draws on constants found in the project's modules imported so far, so
# another selection or order of test files may try other examples.)
# "long", by hand (`pytest --hypothesis-profile long`): random draws, LONG times as many
# examples, and the example database on, so that a failure it finds is replayed first next
# time; keep each one as an @example of its test, which "ci" then always tries.
from hypothesis import HealthCheck, settings  # noqa: E402

LONG = 20  # the long profile's examples per ci example


def _register_profiles() -> None:
    settings.register_profile(
        "ci",
        max_examples=100,
        deadline=None,  # no test may pass or fail by how busy the machine is
        derandomize=True,
        database=None,
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.function_scoped_fixture,  # capsys: read and emptied by every example
        ],
        print_blob=True,
    )
    settings.register_profile(
        "long",
        parent=settings.get_profile("ci"),
        max_examples=100 * LONG,
        derandomize=False,
        database=settings.get_profile("default").database,
    )


# This file is imported twice: by pytest (as ``conftest``), then by the tests that import
# ``Bench`` (as ``tests.conftest``), during collection, after the Hypothesis plugin has loaded
# the profile of --hypothesis-profile. Loading "ci" again then would silently undo that choice
# for every test collected later; so "ci" is loaded only while no profile is chosen (Hypothesis'
# "default", or its own built-in "ci", which it loads when it sees a CI environment variable).
_register_profiles()
if settings.get_current_profile_name() in ("default", "ci"):
    settings.load_profile("ci")


def budget(examples: int) -> settings:
    """``@budget(n)``: a test's own number of examples, n under "ci", scaled as the active
    profile's ``max_examples`` is to ci's (so LONG * n under "long", with or without a
    --hypothesis-verbosity, which makes a profile of its own).

    A plain ``@settings(max_examples=n)`` would hold n in every profile, so "long" would explore
    no further. Read when the test module is imported, after the profile is chosen.
    """
    scale = settings.default.max_examples / settings.get_profile("ci").max_examples
    return settings(max_examples=max(1, round(examples * scale)))


# --- compiling before the workers start (make test) -----------------------------------------


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--warm-kernels",
        action="store_true",
        help="compile the nine policies' kernel and Mesa code that numba has not cached yet "
        "before pytest-xdist's workers start (make test), so that no two workers compile it",
    )


def pytest_configure(config: pytest.Config) -> None:
    if not config.getoption("--warm-kernels") or hasattr(config, "workerinput"):
        return  # asked for, and only in the process that starts the workers
    from swarm_forage.agents.policies import PAPER_POLICIES
    from swarm_forage.experiments.protocol import warm_up

    for engine in ("kernel", "mesa"):
        warm_up(PAPER_POLICIES, engine, say=True, here=False)
