"""Large synthetic paired datasets for scale tests and benchmarks: generated arrays (no simulation) written as a
LeRobotDataset v3.0 by `write_lerobot_dataset`, one episode at a time, so memory stays flat in the pair count.

Each pair is `core.synthetic.planted_pair` (a success and a failure from one initial state, the failure turning
away at a planted step) on one task shared by all pairs, Can-sized by default (23-D state, 7-D action, 90-150
frames). Episodes are stored in a seeded random order (pairs are not adjacent, as in a real log), labelled by
lerobot-eval's frame-level `next.success`; the pair ids go to a labels file (episode_index, success, pair_id),
since LeRobot has no pair-id field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_fork.core.synthetic import planted_pair

TASK = "synthetic paired task"
FPS = 20


def synthetic_pair(seed: int, pair: int, *, dim: int = 23, adim: int = 7, lengths=(90, 150)):
    """Pair `pair` of the dataset drawn with `seed`: (obs_s, act_s, obs_f, act_f, true fork in the failure).
    Each pair has its own generator (seed, pair), so any pair can be made alone, in any order."""
    task_rng = np.random.default_rng([seed, 0])
    task = (task_rng.normal(size=(4, dim)), task_rng.normal(size=(4, adim)))
    rng = np.random.default_rng([seed, 1, pair])
    ts = int(rng.integers(*lengths))
    tf = int(rng.integers(max(lengths[0] // 2, 20), ts + 10))
    fork = int(rng.uniform(0.3, 0.6) * min(ts, tf))
    return planted_pair(rng, ts, fork, tf, dim=dim, adim=adim, noise=0.005, jump=3.0, task=task,
                        start=rng.normal(scale=0.3, size=dim))


def episode_order(pairs: int, seed: int) -> np.ndarray:
    """[2 * pairs] the (pair, role) stored as each episode: value 2 * pair + (1 for the failure)."""
    return np.random.default_rng([seed, 2]).permutation(2 * pairs)


def write_synthetic_pairs(root: Path, repo_id: str = "local/synthetic_pairs", pairs: int = 1000, *, seed: int = 0,
                          dim: int = 23, adim: int = 7, lengths=(90, 150), labels_path: Path | None = None,
                          overwrite: bool = False, progress: bool = True) -> dict:
    """Write `pairs` synthetic pairs at `root` (module doc) and their labels file at `labels_path` (default
    `root`'s sibling `<name>_labels.parquet`). Returns {"labels": path, "forks": {failure episode: fork},
    "frames": total frames}."""
    from lerobot_fork.datasets.lerobot_writer import write_lerobot_dataset

    root = Path(root)
    labels_path = Path(labels_path) if labels_path is not None else root.with_name(f"{root.name}_labels.parquet")
    order = episode_order(pairs, seed)
    features = {
        "observation.state": {"dtype": "float32", "shape": (dim,), "names": [f"s{k}" for k in range(dim)]},
        "action": {"dtype": "float32", "shape": (adim,), "names": [f"a{k}" for k in range(adim)]},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    forks, frames = {}, [0]

    def episodes():
        for episode, code in enumerate(order):
            pair, failure = divmod(int(code), 2)
            obs_s, act_s, obs_f, act_f, fork = synthetic_pair(seed, pair, dim=dim, adim=adim, lengths=lengths)
            obs, act = (obs_f, act_f) if failure else (obs_s, act_s)
            success = np.zeros(len(act), bool)
            success[-1] = not failure
            if failure:
                forks[episode] = int(fork)
            frames[0] += len(act)
            yield {"observation.state": obs.astype(np.float32), "action": act.astype(np.float32),
                   "next.success": success, "task": TASK}

    class _Episodes:
        def __len__(self):
            return len(order)

        def __iter__(self):
            return episodes()

    write_lerobot_dataset(root, repo_id, FPS, features, _Episodes(), overwrite=overwrite, progress=progress)
    labels = pd.DataFrame({"episode_index": np.arange(len(order)), "success": order % 2 == 0,
                           "pair_id": order // 2})
    tmp = labels_path.with_name(f".{labels_path.name}.partial")
    labels.to_parquet(tmp, index=False)
    tmp.replace(labels_path)
    return {"labels": labels_path, "forks": forks, "frames": frames[0]}
