"""The learning policies, by name.

Each policy is one file in this folder; the paper's nine are listed in ``BUILTIN``, one line
each. Your own: ``register(MyPolicy)`` from your code (see ``agents.policies.base``), then
``swarm_forage.model.check.check_policy(MyPolicy)`` to prove both drivers run it alike.
"""

from __future__ import annotations

import inspect
from importlib import import_module

from swarm_forage.agents.policies.base import CAPABILITIES, Policy
from swarm_forage.model.declarations import RESERVED
from swarm_forage.model.params import Param

BUILTIN: tuple[str, ...] = (
    "random_search.RandomSearch",
    "greedy.Greedy",
    "epsilon_greedy.EpsilonGreedy",
    "boltzmann.Boltzmann",
    "simulated_annealing.SimulatedAnnealing",
    "probability_matching.ProbabilityMatching",
    "adaptive_pursuit.AdaptivePursuit",
    "rmax.RMax",
    "fifo_list.FifoList",
)

REGISTRY: dict[str, type[Policy]] = {}
_RULES = {"choose": 5, "learn": 4, "start_set": 2, "start_run": 2}


def _load(spec: str) -> type[Policy]:
    module, name = spec.rsplit(".", 1)
    return getattr(import_module(f"{__name__}.{module}"), name)


def declared_params() -> dict[str, Param]:
    """Every registered policy's parameters, by name (a shared one appears once)."""
    found: dict[str, Param] = {}
    for policy in REGISTRY.values():
        for param in policy.PARAMS:
            found.setdefault(param.name, param)
    return found


def check_declarations(policy: type[Policy]) -> None:
    """Refuse a policy whose declarations are inconsistent; one sentence naming the problem."""
    if not (isinstance(policy, type) and issubclass(policy, Policy)):
        raise ValueError(f"{policy!r} is not a subclass of swarm_forage.agents.policies.Policy")
    name = policy.NAME
    if not name or not isinstance(name, str):
        raise ValueError(f"policy class {policy.__name__} has no NAME")
    for rule_name, arity in _RULES.items():
        fn = getattr(policy, rule_name, None)
        if not hasattr(fn, "py_func"):
            raise ValueError(
                f"policy {name!r}: {rule_name} must be a compiled rule "
                "(@staticmethod over @swarm_forage.model.jit.rule)"
            )
        got = len(inspect.signature(fn.py_func).parameters)
        if got != arity:
            raise ValueError(f"policy {name!r}: {rule_name} takes {got} arguments, not {arity}")
    unknown = set(policy.CAPABILITIES) - set(CAPABILITIES)
    if unknown:
        raise ValueError(
            f"policy {name!r}: unknown capability {sorted(unknown)[0]!r} "
            f"(known: {', '.join(CAPABILITIES)})"
        )
    if "tabu-list" in policy.CAPABILITIES and policy.listed_states.__func__ is (
        Policy.listed_states.__func__
    ):
        raise ValueError(f"policy {name!r} has the tabu-list capability but no listed_states")
    others = declared_params()
    names = set()
    for param in policy.PARAMS:
        if not isinstance(param, Param):
            raise ValueError(f"policy {name!r}: PARAMS must hold Param declarations, not {param!r}")
        if param.name in names:
            raise ValueError(f"policy {name!r} declares {param.name!r} twice")
        names.add(param.name)
        if param.name in RESERVED:
            raise ValueError(f"policy {name!r}: {param.name!r} is a scenario parameter already")
        known = others.get(param.name)
        owner = REGISTRY.get(name)
        if known is not None and known != param and not (owner and param in owner.PARAMS):
            raise ValueError(
                f"policy {name!r} declares {param.name!r} unlike another policy does; "
                "share the declaration instead (import it from that policy's file)"
            )
    clash = set(policy.DERIVED) & names
    if clash:
        raise ValueError(f"policy {name!r}: {sorted(clash)[0]!r} is both declared and derived")


def register(policy: type[Policy]) -> type[Policy]:
    """Make a policy available by its ``NAME`` (usable as a class decorator).

    Its declarations are checked first (``check_declarations``); its parameters then work as
    scenario keywords, in ``--param``, in sweep files and in the app.
    """
    check_declarations(policy)
    REGISTRY[policy.NAME] = policy
    return policy


def unregister(name: str) -> None:
    """Forget a policy registered from your own code (the built-in ones stay)."""
    if name in PAPER_POLICIES:
        raise ValueError(f"{name!r} is one of the paper's policies")
    REGISTRY.pop(name, None)


def get_policy(name: str | type[Policy]) -> type[Policy]:
    """The policy class called ``name``; ``ValueError`` naming the known ones otherwise."""
    if isinstance(name, type) and issubclass(name, Policy):
        return name
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown policy {name!r} (known: {', '.join(REGISTRY)})") from None


for _spec in BUILTIN:
    register(_load(_spec))
PAPER_POLICIES: tuple[str, ...] = tuple(REGISTRY)

__all__ = [
    "BUILTIN",
    "CAPABILITIES",
    "PAPER_POLICIES",
    "REGISTRY",
    "Policy",
    "declared_params",
    "get_policy",
    "register",
    "unregister",
]
