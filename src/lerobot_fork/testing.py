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


PLAIN_FPS = 10


def write_plain_lerobot_dataset(root: Path, repo_id: str = "local/plain", pairs: int = 4, *, seed: int = 0,
                                labels: str | None = "next.success", video: bool = False, image: bool = False,
                                image_shape=(24, 32, 3), lengths=(40, 60), init_noise: float = 0.0,
                                state_names=None, file_episodes: int | None = None) -> dict:
    """A LeRobotDataset written with lerobot's own API (`LeRobotDataset.create` / `add_frame` / `save_episode` /
    `finalize`), as `lerobot-record` and `lerobot-eval` write them: per pair a success and then a failure from one
    initial state, the failure following the success's commands until a planted fork and then turning away.

    Features: observation.state [3] (gripper x, y, opening), observation.environment_state [2] (object x, y),
    action [3] (dx, dy, gripper command -1/+1), and per `labels`: "next.success" (bool, True on a success's last
    frame), "next.reward" (float32, 1 on a success's last frame), or None (no label feature). video=True adds an
    mp4 camera `observation.images.top` that draws the gripper and the object (image=True: the same camera as PNG
    frames in the data parquet). file_episodes=N: a new data file (and mp4 file) every N episodes, as lerobot's
    file-size rule starts one when the current file is full. init_noise > 0 perturbs each
    failure's initial state (logs without exact resets). Returns {"forks": {failure episode: planted fork},
    "success": {episode: bool}, "pair_id": {episode: pair}}.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    rng = np.random.default_rng(seed)
    features = {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": state_names or ["x", "y", "opening"]},
        "observation.environment_state": {"dtype": "float32", "shape": (2,), "names": ["object_x", "object_y"]},
        "action": {"dtype": "float32", "shape": (3,), "names": ["dx", "dy", "gripper"]},
    }
    if labels == "next.success":
        features["next.success"] = {"dtype": "bool", "shape": (1,), "names": None}
    elif labels == "next.reward":
        features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    elif labels is not None:
        raise ValueError(f"labels must be 'next.success', 'next.reward' or None, got {labels!r}")
    if video or image:  # an mp4 camera, or PNG frames stored in the data parquet
        features["observation.images.top"] = {"dtype": "video" if video else "image", "shape": tuple(image_shape),
                                              "names": ["height", "width", "channels"]}
    from lerobot_fork.datasets.source import video_backend

    dataset = LeRobotDataset.create(repo_id, fps=PLAIN_FPS, features=features, root=root, use_videos=video,
                                    video_backend=video_backend())
    out = {"forks": {}, "success": {}, "pair_id": {}}
    episode = 0
    try:
        for pair in range(pairs):
            obj = rng.uniform(-1, 1, size=2)
            start = np.array([*rng.uniform(-1, 1, size=2), 0.0])
            ts = int(rng.integers(*lengths))
            fork = int(rng.uniform(0.35, 0.6) * ts)
            tf = int(rng.integers(fork + 15, ts + 5))
            turn = rng.uniform(2.0, 4.0) * rng.choice([-1, 1])
            for success in (True, False):
                s0 = start + (0 if success else init_noise * rng.normal(size=3))
                states, actions = _point_attempt(s0, obj, ts if success else tf, None if success else (fork, turn), rng)
                for t in range(len(actions)):
                    frame = {"observation.state": states[t].astype(np.float32),
                             "observation.environment_state": obj.astype(np.float32),
                             "action": actions[t].astype(np.float32), "task": "reach the object"}
                    last = t == len(actions) - 1
                    if labels == "next.success":
                        frame["next.success"] = np.array([success and last])
                    elif labels == "next.reward":
                        frame["next.reward"] = np.array([1.0 if success and last else 0.0], np.float32)
                    if video or image:
                        frame["observation.images.top"] = _draw(states[t], obj, image_shape)
                    dataset.add_frame(frame)
                if file_episodes:  # lerobot starts a new file once the current one would pass these sizes
                    size = 1e-9 if episode % file_episodes == 0 else 1e3
                    dataset.meta.info.data_files_size_in_mb = dataset.meta.info.video_files_size_in_mb = size
                dataset.save_episode()
                out["success"][episode], out["pair_id"][episode] = success, pair
                if not success:
                    out["forks"][episode] = fork
                episode += 1
    finally:
        dataset.finalize()
    return out


def save_untrained_policy(path: Path, seed: int = 0) -> Path:
    """An untrained bc_rnn_gmm for the robosuite Can env's observations (state 9, environment state 14, action 7),
    saved with its processors at `path` as lerobot-train saves a checkpoint's pretrained_model."""
    import torch
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

    from lerobot_fork.policies.bc_rnn_gmm import (
        BCRNNGMMConfig,
        BCRNNGMMPolicy,
        make_bc_rnn_gmm_pre_post_processors,
    )

    torch.manual_seed(seed)
    policy = BCRNNGMMPolicy(BCRNNGMMConfig(
        device="cpu", rnn_hidden_dim=8, num_modes=2,
        input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (9,)),
                        OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (14,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (7,))}))
    policy.save_pretrained(path)
    for proc in make_bc_rnn_gmm_pre_post_processors(policy.config):
        proc.save_pretrained(path)
    return Path(path)


def _point_attempt(s0, obj, length, fork, rng):
    """States [T, 3] and actions [T, 3] of a point gripper moving toward `obj` (closing when near); after
    `fork` = (step, turn) it heads off at an angle `turn` (radians) instead."""
    state, states, actions = np.array(s0, np.float64), [], []
    for t in range(length):
        to_obj = obj - state[:2]
        heading = np.arctan2(to_obj[1], to_obj[0])
        if fork is not None and t >= fork[0]:
            heading += fork[1]
        speed = min(0.08, 0.5 * float(np.linalg.norm(to_obj)) + 0.02)
        grip = 1.0 if np.linalg.norm(to_obj) < 0.15 and fork is None else -1.0
        act = np.array([speed * np.cos(heading), speed * np.sin(heading), grip]) + [*rng.normal(0, 0.002, 2), 0]
        states.append(state.copy())
        actions.append(act)
        state = state + [act[0], act[1], 0.0]
        state[2] = min(1.0, max(0.0, state[2] + 0.2 * grip))
    return np.array(states), np.array(actions)


def _draw(state, obj, shape):
    """uint8 [H, W, 3]: a red block at the gripper, a green one at the object, brightness = opening."""
    h, w, _ = shape
    img = np.full(shape, 30, np.uint8)
    for (x, y), channel in ((state[:2], 0), (obj, 1)):
        r, c = int((1 - (y + 1.5) / 3) * (h - 4)), int((x + 1.5) / 3 * (w - 4))
        r, c = min(max(r, 0), h - 4), min(max(c, 0), w - 4)
        img[r:r + 4, c:c + 4, channel] = 120 + int(135 * state[2]) if channel == 0 else 220
    return img
