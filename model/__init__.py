"""swarm-forage: swarm robots learning to forage (Yogeswaran et al., IEEE SIS 2013).

``ForagingModel`` (Mesa) and ``model.kernel.simulate_set`` (compiled) drive the one rulebook in
``model.rules``; ``ForagingScenario`` names every parameter.
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("swarm-forage")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

_LAZY = {"ForagingModel": "model.model", "ForagingScenario": "model.scenario"}


def __getattr__(name: str) -> Any:
    # Lazy, so that ``agents`` and ``model`` can import each other's submodules in any order.
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'model' has no attribute {name!r}")


__all__ = ["ForagingModel", "ForagingScenario", "__version__"]
