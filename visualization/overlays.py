"""What an overlay shows: values per cell read from a set's state, for the renderer to colour.

Each overlay is a function of the set's state (``model.state.Sim``), its policy and one robot, so
the app, ``forage record`` and the RL environment draw the same thing. Which overlays a policy
offers follows its declared capabilities: the tabu list needs ``"tabu-list"``.
"""

from __future__ import annotations

import numpy as np

from swarm_forage.agents.policies import Policy
from swarm_forage.visualization.render import CYANS, REDS, VIRIDIS, Overlay

#: overlay key -> what it shows (the app's menu, ``forage record --overlay``)
OVERLAYS: dict[str, str] = {
    "none": "none",
    "max-q-0": "max Q, G = 0 (empty gripper)",
    "max-q-1": "max Q, G = 1 (carrying)",
    "visited": "states visited this run",
    "tabu": "tabu list",
}
#: overlays about one robot (the others are the swarm's)
ROBOT_OVERLAYS = ("max-q-0", "max-q-1", "tabu")
#: overlays that need a capability of the policy
NEEDS = {"tabu": "tabu-list"}


def offered(policy: type[Policy]) -> list[str]:
    """The overlays ``policy`` can show, in menu order."""
    return [k for k in OVERLAYS if NEEDS.get(k) is None or NEEDS[k] in policy.CAPABILITIES]


def check_overlay(kind: str, policy: type[Policy]) -> None:
    """``ValueError`` with one sentence unless ``policy`` can show overlay ``kind``."""
    if kind not in OVERLAYS:
        raise ValueError(f"unknown overlay {kind!r} (known: {', '.join(OVERLAYS)})")
    if kind not in offered(policy):
        raise ValueError(
            f"overlay {kind!r} needs the {NEEDS[kind]!r} capability, which policy "
            f"{policy.NAME!r} does not have"
        )


def overlay(kind: str, sim, policy: type[Policy], robot: int = 0) -> Overlay | None:
    """The overlay ``kind`` of the set's state now, about ``robot``; None for ``"none"``."""
    if kind == "none":
        return None
    robot = min(max(robot, 0), sim.swarm.pos.shape[0] - 1)
    if kind in ("max-q-0", "max-q-1"):
        g = int(kind[-1])
        values = sim.swarm.q[robot, :, :, g, :].max(axis=-1)
        return Overlay(values, colours=VIRIDIS, label=f"robot {robot}: max Q, G = {g}")
    if kind == "visited":
        counts = sim.floor.visited.sum(axis=2).astype(np.float64)  # gripper states seen: 0-2
        counts[counts == 0] = np.nan
        return Overlay(counts, 1.0, 2.0, 0.7, CYANS, label="gripper states visited", discrete=True)
    if kind == "tabu":
        check_overlay(kind, policy)
        counts = np.zeros(sim.floor.puck.shape)
        for x, z, _g in policy.listed_states(sim.swarm.memory[robot]):
            counts[x, z] += 1
        top = max(2.0, float(counts.max()))
        counts[counts == 0] = np.nan
        label = f"robot {robot}: tabu list"
        return Overlay(counts, 1.0, top, 0.8, REDS, label=label, discrete=True)
    check_overlay(kind, policy)
    raise AssertionError(kind)  # pragma: no cover - every known overlay is handled above
