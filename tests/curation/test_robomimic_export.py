"""`curate --format robomimic` read back by robomimic 0.5's own loader (praxis-robomimic, installed by
scripts/setup.sh without its heavy dependencies), and its BC training for one epoch on one filter key."""

import json
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.commands.curate import ROBOMIMIC_RULES
from lerobot_fork.curation.curate import CurateConfig, curate
from lerobot_fork.testing import KEYS

OBS_KEYS = tuple(KEYS)  # the planted files' low-dim keys


def _robomimic_dataset_module():
    """robomimic.utils.dataset; a skip only where scripts/setup.sh recorded that robomimic cannot be installed."""
    try:
        import robomimic.utils.dataset as dataset_utils
        from robomimic.utils import obs_utils
    except ImportError as err:
        marker = Path(sys.prefix) / ".robomimic-unavailable"
        if marker.is_file():
            pytest.skip(f"praxis-robomimic could not be installed here (scripts/setup.sh): {marker.read_text().strip()}")
        pytest.fail(f"robomimic is not importable ({err}); scripts/setup.sh installs praxis-robomimic==0.5.0")
    obs_utils.initialize_obs_modality_mapping_from_dict({"low_dim": list(OBS_KEYS)})
    return dataset_utils


@pytest.fixture
def export(planted_dataset, tmp_path):
    hdf5, root, repo = planted_dataset(4)
    out = tmp_path / "curated"
    res = curate(repo, root, "local/curated", out, CurateConfig(rule="cop_prefix"), report=False, progress=False,
                 robomimic_rules=ROBOMIMIC_RULES)
    return hdf5, out, res.table


def _sequence_dataset(dataset_utils, path, key, seq_length=10):
    return dataset_utils.SequenceDataset(
        hdf5_path=str(path), obs_keys=OBS_KEYS, action_keys=("actions",), dataset_keys=("actions", "rewards", "dones"),
        action_config={"actions": {"normalization": None}}, seq_length=seq_length, pad_seq_length=True,
        hdf5_cache_mode=None, filter_by_attribute=key, load_next_obs=True)


def test_robomimic_sequence_dataset_reads_every_filter_key(export):
    dataset_utils = _robomimic_dataset_module()
    source, out, _ = export
    path = out / "robomimic" / "curated.hdf5"
    with h5py.File(source) as f:
        source_demos = set(f["data"])
    with h5py.File(path) as f:
        assert set(f["mask"]) >= set(ROBOMIMIC_RULES) | {"train", "valid"}
        masks = {key: [n.decode() for n in f[f"mask/{key}"][:]] for key in ROBOMIMIC_RULES}
        lengths = {name: int(f[f"data/{name}"].attrs["num_samples"]) for name in f["data"]}
        for name in set(f["data"]) - source_demos:  # every new demo: a prefix (or copy) of its source demo
            attrs = f[f"data/{name}"].attrs
            demo, keep = str(attrs["lerobot_fork_source_demo"]), int(attrs["lerobot_fork_keep_len"])
            assert re.fullmatch(r"demo_[0-9]+", name) and demo in source_demos and lengths[name] == keep
            for key in ("actions", "rewards", "states", "obs/object", "next_obs/object"):
                np.testing.assert_array_equal(f[f"data/{name}/{key}"][:], f[f"data/{demo}/{key}"][:keep])
        assert int(f["data"].attrs["total"]) == sum(lengths.values())
    for key, names in masks.items():
        assert len(names) == len(set(names)), key  # a filter key is a set for robomimic
        ds = _sequence_dataset(dataset_utils, path, key)
        assert ds.n_demos == len(names) and sorted(ds.demos) == sorted(names), key
        assert len(ds) == sum(lengths[n] for n in names), key
        for index in (0, len(ds) - 1):
            item = ds[index]
            assert item["actions"].shape == (10, 7) and item["obs"]["object"].shape == (10, 14), key
            assert np.isfinite(item["actions"]).all()
        ds.close_and_delete_hdf5_handle()

    # the repeats of bc_success_equal_transitions are distinct demos holding the same frames
    repeated = masks["bc_success_equal_transitions"]
    with h5py.File(path) as f:
        sources = Counter(str(f[f"data/{n}"].attrs.get("lerobot_fork_source_demo", n)) for n in repeated)
    assert max(sources.values()) > 1 and len(repeated) > len(sources)


