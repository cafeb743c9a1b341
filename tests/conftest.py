"""Shared fixtures: the LeRobotDataset converted from a RoboMimic-layout file of planted pairs."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from lerobot_fork.testing import write_planted_hdf5


@pytest.fixture
def planted_dataset(tmp_path):
    """planted_dataset(pairs=6, **kw) -> (hdf5 path, LeRobotDataset root, repo_id)."""
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    def make(pairs: int = 6, name: str = "planted", **kwargs):
        hdf5 = write_planted_hdf5(tmp_path / f"{name}.hdf5", pairs, **kwargs)
        root = tmp_path / f"{name}_lerobot"
        convert_robomimic(hdf5, f"local/{name}", root, min_length=15)  # let curate see short pairs
        return hdf5, root, f"local/{name}"

    return make
