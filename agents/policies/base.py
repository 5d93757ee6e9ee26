"""What a learning policy is: a few compiled rules, the parameters they read, what it can do.

A policy is a class with static, compiled (``@rule``) methods of fixed signatures:

``choose(me, sight, params, t, rng) -> a``
    the action when repulsion does not decide. ``me`` is the robot (``me.x, me.z, me.g``, its
    own ``me.q``, ``me.table`` and ``me.memory``), ``sight`` the state each action would lead
    to (filled only if the policy has the ``senses`` capability) and ``sight.free`` the bit
    mask of the actions it may choose among (all four unless ``available_actions = "free"``:
    choose within it, e.g. with ``rules.random_member``, ``best_action``, ``sample_among``),
    ``t`` the clock of eq. (6).
``learn(me, step, params, rng)``
    bookkeeping after the Q update of the action taken (repulsion's too, unless
    ``repulsion_learning = "skipped"``); ``step`` holds
    ``a, q_old, q_new, nx, nz, ng`` (``model.state.Learned``).
``start_set(me, params)``
    once per set, after the Q-table is zeroed (R-Max makes Q optimistic here);
``start_run(me, params)``
    at every run start (FIFO-list empties its list here).

``params`` is ``pack(scenario)``: a named record with one field per declared parameter
(``PARAMS``, each a ``model.params.Param``), plus any ``derive`` adds; the paper's nine, which
share one compiled engine (``model.engine``), get every one of the nine's fields in one record.
``CAPABILITIES`` says what the policy does beyond choosing, for the drivers and the app
(``CAPABILITIES`` below).

To add a policy, write one file with such a class and add one line to ``BUILTIN`` in
``agents/policies/__init__.py``; or call ``swarm_forage.agents.policies.register(MyPolicy)`` from
your own code, then ``swarm_forage.model.check.check_policy(MyPolicy)``. Both the Mesa model and
the compiled kernel then run it, and its parameters work everywhere the built-in ones do.

The rules in this folder and ``model/`` index arrays as C does (``model.jit._index_as_c``):
never with a negative index, which would read outside the array (``tests/test_jit.py`` runs
the policies in ``BUILTIN`` with numba's bounds checks on); a file added here is one of them.
The rules of a policy of your own index as Python does; the built-in rules they call
(``best_action``, ``max_q``...) still index as C does, and so does a subclass of a built-in
policy that keeps its rules.
"""

from __future__ import annotations

from collections import namedtuple
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from swarm_forage.model.jit import rule
from swarm_forage.model.params import Param

if TYPE_CHECKING:
    from swarm_forage.model.scenario import ForagingScenario

#: What a policy may declare it does, and what each capability makes the project do.
CAPABILITIES: dict[str, str] = {
    "senses": "chooses from the states its actions lead to: the drivers fill ``sight``",
    "state-table": "keeps a per-state table [x, z, G, action] in ``me.table`` (AP, R-Max)",
    "tabu-list": "keeps visited states to avoid; ``listed_states`` returns them (app overlay)",
    "clock": "reads the clock t of eq. (6) (temperature schedules)",
}


@rule
def no_learn(me, step, params, rng):
    """Nothing to remember beyond the Q-table."""


@rule
def no_start_set(me, params):
    """Q starts at 0 (the paper, section IV)."""


@rule
def no_start_run(me, params):
    """Nothing to reset between runs."""


class Policy:
    """Base class: override ``choose`` and, where needed, the other three rules."""

    NAME: ClassVar[str] = ""
    PARAMS: ClassVar[tuple[Param, ...]] = ()
    #: Names of fields ``derive`` adds to ``params`` (values computed from the scenario).
    DERIVED: ClassVar[tuple[str, ...]] = ()
    CAPABILITIES: ClassVar[frozenset[str]] = frozenset()
    #: What the policy adds to ``me.gauge`` (sum, count) at its decisions, if anything: the run's
    #: mean is the ``policy_gauge`` metric (FIFO-list reports its list size N_t).
    GAUGE: ClassVar[str] = ""
    #: The named record ``pack`` returns; built for each subclass from ``PARAMS`` and ``DERIVED``.
    Params: ClassVar[type]

    learn = staticmethod(no_learn)
    start_set = staticmethod(no_start_set)
    start_run = staticmethod(no_start_run)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        fields = [getattr(p, "name", str(p)) for p in cls.PARAMS] + list(cls.DERIVED)
        # a name given twice is reported by ``check_declarations`` in words, at registration
        fields = list(dict.fromkeys(fields))
        name = "".join(part.capitalize() for part in (cls.NAME or cls.__name__).split("-"))
        cls.Params = namedtuple(f"{name}Params", fields)  # a record numba compiles against
        cls.Params.__module__ = cls.__module__  # pickled by reference in numba's cache index
        cls.Params.__qualname__ = f"{cls.__qualname__}.Params"

    @classmethod
    def derive(cls, scenario: ForagingScenario) -> dict[str, Any]:
        """Values computed from the scenario: ``DERIVED`` fields, or a declared one replaced."""
        return {}

    @classmethod
    def pack(cls, scenario: ForagingScenario) -> Any:
        """The record ``choose`` and ``learn`` read: ``params.epsilon`` and so on."""
        values = {p.name: _plain(getattr(scenario, p.name), p) for p in cls.PARAMS}
        values.update(cls.derive(scenario))
        return cls.Params(**values)

    @classmethod
    def validate(cls, values: dict[str, Any]) -> None:
        """Checks across this policy's parameters (each one's own range is checked already)."""

    @classmethod
    def memory_size(cls, scenario: ForagingScenario) -> int:
        """Length of each robot's ``memory`` (int64)."""
        return 1

    @classmethod
    def listed_states(cls, memory: np.ndarray) -> list[tuple[int, int, int]]:
        """States (x, z, G) the policy keeps to avoid (the ``tabu-list`` capability)."""
        return []

    @classmethod
    def new_state(
        cls, scenario: ForagingScenario, width: int, height: int, robots: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fresh ``(table, memory)`` for one robot, or stacked for ``robots`` robots."""
        shape = (width, height, 2, 4) if "state-table" in cls.CAPABILITIES else (1, 1, 1, 4)
        lead = () if robots is None else (robots,)
        table = np.zeros(lead + shape, dtype=np.float64)
        memory = np.zeros((*lead, cls.memory_size(scenario)), dtype=np.int64)
        return table, memory


def _plain(value: Any, param: Param) -> Any:
    """A parameter value as numba should see it: a choice as its index in ``choices`` (compiled
    rules compare numbers, not text); None stays (``derive`` replaces it)."""
    if param.choices and isinstance(value, str):
        return param.choices.index(value)
    return value  # a plain Python value already: the scenario coerced it (Param.coerce)
