"""The scenario: the parameter schema of a foraging experiment, with the paper's defaults.

Names are public: the same in ``ForagingModel(...)`` keywords, ``mesa.batch_run`` parameter
dicts, ``forage run --param key=value``, sweep files and the app. Each is declared once, as a
``model.params.Param``: the scenario's own in ``model.declarations``, each policy's in its file
(``PARAMS``). Defaults follow the paper and, where it is silent, the assumptions of
``docs/model.md`` (each marked *assumption* there, and cited by number in a ``Param``'s source).
Where things are (the arena, start and puck cells) is ``model.layout``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from mesa.experimental.scenarios import Scenario

from swarm_forage.agents.policies import declared_params, get_policy
from swarm_forage.model.declarations import REWARD_BOUND, SCENARIO_PARAMS
from swarm_forage.model.layout import layout, world_for
from swarm_forage.model.params import Param
from swarm_forage.model.params import table as param_table
from swarm_forage.model.world import WorldError

__all__ = ["PARAMETERS", "REWARD_BOUND", "SCENARIO_PARAMS", "ForagingScenario", "coerce"]

_OWN = {p.name: p for p in SCENARIO_PARAMS}


class _Parameters(Mapping[str, Param]):
    """Every parameter by name: the scenario's own, then every registered policy's.

    Live: a policy registered later (``agents.policies.register``) adds its parameters here.
    """

    def _all(self) -> dict[str, Param]:
        # the registry refuses a policy parameter named like the scenario's own; should one
        # slip in all the same, the scenario's declaration wins
        theirs = {k: v for k, v in declared_params().items() if k not in _OWN}
        return {**_OWN, **theirs}

    def __getitem__(self, name: str) -> Param:
        return self._all()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())

    def defaults(self) -> dict[str, Any]:
        return {name: p.default for name, p in self._all().items()}


PARAMETERS = _Parameters()


def _docstring() -> str:
    own = param_table(list(SCENARIO_PARAMS))
    theirs = param_table(list(declared_params().values()))
    return (
        "Parameters of one *set*: fresh Q-tables, then ``runs`` runs back to back.\n\n"
        "Give any parameter as a keyword; the others keep these defaults. The scenario's own:\n\n"
        f"{own}\nThe policies' (each read only by the policies that declare it):\n\n{theirs}"
    )


class ForagingScenario(Scenario):
    """Parameters of one set (the class docstring is generated from the declarations)."""

    def __init__(self, *, rng: Any = None, **params: Any) -> None:
        params.pop("_scenario_id", None)
        known = dict(PARAMETERS.items())
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ValueError(
                f"unknown parameter {unknown[0]!r} (known: {', '.join(sorted(known))})"
            )
        values = {name: p.default for name, p in known.items()}
        explicit = {k: known[k].coerce(v) for k, v in params.items()}
        world = explicit.get("world", values["world"])
        values.update(world_parameters(world))  # the world's settings, then the caller's
        values.update(explicit)
        super().__init__(rng=rng, **values)
        self.validate()

    def params(self) -> dict[str, Any]:
        """The parameters as a plain dict (no ``rng``, no Mesa bookkeeping)."""
        return {name: getattr(self, name) for name in PARAMETERS}

    def validate(self) -> None:
        """Raise ``ValueError`` with one clear sentence for the first parameter out of range."""
        policy = get_policy(self.policy)
        values = self.params()
        for name, param in PARAMETERS.items():
            param.check(values[name])
        if self.move_steps > self.steps_per_run:
            raise ValueError(
                f"move_steps = {self.move_steps} does not fit a run of steps_per_run = "
                f"{self.steps_per_run}: a run must hold at least one move"
            )
        policy.validate(values)
        layout(self)  # the map parses and the robots and pucks fit


ForagingScenario.__doc__ = _docstring()


def coerce(name: str, value: Any) -> Any:
    """Convert a value (possibly a string from the command line) to the parameter's type."""
    if name not in PARAMETERS:
        raise ValueError(f"unknown parameter {name!r} (known: {', '.join(sorted(PARAMETERS))})")
    return PARAMETERS[name].coerce(value)


def world_parameters(spec: str) -> dict[str, Any]:
    """The parameters a world file sets, checked against the declarations."""
    world = world_for(spec)
    known = dict(PARAMETERS.items())
    values = {}
    for name, value in world.parameters.items():
        if name not in known:
            raise WorldError(f"world {world.name!r}: [parameters] {name!r} is not a parameter")
        try:
            values[name] = known[name].coerce(value)
        except ValueError as err:
            raise WorldError(f"world {world.name!r}: [parameters] {err}") from None
    return values
