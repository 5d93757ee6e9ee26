"""The environments' own keywords, declared once: every environment takes these and passes the
rest (the model's parameters, by name) to the scenario.

``ForagingEnv``, ``ForagingParallelEnv`` and ``SingleRobotEnv`` take ``**keywords`` and split
them here (``EnvOptions.take``), so a keyword is added, documented and checked in one place.
Their signatures are generated from the same fields (``with_options``), so ``help()`` and
``inspect.signature`` still show ``render_mode=None, observation='state', ...`` as PettingZoo
and Gymnasium users expect of a constructor.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import MISSING, dataclass, fields
from typing import Any

import numpy as np

from swarm_forage.errors import UsageError

#: The environments' metadata (PettingZoo's and Gymnasium's ``metadata``).
METADATA = {
    "name": "foraging_v0",
    "render_modes": ["human", "rgb_array", "ansi"],
    "render_fps": 10,
    "is_parallelizable": True,
}
OBSERVATIONS = ("state", "local")


@dataclass(frozen=True)
class EnvOptions:
    """What an environment adds to the model's parameters.

    ``render_mode``: one of ``METADATA["render_modes"]`` or None (PettingZoo's and Gymnasium's
    keyword). ``observation``: ``"state"``, the paper's (x, z, G) as a ``MultiDiscrete``, or
    ``"local"``, an egocentric ``view`` x ``view`` window of walls, pucks, other robots and home,
    and G, as a ``Box`` of shape (5, view, view). ``view``: the window's side in cells (odd,
    at least 3). ``repulsion``: as in the paper (True), or off (``repulsion_mm = 0``).
    ``max_cycles``: rounds per episode, PettingZoo's name for ``steps_per_run / move_steps``
    (None: the scenario's ``steps_per_run``).
    """

    render_mode: str | None = None
    observation: str = "state"
    view: int = 7
    repulsion: bool = True
    max_cycles: int | None = None

    def __post_init__(self) -> None:
        # repulsion and max_cycles are checked where they become parameters (task.scenario_for)
        if self.render_mode is not None and self.render_mode not in METADATA["render_modes"]:
            modes = ", ".join(METADATA["render_modes"])
            raise UsageError(
                f"render_mode must be one of {modes} or None, not {self.render_mode!r}"
            )
        if self.observation not in OBSERVATIONS:
            raise UsageError(
                f"observation must be one of {', '.join(OBSERVATIONS)}, not {self.observation!r}"
            )
        view = self.view
        if isinstance(view, bool) or not isinstance(view, int | np.integer):
            raise UsageError(f"view must be an odd whole number of cells, not {view!r}")
        if view < 3 or view % 2 == 0:
            raise UsageError(f"view = {view} must be odd and at least 3 (the robot in the middle)")

    @classmethod
    def take(cls, keywords: dict[str, Any]) -> tuple[EnvOptions, dict[str, Any]]:
        """An environment's keywords as its options (checked) and the model's parameters."""
        names = {f.name for f in fields(cls)}
        options = cls(**{k: v for k, v in keywords.items() if k in names})
        return options, {k: v for k, v in keywords.items() if k not in names}


def with_options[F: Callable[..., Any]](init: F) -> F:
    """Give an ``__init__(self, ..., **keywords)`` the signature it accepts: its own
    parameters, then ``EnvOptions``'s fields as keyword-only, then ``**params``."""
    own = [p for p in inspect.signature(init).parameters.values() if p.kind is not p.VAR_KEYWORD]
    options = [
        inspect.Parameter(
            f.name,
            inspect.Parameter.KEYWORD_ONLY,
            default=None if f.default is MISSING else f.default,
            annotation=f.type,
        )
        for f in fields(EnvOptions)
    ]
    params = inspect.Parameter("params", inspect.Parameter.VAR_KEYWORD, annotation="Any")
    init.__signature__ = inspect.Signature([*own, *options, params])  # type: ignore[attr-defined]
    return init
