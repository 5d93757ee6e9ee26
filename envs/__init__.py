"""The foraging task as multi-agent RL environments (``pip install 'swarm-forage[rl]'``).

``foraging_v0`` is the PettingZoo module: ``foraging_v0.env()`` (AEC, the robots one at a time
as in the model), ``foraging_v0.parallel_env()`` (every robot's action per round at once).
``SingleRobotEnv`` is a Gymnasium environment for one learning robot among built-in learners,
and ``PolicyAgent`` plays a built-in policy through the AEC API. All run the model's rulebook
(``swarm_forage.model.rules``) in the model's order: the same seed gives ``ForagingModel``'s
trajectory.
"""

try:
    import gymnasium
    import pettingzoo  # noqa: F401
except ModuleNotFoundError as err:  # pragma: no cover - depends on the installed extras
    raise ModuleNotFoundError(
        f"swarm_forage.envs needs {err.name}: pip install 'swarm-forage[rl]'"
    ) from err

if "swarm_forage/SingleRobot-v0" not in gymnasium.registry:
    gymnasium.register(
        id="swarm_forage/SingleRobot-v0",
        entry_point="swarm_forage.envs.single:SingleRobotEnv",
    )