def test_cop_prefix_key_holds_the_curated_lerobot_frames(export):
    dataset_utils = _robomimic_dataset_module()
    _, out, table = export
    path = out / "robomimic" / "curated.hdf5"
    with h5py.File(path) as f:  # read before robomimic opens the file (it opens it in SWMR mode)
        source_of = {n: str(f[f"data/{n}"].attrs.get("lerobot_fork_source_demo", n)) for n in f["data"]}
    ds = _sequence_dataset(dataset_utils, path, "cop_prefix", seq_length=1)
    curated = LeRobotDataset("local/curated", root=out)
    hf = curated.hf_dataset.with_format("numpy")
    episodes = json.loads((out / "meta" / "lerobot_fork_curation.json").read_text())["episodes"]
    by_source = {f"demo_{e['source_episode_index']}": e for e in episodes}
    assert sorted(source_of[d] for d in ds.demos) == sorted(by_source) and len(ds.demos) == len(episodes)
    for demo in ds.demos:
        episode = by_source[source_of[demo]]
        a, b = (curated.meta.episodes["dataset_from_index"][episode["episode_index"]],
                curated.meta.episodes["dataset_to_index"][episode["episode_index"]])
        np.testing.assert_array_equal(ds.get_dataset_for_ep(demo, "actions").astype(np.float32),
                                      np.asarray(hf["action"][a:b]))
    kept = table[table.multiplicity > 0]
    assert len(ds) == int((kept.keep_len * kept.multiplicity).sum())
    assert pd.Series(ds._demo_id_to_demo_length).sum() == len(ds)
    ds.close_and_delete_hdf5_handle()


@pytest.mark.slow
def test_robomimic_bc_trains_one_epoch_on_a_filter_key(export, tmp_path):
    _robomimic_dataset_module()
    _, out, _ = export
    from robomimic.config import config_factory

    config = config_factory("bc")
    with config.values_unlocked():
        config.train.data = [{"path": str(out / "robomimic" / "curated.hdf5")}]
        config.train.hdf5_filter_key = "cop_prefix"
        config.train.output_dir = str(tmp_path / "bc")
        config.train.num_epochs, config.train.batch_size, config.train.seq_length = 1, 16, 1
        config.train.num_data_workers, config.train.cuda, config.train.hdf5_cache_mode = 0, False, None
        config.experiment.name = "cop_prefix_one_epoch"
        config.experiment.epoch_every_n_steps, config.experiment.validate = 5, False
        config.experiment.rollout.enabled, config.experiment.render_video = False, False
        config.experiment.logging.log_tb, config.experiment.logging.terminal_output_to_txt = False, False
        config.experiment.save.enabled = False
        config.observation.modalities.obs.low_dim = list(OBS_KEYS)
        config.algo.actor_layer_dims = (32, 32)
    cfg = tmp_path / "bc.json"
    cfg.write_text(config.dump())
    run = subprocess.run([sys.executable, "-m", "robomimic.scripts.train", "--config", str(cfg)],
                         capture_output=True, text=True, timeout=300, check=False,
                         env={**os.environ, "CUDA_VISIBLE_DEVICES": "", "WANDB_MODE": "disabled"})
    # robomimic's train script prints the error and exits 0 on failure: read what it says
    assert "finished run successfully!" in run.stdout, run.stdout[-3000:] + run.stderr[-3000:]
    assert "Train Epoch 1" in run.stdout and re.search(r'"Loss": [0-9.]+', run.stdout)
    assert list((tmp_path / "bc").rglob("last.pth"))
