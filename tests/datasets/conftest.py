"""Factory for tiny RoboMimic-layout HDF5 files (Can Paired shape: pairs of one success + one failure)."""

from __future__ import annotations

import pytest

from lerobot_fork.datasets.synthetic_robomimic import ENV_ARGS, build_demos, write_robomimic


@pytest.fixture
def make_robomimic(tmp_path):
    """make_robomimic(num_pairs=3, name=None, edit=None, env_args=..., masks=None, **build_kwargs) -> (path, demos).
    `edit(demos)` may change the arrays before they are written."""
    counter = iter(range(1000))

    def make(
        num_pairs: int = 3, *, name: str | None = None, edit=None, env_args=ENV_ARGS, masks=None, **kwargs
    ):
        demos = build_demos(num_pairs, **kwargs)
        if edit is not None:
            edit(demos)
        path = tmp_path / (name or f"source_{next(counter)}.hdf5")
        return write_robomimic(path, demos, env_args=env_args, masks=masks), demos

    return make
