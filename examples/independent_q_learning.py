"""Independent Q-learners of your own on the foraging task (PettingZoo AEC), CleanRL style.

Every robot learns its own table Q[x, z, G, action] over the paper's state, exploring
epsilon-greedily with a decaying epsilon. Repulsion can override a robot's action (another
robot within 300 mm): the info says so beforehand (``info["repulsion"]``) and says afterwards
which action was actually taken (``info["action"]``), and the update uses that one, off-policy.
The reward ``last()`` returns at a robot's turn is what its previous move earned. One episode is
one run of the paper's protocol (all ten pucks home, or the step budget spent); the learning
curve is each run's pucks home, collisions and summed reward, episode by episode.

    python examples/independent_q_learning.py --episodes 40 --out learning_curve.png
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from swarm_forage.envs import foraging_v0


@dataclass
class Args:
    seed: int = 1
    episodes: int = 40
    steps_per_run: int = 5000  # the episode's budget in time-steps
    alpha: float = 0.1  # learning rate
    gamma: float = 0.9  # discount
    epsilon_start: float = 0.5
    epsilon_end: float = 0.1
    epsilon_decay: float = 0.9  # per episode
    out: str = "independent_q_learning.png"


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in vars(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    return Args(**vars(parser.parse_args()))


if __name__ == "__main__":
    args = parse_args()
    env = foraging_v0.env(steps_per_run=args.steps_per_run)  # the paper's arena, 3 robots
    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)  # the learners' own draws
    width, height, carrying = env.observation_space("robot_0").nvec
    q = {agent: np.zeros((width, height, carrying, 4)) for agent in env.possible_agents}

    curve = []
    for episode in range(args.episodes):
        if episode > 0:
            env.reset()  # the next run: the robots' Q-tables are kept
        epsilon = max(args.epsilon_end, args.epsilon_start * args.epsilon_decay**episode)
        before = {}  # each robot's state when it last acted
        for agent in env.agent_iter():
            observation, reward, terminated, truncated, info = env.last()
            state = tuple(observation)  # (x, z, G)
            if agent in before:  # learn from its last move, on the action actually taken
                s_a = (*before[agent], info["action"])
                future = 0.0 if terminated else args.gamma * q[agent][state].max()
                q[agent][s_a] += args.alpha * (reward + future - q[agent][s_a])
            if terminated or truncated:
                env.step(None)  # PettingZoo's last step of a finished agent
                continue
            if info["repulsion"] >= 0:
                action = info["repulsion"]  # repulsion decides this move, whatever we say
            elif rng.random() < epsilon:
                action = int(rng.integers(4))
            else:
                best = np.flatnonzero(q[agent][state] == q[agent][state].max())
                action = int(rng.choice(best))
            before[agent] = state
            env.step(action)
        run = info["metrics"]  # the finished run, as ForagingModel reports it
        curve.append(run)
        print(
            f"episode {episode + 1:3d}  epsilon {epsilon:.3f}  steps {run['steps']:5d}  "
            f"pucks {run['pucks_home']:2d}  collisions {run['collisions']:4d}  "
            f"states explored {run['explored_states']:.1%}"
        )

    episodes = np.arange(1, len(curve) + 1)
    panels = [("pucks_home", "pucks home"), ("collisions", "collisions"), ("reward", "reward")]
    figure, axes = plt.subplots(len(panels), 1, figsize=(7, 6.5), sharex=True)
    for axis, (metric, label) in zip(axes, panels, strict=True):
        axis.plot(episodes, [run[metric] for run in curve], marker="o", markersize=3)
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0].set_title(
        f"Independent Q-learners on foraging_v0: 3 robots, 10 pucks, {args.steps_per_run} steps"
    )
    axes[-1].set_xlabel("episode (one run; epsilon decays from episode to episode)")
    figure.tight_layout()
    figure.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
