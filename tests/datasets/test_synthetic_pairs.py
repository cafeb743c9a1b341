"""Synthetic paired datasets for scale runs: what lerobot reads back, labels, determinism."""

import numpy as np
import pandas as pd
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.datasets.synthetic_pairs import episode_order, synthetic_pair, write_synthetic_pairs


def test_lerobot_reads_it_and_labels_match(tmp_path):
    out = write_synthetic_pairs(tmp_path / "syn", "local/syn", pairs=6, seed=2, dim=5, adim=3, progress=False)
    ds = LeRobotDataset("local/syn", root=tmp_path / "syn", video_backend="pyav")
    labels = pd.read_parquet(out["labels"])
    assert ds.meta.total_episodes == 12 == len(labels)
    assert sorted(labels.pair_id.value_counts().unique()) == [2]  # each pair: one success, one failure
    hf = ds.hf_dataset.with_format("numpy")
    order = episode_order(6, 2)
    for ep in range(12):
        a, b = ds.meta.episodes["dataset_from_index"][ep], ds.meta.episodes["dataset_to_index"][ep]
        pair, failure = divmod(int(order[ep]), 2)
        assert labels.pair_id[ep] == pair and labels.success[ep] == (not failure)
        _, act_s, _, act_f, fork = synthetic_pair(2, pair, dim=5, adim=3)
        np.testing.assert_allclose(hf["action"][a:b], (act_f if failure else act_s).astype(np.float32))
        assert bool(hf["next.success"][a:b].any()) == (not failure)
        if failure:
            assert out["forks"][ep] == fork


def test_same_seed_same_files_other_seed_other_data(tmp_path):
    a = write_synthetic_pairs(tmp_path / "a", pairs=3, seed=1, progress=False)
    b = write_synthetic_pairs(tmp_path / "b", pairs=3, seed=1, progress=False)
    write_synthetic_pairs(tmp_path / "c", pairs=3, seed=4, progress=False)
    data = min((tmp_path / "a" / "data").glob("*/*.parquet")).relative_to(tmp_path / "a")
    assert (tmp_path / "a" / data).read_bytes() == (tmp_path / "b" / data).read_bytes()
    assert (tmp_path / "a" / data).read_bytes() != (tmp_path / "c" / data).read_bytes()
    assert a["forks"] == b["forks"]
    assert (tmp_path / "a" / "meta" / "stats.json").read_text() == (tmp_path / "b" / "meta" / "stats.json").read_text()
