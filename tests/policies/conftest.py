"""Factories for tiny bc_rnn_gmm configs and tiny LeRobot datasets with the Can dataset's features."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_fork.policies.bc_rnn_gmm import BCRNNGMMConfig

STATE_DIM, ENV_DIM, ACTION_DIM = 9, 14, 7
FEATURES = {
    OBS_STATE: {"dtype": "float32", "shape": (STATE_DIM,), "names": None},
    OBS_ENV_STATE: {"dtype": "float32", "shape": (ENV_DIM,), "names": None},
    ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
}


@pytest.fixture
def make_config():
    def make(**overrides) -> BCRNNGMMConfig:
        kwargs = {
            "device": "cpu",
            "rnn_hidden_dim": 16,
            "input_features": {
                OBS_STATE: PolicyFeature(FeatureType.STATE, (STATE_DIM,)),
                OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (ENV_DIM,)),
            },
            "output_features": {ACTION: PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
        }
        kwargs.update(overrides)
        return BCRNNGMMConfig(**kwargs)

    return make


@pytest.fixture
def make_dataset(tmp_path):
    """A LeRobot dataset at tmp_path/<name> with random frames, and a lerobot_fork sidecar with env_args."""

    def make(name: str = "ds", lengths=(15, 12), seed: int = 0):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        from lerobot_fork.sim.robosuite_can import default_env_args

        root = tmp_path / name
        ds = LeRobotDataset.create(
            repo_id=f"local/{name}", fps=20, features=FEATURES, root=root, use_videos=False
        )
        rng = np.random.default_rng(seed)
        for length in lengths:
            for _ in range(length):
                ds.add_frame(
                    {
                        OBS_STATE: rng.normal(size=STATE_DIM).astype(np.float32),
                        OBS_ENV_STATE: rng.normal(size=ENV_DIM).astype(np.float32),
                        ACTION: rng.uniform(-1, 1, ACTION_DIM).astype(np.float32),
                        "task": "PickPlaceCan",
                    }
                )
            ds.save_episode()
        ds.finalize()
        (root / "meta" / "lerobot_fork.json").write_text(
            json.dumps({"source": {"env_args": default_env_args()}})
        )
        return root

    return make
