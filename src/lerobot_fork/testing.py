"""Factories of small inputs for tests and examples: a RoboMimic-layout HDF5 of planted pairs (a success and a
failure from one initial state, the failure diverging at a recorded step), with the ground-truth attributes
that `lerobot-fork generate can-paired` writes."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from lerobot_fork.core.synthetic import planted_pair

KEYS = {"robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2, "object": 14}


def write_planted_hdf5(path: Path, pairs: int = 6, *, seed: int = 0, lengths=(70, 110), short_pair=None) -> Path:
    """Pairs of demos (demo_2k success with reward 1 at its end, demo_2k+1 failure) in the RoboMimic layout,
    23-D observations split into the BC keys, ground-truth attrs as `lerobot-fork generate` writes them."""
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps({"env_name": "PickPlaceCan", "type": 1, "env_kwargs": {"control_freq": 20}})
        names, total = [], 0
        for k in range(pairs):
            ts, tf = (int(x) for x in rng.integers(*lengths, size=2))
            if short_pair == k:
                tf = 15
            fork = int(rng.uniform(0.35, 0.65) * ts)
            obs_s, act_s, obs_f, act_f, f_fork = planted_pair(rng, ts, min(fork, tf - 3), tf, dim=23, adim=7,
                                                              noise=0.005, jump=3.0)
            init = rng.normal(size=32)
            for role, obs, act, true in (("success", obs_s, act_s, -1), ("failure", obs_f, act_f, f_fork)):
                g = data.create_group(f"demo_{len(names)}")
                t = len(act)
                g.create_dataset("actions", data=np.clip(act / 4, -1, 1))
                rewards = np.zeros(t)
                if role == "success":
                    rewards[-5:] = 1.0
                g.create_dataset("rewards", data=rewards)
                g.create_dataset("dones", data=(np.arange(t) == t - 1).astype(np.int64))
                states = np.tile(init, (t, 1))
                states[1:] += 0.01 * rng.normal(size=(t - 1, 32))
                g.create_dataset("states", data=states)
                col = 0
                for key, dim in KEYS.items():
                    g.create_dataset(f"obs/{key}", data=obs[:, col:col + dim])
                    g.create_dataset(f"next_obs/{key}", data=np.concatenate([obs[1:, col:col + dim], obs[-1:, col:col + dim]]))
                    col += dim
                g.attrs["num_samples"] = t
                g.attrs["model_file"] = "<mujoco/>"
                g.attrs["lerobot_fork_pair_id"] = k
                g.attrs["lerobot_fork_role"] = role
                g.attrs["lerobot_fork_true_fork"] = true
                g.attrs["lerobot_fork_command_fork"] = true  # the planted divergence changes the commands at once
                g.attrs["lerobot_fork_failure_mode"] = "" if role == "success" else "planted"
                names.append(g.name.split("/")[-1])
                total += t
        data.attrs["total"] = total
        f.create_dataset("mask/train", data=np.array([n.encode() for n in names[:-2]], dtype="S"))
        f.create_dataset("mask/valid", data=np.array([n.encode() for n in names[-2:]], dtype="S"))
    return path


def planted_fork_errors(config, seeds=range(40)) -> np.ndarray:
    """|mined tau_f - planted fork| over planted pairs of random lengths, fork positions and length ratios
    (one pair per seed; low noise, a clear divergence): the accuracy check of the onset-type rules."""
    from lerobot_fork.core import mine_pair

    errors = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        ts = int(rng.integers(90, 160))
        obs_s, act_s, obs_f, act_f, fork = planted_pair(rng, ts, int(rng.uniform(0.3, 0.7) * ts),
                                                        int(ts * rng.uniform(0.8, 1.25)), noise=0.005, jump=3.0)
        errors.append(mine_pair(obs_s, act_s, obs_f, act_f, config).tau_f - fork)
    return np.abs(errors)
