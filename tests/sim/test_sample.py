"""The bundled 12-pair sample (src/lerobot_fork/data/can_paired_sample.hdf5): small, complete, labelled."""

import json

import h5py
import numpy as np

from lerobot_fork.data import CAN_PAIRED_SAMPLE
from lerobot_fork.sim.expert import FAILURE_MODES
from lerobot_fork.sim.robomimic_file import GENERATOR_ATTR, read_ground_truth

# Regenerate with: lerobot-fork generate can-paired --pairs 12 --seed 7 --failure-modes toss,drop,wrong_bin,miss
#                  --out src/lerobot_fork/data/can_paired_sample.hdf5


def test_sample_is_small_and_made_by_the_documented_command():
    assert CAN_PAIRED_SAMPLE.stat().st_size <= 5_000_000
    with h5py.File(CAN_PAIRED_SAMPLE, "r") as f:
        generator = json.loads(f["data"].attrs[GENERATOR_ATTR])
    assert (generator["pairs"], generator["seed"], tuple(generator["failure_modes"])) == (12, 7, FAILURE_MODES)
    assert generator["mode_counts"] == {m: 3 for m in FAILURE_MODES}


def test_sample_ground_truth_and_labels():
    truth = read_ground_truth(CAN_PAIRED_SAMPLE)
    assert len(truth) == 24 and sorted({t["pair_id"] for t in truth}) == list(range(12))
    with h5py.File(CAN_PAIRED_SAMPLE, "r") as f:
        for t in truth:
            rewards = f["data"][t["name"]]["rewards"][()]
            T = len(rewards)
            assert (rewards.sum() > 0) == (t["role"] == "success")
            if t["role"] == "failure":
                assert t["failure_mode"] in FAILURE_MODES and 0 < t["true_fork"] <= t["command_fork"] < T
            assert np.isfinite(f["data"][t["name"]]["obs/object"][()]).all()
