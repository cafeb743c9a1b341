"""`batched_items`: inside the block `LeRobotDataset.__getitems__` gives exactly lerobot's own items (through a
torch DataLoader too), only while lerobot's item path is the mirrored one; outside it lerobot is untouched."""

import logging

import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.sampler import EpisodeAwareSampler

from lerobot_fork.datasets import batched_items as module
from lerobot_fork.datasets.batched_items import batched_items, mirrored_lerobot
from lerobot_fork.plugins import run_lerobot_entry
from lerobot_fork.testing import write_plain_lerobot_dataset

IMAGE = "observation.images.top"
WINDOWS = {"observation.state": [-0.1, 0.0], "action": [0.1 * k for k in range(10)]}  # 10 fps: t-1..t, t..t+9


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("batched") / "plain"
    write_plain_lerobot_dataset(root, pairs=2)
    return root


def _assert_same(reference: list[dict], got: list[dict]) -> None:
    assert len(got) == len(reference)
    for a, b in zip(reference, got, strict=True):
        assert list(a) == list(b)  # same keys in the same order
        for key, value in a.items():
            if torch.is_tensor(value):
                assert value.dtype == b[key].dtype and value.shape == b[key].shape, key
                assert torch.equal(value, b[key]), key
            else:
                assert value == b[key], key


def test_the_installed_lerobot_is_the_mirrored_one():
    """Fails when lerobot changes a method `_gather` reproduces: read the new item path, mend `_gather` if its
    behaviour changed, and record the new source hashes in MIRRORED_SOURCES."""
    assert mirrored_lerobot() == []


@pytest.mark.parametrize("windows", [None, WINDOWS])
@pytest.mark.parametrize("episodes", [None, [0, 3]])
def test_batches_are_lerobots_own_items(root, windows, episodes):
    ds = LeRobotDataset("local/plain", root=root, delta_timestamps=windows, episodes=episodes)
    indices = [5, 0, len(ds) - 1, 12, 13, 5, 7]
    reference = [ds[i] for i in indices]
    with batched_items() as installed:
        assert installed and hasattr(LeRobotDataset, "__getitems__")
        got = ds.__getitems__(indices)
        _assert_same(reference, got)
        if windows:
            assert got[2]["action_is_pad"][1:].all() and got[1]["observation.state_is_pad"].tolist() == [True, False]
    assert not hasattr(LeRobotDataset, "__getitems__")


def test_a_dataloader_collates_the_same_batches(root):
    ds = LeRobotDataset("local/plain", root=root, delta_timestamps=WINDOWS)

    def batches():
        sampler = EpisodeAwareSampler(ds.meta.episodes["dataset_from_index"], ds.meta.episodes["dataset_to_index"],
                                      shuffle=True, seed=3)
        return list(torch.utils.data.DataLoader(ds, batch_size=16, sampler=sampler, num_workers=0))

    reference = batches()
    with batched_items():
        seen = []
        original = module._gather
        try:
            module._gather = lambda cols, idx: seen.append(len(idx)) or original(cols, idx)
            got = batches()
        finally:
            module._gather = original
    assert seen and sum(seen) == len(ds)  # the DataLoader fetched through the batched path
    _assert_same(reference, got)


def test_camera_datasets_keep_lerobots_per_item_path(tmp_path):
    root = tmp_path / "img"
    write_plain_lerobot_dataset(root, pairs=1, image=True)
    windows = {IMAGE: [-0.1, 0.0], "action": [0.0, 0.1]}
    ds = LeRobotDataset("local/plain", root=root, delta_timestamps=windows)
    reference = [ds[i] for i in (3, 0, 20)]
    with batched_items():
        got = ds.__getitems__([3, 0, 20])
        assert ds.reader._lerobot_fork_batched is False  # no column held in memory
    _assert_same(reference, got)


def test_a_changed_lerobot_turns_it_off_with_the_reason(monkeypatch):
    monkeypatch.setitem(module.MIRRORED_SOURCES, "DatasetReader.get_item", "0" * 64)
    messages = []
    handler = logging.Handler()
    handler.emit = lambda record: messages.append(record.getMessage())
    module.log.addHandler(handler)
    try:
        with batched_items() as installed:
            assert not installed and not hasattr(LeRobotDataset, "__getitems__")
    finally:
        module.log.removeHandler(handler)
    assert len(messages) == 1 and "DatasetReader.get_item changed" in messages[0]


def test_nested_and_error_exits_remove_it():
    with pytest.raises(RuntimeError, match="inside"), batched_items():
        with batched_items():
            installed = LeRobotDataset.__getitems__
        assert LeRobotDataset.__getitems__ is installed  # left to the outer block
        raise RuntimeError("inside")
    assert not hasattr(LeRobotDataset, "__getitems__")


def test_lerobot_entry_runs_inside_the_block():
    seen = []

    def main():
        import sys

        seen.append((list(sys.argv), hasattr(LeRobotDataset, "__getitems__")))
        raise SystemExit(0)

    with pytest.raises(SystemExit):
        run_lerobot_entry("lerobot-train", main, ["--steps=1"])
    assert seen == [(["lerobot-train", "--steps=1"], True)] and not hasattr(LeRobotDataset, "__getitems__")
    run_lerobot_entry("lerobot-eval", lambda: seen.append(hasattr(LeRobotDataset, "__getitems__")), [],
                      batched=False)
    assert seen[1] is False
