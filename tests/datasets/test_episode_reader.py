"""EpisodeReader reads what LeRobotDataset holds, episode by episode, from datasets written by lerobot's API."""

import numpy as np
import pyarrow.parquet as pq
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.datasets.episode_reader import EpisodeReader
from lerobot_fork.errors import ForkError
from lerobot_fork.testing import write_plain_lerobot_dataset

REPO = "local/plain"
KEYS = ["observation.state", "observation.environment_state", "action", "next.success", "frame_index", "index"]


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    root = tmp_path_factory.mktemp("reader") / "plain"
    write_plain_lerobot_dataset(root, REPO, pairs=4, seed=5)
    return root


def _hf_rows(root):
    ds = LeRobotDataset(REPO, root=root, video_backend="pyav")
    hf = ds.hf_dataset.with_format("numpy")
    spans = list(zip(ds.meta.episodes["dataset_from_index"], ds.meta.episodes["dataset_to_index"]))
    return hf, spans


def test_every_episode_equals_lerobots_rows(plain):
    hf, spans = _hf_rows(plain)
    reader = EpisodeReader(plain)
    assert reader.total_episodes == len(spans)
    for ep, (a, b) in enumerate(spans):
        got = reader.arrays(ep, KEYS)
        assert reader.length(ep) == b - a
        for key in KEYS:
            want = np.asarray(hf[key][a:b])
            assert got[key].shape == want.shape, key
            np.testing.assert_array_equal(got[key], want, err_msg=f"episode {ep} {key}")
        np.testing.assert_array_equal(reader.columns(ep, ["observation.state", "action"], stop=5),
                                      np.concatenate([hf["observation.state"][a:a + 5],
                                                      hf["action"][a:a + 5]], 1).astype(np.float64))


def test_episodes_across_row_groups(plain, tmp_path):
    """A data file written with small row groups (not lerobot's one per episode) still reads each episode."""
    import shutil

    root = tmp_path / "regrouped"
    shutil.copytree(plain, root)
    for path in (root / "data").glob("*/*.parquet"):
        pq.write_table(pq.read_table(path), path, row_group_size=7)
    assert pq.ParquetFile(next((root / "data").glob("*/*.parquet"))).metadata.num_row_groups > 8
    want, got = EpisodeReader(plain), EpisodeReader(root)
    for ep in range(want.total_episodes):
        for stop in (None, 1, 8, 15):
            np.testing.assert_array_equal(got.columns(ep, ["action"], stop), want.columns(ep, ["action"], stop))


def test_files_reopened_after_eviction_read_the_same(tmp_path):
    """Several data files, at most one open: every episode read twice over, each read reopening a file."""
    root = tmp_path / "files"
    write_plain_lerobot_dataset(root, REPO, pairs=3, seed=5, file_episodes=2)
    assert len(list((root / "data").glob("*/*.parquet"))) == 3
    hf, spans = _hf_rows(root)
    reader = EpisodeReader(root, max_open=1)
    for ep in [0, 2, 4, 1, 3, 5, 0, 5]:
        a, b = spans[ep]
        np.testing.assert_array_equal(reader.columns(ep, ["action"]), np.asarray(hf["action"][a:b], np.float64))
        assert len(reader._open) == 1


def test_bad_episode_and_damaged_file_are_named(plain, tmp_path):
    import shutil

    with pytest.raises(ForkError, match="no episode 99"):
        EpisodeReader(plain).table(99)
    root = tmp_path / "damaged"
    shutil.copytree(plain, root)
    path = next((root / "data").glob("*/*.parquet"))
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ForkError) as err:
        EpisodeReader(root).table(0)
    assert str(path) in str(err.value)
