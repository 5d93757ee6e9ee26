"""One browser tab's model: built from the controls' settings, stepped a frame at a time.

``AppModel`` is the Mesa model as the app runs it. Instead of the DataCollector's per-step rows
(which grow with the set and cost more than the step) it keeps the current run's metrics step by
step in a numpy buffer for the live chart, and the last events of the run for the run card; the
DataCollector keeps the per-run table, as in every other use of the model. A lock serialises
everything that steps or reads it, so that a frame is drawn from one state.
"""

from __future__ import annotations

import logging
import threading
import time
import weakref
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_forage.model.engine import MEASURE
from swarm_forage.model.metrics import metric_names
from swarm_forage.model.model import ForagingModel
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario
from swarm_forage.model.state import EVENT_KINDS, RUN_STEP
from swarm_forage.paths import shipped

log = logging.getLogger(__name__)

#: Controls every policy shows; each policy adds its own ``PARAMS``.
COMMON = ("policy", "world", "map", "robots", "pucks", "alpha", "gamma", "steps_per_run", "runs")
LAST_EVENTS = 8  # events the run card lists
_COUNT = threading.Lock()
_LIVE = [0]  # how many app models this process holds, for the server's log


def defaults() -> dict[str, Any]:
    """What the controls start from: every declared default, and seed 42 (text, as typed)."""
    return {**PARAMETERS.defaults(), "seed": "42"}


DEFAULTS: dict[str, Any] = defaults()


def map_names() -> list[str]:
    """The maps shipped in ``data/maps``."""
    return list(shipped("maps", ".txt"))


def world_names() -> list[str]:
    """The worlds shipped in ``data/worlds``."""
    return list(shipped("worlds", ".toml"))


def parse_seed(text: Any) -> int:
    """The seed typed into the controls as an int (the text field gives a string)."""
    try:
        return int(str(text).strip())
    except ValueError:
        raise ValueError(f"seed = {text!r} is not an integer") from None


def build_scenario(settings: dict[str, Any]) -> ForagingScenario:
    """The scenario of ``settings``; ``ValueError`` with one sentence when a value is bad."""
    params = {k: v for k, v in settings.items() if k != "seed"}
    return ForagingScenario(rng=parse_seed(settings.get("seed", DEFAULTS["seed"])), **params)


def problem(settings: dict[str, Any]) -> str | None:
    """Why ``settings`` cannot build a model, or None when they can."""
    try:
        build_scenario(settings)
    except ValueError as error:
        return str(error)
    return None


class RunSeries:
    """Every metric of the current run at every step: rows of (step, metrics...), growing."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self._rows = np.zeros((1024, 1 + len(names)))
        self.count = 0

    def restart(self) -> None:
        self.count = 0

    def add(self, step: int, values: np.ndarray) -> None:
        if self.count == len(self._rows):
            self._rows = np.concatenate([self._rows, np.zeros_like(self._rows)])
        self._rows[self.count, 0] = step
        self._rows[self.count, 1:] = values
        self.count += 1

    @property
    def steps(self) -> np.ndarray:
        return self._rows[: self.count, 0]

    def column(self, name: str) -> np.ndarray:
        return self._rows[: self.count, 1 + self.names.index(name)]


@dataclass(frozen=True)
class Event:
    """One line of the event log (``model.state.EVENT_COLUMNS``)."""

    run: int
    step: int
    robot: int
    kind: str
    x: int
    z: int

    def __str__(self) -> str:
        return f"step {self.step}: robot {self.robot} {self.kind} at ({self.x}, {self.z})"


class AppModel(ForagingModel):
    """The foraging model as the app builds it: from the controls' settings, under a lock."""

    def __init__(self, settings: dict[str, Any] | None = None) -> None:
        self.lock = threading.RLock()
        self.series = RunSeries(metric_names())
        self._last: deque[list[int]] = deque(maxlen=LAST_EVENTS)  # the run's last log rows
        super().__init__(
            build_scenario({**defaults(), **(settings or {})}), collect_steps=False, events=True
        )
        with _COUNT:
            _LIVE[0] += 1
            log.info("model built (%s); %d on this server", self.scenario.policy, _LIVE[0])
        weakref.finalize(self, _gone, self.scenario.policy).atexit = False

    def _record(self) -> None:
        """The metrics now into the run's series (``MEASURE``, at the cost of the call alone)."""
        self._call(MEASURE)
        self.series.add(int(self.sim.floor.clock[RUN_STEP]), self._out.metrics[0])

    def _start_run(self) -> None:
        """A run begins (the set's first, or the next as a run ends): its series and events
        start afresh, from its step 0."""
        super()._start_run()
        self.series.restart()
        self._last.clear()
        self._record()

    def step(self) -> None:
        """A round (``ForagingModel.step``), then its metrics into the run's series and its
        events into the card's list; the run's end, if this round ended it, follows as Mesa's
        event and starts the next run (``_start_run``).

        The event log is emptied after every round (the app keeps only the last events).
        """
        if not self.running:
            return
        super().step()
        self._record()
        log_ = self.sim.log
        count = int(log_.count[0])
        if count:
            run = self.run
            rows = log_.rows[max(0, count - LAST_EVENTS) : count].tolist()
            self._last.extend(row for row in rows if row[0] == run)
            log_.count[0] = 0

    @property
    def events(self) -> list[Event]:
        """The run's last events, oldest first (at most ``LAST_EVENTS``)."""
        return [Event(r[0], r[1], r[2], EVENT_KINDS[r[3]], *r[4:]) for r in self._last]

    def advance(self, steps: int) -> float:
        """Up to ``steps`` rounds (fewer when the set ends); returns the seconds they took."""
        start = time.perf_counter()
        with self.lock:
            for _ in range(steps):
                if not self.running:
                    break
                self.step()
        return time.perf_counter() - start

    def finish_run(self) -> None:
        with self.lock:
            super().finish_run()

    def stop(self) -> None:
        """End the set where it is: a closed tab's model steps no more."""
        with self.lock:
            self.running = False
        log.info("model stopped (%s)", self.scenario.policy)


def _gone(policy: str) -> None:
    with _COUNT:
        _LIVE[0] -= 1
        log.info("model freed (%s); %d on this server", policy, _LIVE[0])
