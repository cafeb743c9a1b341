"""Generated image pairs with a planted visual fork, written as a LeRobotDataset (tests and benchmarks).

A 2-D pick-and-place: an agent (red blob) reaches an object (green blob), carries it to a goal (blue square)
and holds. The failure replays the same initial state with the same closed-loop policy (independent action
noise) until its fork step, then turns away and tosses the object off in another direction. The images
render everything; the low-dim state holds the agent position (observation.state) and, if asked, the
object position (observation.environment_state).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_fork.errors import ForkError

SPEED = 0.015  # agent displacement per step at full action
GRASP_RADIUS = 0.03  # the agent picks the object up within this distance


@dataclass(frozen=True)
class VisualPair:
    success_episode: int
    failure_episode: int
    fork: int  # first step at which the failure acts differently (its true fork index)


def render_scene(agent: np.ndarray, obj: np.ndarray, goal: np.ndarray, size: int) -> np.ndarray:
    """Positions in [0, 1]^2 -> uint8 image [size, size, 3]: soft blobs, so sub-pixel motion shows."""
    grid = (np.arange(size) + 0.5) / size
    yy, xx = np.meshgrid(grid, grid, indexing="ij")  # [H, W]
    sigma = 1.5 / size

    def blob(p):
        return np.exp(-((xx - p[0]) ** 2 + (yy - p[1]) ** 2) / (2 * sigma**2))

    img = np.full((size, size, 3), 0.1)
    goal_mask = (np.abs(xx - goal[0]) < 0.06) & (np.abs(yy - goal[1]) < 0.06)
    img[..., 2] += 0.5 * goal_mask
    img[..., 0] += blob(agent)
    img[..., 1] += blob(obj)
    return (np.clip(img, 0, 1) * 255).round().astype(np.uint8)


def _rollout(rng, agent0, obj0, goal, steps, fork, noise, turn, toss):
    """One attempt: states agent [T, 2], object [T, 2], actions [T, 2]. fork=None: the success."""
    agent, obj = agent0.copy(), obj0.copy()
    carrying, tossed = False, None
    agents, objs, acts = [], [], []
    for t in range(steps):
        agents.append(agent.copy())
        objs.append(obj.copy())
        if not carrying and np.linalg.norm(obj - agent) < GRASP_RADIUS and tossed is None:
            carrying = True
        target = goal if carrying else obj
        action = np.clip((target - agent) / (2 * SPEED), -1, 1)  # saturates beyond two steps away
        if fork is not None and t >= fork:
            heading = action / (np.linalg.norm(action) + 1e-9) if np.linalg.norm(action) > 1e-3 else np.array([1.0, 0.0])
            action = turn @ heading  # turned away from where the task leads
            if carrying:
                carrying, tossed = False, toss
        action = np.clip(action + noise * rng.normal(size=2), -1, 1)
        acts.append(action)
        agent = np.clip(agent + SPEED * action, 0.0, 1.0)
        if carrying:
            obj = agent.copy()
        elif tossed is not None:
            obj = obj + tossed
    return np.array(agents), np.array(objs), np.array(acts)


def visual_pair(rng: np.random.Generator, steps: int = 80, fork: int | None = None, noise: float = 0.05):
    """One success and one failure from the same initial state. Returns (success, failure, fork) with each
    attempt a dict agent [T, 2], object [T, 2], action [T, 2], goal [2]."""
    agent0 = rng.uniform(0.1, 0.3, size=2)
    obj0 = rng.uniform(0.4, 0.6, size=2)
    goal = rng.uniform(0.75, 0.9, size=2)
    fork = int(rng.integers(int(0.3 * steps), int(0.6 * steps))) if fork is None else int(fork)
    angle = rng.uniform(0.5 * np.pi, 1.5 * np.pi) * rng.choice([-1, 1])
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    toss_angle = rng.uniform(0, 2 * np.pi)
    toss = 0.03 * np.array([np.cos(toss_angle), np.sin(toss_angle)])
    attempts = []
    for f in (None, fork):
        a, o, u = _rollout(rng, agent0, obj0, goal, steps, f, noise, turn, toss)
        attempts.append({"agent": a, "object": o, "action": u, "goal": goal})
    return attempts[0], attempts[1], fork


def write_visual_pairs(root: str | Path, n_pairs: int, *, steps: int = 80, image_size: int = 32, seed: int = 0,
                       object_state: bool = True, forks: Sequence[int] | None = None,
                       repo_id: str = "local/visual_pairs", fps: int = 20):
    """Write n_pairs pairs (episodes 2k = success, 2k + 1 = failure) as a LeRobotDataset with image feature
    observation.images.agentview (uint8 HWC, stored as PNG, not video). forks: the fork step of each pair
    (None: drawn in [0.3, 0.6) of the length). Returns (dataset, [VisualPair])."""
    if forks is not None and len(forks) != n_pairs:
        raise ForkError(f"{n_pairs} pairs but {len(forks)} forks")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

    camera = "observation.images.agentview"
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (2,), "names": ["agent_x", "agent_y"]},
        camera: {"dtype": "image", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]},
        ACTION: {"dtype": "float32", "shape": (2,), "names": ["dx", "dy"]},
    }
    if object_state:
        features[OBS_ENV_STATE] = {"dtype": "float32", "shape": (2,), "names": ["object_x", "object_y"]}
    dataset = LeRobotDataset.create(repo_id, fps=fps, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(seed)
    pairs = []
    for k in range(n_pairs):
        success, failure, fork = visual_pair(rng, steps, None if forks is None else forks[k])
        for attempt in (success, failure):
            for t in range(steps):
                frame = {
                    OBS_STATE: attempt["agent"][t].astype(np.float32),
                    camera: render_scene(attempt["agent"][t], attempt["object"][t], attempt["goal"], image_size),
                    ACTION: attempt["action"][t].astype(np.float32),
                    "task": "carry the object to the goal",
                }
                if object_state:
                    frame[OBS_ENV_STATE] = attempt["object"][t].astype(np.float32)
                dataset.add_frame(frame)
            dataset.save_episode()
        pairs.append(VisualPair(2 * k, 2 * k + 1, fork))
    dataset.finalize()
    return dataset, pairs
