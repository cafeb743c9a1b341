"""`plugins.cached_window_queries`: the same windows as lerobot's own `DatasetReader._query_hf_dataset`, only
inside the block (lerobot's function object is back afterwards, also after an error), and image features left
to lerobot (never held in memory)."""

import pytest
import torch
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.dataset_reader import DatasetReader
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.plugins import cached_window_queries, run_lerobot_entry
from lerobot_fork.testing import write_plain_lerobot_dataset

IMAGE = "observation.images.top"


def _items(ds) -> list[dict]:
    return [ds[i] for i in range(len(ds))]


def _assert_same(reference: list[dict], cached: list[dict]) -> None:
    assert len(cached) == len(reference)
    for a, b in zip(reference, cached, strict=True):
        assert a.keys() == b.keys()
        for key, value in a.items():
            if torch.is_tensor(value):
                assert value.dtype == b[key].dtype and torch.equal(value, b[key]), key
            else:
                assert value == b[key], key


def test_cached_window_queries_return_what_lerobot_returns_and_are_undone(make_config, make_dataset):
    original = DatasetReader._query_hf_dataset
    assert not getattr(original, "_lerobot_fork_cached", False)  # no earlier test left the patch installed
    root = make_dataset(lengths=(15, 12, 9))
    meta = LeRobotDatasetMetadata("local/ds", root=root)
    windows = resolve_delta_timestamps(make_config(), meta)
    for episodes in (None, [0, 2]):
        reference = _items(LeRobotDataset("local/ds", root=root, delta_timestamps=windows, episodes=episodes))
        with cached_window_queries():
            patched = DatasetReader._query_hf_dataset
            assert patched is not original and patched._lerobot_fork_cached
            with cached_window_queries():  # nested: installed once, left to the outer block
                assert DatasetReader._query_hf_dataset is patched
            assert DatasetReader._query_hf_dataset is patched
            cached = _items(LeRobotDataset("local/ds", root=root, delta_timestamps=windows, episodes=episodes))
        assert DatasetReader._query_hf_dataset is original
        assert len(cached) == (36 if episodes is None else 24)
        _assert_same(reference, cached)
        assert cached[14]["action"].shape == (10, 7) and cached[14]["action_is_pad"][1:].all()


def test_cached_window_queries_are_undone_after_an_error():
    original = DatasetReader._query_hf_dataset
    with pytest.raises(RuntimeError, match="inside"), cached_window_queries():
        assert DatasetReader._query_hf_dataset is not original
        raise RuntimeError("inside")
    assert DatasetReader._query_hf_dataset is original


def test_image_columns_go_through_lerobot_and_are_never_cached(tmp_path, monkeypatch):
    root = tmp_path / "plain"
    write_plain_lerobot_dataset(root, pairs=1, lengths=(40, 41), image=True)
    windows = {IMAGE: [-0.1, 0.0], "action": [0.0, 0.1, 0.2, 0.3]}  # 10 fps: frames t-1, t and t..t+3
    reference = _items(LeRobotDataset("local/plain", root=root, delta_timestamps=windows))
    lerobot_query, asked = DatasetReader._query_hf_dataset, []

    def spy(self, query_indices):  # lerobot's method, recording the keys it is asked for
        asked.extend(query_indices)
        return lerobot_query(self, query_indices)

    monkeypatch.setattr(DatasetReader, "_query_hf_dataset", spy)
    with cached_window_queries():
        ds = LeRobotDataset("local/plain", root=root, delta_timestamps=windows)
        cached = _items(ds)
    assert DatasetReader._query_hf_dataset is spy  # the method found on entry is back
    _assert_same(reference, cached)
    assert cached[0][IMAGE].shape == (2, 3, 24, 32) and cached[0]["action"].shape == (4, 3)
    assert set(asked) == {IMAGE}  # lerobot's own path read every image window, and nothing else
    assert set(ds.reader._lerobot_fork_columns[1]) == {"action"}  # only the low-dim column is in memory


def test_lerobot_entry_runs_inside_the_block_and_restores_it():
    original, seen = DatasetReader._query_hf_dataset, []

    def main():
        import sys

        seen.append((list(sys.argv), DatasetReader._query_hf_dataset))
        raise SystemExit(0)

    with pytest.raises(SystemExit):
        run_lerobot_entry("lerobot-train", main, ["--steps=1"])
    assert seen[0][0] == ["lerobot-train", "--steps=1"] and seen[0][1]._lerobot_fork_cached
    assert DatasetReader._query_hf_dataset is original
    run_lerobot_entry("lerobot-eval", lambda: seen.append(DatasetReader._query_hf_dataset), [], cached_windows=False)
    assert seen[1] is original and DatasetReader._query_hf_dataset is original
