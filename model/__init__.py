"""swarm-forage: swarm robots learning to forage (Yogeswaran et al., IEEE SIS 2013).

``ForagingModel`` (Mesa) and ``model.kernel.simulate_set`` (compiled) drive the one rulebook in
``model.rules``; ``ForagingScenario`` names every parameter.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("swarm-forage")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

from model.model import ForagingModel
from model.scenario import ForagingScenario

__all__ = ["ForagingModel", "ForagingScenario", "__version__"]
