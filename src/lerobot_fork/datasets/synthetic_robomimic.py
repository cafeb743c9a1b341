"""Synthetic RoboMimic-layout HDF5 files (random arrays, Can Paired shape) for tests and benchmarks.

Demo 2k succeeds (reward 1 on its last frame) and demo 2k+1 fails from the same initial state, as in
Can Paired. Nothing here is physically meaningful; use the generator for simulated demonstrations.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

LOW_DIM = {
    "robot0_eef_pos": 3,
    "robot0_eef_quat": 4,
    "robot0_gripper_qpos": 2,
    "object": 14,
    "robot0_joint_pos": 7,
}
ENV_ARGS = {"env_name": "PickPlaceCan", "type": 1, "env_kwargs": {"control_freq": 20, "robots": ["Panda"]}}
STATE_DIM = 71  # length of a Can flattened simulator state


def build_demos(
    num_pairs: int = 3,
    *,
    seed: int = 0,
    lengths: list[int] | None = None,
    length_range: tuple[int, int] = (24, 40),
    cameras: tuple[str, ...] = (),
    image_hw: tuple[int, int] = (8, 8),
) -> dict[str, dict]:
    """{demo name: {"actions": [T, 7], "rewards": [T], "dones": [T], "states": [T, S], "obs/<key>": [T, d],
    "attrs": {...}}}; `lengths` fixes each demo's length, else drawn from `length_range`."""
    rng = np.random.default_rng(seed)
    demos = {}
    for k in range(2 * num_pairs):
        length = lengths[k] if lengths is not None else int(rng.integers(*length_range))
        states = np.random.default_rng([seed, k // 2]).normal(size=(length, STATE_DIM))  # same start per pair
        states[1:] += rng.normal(size=(length - 1, STATE_DIM))
        rewards = np.zeros(length)
        if k % 2 == 0:
            rewards[-1] = 1.0
        dones = np.zeros(length, dtype=np.int64)
        dones[-1] = 1
        demo = {
            "actions": rng.uniform(-1, 1, size=(length, 7)),
            "rewards": rewards,
            "dones": dones,
            "states": states,
            "attrs": {"num_samples": length, "model_file": f"<mujoco model='demo_{k}'/>"},
        }
        for key, dim in LOW_DIM.items():
            demo[f"obs/{key}"] = rng.normal(size=(length, dim))
        for key in cameras:
            demo[f"obs/{key}"] = rng.integers(0, 256, size=(length, *image_hw, 3), dtype=np.uint8)
        demos[f"demo_{k}"] = demo
    return demos


def write_robomimic(
    path: Path, demos: dict[str, dict], *, env_args: dict | None = ENV_ARGS, masks=None
) -> Path:
    """Write `demos` (as from `build_demos`) in the RoboMimic layout. Default masks: the last two demos
    are "valid", the others "train"."""
    path = Path(path)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        if env_args is not None:
            data.attrs["env_args"] = json.dumps(env_args)
        data.attrs["total"] = sum(len(d["actions"]) for d in demos.values() if "actions" in d)
        for name, demo in demos.items():
            group = data.create_group(name)
            for key, value in demo.items():
                if key == "attrs":
                    group.attrs.update(value)
                else:
                    group.create_dataset(key, data=value)
        names = list(demos)
        if masks is None:
            split = max(1, len(names) - 2)
            masks = {"train": names[:split], "valid": names[split:]}
        for mask, members in masks.items():
            f.create_dataset(f"mask/{mask}", data=np.array([m.encode() for m in members], dtype="S"))
    return path
