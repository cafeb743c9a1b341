"""Writing the RoboMimic HDF5 layout (low-dim v1.5, as robomimic's dataset_states_to_obs writes it), plus the
ground truth of generated pairs, kept where robomimic readers ignore it (demo and file attributes).

    data.attrs: env_args (JSON), total (int), lerobot_fork_generator (JSON: seed, version, counts, redraws)
    data/demo_N/
        attrs: num_samples, model_file (MJCF xml, indentation stripped),
               lerobot_fork_pair_id (int), lerobot_fork_role ("success" | "failure"),
               lerobot_fork_true_fork (int step in this demo where the failure behaviour takes over; -1 if
                 undefined), lerobot_fork_command_fork (int: failures, the first step from the true fork on
                 whose noise-free command differs from the expert's; successes, = true_fork),
               lerobot_fork_failure_mode (str; "" for successes)
        states [T, S] f8, actions [T, 7] f8, rewards [T] f8, dones [T] i8,
        obs/<key> [T, d] f8, next_obs/<key> [T, d] f8   (images: [T, H, W, 3] u1)
    mask/<filter_key> = demo names (bytes), here train and valid
"""

from __future__ import annotations

import json
import re

import h5py
import numpy as np

from lerobot_fork.provenance import code_revision, environment

PAIR_ID_ATTR = "lerobot_fork_pair_id"
ROLE_ATTR = "lerobot_fork_role"
TRUE_FORK_ATTR = "lerobot_fork_true_fork"
COMMAND_FORK_ATTR = "lerobot_fork_command_fork"
FAILURE_MODE_ATTR = "lerobot_fork_failure_mode"
GENERATOR_ATTR = "lerobot_fork_generator"
TIMING_ATTR = "lerobot_fork_generator_timing"  # wall-clock figures of files made before session 5; newer files keep
# them out (the generate command prints them), so that a seed and a code revision give the same file, byte for byte
REVISION_ATTR = "lerobot_fork_code_revision"  # provenance.code_revision() of the code that wrote the file
ENVIRONMENT_ATTR = "lerobot_fork_environment"  # provenance.environment(): packages and CPU that wrote it


def demo_name(index: int) -> str:
    return f"demo_{index}"


COMPRESS_MIN_BYTES = 512  # smaller arrays stay contiguous: there a chunk index costs more than gzip saves


_CONTENT_TYPE = re.compile(r' content_type="[^"]*"')


def compact_xml(xml: str) -> str:
    """The MJCF without indentation and blank lines (MJCF has no significant text content): ~8 % smaller.
    Mesh `content_type` attributes are dropped: MuJoCo's saved XML writes them or not depending on what the
    process compiled before (seen between a fresh worker and a long-lived test process), which would make the
    same seed give different files; MuJoCo infers the type from the file extension anyway."""
    xml = _CONTENT_TYPE.sub("", xml)
    return "\n".join(line.strip() for line in xml.splitlines() if line.strip())


def _dataset(group: h5py.Group, name: str, array: np.ndarray, compression: str | None) -> None:
    array = np.asarray(array)
    compress = compression is not None and array.nbytes >= COMPRESS_MIN_BYTES
    kwargs = {"compression": compression, "shuffle": True} if compress else {}
    group.create_dataset(name, data=array, **kwargs)


def write_demo(
    data: h5py.Group,
    name: str,
    *,
    states: np.ndarray,  # [T, S]
    actions: np.ndarray,  # [T, 7]
    rewards: np.ndarray,  # [T]
    dones: np.ndarray,  # [T]
    obs: dict[str, np.ndarray],  # key -> [T, ...]
    next_obs: dict[str, np.ndarray],  # key -> [T, ...]
    model_xml: str,
    pair_id: int,
    role: str,
    true_fork: int,
    failure_mode: str,
    command_fork: int | None = None,
    compression: str | None = "gzip",
) -> h5py.Group:
    demo = data.create_group(name)
    _dataset(demo, "states", np.asarray(states, dtype=np.float64), compression)
    _dataset(demo, "actions", np.asarray(actions, dtype=np.float64), compression)
    _dataset(demo, "rewards", np.asarray(rewards, dtype=np.float64), compression)
    _dataset(demo, "dones", np.asarray(dones, dtype=np.int64), compression)
    for group_name, observations in (("obs", obs), ("next_obs", next_obs)):
        group = demo.create_group(group_name)
        for key in sorted(observations):
            _dataset(group, key, observations[key], compression)
    demo.attrs["num_samples"] = int(np.asarray(actions).shape[0])
    demo.attrs["model_file"] = compact_xml(model_xml)
    demo.attrs[PAIR_ID_ATTR] = int(pair_id)
    demo.attrs[ROLE_ATTR] = role
    demo.attrs[TRUE_FORK_ATTR] = int(true_fork)
    if command_fork is not None:
        demo.attrs[COMMAND_FORK_ATTR] = int(command_fork)
    demo.attrs[FAILURE_MODE_ATTR] = failure_mode
    return demo


def write_header(f: h5py.File, *, env_args: dict, total: int, generator: dict) -> None:
    data = f.require_group("data")
    data.attrs["env_args"] = json.dumps(env_args)
    data.attrs["total"] = int(total)
    data.attrs[GENERATOR_ATTR] = json.dumps(generator, sort_keys=True)
    data.attrs[REVISION_ATTR] = json.dumps(code_revision(), sort_keys=True)
    data.attrs[ENVIRONMENT_ATTR] = json.dumps(environment(), sort_keys=True)


def write_masks(f: h5py.File, masks: dict[str, list[str]]) -> None:
    group = f.require_group("mask")
    for key, names in masks.items():
        group.create_dataset(key, data=np.array([n.encode() for n in names], dtype="S"))


def read_ground_truth(path) -> list[dict]:
    """The generator's ground truth per demo, in file order: name, pair_id, role, true_fork, command_fork (None in
    files from before it was recorded), failure_mode."""
    with h5py.File(path, "r") as f:
        names = sorted(f["data"].keys(), key=lambda n: int(n.split("_")[-1]))
        return [
            {
                "name": n,
                "pair_id": int(f["data"][n].attrs[PAIR_ID_ATTR]),
                "role": str(f["data"][n].attrs[ROLE_ATTR]),
                "true_fork": int(f["data"][n].attrs[TRUE_FORK_ATTR]),
                "command_fork": (int(f["data"][n].attrs[COMMAND_FORK_ATTR])
                                 if COMMAND_FORK_ATTR in f["data"][n].attrs else None),
                "failure_mode": str(f["data"][n].attrs[FAILURE_MODE_ATTR]),
            }
            for n in names
        ]
