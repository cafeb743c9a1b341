import torch
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.dataset_reader import DatasetReader
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.plugins import use_cached_window_queries


def test_cached_window_queries_return_what_lerobot_returns(make_config, make_dataset, monkeypatch):
    # lerobot's own method, also when an earlier test in this process already installed the cached one
    original = getattr(DatasetReader._query_hf_dataset, "_lerobot_fork_original", DatasetReader._query_hf_dataset)
    root = make_dataset(lengths=(15, 12, 9))
    meta = LeRobotDatasetMetadata("local/ds", root=root)
    windows = resolve_delta_timestamps(make_config(), meta)
    for episodes in (None, [0, 2]):
        monkeypatch.setattr(DatasetReader, "_query_hf_dataset", original)  # restored after the test too
        ds = LeRobotDataset("local/ds", root=root, delta_timestamps=windows, episodes=episodes)
        reference = [ds[i] for i in range(len(ds))]
        use_cached_window_queries()
        use_cached_window_queries()  # idempotent: wraps once
        assert DatasetReader._query_hf_dataset is not original
        assert DatasetReader._query_hf_dataset._lerobot_fork_cached
        ds = LeRobotDataset("local/ds", root=root, delta_timestamps=windows, episodes=episodes)
        cached = [ds[i] for i in range(len(ds))]
        assert len(cached) == len(reference) == (36 if episodes is None else 24)
        for a, b in zip(reference, cached, strict=True):
            assert a.keys() == b.keys()
            for key, value in a.items():
                if torch.is_tensor(value):
                    assert value.dtype == b[key].dtype and torch.equal(value, b[key]), key
                else:
                    assert value == b[key], key
        assert cached[14]["action"].shape == (10, 7) and cached[14]["action_is_pad"][1:].all()
